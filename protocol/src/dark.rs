//! Dark libraries: the master darks a camera's library holds (its `index.json`) and what a
//! capture took from it or added to it.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::{DarkMatchKind, PixelFormat};

/// What a capture with `darks` > 0 does with its camera's dark library.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DarkLibraryMode {
    /// Use stored masters that match the frames; take the missing darks and store their masters.
    #[default]
    Reuse,
    /// Take every dark again and replace the stored masters at those settings.
    Refresh,
    /// Take the darks for this capture only; the library is neither read nor written.
    Off,
}

/// How a master combines its frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DarkStatistic {
    /// Per-value median (up to 5 frames).
    Median,
    /// Mean of the values within 3 robust σ of the median.
    ClippedMean,
}

/// One master dark of a library, with the settings its frames were taken at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DarkMaster {
    /// Unique in its library; also the stem of its file.
    pub id: String,
    /// EXR file in the library folder: dark signal (RGB) and its variance (layer `variance`),
    /// f32 DN above black.
    pub file: String,
    pub bytes: u64,
    pub sha256: String,
    /// Camera model and driver as the device described itself.
    pub camera_model: String,
    pub camera_driver: String,
    pub width: u32,
    pub height: u32,
    pub format: PixelFormat,
    pub bit_depth: u32,
    pub exposure_s: f64,
    pub iso: u32,
    /// Mean sensor temperature of its frames, where the camera reports one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature_c: Option<f64>,
    pub black_level: f64,
    pub white_level: f64,
    pub frame_count: usize,
    pub statistic: DarkStatistic,
    /// σ of one dark frame's noise per channel, DN (hot values left out).
    pub noise_sigma: [f64; 3],
    /// Seconds since the Unix epoch when the master was made.
    pub created_unix_s: u64,
}

/// Whether a capture found a master in its library or made it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DarkOrigin {
    Reused,
    Taken,
}

/// A master of the library that served a capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LibraryDark {
    pub origin: DarkOrigin,
    pub master: DarkMaster,
}

/// The master that serves one light frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LibraryDarkUse {
    /// Index of the light frame in the capture.
    pub frame: u32,
    /// Id of the master in `DarkLibraryRecord::masters`.
    pub master: String,
    pub kind: DarkMatchKind,
    /// Factor on the master's signal: the frame's exposure over the master's.
    pub scale: f64,
}

/// What a capture did with its camera's dark library.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DarkLibraryRecord {
    /// The library folder, relative to the data directory where it lies inside it.
    pub folder: String,
    pub mode: DarkLibraryMode,
    /// Masters reused or taken, each once.
    pub masters: Vec<LibraryDark>,
    pub uses: Vec<LibraryDarkUse>,
    /// Masters passed over or dropped (other settings, too old, damaged) and index problems.
    #[serde(default)]
    pub notes: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_without_a_library_mode_reuse() {
        let request: crate::CaptureRequest =
            serde_json::from_str(r#"{"camera": "c", "exposures_s": [1], "darks": 2}"#).unwrap();
        assert_eq!(request.dark_library, DarkLibraryMode::Reuse);
        let request: crate::CaptureRequest =
            serde_json::from_str(r#"{"camera": "c", "darks": 2, "dark_library": "refresh"}"#)
                .unwrap();
        assert_eq!(request.dark_library, DarkLibraryMode::Refresh);
    }
}
