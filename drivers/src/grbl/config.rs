//! Options of one `grbl` axis device, read from its TOML table.

use std::f64::consts::PI;
use std::time::Duration;

use toml::Table;

use super::controller::LinkTiming;
use super::protocol::AXIS_LETTERS;
use crate::options::{OptionError, Options};

/// One configured axis, in the controller's units (mm, or degrees for a rotary axis).
#[derive(Debug, Clone, PartialEq)]
pub struct GrblAxisConfig {
    pub port: String,
    pub baud: u32,
    /// Axis letter, X, Y, Z or A.
    pub letter: char,
    /// Index in GRBL's coordinate lists (X = 0 ... A = 3).
    pub index: usize,
    pub rotary: bool,
    /// Controller units per SI unit (1000 mm per metre, 180/π degrees per radian).
    pub units_per_si: f64,
    pub min: f64,
    pub max: f64,
    /// Cruise feed rate, units per minute; `None` means the controller's maximum (`$11x`).
    pub speed: Option<f64>,
    /// Whether the axis homes; `None` means what the controller says (`$22`).
    pub homing: Option<bool>,
    pub timing: LinkTiming,
}

impl GrblAxisConfig {
    pub fn from_options(options: &Table) -> Result<Self, OptionError> {
        let mut o = Options::new(options, "grbl axis options");
        let port = o.str("port")?.to_owned();
        let baud = o.u32("baud", 115_200)?;
        let name = o.str("axis")?;
        let (index, letter) = AXIS_LETTERS
            .iter()
            .enumerate()
            .find(|(_, l)| name.eq_ignore_ascii_case(&l.to_string()))
            .map(|(i, l)| (i, *l))
            .ok_or_else(|| o.invalid("axis", format!("`{name}` is not one of X, Y, Z, A")))?;
        let rotary = o.bool("rotary", false)?;
        let units_per_si =
            o.positive_f64("units_per_si", if rotary { 180.0 / PI } else { 1000.0 })?;
        let min = o.required_f64("min")?;
        let max = o.required_f64("max")?;
        if min >= max {
            return Err(o.invalid("max", format!("{max} must exceed min {min}")));
        }
        let speed = match o.opt_f64("speed")? {
            Some(s) if s <= 0.0 => {
                return Err(o.invalid("speed", format!("{s} must be greater than 0")));
            }
            other => other,
        };
        let homing = o.opt_bool("homing")?;
        let reply = o.positive_f64("reply_timeout_s", 2.0)?;
        let boot = o.f64("boot_wait_s", 2.5)?;
        if boot < 0.0 {
            return Err(o.invalid("boot_wait_s", format!("{boot} must not be negative")));
        }
        o.finish()?;
        Ok(Self {
            port,
            baud,
            letter,
            index,
            rotary,
            units_per_si,
            min,
            max,
            speed,
            homing,
            timing: LinkTiming {
                reply: Duration::from_secs_f64(reply),
                boot: Duration::from_secs_f64(boot),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn defaults_and_rotary_scale() {
        let c = GrblAxisConfig::from_options(&table(
            "port = \"/dev/ttyACM0\"\naxis = \"a\"\nrotary = true\nmin = -180\nmax = 180",
        ))
        .unwrap();
        assert_eq!((c.letter, c.index, c.baud), ('A', 3, 115_200));
        assert!((c.units_per_si - 57.295_779_513).abs() < 1e-6);
        assert_eq!((c.speed, c.homing), (None, None));
        let linear = GrblAxisConfig::from_options(&table(
            "port = \"p\"\naxis = \"X\"\nmin = 0\nmax = 300\nspeed = 600",
        ))
        .unwrap();
        assert_eq!((linear.units_per_si, linear.speed), (1000.0, Some(600.0)));
    }

    #[test]
    fn bad_options_are_named() {
        for (text, key) in [
            (
                "port = \"p\"\naxis = \"X\"\nmin = 0\nmax = 1\nfeed = 3",
                "feed",
            ),
            ("port = \"p\"\naxis = \"Q\"\nmin = 0\nmax = 1", "axis"),
            ("port = \"p\"\naxis = \"X\"\nmin = 2\nmax = 1", "max"),
            ("port = \"p\"\naxis = \"X\"\nmax = 1", "min"),
            ("axis = \"X\"\nmin = 0\nmax = 1", "port"),
            (
                "port = \"p\"\naxis = \"X\"\nmin = 0\nmax = 1\nspeed = 0",
                "speed",
            ),
        ] {
            let err = GrblAxisConfig::from_options(&table(text)).unwrap_err();
            assert_eq!(err.key(), key, "{text}");
        }
    }
}
