//! The `[model]` section's serde form: a [`ModelConfig`]'s fields in their
//! order but `seed`, then `init` when set.
//!
//! Reading takes `init` out of the table and reads the rest as a
//! `ModelConfig` (whose `deny_unknown_fields` refuses anything else).
//! Writing serialises the `ModelConfig` itself through a serializer that
//! passes every field on but `seed` and appends `init`, so that no field
//! list is repeated here and the form stays the one every run recorded.

use std::path::{Path, PathBuf};

use rpf_model::ModelConfig;
use serde::de::Error as _;
use serde::ser::{Impossible, SerializeStruct};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::ModelSection;

/// The `ModelConfig` field the section leaves out.
const SEED: &str = "seed";
/// The section's own fields.
const INIT: &str = "init";
const INIT_PHI: &str = "init_phi";

impl<'de> Deserialize<'de> for ModelSection {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut table = toml::Table::deserialize(deserializer)?;
        if table.contains_key(SEED) {
            return Err(D::Error::custom(
                "model.seed is not a setting: the root `seed` seeds the model",
            ));
        }
        let mut path = |key: &str| {
            table
                .remove(key)
                .map(PathBuf::deserialize)
                .transpose()
                .map_err(|e| D::Error::custom(format!("model.{key}: {e}")))
        };
        let init = path(INIT)?;
        let init_phi = path(INIT_PHI)?;
        let config =
            ModelConfig::deserialize(toml::Value::Table(table)).map_err(D::Error::custom)?;
        Ok(Self {
            config,
            init,
            init_phi,
        })
    }
}

impl Serialize for ModelSection {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.config.serialize(Section {
            out: serializer,
            init: self.init.as_deref(),
            init_phi: self.init_phi.as_deref(),
        })
    }
}

/// Serializes a `ModelConfig` (a struct) as the section.
struct Section<'a, S> {
    out: S,
    init: Option<&'a Path>,
    init_phi: Option<&'a Path>,
}

/// The section's fields, passed on to the real serializer.
struct Fields<'a, S> {
    out: S,
    init: Option<&'a Path>,
    init_phi: Option<&'a Path>,
}

impl<S: SerializeStruct> SerializeStruct for Fields<'_, S> {
    type Ok = S::Ok;
    type Error = S::Error;

    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), S::Error> {
        if key == SEED {
            self.out.skip_field(key)
        } else {
            self.out.serialize_field(key, value)
        }
    }

    fn end(mut self) -> Result<S::Ok, S::Error> {
        for (key, value) in [(INIT, self.init), (INIT_PHI, self.init_phi)] {
            match value {
                Some(path) => self.out.serialize_field(key, path)?,
                None => self.out.skip_field(key)?,
            }
        }
        self.out.end()
    }
}

fn not_a_struct<E: serde::ser::Error>() -> E {
    E::custom("a model config serialises as a struct")
}

/// Serializer methods for everything a `ModelConfig` is not.
macro_rules! not_a_struct {
    ($($method:ident($($arg:ty),*) -> $ret:ty;)*) => {$(
        fn $method(self, $(_: $arg),*) -> Result<$ret, S::Error> {
            Err(not_a_struct())
        }
    )*};
}

impl<'a, S: Serializer> Serializer for Section<'a, S> {
    type Ok = S::Ok;
    type Error = S::Error;
    type SerializeStruct = Fields<'a, S::SerializeStruct>;
    type SerializeSeq = Impossible<S::Ok, S::Error>;
    type SerializeTuple = Impossible<S::Ok, S::Error>;
    type SerializeTupleStruct = Impossible<S::Ok, S::Error>;
    type SerializeTupleVariant = Impossible<S::Ok, S::Error>;
    type SerializeMap = Impossible<S::Ok, S::Error>;
    type SerializeStructVariant = Impossible<S::Ok, S::Error>;

    fn is_human_readable(&self) -> bool {
        self.out.is_human_readable()
    }

    fn serialize_struct(
        self,
        name: &'static str,
        len: usize,
    ) -> Result<Self::SerializeStruct, S::Error> {
        let len = len.saturating_sub(1)
            + usize::from(self.init.is_some())
            + usize::from(self.init_phi.is_some());
        Ok(Fields {
            out: self.out.serialize_struct(name, len)?,
            init: self.init,
            init_phi: self.init_phi,
        })
    }

    not_a_struct! {
        serialize_bool(bool) -> S::Ok;
        serialize_i8(i8) -> S::Ok;
        serialize_i16(i16) -> S::Ok;
        serialize_i32(i32) -> S::Ok;
        serialize_i64(i64) -> S::Ok;
        serialize_u8(u8) -> S::Ok;
        serialize_u16(u16) -> S::Ok;
        serialize_u32(u32) -> S::Ok;
        serialize_u64(u64) -> S::Ok;
        serialize_f32(f32) -> S::Ok;
        serialize_f64(f64) -> S::Ok;
        serialize_char(char) -> S::Ok;
        serialize_str(&str) -> S::Ok;
        serialize_bytes(&[u8]) -> S::Ok;
        serialize_none() -> S::Ok;
        serialize_unit() -> S::Ok;
        serialize_unit_struct(&'static str) -> S::Ok;
        serialize_unit_variant(&'static str, u32, &'static str) -> S::Ok;
        serialize_seq(Option<usize>) -> Self::SerializeSeq;
        serialize_tuple(usize) -> Self::SerializeTuple;
        serialize_tuple_struct(&'static str, usize) -> Self::SerializeTupleStruct;
        serialize_tuple_variant(&'static str, u32, &'static str, usize) -> Self::SerializeTupleVariant;
        serialize_map(Option<usize>) -> Self::SerializeMap;
        serialize_struct_variant(&'static str, u32, &'static str, usize) -> Self::SerializeStructVariant;
    }

    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<S::Ok, S::Error> {
        Err(not_a_struct())
    }

    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: &T,
    ) -> Result<S::Ok, S::Error> {
        Err(not_a_struct())
    }

    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<S::Ok, S::Error> {
        Err(not_a_struct())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Doc {
        model: ModelSection,
    }

    const SECTION: &str = "[model]
variant = \"plain-gru\"
conv_widths = [4, 8]
image_height = 16
image_width = 16
fc_hidden = 8
feature_dim = 8
memory_dim = 8
mlp_hidden = 8
gru_hidden = 8
init = \"runs/a/model\"
";

    #[test]
    fn the_section_round_trips_in_its_recorded_form() {
        let d: Doc = toml::from_str(SECTION).unwrap();
        assert_eq!(d.model.config.variant, rpf_model::Variant::PlainGru);
        assert_eq!(d.model.config.seed, 0);
        assert_eq!(d.model.init.as_deref(), Some(Path::new("runs/a/model")));
        assert_eq!(toml::to_string(&d).unwrap(), SECTION);
        let json = serde_json::to_string(&d.model).unwrap();
        assert!(json.starts_with("{\"variant\":\"plain-gru\",\"conv_widths\":[4,8],"));
        assert!(json.ends_with("\"gru_hidden\":8,\"init\":\"runs/a/model\"}"));
        assert!(!json.contains("seed"));
        // Without `init` or `variant`.
        let text = SECTION
            .replace("init = \"runs/a/model\"\n", "")
            .replace("variant = \"plain-gru\"\n", "");
        let d: Doc = toml::from_str(&text).unwrap();
        assert_eq!(d.model.config.variant, rpf_model::Variant::Rpf);
        assert_eq!(d.model.init, None);
        assert!(
            toml::to_string(&d)
                .unwrap()
                .starts_with("[model]\nvariant = \"rpf\"\n")
        );
    }

    #[test]
    fn init_phi_follows_init_and_is_left_out_when_unset() {
        let text = SECTION.replace("init = \"runs/a/model\"\n", "init_phi = \"runs/b/model\"\n");
        let d: Doc = toml::from_str(&text).unwrap();
        assert_eq!(d.model.init, None);
        assert_eq!(d.model.init_phi.as_deref(), Some(Path::new("runs/b/model")));
        assert_eq!(toml::to_string(&d).unwrap(), text);
        let d: Doc = toml::from_str(SECTION).unwrap();
        assert!(!toml::to_string(&d).unwrap().contains("init_phi"));
    }

    #[test]
    fn unknown_fields_and_a_seed_are_refused() {
        for (extra, word) in [("fc_hiden = 8\n", "fc_hiden"), ("seed = 3\n", "seed")] {
            let e = toml::from_str::<Doc>(&format!("{SECTION}{extra}")).unwrap_err();
            assert!(e.to_string().contains(word), "{e}");
        }
        let e = toml::from_str::<Doc>(&SECTION.replace("image_height = 16\n", "")).unwrap_err();
        assert!(e.to_string().contains("image_height"), "{e}");
    }
}
