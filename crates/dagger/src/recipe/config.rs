//! The recipe config (`configs/recipe/*.toml`): the data, the train config
//! every phase starts from, the validation suites that choose each
//! phase's model, and the phases in order.

use std::path::{Path, PathBuf};

use rpf_train::TrainConfig;
use serde::{Deserialize, Serialize};

use crate::error::DaggerError;

/// What a phase does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PhaseKind {
    /// The whole network (phi included) trains `steps` on the data so far;
    /// the first phase starts from fresh weights (or `start_phi`).
    Train,
    /// DAgger rounds of the whole network: each round rolls out the
    /// current model mixed with the expert (`beta`, one share per round),
    /// adds the labelled roll-outs to the data and trains `steps` on all of it.
    Dagger,
    /// phi's features of every training image so far, computed once with
    /// the current model's phi and kept in the feature cache.
    Cache,
    /// The controller trains `steps` with phi frozen at the current model,
    /// on the cached features (`fresh_controller`: all weights but phi
    /// start new, e.g. a wider controller).
    Frozen,
    /// DAgger rounds with phi frozen: roll-outs, their features added to
    /// the cache, `steps` of controller training per round.
    FrozenDagger,
    /// phi refreshed: the whole network trains `steps` on all the data so
    /// far, then the cache is recomputed for the new phi.
    Refresh,
}

impl PhaseKind {
    /// The name in configs and records.
    pub fn as_str(self) -> &'static str {
        match self {
            PhaseKind::Train => "train",
            PhaseKind::Dagger => "dagger",
            PhaseKind::Cache => "cache",
            PhaseKind::Frozen => "frozen",
            PhaseKind::FrozenDagger => "frozen-dagger",
            PhaseKind::Refresh => "refresh",
        }
    }

    /// Whether it has DAgger rounds.
    pub fn has_rounds(self) -> bool {
        matches!(self, PhaseKind::Dagger | PhaseKind::FrozenDagger)
    }

    /// Whether it trains (and so needs `steps`).
    pub fn trains(self) -> bool {
        self != PhaseKind::Cache
    }

    /// Whether its training keeps phi frozen on cached features.
    pub fn frozen(self) -> bool {
        matches!(self, PhaseKind::Frozen | PhaseKind::FrozenDagger)
    }
}

/// Which of a phase's candidates becomes its model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Choose {
    /// The highest mean closed-loop success on the selection suites among
    /// the model the phase started from and every model it trained (each
    /// round's, for DAgger phases); ties go to the earlier one.
    #[default]
    Best,
    /// The last model the phase trained.
    Last,
}

/// One phase of a recipe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseConfig {
    /// Its name: the run directory `OUT/<index>-<name>` and its records.
    pub name: String,
    /// What it does.
    pub kind: PhaseKind,
    /// Training steps (of each round, for DAgger phases).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub steps: u64,
    /// DAgger phases: the expert's share of the actions in each round's
    /// roll-outs, one entry per round, each in [0, 1].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beta: Vec<f64>,
    /// Train-config overrides of this phase's runs (`KEY=VALUE`, as
    /// `rpf train --set`): learning rate, batch size, validation.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<String>,
    /// Frozen phases: all weights but phi start new.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fresh_controller: bool,
    /// `model.*` overrides that hold from this phase on (a wider
    /// controller): only where the network starts new (the first phase,
    /// or a frozen phase with `fresh_controller`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub model: Vec<String>,
    /// How its model is chosen.
    #[serde(default)]
    pub choose: Choose,
    /// One more candidate (with `choose = "best"`): the mean of the weights
    /// of the model the phase started from and of every model it trained
    /// (each round's), saved as `OUT/<index>-<name>/average/model`. Rounds
    /// fine-tuned from one another lie in one basin, and their mean is
    /// often steadier than any of them. Left out of the serialised config
    /// when off, so recipes written before it keep their hashes.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub average: bool,
}

fn is_zero(x: &u64) -> bool {
    *x == 0
}

/// The validation suites that choose each phase's model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectConfig {
    /// Frozen eval manifests (validation houses only, never a test suite).
    pub suites: Vec<PathBuf>,
    /// Root of generated scenes (missing houses are regenerated there).
    #[serde(default = "default_scenes")]
    pub scenes: PathBuf,
}

fn default_scenes() -> PathBuf {
    PathBuf::from("datasets/scenes")
}

fn default_features() -> PathBuf {
    PathBuf::from("datasets/features")
}

/// A training recipe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecipeConfig {
    /// The train config every run starts from (model, optimiser,
    /// checkpoints, in-run validation); the recipe sets its data, seed,
    /// steps, starting weights and feature cache.
    pub train: PathBuf,
    /// The expert data (datagen config): made first, the first phase's data.
    pub data: PathBuf,
    /// More expert data (datagen configs), made after `data` and added to
    /// it: houses of another size, longer references. Left out of the
    /// serialised config when empty, so recipes written before it keep
    /// their hashes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more_data: Vec<PathBuf>,
    /// The validation-loss data (datagen config): made first, the train
    /// runs' `val.manifest`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_data: Option<PathBuf>,
    /// The roll-outs of every DAgger round (datagen config): named
    /// `<name>-<phase>-r<round>`, seeded by its seed plus the round's
    /// number over the whole recipe (new references every round).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollouts: Option<PathBuf>,
    /// More roll-outs of every DAgger round (datagen configs), made after
    /// `rollouts`' and named and seeded the same way: e.g. long references
    /// in large houses beside the standard ones. Needs `rollouts`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more_rollouts: Vec<PathBuf>,
    /// A saved model whose phi the first phase starts from (committed
    /// perception weights), the rest of the network new.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_phi: Option<PathBuf>,
    /// A saved model the recipe continues, whole (phi and controller, its
    /// architecture and variant): the first phase starts from all of its
    /// weights, e.g. to go on training a committed model on new data. Not
    /// with `start_phi`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_model: Option<PathBuf>,
    /// Root of the feature cache of the frozen phases.
    #[serde(default = "default_features")]
    pub features: PathBuf,
    /// Model selection.
    pub select: SelectConfig,
    /// The phases, in order.
    pub phase: Vec<PhaseConfig>,
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
}

impl RecipeConfig {
    /// Read and check a config file (the checks that need no other file;
    /// [`crate::recipe::run`] checks the configs it names before anything
    /// trains).
    pub fn read(path: &Path) -> Result<Self, DaggerError> {
        let err = |message: String| DaggerError::Config {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let cfg: RecipeConfig = toml::from_str(&text).map_err(|e| err(e.message().to_string()))?;
        cfg.check().map_err(err)?;
        Ok(cfg)
    }

    /// The checks of one recipe's own values.
    pub fn check(&self) -> Result<(), String> {
        if self.phase.is_empty() {
            return Err("the recipe has no [[phase]]".into());
        }
        if self.select.suites.is_empty() {
            return Err("select.suites names no validation suite".into());
        }
        if self.start_phi.is_some() && self.start_model.is_some() {
            return Err("give start_phi or start_model, not both".into());
        }
        if !self.more_rollouts.is_empty() && self.rollouts.is_none() {
            return Err("more_rollouts adds to rollouts: give rollouts too".into());
        }
        let mut has_model = self.start_phi.is_some() || self.start_model.is_some();
        for (i, p) in self.phase.iter().enumerate() {
            let at = |m: String| format!("phase {} ({:?}): {m}", i + 1, p.name);
            if !valid_name(&p.name) {
                return Err(at("a name is lower-case letters, digits and dashes".into()));
            }
            if self.phase[..i].iter().any(|q| q.name == p.name) {
                return Err(at("another phase has this name".into()));
            }
            if p.kind.trains() && p.steps == 0 {
                return Err(at(format!("a {} phase needs steps > 0", p.kind.as_str())));
            }
            if !p.kind.trains() && (p.steps > 0 || !p.set.is_empty()) {
                return Err(at("a cache phase takes no steps and no set".into()));
            }
            if p.kind.has_rounds() {
                if p.beta.is_empty() {
                    return Err(at("beta lists no round".into()));
                }
                if let Some(b) = p.beta.iter().find(|b| !(0.0..=1.0).contains(*b)) {
                    return Err(at(format!("beta {b} is not a probability in [0, 1]")));
                }
                if self.rollouts.is_none() {
                    return Err(at("DAgger rounds need the recipe's rollouts config".into()));
                }
            } else if !p.beta.is_empty() {
                return Err(at(format!(
                    "beta is for DAgger phases, not {}",
                    p.kind.as_str()
                )));
            }
            if p.average && (!p.kind.trains() || p.choose != Choose::Best) {
                return Err(at(
                    "average adds a candidate: it needs a phase that trains and choose = \"best\""
                        .into(),
                ));
            }
            if p.fresh_controller && p.kind != PhaseKind::Frozen {
                return Err(at("fresh_controller is for frozen phases".into()));
            }
            let starts_new = (i == 0 && p.kind == PhaseKind::Train && self.start_model.is_none())
                || p.fresh_controller;
            if !p.model.is_empty() && !starts_new {
                return Err(at(
                    "model overrides need a network that starts new (the first train phase without start_model, or fresh_controller)".into(),
                ));
            }
            if let Some(m) = p
                .model
                .iter()
                .find(|m| !m.trim_start().starts_with("model."))
            {
                return Err(at(format!("{m:?} in model is not a model.* override")));
            }
            let needs_model = p.kind != PhaseKind::Train;
            if needs_model && !has_model {
                return Err(at(format!(
                    "a {} phase needs a model before it (an earlier phase, start_phi or start_model)",
                    p.kind.as_str()
                )));
            }
            has_model = true;
        }
        Ok(())
    }

    /// The train config of a phase's run, before the recipe's settings.
    pub fn read_train(&self, overrides: &[String]) -> Result<TrainConfig, DaggerError> {
        TrainConfig::read(&self.train, overrides).map_err(|e| DaggerError::Config {
            path: self.train.clone(),
            message: e.to_string(),
        })
    }

    /// Rounds of DAgger over the whole recipe.
    pub fn rounds(&self) -> usize {
        self.phase.iter().map(|p| p.beta.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phase(name: &str, kind: PhaseKind) -> PhaseConfig {
        PhaseConfig {
            name: name.into(),
            kind,
            steps: if kind.trains() { 10 } else { 0 },
            beta: if kind.has_rounds() {
                vec![0.5]
            } else {
                Vec::new()
            },
            set: Vec::new(),
            fresh_controller: false,
            model: Vec::new(),
            choose: Choose::Best,
            average: false,
        }
    }

    fn recipe(phases: Vec<PhaseConfig>) -> RecipeConfig {
        RecipeConfig {
            train: "t.toml".into(),
            data: "d.toml".into(),
            more_data: Vec::new(),
            val_data: None,
            rollouts: Some("r.toml".into()),
            more_rollouts: Vec::new(),
            start_phi: None,
            start_model: None,
            features: default_features(),
            select: SelectConfig {
                suites: vec!["v.json".into()],
                scenes: default_scenes(),
            },
            phase: phases,
        }
    }

    #[test]
    fn every_kind_in_order_is_accepted() {
        use PhaseKind::*;
        let r = recipe(vec![
            phase("a", Train),
            phase("b", Dagger),
            phase("c", Cache),
            phase("d", Frozen),
            phase("e", FrozenDagger),
            phase("f", Refresh),
        ]);
        assert_eq!(r.check(), Ok(()));
        assert_eq!(r.rounds(), 2);
    }

    #[test]
    fn bad_recipes_are_refused_with_the_reason() {
        use PhaseKind::*;
        let refused = |r: RecipeConfig, what: &str| {
            let e = r.check().unwrap_err();
            assert!(e.contains(what), "{e:?} should say {what:?}");
        };
        refused(recipe(vec![]), "no [[phase]]");
        refused(recipe(vec![phase("a", Frozen)]), "needs a model before it");
        refused(
            recipe(vec![phase("a", Train), phase("a", Cache)]),
            "another phase",
        );
        refused(recipe(vec![phase("A b", Train)]), "lower-case");
        let mut p = phase("a", Train);
        p.steps = 0;
        refused(recipe(vec![p]), "steps > 0");
        let mut p = phase("b", Dagger);
        p.beta = vec![1.5];
        refused(recipe(vec![phase("a", Train), p]), "1.5");
        let mut p = phase("b", Dagger);
        p.beta.clear();
        refused(recipe(vec![phase("a", Train), p]), "no round");
        let mut p = phase("b", Cache);
        p.steps = 3;
        refused(recipe(vec![phase("a", Train), p]), "cache phase");
        let mut p = phase("b", Frozen);
        p.model = vec!["model.gru_hidden=256".into()];
        refused(recipe(vec![phase("a", Train), p.clone()]), "starts new");
        p.fresh_controller = true;
        p.model = vec!["optim.lr=1".into()];
        refused(recipe(vec![phase("a", Train), p]), "not a model.*");
        let mut r = recipe(vec![phase("a", Train), phase("b", Dagger)]);
        r.rollouts = None;
        refused(r, "rollouts");
        let mut r = recipe(vec![phase("a", Train)]);
        r.select.suites.clear();
        refused(r, "select.suites");
        let mut r = recipe(vec![phase("a", Train)]);
        r.rollouts = None;
        r.more_rollouts = vec!["long.toml".into()];
        refused(r, "give rollouts too");
        let mut r = recipe(vec![phase("a", Train)]);
        r.start_phi = Some("m".into());
        r.start_model = Some("m".into());
        refused(r, "not both");
        // A started model has its architecture: no model overrides on it.
        let mut p = phase("a", Train);
        p.model = vec!["model.gru_hidden=256".into()];
        let mut r = recipe(vec![p]);
        r.start_model = Some("m".into());
        refused(r, "starts new");
    }

    #[test]
    fn a_started_model_lets_the_first_phase_need_one() {
        use PhaseKind::*;
        let mut r = recipe(vec![phase("a", Cache), phase("b", FrozenDagger)]);
        refused_needs_model(&r);
        r.start_model = Some("m".into());
        assert_eq!(r.check(), Ok(()));
    }

    fn refused_needs_model(r: &RecipeConfig) {
        let e = r.check().unwrap_err();
        assert!(e.contains("needs a model before it"), "{e}");
    }

    #[test]
    fn an_unknown_phase_kind_or_field_is_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("recipe.toml");
        let head = "train = \"t.toml\"\ndata = \"d.toml\"\n[select]\nsuites = [\"v.json\"]\n";
        std::fs::write(
            &path,
            format!("{head}[[phase]]\nname = \"a\"\nkind = \"warmup\"\nsteps = 3\n"),
        )
        .unwrap();
        let e = RecipeConfig::read(&path).unwrap_err().to_string();
        assert!(e.contains("recipe.toml") && e.contains("warmup"), "{e}");
        std::fs::write(
            &path,
            format!("{head}[[phase]]\nname = \"a\"\nkind = \"train\"\nsteps = 3\nlr = 1\n"),
        )
        .unwrap();
        let e = RecipeConfig::read(&path).unwrap_err().to_string();
        assert!(e.contains("lr"), "{e}");
        std::fs::write(
            &path,
            format!("{head}[[phase]]\nname = \"a\"\nkind = \"train\"\nsteps = 3\n"),
        )
        .unwrap();
        assert_eq!(RecipeConfig::read(&path).unwrap().phase.len(), 1);
    }
}
