//! Merging an exposure bracket of linear (RAW) frames into one radiance image, for captures
//! made outside sessions; a hat weight keeps saturated and near-black values out.

use lumitexel_core::linear_image::LinearImage;
use lumitexel_drivers::{Frame, FrameData};
use rayon::prelude::*;

/// Normalised values at or below this carry no weight (noise floor).
pub const LOW: f64 = 0.02;
/// Normalised values at or above this carry no weight (at and near saturation).
pub const HIGH: f64 = 0.92;

/// Why a bracket cannot be merged.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum HdrError {
    #[error("hdr of non-linear frames needs a response curve (not yet supported)")]
    NonLinear,
    #[error("frame {index} is {width}×{height}, the first is {first_width}×{first_height}")]
    Size {
        index: usize,
        width: u32,
        height: u32,
        first_width: u32,
        first_height: u32,
    },
    #[error("no frames to merge")]
    Empty,
}

/// The merged image, in sensor counts above black per second at ISO 100, and what could not be
/// measured: channels saturated in every frame (shortest exposure used, a lower bound) and
/// channels too dark in every frame (longest exposure used).
#[derive(Debug, Clone, PartialEq)]
pub struct Merged {
    pub image: LinearImage,
    pub saturated: usize,
    pub unexposed: usize,
}

/// Hat weight of a normalised value: zero outside (LOW, HIGH), one in the middle.
pub fn weight(u: f64) -> f64 {
    if u <= LOW || u >= HIGH {
        0.0
    } else {
        (u - LOW).min(HIGH - u) / ((HIGH - LOW) / 2.0)
    }
}

/// Weighted mean over the frames of (value − black) / (exposure · ISO/100), per pixel and channel.
pub fn merge(frames: &[&Frame]) -> Result<Merged, HdrError> {
    let first = frames.first().ok_or(HdrError::Empty)?;
    let mut data = Vec::with_capacity(frames.len());
    for (index, frame) in frames.iter().enumerate() {
        let FrameData::U16(values) = &frame.data else {
            return Err(HdrError::NonLinear);
        };
        if (frame.width, frame.height) != (first.width, first.height) {
            return Err(HdrError::Size {
                index,
                width: frame.width,
                height: frame.height,
                first_width: first.width,
                first_height: first.height,
            });
        }
        let s = &frame.settings;
        let scale = s.exposure_s * f64::from(s.iso) / 100.0;
        data.push((
            values.as_slice(),
            s.black_level,
            (s.white_level - s.black_level).max(1.0),
            scale,
        ));
    }
    let shortest = (0..data.len())
        .min_by(|&a, &b| data[a].3.total_cmp(&data[b].3))
        .unwrap_or(0);
    let longest = (0..data.len())
        .max_by(|&a, &b| data[a].3.total_cmp(&data[b].3))
        .unwrap_or(0);
    let channels = first.pixel_count() * 3;
    let merged: Vec<(f32, u8)> = (0..channels)
        .into_par_iter()
        .map(|i| {
            let (mut sum, mut total) = (0.0, 0.0);
            for &(values, black, span, scale) in &data {
                let v = f64::from(values[i]) - black;
                let w = weight(v / span);
                sum += w * v / scale;
                total += w;
            }
            if total > 0.0 {
                return ((sum / total) as f32, 0);
            }
            let estimate = |k: usize| {
                let (values, black, _, scale) = data[k];
                ((f64::from(values[i]) - black) / scale) as f32
            };
            let (values, black, span, _) = data[shortest];
            if (f64::from(values[i]) - black) / span >= HIGH {
                (estimate(shortest), 1)
            } else {
                (estimate(longest), 2)
            }
        })
        .collect();
    let saturated = merged.iter().filter(|(_, flag)| *flag == 1).count();
    let unexposed = merged.iter().filter(|(_, flag)| *flag == 2).count();
    let pixels = merged
        .chunks_exact(3)
        .map(|p| [p[0].0, p[1].0, p[2].0])
        .collect();
    Ok(Merged {
        image: LinearImage {
            width: first.width,
            height: first.height,
            pixels,
        },
        saturated,
        unexposed,
    })
}

#[cfg(test)]
mod tests {
    use lumitexel_drivers::{Camera, ExposureSettings};
    use lumitexel_protocol::PixelFormat;

    use super::*;
    use crate::fake::{self, FakeCamera, FakeWorld};

    fn bracket(exposures: &[f64], format: PixelFormat) -> Vec<Frame> {
        let mut camera = FakeCamera::new("camera", FakeWorld::new());
        exposures
            .iter()
            .map(|&exposure_s| {
                camera
                    .configure(&ExposureSettings {
                        exposure_s,
                        iso: 200,
                        format,
                    })
                    .unwrap();
                camera.capture().unwrap()
            })
            .collect()
    }

    #[test]
    fn weights_vanish_at_both_ends() {
        assert_eq!(weight(0.0), 0.0);
        assert_eq!(weight(LOW), 0.0);
        assert_eq!(weight(1.0), 0.0);
        assert_eq!(weight(HIGH), 0.0);
        assert!((weight((LOW + HIGH) / 2.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn merged_bracket_recovers_the_radiance_the_sensor_saw() {
        let frames = bracket(&[0.01, 0.1, 1.0], PixelFormat::RawLinear);
        // The longest frame saturates the brightest pixels and the shortest leaves the darkest near black.
        assert!(frames[2].value(fake::WIDTH - 1, fake::HEIGHT - 1, 2) >= fake::WHITE);
        let merged = merge(&frames.iter().collect::<Vec<_>>()).unwrap();
        assert_eq!((merged.saturated, merged.unexposed), (0, 0));
        for y in 0..fake::HEIGHT {
            for x in 0..fake::WIDTH {
                for c in 0..3 {
                    let got = f64::from(merged.image.get(x, y)[c]) / fake::GAIN;
                    let truth = fake::radiance(x, y, c);
                    // Rounding to whole counts in a frame of at least ~2 % of full scale: ≤ 1 % error.
                    assert!(
                        (got - truth).abs() <= 0.01 * truth,
                        "({x},{y},{c}): {got} vs {truth}"
                    );
                }
            }
        }
    }

    #[test]
    fn saturated_everywhere_is_counted_not_hidden() {
        let frames = bracket(&[30.0], PixelFormat::RawLinear);
        let merged = merge(&[&frames[0]]).unwrap();
        assert_eq!(merged.saturated, (fake::WIDTH * fake::HEIGHT * 3) as usize);
    }

    #[test]
    fn eight_bit_and_mixed_sizes_are_refused() {
        let frames = bracket(&[0.1], PixelFormat::Rgb8);
        assert_eq!(merge(&[&frames[0]]), Err(HdrError::NonLinear));
        let mut small = bracket(&[0.1], PixelFormat::RawLinear).remove(0);
        let big = small.clone();
        small.width = 4;
        assert!(matches!(
            merge(&[&big, &small]),
            Err(HdrError::Size { index: 1, .. })
        ));
        assert_eq!(merge(&[]), Err(HdrError::Empty));
    }
}
