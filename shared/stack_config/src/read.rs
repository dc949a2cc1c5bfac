//! Reading the document's tables with serde. What serde finds wrong arrives through the
//! `serde::de::Error` hook that fired (missing field, unknown field, wrong type, unknown
//! variant) into our own error type, so each [`ConfigError`] gets its kind from the hook, never
//! from the text of a message; `serde_path_to_error` gives the key it happened at.

use std::fmt::Display;

use serde::de::{self, DeserializeOwned, Expected, Unexpected};
use serde_path_to_error::Segment;
use serde_value::ValueDeserializer;

use crate::{ConfigError, ConfigErrorKind};

/// What serde reported, by hook; the key is added from the path.
#[derive(Debug, thiserror::Error)]
pub(crate) enum ReadError {
    #[error("missing field `{0}`")]
    Missing(&'static str),
    #[error("unknown field `{0}`")]
    Unknown(String),
    #[error("{0}")]
    WrongType(String),
    #[error("{0}")]
    OutOfRange(String),
}

impl de::Error for ReadError {
    /// Raised by a Deserialize impl with no more specific hook: a value it could not take.
    fn custom<T: Display>(msg: T) -> Self {
        Self::WrongType(msg.to_string())
    }

    fn invalid_type(unexp: Unexpected, exp: &dyn Expected) -> Self {
        Self::WrongType(format!("expected {exp}, found {}", found(&unexp)))
    }

    fn invalid_value(_unexp: Unexpected, exp: &dyn Expected) -> Self {
        Self::OutOfRange(format!("must be {exp}"))
    }

    fn invalid_length(len: usize, exp: &dyn Expected) -> Self {
        Self::WrongType(format!("expected {exp}, found {len} elements"))
    }

    fn unknown_variant(_variant: &str, expected: &'static [&'static str]) -> Self {
        Self::OutOfRange(format!("must be one of {}", expected.join(", ")))
    }

    fn unknown_field(field: &str, _expected: &'static [&'static str]) -> Self {
        Self::Unknown(field.to_string())
    }

    fn missing_field(field: &'static str) -> Self {
        Self::Missing(field)
    }
}

/// The TOML type name of what serde found (the words of `toml::Value::type_str`).
fn found(unexp: &Unexpected) -> String {
    match unexp {
        Unexpected::Bool(_) => "boolean".into(),
        Unexpected::Unsigned(_) | Unexpected::Signed(_) => "integer".into(),
        Unexpected::Float(_) => "float".into(),
        Unexpected::Char(_) | Unexpected::Str(_) => "string".into(),
        Unexpected::Seq => "array".into(),
        Unexpected::Map => "table".into(),
        other => other.to_string(),
    }
}

/// The parsed document. Its top-level tables are read one by one, in the order the caller asks
/// for them, so the first broken table in that order is the one reported.
pub(crate) struct Document {
    root: toml::Table,
    read: Vec<&'static str>,
}

impl Document {
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let root = text.parse().map_err(|e: toml::de::Error| {
            ConfigError::new(ConfigErrorKind::Syntax, "(file)", "(not TOML)", e.message())
        })?;
        Ok(Self { root, read: vec![] })
    }

    /// The table `name` read into T: every key present, none unknown, each of its type.
    pub fn section<T: DeserializeOwned>(&mut self, name: &'static str) -> Result<T, ConfigError> {
        self.read.push(name);
        let value = self.root.get(name).ok_or_else(|| {
            ConfigError::new(ConfigErrorKind::Missing, name, "(missing)", "required key")
        })?;
        // Checked here rather than by serde: a derived struct would also take an array, by
        // position.
        if !value.is_table() {
            return Err(ConfigError::new(
                ConfigErrorKind::WrongType,
                name,
                value,
                format!("expected a table, found {}", value.type_str()),
            ));
        }
        let value = serde_value::to_value(value)
            .map_err(|e| ConfigError::new(ConfigErrorKind::Syntax, name, "(not readable)", e))?;
        serde_path_to_error::deserialize(ValueDeserializer::<ReadError>::new(value)).map_err(|e| {
            let mut path = vec![name.to_string()];
            // The TOML key: map keys only; an error inside an array is the array's key's.
            path.extend(e.path().iter().filter_map(|s| match s {
                Segment::Map { key } => Some(key.clone()),
                _ => None,
            }));
            let (kind, value, rule) = match e.into_inner() {
                ReadError::Missing(field) => {
                    path.push(field.to_string());
                    (
                        ConfigErrorKind::Missing,
                        "(missing)".into(),
                        "required key".into(),
                    )
                }
                // The path already ends in the unknown key: serde_path_to_error records a key
                // that fails to deserialize.
                ReadError::Unknown(_) => (
                    ConfigErrorKind::Unknown,
                    self.written(&path),
                    "unknown key".into(),
                ),
                ReadError::WrongType(rule) => {
                    (ConfigErrorKind::WrongType, self.written(&path), rule)
                }
                ReadError::OutOfRange(rule) => {
                    (ConfigErrorKind::OutOfRange, self.written(&path), rule)
                }
            };
            ConfigError::new(kind, &path.join("."), value, rule)
        })
    }

    /// Refuses top-level tables nobody read. Called after the required ones are read, so a
    /// misspelt `[planer]` reads as the missing `planner`, which is what needs fixing.
    pub fn finish(&self) -> Result<(), ConfigError> {
        match self
            .root
            .iter()
            .find(|(k, _)| !self.read.contains(&k.as_str()))
        {
            Some((k, v)) => Err(ConfigError::new(
                ConfigErrorKind::Unknown,
                k,
                v,
                "unknown key",
            )),
            None => Ok(()),
        }
    }

    /// The value at a key path as the file wrote it (TOML), for the error messages.
    pub fn written<S: AsRef<str>>(&self, path: &[S]) -> String {
        self.value(path)
            .map_or_else(|| "(missing)".into(), ToString::to_string)
    }

    /// The value at a key path, if the file has one.
    pub fn value<S: AsRef<str>>(&self, path: &[S]) -> Option<&toml::Value> {
        let (first, rest) = path.split_first()?;
        rest.iter()
            .try_fold(self.root.get(first.as_ref())?, |v, key| v.get(key.as_ref()))
    }
}
