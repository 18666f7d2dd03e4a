//! The result of a merge: radiance and variance images, per-pixel flags for channels that no
//! frame measured, and their EXR file; plus the row-parallel driver both merges share.

use std::path::Path;

use rayon::prelude::*;

use crate::linear_image::{ImageError, LinearImage, write_exr_layers};

/// Flag bit (shifted left by the channel) of a channel saturated in every frame: its radiance is
/// the shortest exposure's reading, a lower bound, and its variance is infinite.
pub const SATURATED: u8 = 0b001;
/// Flag bit (shifted left by 3 + the channel) of a channel under-exposed in every frame: its
/// radiance is the longest unsaturated exposure's reading, with that reading's variance.
pub const UNEXPOSED: u8 = 0b001_000;

/// A merged bracket. Radiance is in ISO-100 DN per second above black (RAW) or in curve units
/// per second (8-bit, the curve's exposure 1 at byte 128) until calibrated.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedHdr {
    pub radiance: LinearImage,
    /// Variance of each radiance value, from the noise model; infinite where saturated.
    pub variance: LinearImage,
    /// Per pixel: `SATURATED << c` and `UNEXPOSED << c` bits.
    pub flags: Vec<u8>,
    /// Channel values saturated in every frame.
    pub saturated: usize,
    /// Channel values under-exposed in every frame.
    pub unexposed: usize,
}

impl MergedHdr {
    pub fn is_saturated(&self, x: u32, y: u32, channel: usize) -> bool {
        self.flag(x, y) & (SATURATED << channel) != 0
    }

    pub fn is_unexposed(&self, x: u32, y: u32, channel: usize) -> bool {
        self.flag(x, y) & (UNEXPOSED << channel) != 0
    }

    fn flag(&self, x: u32, y: u32) -> u8 {
        self.flags[y as usize * self.radiance.width as usize + x as usize]
    }

    /// Write `hdr.exr`: the radiance as the RGB layer "" and the variance as layer "variance".
    pub fn write_exr(&self, path: &Path) -> Result<(), ImageError> {
        write_exr_layers(path, &[("", &self.radiance), ("variance", &self.variance)])
    }
}

/// How one channel value was settled when no frame gave it weight.
pub(crate) enum Fallback {
    Saturated,
    Unexposed,
}

/// Run `row(scratch, y, radiance, variance, flags)` over every row in parallel, each with
/// O(width) scratch from `init`; `row` returns its (saturated, unexposed) counts.
pub(crate) fn merge_rows<S>(
    width: u32,
    height: u32,
    init: impl Fn() -> S + Sync + Send,
    row: impl Fn(&mut S, usize, &mut [f32], &mut [f32], &mut [u8]) -> (usize, usize) + Sync + Send,
) -> MergedHdr {
    let (w, h) = (width as usize, height as usize);
    let mut radiance = LinearImage::new(width, height);
    let mut variance = LinearImage::new(width, height);
    let mut flags = vec![0u8; w * h];
    let (saturated, unexposed) = radiance
        .pixels
        .par_chunks_mut(w.max(1))
        .zip(variance.pixels.par_chunks_mut(w.max(1)))
        .zip(flags.par_chunks_mut(w.max(1)))
        .enumerate()
        .map_init(init, |scratch, (y, ((r, v), f))| {
            row(scratch, y, r.as_flattened_mut(), v.as_flattened_mut(), f)
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    MergedHdr {
        radiance,
        variance,
        flags,
        saturated,
        unexposed,
    }
}

/// Record a fallback for value `j` of a row in its pixel's flags and the counts.
pub(crate) fn flag(flags: &mut [u8], j: usize, fallback: Fallback, counts: &mut (usize, usize)) {
    let channel = j % 3;
    match fallback {
        Fallback::Saturated => {
            flags[j / 3] |= SATURATED << channel;
            counts.0 += 1;
        }
        Fallback::Unexposed => {
            flags[j / 3] |= UNEXPOSED << channel;
            counts.1 += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_visited_once_and_flags_land_on_their_pixel() {
        let merged = merge_rows(
            4,
            3,
            || (),
            |_, y, radiance, variance, flags| {
                let mut counts = (0, 0);
                for (j, (r, v)) in radiance.iter_mut().zip(variance).enumerate() {
                    *r += (y * 100 + j) as f32;
                    *v = 1.0;
                }
                flag(flags, 5, Fallback::Saturated, &mut counts);
                flag(flags, 6, Fallback::Unexposed, &mut counts);
                counts
            },
        );
        assert_eq!(merged.radiance.get(3, 2), [209.0, 210.0, 211.0]);
        assert_eq!((merged.saturated, merged.unexposed), (3, 3));
        assert!(merged.is_saturated(1, 0, 2) && !merged.is_saturated(1, 0, 1));
        assert!(merged.is_unexposed(2, 2, 0) && !merged.is_unexposed(1, 2, 0));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hdr.exr");
        merged.write_exr(&path).unwrap();
        assert_eq!(LinearImage::read_exr(&path).unwrap(), merged.radiance);
    }
}
