//! The four macro-actions and sets of them.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Nominal rotation of a turn action: 30 degrees, in radians.
pub const TURN: f64 = std::f64::consts::PI / 6.0;

/// Nominal translation of a forward action in metres.
pub const STEP: f64 = 0.40;

/// A macro-action. Serialised as its code: 0 stay, 1 rotate left (counter-
/// clockwise) by 30 degrees, 2 rotate right by 30 degrees, 3 forward 0.40 m.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(into = "u8", try_from = "u8")]
pub enum Action {
    /// Do nothing.
    Stay = 0,
    /// Rotate counter-clockwise by 30 degrees.
    Left = 1,
    /// Rotate clockwise by 30 degrees.
    Right = 2,
    /// Turn slightly (noise only), then move 0.40 m along the new heading.
    Forward = 3,
}

impl Action {
    /// All actions in code order.
    pub const ALL: [Action; 4] = [Action::Stay, Action::Left, Action::Right, Action::Forward];

    /// The action's code (0..4).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The action with this code.
    pub fn from_code(code: u8) -> Result<Action, SimError> {
        match code {
            0 => Ok(Action::Stay),
            1 => Ok(Action::Left),
            2 => Ok(Action::Right),
            3 => Ok(Action::Forward),
            _ => Err(SimError::BadAction { code }),
        }
    }

    /// Left and right exchanged (the action that undoes a rotation when the
    /// path is walked backwards); stay and forward unchanged.
    pub const fn mirrored(self) -> Action {
        match self {
            Action::Left => Action::Right,
            Action::Right => Action::Left,
            a => a,
        }
    }

    /// One-letter name: S, L, R, F.
    pub const fn letter(self) -> char {
        match self {
            Action::Stay => 'S',
            Action::Left => 'L',
            Action::Right => 'R',
            Action::Forward => 'F',
        }
    }
}

impl From<Action> for u8 {
    fn from(a: Action) -> u8 {
        a.code()
    }
}

impl TryFrom<u8> for Action {
    type Error = SimError;
    fn try_from(code: u8) -> Result<Self, Self::Error> {
        Action::from_code(code)
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Action::Stay => "stay",
            Action::Left => "left",
            Action::Right => "right",
            Action::Forward => "forward",
        };
        f.write_str(name)
    }
}

/// A set of actions as a 4-bit mask: bit `a.code()` is set for each member
/// (bit 0 stay, bit 1 left, bit 2 right, bit 3 forward). This is the
/// good-action label stored with every training step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ActionMask(pub u8);

impl ActionMask {
    /// The empty set.
    pub const EMPTY: ActionMask = ActionMask(0);

    /// The set holding one action.
    pub const fn only(a: Action) -> ActionMask {
        ActionMask(1 << a as u8)
    }

    /// Add an action.
    pub fn insert(&mut self, a: Action) {
        self.0 |= 1 << a.code();
    }

    /// Is `a` a member?
    pub const fn contains(self, a: Action) -> bool {
        self.0 & (1 << a as u8) != 0
    }

    /// No member at all (the goal is unreachable from the pose).
    pub const fn is_empty(self) -> bool {
        self.0 & 0b1111 == 0
    }

    /// Number of members.
    pub const fn len(self) -> u32 {
        (self.0 & 0b1111).count_ones()
    }

    /// Members in code order.
    pub fn iter(self) -> impl Iterator<Item = Action> {
        Action::ALL.into_iter().filter(move |a| self.contains(*a))
    }

    /// The `i`-th member in code order.
    pub fn nth(self, i: usize) -> Option<Action> {
        self.iter().nth(i)
    }
}

impl fmt::Display for ActionMask {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("{")?;
        for (i, a) in self.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{}", a.letter())?;
        }
        f.write_str("}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_serde() {
        for a in Action::ALL {
            assert_eq!(Action::from_code(a.code()).unwrap(), a);
        }
        assert!(Action::from_code(4).is_err());
        let json = serde_json::to_string(&vec![Action::Stay, Action::Forward]).unwrap();
        assert_eq!(json, "[0,3]");
        let back: Vec<Action> = serde_json::from_str("[1,2]").unwrap();
        assert_eq!(back, vec![Action::Left, Action::Right]);
        assert!(serde_json::from_str::<Action>("7").is_err());
    }

    #[test]
    fn masks() {
        let mut m = ActionMask::EMPTY;
        assert!(m.is_empty());
        m.insert(Action::Left);
        m.insert(Action::Forward);
        assert_eq!(m.0, 0b1010);
        assert_eq!(m.len(), 2);
        assert!(m.contains(Action::Forward) && !m.contains(Action::Stay));
        assert_eq!(
            m.iter().collect::<Vec<_>>(),
            vec![Action::Left, Action::Forward]
        );
        assert_eq!(m.to_string(), "{L,F}");
        assert_eq!(ActionMask::only(Action::Stay).0, 1);
    }

    #[test]
    fn mirror() {
        assert_eq!(Action::Left.mirrored(), Action::Right);
        assert_eq!(Action::Right.mirrored(), Action::Left);
        assert_eq!(Action::Forward.mirrored(), Action::Forward);
        assert_eq!(Action::Stay.mirrored(), Action::Stay);
    }
}
