//! Typed reading of TOML option tables (device options, the simulator's tables): every error
//! names the key, and keys nobody asked for are refused. Shared by every driver factory.

use crate::{DeviceError, DeviceErrorKind};
use toml::{Table, Value};

/// Why an option table was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptionError {
    #[error("unknown option `{key}` in {context}; known options: {known}")]
    UnknownKey {
        key: String,
        context: String,
        known: String,
    },
    #[error("option `{key}` is required in {context}")]
    Missing { key: String, context: String },
    #[error("option `{key}` in {context} must be {expected}, found {found}")]
    WrongType {
        key: String,
        context: String,
        expected: &'static str,
        found: String,
    },
    #[error("option `{key}` in {context}: {message}")]
    Invalid {
        key: String,
        context: String,
        message: String,
    },
}

impl OptionError {
    /// The option the error is about.
    pub fn key(&self) -> &str {
        match self {
            Self::UnknownKey { key, .. }
            | Self::Missing { key, .. }
            | Self::WrongType { key, .. }
            | Self::Invalid { key, .. } => key,
        }
    }

    /// As a device error of device `device`: unknown keys are `Unsupported`, bad values
    /// `OutOfRange`, missing or mistyped ones `Other`; the option error is the source.
    pub fn into_device_error(self, device: &str) -> DeviceError {
        let kind = match self {
            Self::UnknownKey { .. } => DeviceErrorKind::Unsupported,
            Self::Invalid { .. } => DeviceErrorKind::OutOfRange,
            Self::Missing { .. } | Self::WrongType { .. } => DeviceErrorKind::Other,
        };
        DeviceError::new(kind, device, self.to_string()).with_source(self)
    }
}

/// Reads options from one table, remembering which keys were asked for so `finish` can
/// refuse the others.
pub struct Options<'a> {
    table: &'a Table,
    context: String,
    known: Vec<&'static str>,
}

impl<'a> Options<'a> {
    pub fn new(table: &'a Table, context: impl Into<String>) -> Self {
        Self {
            table,
            context: context.into(),
            known: Vec::new(),
        }
    }

    fn get(&mut self, key: &'static str) -> Option<&'a Value> {
        self.known.push(key);
        self.table.get(key)
    }

    fn wrong_type(&self, key: &str, expected: &'static str, found: &Value) -> OptionError {
        OptionError::WrongType {
            key: key.to_owned(),
            context: self.context.clone(),
            expected,
            found: found.type_str().to_owned(),
        }
    }

    /// An `Invalid` error for `key` in this table.
    pub fn invalid(&self, key: &str, message: impl Into<String>) -> OptionError {
        OptionError::Invalid {
            key: key.to_owned(),
            context: self.context.clone(),
            message: message.into(),
        }
    }

    pub fn opt_f64(&mut self, key: &'static str) -> Result<Option<f64>, OptionError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Float(x)) if x.is_finite() => Ok(Some(*x)),
            Some(Value::Float(x)) => Err(self.invalid(key, format!("{x} is not a finite number"))),
            Some(Value::Integer(i)) => Ok(Some(*i as f64)),
            Some(other) => Err(self.wrong_type(key, "a number", other)),
        }
    }

    /// A number that must be given.
    pub fn required_f64(&mut self, key: &'static str) -> Result<f64, OptionError> {
        self.opt_f64(key)?.ok_or_else(|| OptionError::Missing {
            key: key.to_owned(),
            context: self.context.clone(),
        })
    }

    pub fn f64(&mut self, key: &'static str, default: f64) -> Result<f64, OptionError> {
        Ok(self.opt_f64(key)?.unwrap_or(default))
    }

    /// A number greater than zero.
    pub fn positive_f64(&mut self, key: &'static str, default: f64) -> Result<f64, OptionError> {
        let x = self.f64(key, default)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(key, format!("{x} must be greater than 0")))
        }
    }

    /// A number, or an array of three numbers (RGB); a single number means grey.
    pub fn rgb(&mut self, key: &'static str, default: [f64; 3]) -> Result<[f64; 3], OptionError> {
        match self.get(key) {
            None => Ok(default),
            Some(Value::Array(items)) if items.len() == 3 => {
                let mut rgb = [0.0; 3];
                for (slot, item) in rgb.iter_mut().zip(items) {
                    *slot = match item {
                        Value::Float(x) if x.is_finite() => *x,
                        Value::Integer(i) => *i as f64,
                        other => return Err(self.wrong_type(key, "a number or 3 numbers", other)),
                    };
                }
                Ok(rgb)
            }
            Some(Value::Float(x)) if x.is_finite() => Ok([*x; 3]),
            Some(Value::Integer(i)) => Ok([*i as f64; 3]),
            Some(other) => Err(self.wrong_type(key, "a number or 3 numbers", other)),
        }
    }

    pub fn opt_u64(&mut self, key: &'static str) -> Result<Option<u64>, OptionError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Integer(i)) => u64::try_from(*i)
                .map(Some)
                .map_err(|_| self.invalid(key, format!("{i} must not be negative"))),
            Some(other) => Err(self.wrong_type(key, "a non-negative integer", other)),
        }
    }

    pub fn u32(&mut self, key: &'static str, default: u32) -> Result<u32, OptionError> {
        match self.opt_u64(key)? {
            None => Ok(default),
            Some(v) => u32::try_from(v).map_err(|_| self.invalid(key, format!("{v} is too large"))),
        }
    }

    pub fn bool(&mut self, key: &'static str, default: bool) -> Result<bool, OptionError> {
        Ok(self.opt_bool(key)?.unwrap_or(default))
    }

    pub fn opt_bool(&mut self, key: &'static str) -> Result<Option<bool>, OptionError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Boolean(b)) => Ok(Some(*b)),
            Some(other) => Err(self.wrong_type(key, "true or false", other)),
        }
    }

    pub fn opt_str(&mut self, key: &'static str) -> Result<Option<&'a str>, OptionError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.as_str())),
            Some(other) => Err(self.wrong_type(key, "a string", other)),
        }
    }

    /// A required string.
    pub fn str(&mut self, key: &'static str) -> Result<&'a str, OptionError> {
        self.opt_str(key)?.ok_or_else(|| OptionError::Missing {
            key: key.to_owned(),
            context: self.context.clone(),
        })
    }

    pub fn str_list(&mut self, key: &'static str) -> Result<Vec<&'a str>, OptionError> {
        match self.get(key) {
            None => Ok(Vec::new()),
            Some(Value::Array(items)) => items
                .iter()
                .map(|item| match item {
                    Value::String(s) => Ok(s.as_str()),
                    other => Err(self.wrong_type(key, "an array of strings", other)),
                })
                .collect(),
            Some(other) => Err(self.wrong_type(key, "an array of strings", other)),
        }
    }

    pub fn u32_list(
        &mut self,
        key: &'static str,
        default: &[u32],
    ) -> Result<Vec<u32>, OptionError> {
        match self.get(key) {
            None => Ok(default.to_vec()),
            Some(Value::Array(items)) => items
                .iter()
                .map(|item| match item {
                    Value::Integer(i) => u32::try_from(*i)
                        .map_err(|_| self.invalid(key, format!("{i} is not a valid value"))),
                    other => Err(self.wrong_type(key, "an array of integers", other)),
                })
                .collect(),
            Some(other) => Err(self.wrong_type(key, "an array of integers", other)),
        }
    }

    /// A nested table; an empty one when absent.
    pub fn table(&mut self, key: &'static str) -> Result<&'a Table, OptionError> {
        static EMPTY: std::sync::OnceLock<Table> = std::sync::OnceLock::new();
        match self.get(key) {
            None => Ok(EMPTY.get_or_init(Table::new)),
            Some(Value::Table(t)) => Ok(t),
            Some(other) => Err(self.wrong_type(key, "a table", other)),
        }
    }

    /// Refuse every key that was not asked for.
    pub fn finish(self) -> Result<(), OptionError> {
        let mut unknown: Vec<&String> = self
            .table
            .keys()
            .filter(|k| !self.known.contains(&k.as_str()))
            .collect();
        unknown.sort();
        match unknown.first() {
            None => Ok(()),
            Some(key) => Err(OptionError::UnknownKey {
                key: (*key).clone(),
                context: self.context,
                known: self.known.join(", "),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Table {
        toml::from_str(text).expect("test table parses")
    }

    #[test]
    fn reads_numbers_of_either_type_and_defaults() {
        let t = table("a = 2\nb = 2.5");
        let mut o = Options::new(&t, "test");
        assert_eq!(o.f64("a", 0.0), Ok(2.0));
        assert_eq!(o.f64("b", 0.0), Ok(2.5));
        assert_eq!(o.f64("c", 7.0), Ok(7.0));
        assert_eq!(o.finish(), Ok(()));
    }

    #[test]
    fn unknown_key_is_named_with_the_known_ones() {
        let t = table("width = 10\nwidht = 3");
        let mut o = Options::new(&t, "camera `cam`");
        o.u32("width", 1).unwrap();
        let err = o.finish().unwrap_err();
        assert_eq!(err.key(), "widht");
        assert_eq!(
            err.to_string(),
            "unknown option `widht` in camera `cam`; known options: width"
        );
    }

    #[test]
    fn wrong_types_and_values_name_the_key() {
        let t = table("s = 3\nn = \"x\"\nneg = -1\nzero = 0.0");
        let mut o = Options::new(&t, "test");
        assert!(
            matches!(o.opt_str("s"), Err(OptionError::WrongType { ref key, .. }) if key == "s")
        );
        assert!(
            matches!(o.f64("n", 0.0), Err(OptionError::WrongType { ref key, .. }) if key == "n")
        );
        assert!(
            matches!(o.u32("neg", 0), Err(OptionError::Invalid { ref key, .. }) if key == "neg")
        );
        assert!(
            matches!(o.positive_f64("zero", 1.0), Err(OptionError::Invalid { ref key, .. }) if key == "zero")
        );
        assert!(
            matches!(o.str("missing"), Err(OptionError::Missing { ref key, .. }) if key == "missing")
        );
    }

    #[test]
    fn rgb_accepts_grey_or_three_numbers() {
        let t = table("g = 2\nc = [1, 2.0, 3]\nbad = [1, 2]");
        let mut o = Options::new(&t, "test");
        assert_eq!(o.rgb("g", [0.0; 3]), Ok([2.0; 3]));
        assert_eq!(o.rgb("c", [0.0; 3]), Ok([1.0, 2.0, 3.0]));
        assert!(o.rgb("bad", [0.0; 3]).is_err());
    }
}
