//! Options of one `tic` axis device, read from its TOML table.

use std::f64::consts::TAU;
use std::time::Duration;

use toml::Table;

use crate::options::{OptionError, Options};

/// Which way the Tic's homing procedure runs (`go home` data byte).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HomingDirection {
    Reverse = 0,
    Forward = 1,
}

/// One configured Tic axis; lengths in SI units (radians or metres).
#[derive(Debug, Clone, PartialEq)]
pub struct TicAxisConfig {
    /// USB backend: `nusb` (a real Tic) or one a factory registered (the simulator's `emulator`).
    pub usb: String,
    /// Serial number of the Tic to open; the first Tic found when absent.
    pub serial: Option<String>,
    pub rotary: bool,
    /// Microsteps per radian or metre, as the Tic counts them.
    pub steps_per_unit: f64,
    pub min: f64,
    pub max: f64,
    /// Cruise speed (units/s) set at open; `None` keeps the controller's max speed.
    pub speed: Option<f64>,
    /// Acceleration and deceleration (units/s²) set at open; `None` keeps the controller's.
    pub acceleration: Option<f64>,
    pub homing: Option<HomingDirection>,
    /// Send exit safe start before a move or homing (the move is the user's action).
    pub auto_exit_safe_start: bool,
    /// Period of the command-timeout keep-alive; `None` means a quarter of the controller's
    /// command timeout, zero disables it.
    pub keepalive: Option<Duration>,
    /// Bound on each control transfer.
    pub usb_timeout: Duration,
}

impl TicAxisConfig {
    pub fn from_options(options: &Table) -> Result<Self, OptionError> {
        let mut o = Options::new(options, "tic axis options");
        let usb = o.opt_str("usb")?.unwrap_or("nusb").to_owned();
        let serial = o.opt_str("serial")?.map(str::to_owned);
        let rotary = o.bool("rotary", false)?;
        let per_unit = o.opt_f64("steps_per_unit")?;
        let per_turn = o.opt_f64("steps_per_turn")?;
        let steps_per_unit = match (per_unit, per_turn) {
            (Some(_), Some(_)) => {
                return Err(o.invalid(
                    "steps_per_turn",
                    "give steps_per_unit or steps_per_turn, not both",
                ));
            }
            (Some(s), None) => s,
            (None, Some(_)) if !rotary => {
                return Err(o.invalid(
                    "steps_per_turn",
                    "only a rotary axis has turns; set rotary = true or use steps_per_unit",
                ));
            }
            (None, Some(t)) => t / TAU,
            (None, None) => {
                return Err(OptionError::Missing {
                    key: "steps_per_unit".into(),
                    context: "tic axis options (or steps_per_turn for a rotary axis)".into(),
                });
            }
        };
        if steps_per_unit.is_nan() || steps_per_unit <= 0.0 {
            let key = if per_unit.is_some() {
                "steps_per_unit"
            } else {
                "steps_per_turn"
            };
            return Err(o.invalid(key, "must be greater than 0"));
        }
        let min = o.required_f64("min")?;
        let max = o.required_f64("max")?;
        if min >= max {
            return Err(o.invalid("max", format!("{max} must exceed min {min}")));
        }
        for (key, v) in [("min", min), ("max", max)] {
            if (v * steps_per_unit).abs() > f64::from(i32::MAX) {
                return Err(o.invalid(key, format!("{v} is beyond the Tic's 32-bit step counter")));
            }
        }
        let speed = positive(&mut o, "speed")?;
        let acceleration = positive(&mut o, "acceleration")?;
        let homing = match o.opt_str("homing")? {
            None => None,
            Some("reverse") => Some(HomingDirection::Reverse),
            Some("forward") => Some(HomingDirection::Forward),
            Some(other) => {
                return Err(o.invalid(
                    "homing",
                    format!("`{other}` is not \"reverse\" or \"forward\""),
                ));
            }
        };
        let auto_exit_safe_start = o.bool("auto_exit_safe_start", true)?;
        let keepalive = match o.opt_f64("keepalive_s")? {
            Some(s) if s < 0.0 => {
                return Err(o.invalid("keepalive_s", format!("{s} must not be negative")));
            }
            Some(s) => Some(Duration::from_secs_f64(s)),
            None => None,
        };
        let usb_timeout = Duration::from_secs_f64(o.positive_f64("usb_timeout_s", 0.3)?);
        o.finish()?;
        Ok(Self {
            usb,
            serial,
            rotary,
            steps_per_unit,
            min,
            max,
            speed,
            acceleration,
            homing,
            auto_exit_safe_start,
            keepalive,
            usb_timeout,
        })
    }
}

fn positive(o: &mut Options<'_>, key: &'static str) -> Result<Option<f64>, OptionError> {
    match o.opt_f64(key)? {
        Some(v) if v <= 0.0 => Err(o.invalid(key, format!("{v} must be greater than 0"))),
        other => Ok(other),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn steps_per_turn_becomes_steps_per_radian() {
        let c = TicAxisConfig::from_options(&table(
            "rotary = true\nsteps_per_turn = 6400\nmin = -7\nmax = 7\nhoming = \"reverse\"",
        ))
        .unwrap();
        assert!((c.steps_per_unit - 6400.0 / TAU).abs() < 1e-9);
        assert_eq!(
            (c.usb.as_str(), c.homing),
            ("nusb", Some(HomingDirection::Reverse))
        );
        assert!(c.auto_exit_safe_start && c.keepalive.is_none());
    }

    #[test]
    fn bad_options_are_named() {
        for (text, key) in [
            ("min = 0\nmax = 1", "steps_per_unit"),
            ("steps_per_turn = 200\nmin = 0\nmax = 1", "steps_per_turn"),
            ("steps_per_unit = 0\nmin = 0\nmax = 1", "steps_per_unit"),
            ("steps_per_unit = 10\nmin = 1\nmax = 0", "max"),
            (
                "steps_per_unit = 10\nmin = 0\nmax = 1\nhoming = \"up\"",
                "homing",
            ),
            (
                "steps_per_unit = 10\nmin = 0\nmax = 1\nkeepalive_s = -1",
                "keepalive_s",
            ),
            ("steps_per_unit = 1e9\nmin = 0\nmax = 10", "max"),
            (
                "steps_per_unit = 10\nmin = 0\nmax = 1\nport = \"x\"",
                "port",
            ),
        ] {
            let err = TicAxisConfig::from_options(&table(text)).unwrap_err();
            assert_eq!(err.key(), key, "{text}");
        }
    }
}
