//! Options of one `v4l` camera, read from its TOML table.

use std::time::Duration;

use toml::Table;

use super::settle::SettlePolicy;
use super::transport::FourCc;
use crate::options::{OptionError, Options};

/// One configured V4L2 camera.
#[derive(Debug, Clone, PartialEq)]
pub struct V4lCameraConfig {
    /// Device node, e.g. `/dev/video0`.
    pub device: String,
    pub format: FourCc,
    pub width: u32,
    pub height: u32,
    /// ISO values offered, each with the gain control value that stands for it.
    pub iso_gain: Vec<(u32, i64)>,
    pub buffers: u32,
    /// Wait for one frame.
    pub frame_timeout: Duration,
    pub settle: SettlePolicy,
}

impl V4lCameraConfig {
    pub fn from_options(options: &Table) -> Result<Self, OptionError> {
        let mut o = Options::new(options, "v4l camera options");
        let device = o.opt_str("device")?.unwrap_or("/dev/video0").to_owned();
        let name = o.opt_str("format")?.unwrap_or("yuyv");
        let format = FourCc::from_name(name).ok_or_else(|| {
            o.invalid(
                "format",
                format!("`{name}` is not one of yuyv, mjpeg, grey, y16"),
            )
        })?;
        let width = o.u32("width", 640)?;
        let height = o.u32("height", 480)?;
        let iso = o.u32_list("iso_values", &[100])?;
        let gains = o.u32_list("gain_values", &[])?;
        let iso_gain = if gains.is_empty() {
            if iso.len() != 1 {
                return Err(o.invalid("gain_values", "give one gain value per entry of iso_values"));
            }
            Vec::new()
        } else if gains.len() != iso.len() {
            return Err(o.invalid(
                "gain_values",
                format!("{} values for {} iso_values", gains.len(), iso.len()),
            ));
        } else {
            iso.iter()
                .zip(&gains)
                .map(|(&i, &g)| (i, i64::from(g)))
                .collect()
        };
        let buffers = o.u32("buffers", 4)?;
        if !(2..=32).contains(&buffers) {
            return Err(o.invalid("buffers", format!("{buffers} is not in 2..=32")));
        }
        let frame_timeout = Duration::from_secs_f64(o.positive_f64("frame_timeout_s", 2.0)?);
        let min_frames = o.u32("settle_min_frames", 0)?;
        let fallback_frames = o.u32("settle_frames", 3)?;
        let max_frames = o.u32("settle_max_frames", 12)?;
        if max_frames <= fallback_frames.max(min_frames) {
            return Err(o.invalid(
                "settle_max_frames",
                format!("{max_frames} must exceed settle_frames and settle_min_frames"),
            ));
        }
        let tolerance = o.positive_f64("settle_tolerance", 0.1)?;
        o.finish()?;
        Ok(Self {
            device,
            format,
            width,
            height,
            iso_gain,
            buffers,
            frame_timeout,
            settle: SettlePolicy {
                min_frames,
                fallback_frames,
                max_frames,
                tolerance,
            },
        })
    }

    /// The ISO values offered.
    pub fn iso_values(&self) -> Vec<u32> {
        if self.iso_gain.is_empty() {
            vec![100]
        } else {
            self.iso_gain.iter().map(|(i, _)| *i).collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn defaults_and_iso_table() {
        let c = V4lCameraConfig::from_options(&table("")).unwrap();
        assert_eq!(
            (c.device.as_str(), c.format, c.width),
            ("/dev/video0", FourCc::Yuyv, 640)
        );
        assert_eq!(c.iso_values(), vec![100]);
        let c = V4lCameraConfig::from_options(&table(
            "format = \"MJPEG\"\niso_values = [100, 400]\ngain_values = [0, 64]",
        ))
        .unwrap();
        assert_eq!(
            (c.format, c.iso_gain.clone()),
            (FourCc::Mjpeg, vec![(100, 0), (400, 64)])
        );
    }

    #[test]
    fn bad_options_are_named() {
        for (text, key) in [
            ("format = \"rgb3\"", "format"),
            ("iso_values = [100, 200]", "gain_values"),
            ("iso_values = [100]\ngain_values = [1, 2]", "gain_values"),
            ("buffers = 1", "buffers"),
            (
                "settle_frames = 5\nsettle_max_frames = 5",
                "settle_max_frames",
            ),
            ("exposure = 3", "exposure"),
        ] {
            let err = V4lCameraConfig::from_options(&table(text)).unwrap_err();
            assert_eq!(err.key(), key, "{text}");
        }
    }
}
