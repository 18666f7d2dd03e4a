//! Whole numbers as JSON Schema means them: `200` and `200.0` are the same integer.

use serde::{Deserialize, Deserializer};

/// An optional `u32` that also reads a float with no fractional part.
pub fn optional_u32<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<u32>, D::Error> {
    let Some(value) = Option::<f64>::deserialize(deserializer)? else {
        return Ok(None);
    };
    if value.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&value) {
        Ok(Some(value as u32))
    } else {
        Err(serde::de::Error::custom(format!(
            "{value} is not a whole number from 0 to {}",
            u32::MAX
        )))
    }
}

#[cfg(test)]
mod tests {
    #[derive(serde::Deserialize)]
    struct Iso {
        #[serde(default, deserialize_with = "super::optional_u32")]
        iso: Option<u32>,
    }

    fn iso(json: &str) -> Result<Option<u32>, String> {
        serde_json::from_str::<Iso>(json)
            .map(|i| i.iso)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn integral_floats_are_integers_and_others_are_refused() {
        assert_eq!(iso(r#"{"iso": 200}"#), Ok(Some(200)));
        assert_eq!(iso(r#"{"iso": 200.0}"#), Ok(Some(200)));
        assert_eq!(iso(r#"{"iso": null}"#), Ok(None));
        assert_eq!(iso("{}"), Ok(None));
        for bad in [r#"{"iso": 200.5}"#, r#"{"iso": -1}"#, r#"{"iso": "200"}"#] {
            assert!(iso(bad).is_err(), "{bad}");
        }
    }
}
