//! A master dark's images as an OpenEXR file: the dark signal as the RGB layer and its variance
//! as layer "variance", f32 DN above black. The settings it was taken at live beside it.

use std::path::Path;

use super::dark::MasterDark;
use crate::linear_image::{ImageError, LinearImage, write_exr_layers};

/// Name of the layer holding `MasterDark::variance`.
pub const VARIANCE_LAYER: &str = "variance";

/// The dark signal and its variance read from a master's file, interleaved like `MasterDark`.
#[derive(Debug, Clone, PartialEq)]
pub struct DarkLayers {
    pub width: u32,
    pub height: u32,
    pub signal: Vec<f32>,
    pub variance: Vec<f32>,
}

impl MasterDark {
    /// Write `signal` and `variance` as a two-layer f32 EXR.
    pub fn write_exr(&self, path: &Path) -> Result<(), ImageError> {
        let image = |values: &[f32]| LinearImage {
            width: self.width,
            height: self.height,
            pixels: values.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
        };
        write_exr_layers(
            path,
            &[
                ("", &image(&self.signal)),
                (VARIANCE_LAYER, &image(&self.variance)),
            ],
        )
    }
}

impl DarkLayers {
    /// Read both layers from the bytes of a file `MasterDark::write_exr` wrote; `origin` names
    /// it in errors.
    pub fn from_exr_bytes(bytes: &[u8], origin: &Path) -> Result<Self, ImageError> {
        let signal = LinearImage::read_exr_layer_bytes(bytes, "", origin)?;
        let variance = LinearImage::read_exr_layer_bytes(bytes, VARIANCE_LAYER, origin)?;
        if (variance.width, variance.height) != (signal.width, signal.height) {
            return Err(ImageError::Size {
                width: signal.width,
                height: signal.height,
                got_width: variance.width,
                got_height: variance.height,
            });
        }
        Ok(Self {
            width: signal.width,
            height: signal.height,
            signal: signal.pixels.into_flattened(),
            variance: variance.pixels.into_flattened(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_master_round_trips_exactly() {
        let master = MasterDark {
            width: 3,
            height: 2,
            exposure_s: 4.0,
            iso: 200,
            temperature_c: Some(25.0),
            frame_count: 4,
            signal: (0..18).map(|i| i as f32 * 0.37 - 1.0).collect(),
            variance: (0..18).map(|i| 1e-3 * (i * i) as f32).collect(),
            noise_sigma: [1.0, 2.0, 3.0],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("master.exr");
        master.write_exr(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let layers = DarkLayers::from_exr_bytes(&bytes, &path).unwrap();
        assert_eq!((layers.width, layers.height), (3, 2));
        assert_eq!(layers.signal, master.signal);
        assert_eq!(layers.variance, master.variance);
        let plain = dir.path().join("plain.exr");
        LinearImage::new(3, 2).write_exr(&plain).unwrap();
        let err = DarkLayers::from_exr_bytes(&std::fs::read(&plain).unwrap(), &plain).unwrap_err();
        assert!(
            err.to_string().contains("plain.exr: cannot read EXR"),
            "{err}"
        );
    }
}
