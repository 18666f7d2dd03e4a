//! The pixel sample a response curve is recovered from: per channel, pixels stratified by their
//! summed byte values over the bracket (a monotone proxy for radiance), one per stratum, chosen
//! within it by a seeded hash, so the sample is deterministic and spread over the intensity range.

use rayon::prelude::*;

use crate::hdr::error::{HdrError, check_parameter};
use crate::hdr::frames::{ExposureFrame, check_frames, u8_values};

/// About how many pixels to sample per channel, and the seed that picks them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleOptions {
    pub count: usize,
    pub seed: u64,
}

/// One channel's bytes at the sampled pixels: `bytes[sample · frames + frame]`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Observations {
    pub frames: usize,
    pub bytes: Vec<u8>,
    /// exposure · ISO/100 of each frame.
    pub factor: Vec<f64>,
}

impl Observations {
    pub fn samples(&self) -> usize {
        self.bytes.len() / self.frames
    }

    /// The bytes of sample `s`, one per frame.
    pub fn of(&self, s: usize) -> &[u8] {
        &self.bytes[s * self.frames..(s + 1) * self.frames]
    }
}

/// The observations of each channel of an 8-bit bracket at its sample.
pub(crate) fn observe(
    frames: &[ExposureFrame<'_>],
    options: &SampleOptions,
) -> Result<[Observations; 3], HdrError> {
    check_frames(frames)?;
    check_parameter("sample count", options.count as f64, "at least 2", |v| {
        v >= 2.0
    })?;
    let data = frames
        .iter()
        .enumerate()
        .map(|(index, f)| u8_values(f, index))
        .collect::<Result<Vec<_>, _>>()?;
    let factor: Vec<f64> = frames.iter().map(ExposureFrame::exposure_factor).collect();
    let mut distinct = factor.clone();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup_by(|a, b| (*a / *b - 1.0).abs() < 1e-9);
    if distinct.len() < 2 {
        return Err(HdrError::TooFewExposures(distinct.len()));
    }
    Ok(std::array::from_fn(|channel| {
        let pixels = select_pixels(&data, channel, options);
        Observations {
            frames: data.len(),
            bytes: pixels
                .iter()
                .flat_map(|&p| data.iter().map(move |d| d[p * 3 + channel]))
                .collect(),
            factor: factor.clone(),
        }
    }))
}

/// About `options.count` pixels of `channel` (fewer where strata are empty): strata of equal
/// width over the summed bytes, at most one per summed value (pixels at 0 or 255 in every frame
/// carry nothing and are left out), in each the ⌈count/strata⌉ pixels of smallest seeded hash.
/// Sorted by index.
pub fn select_pixels(data: &[&[u8]], channel: usize, options: &SampleOptions) -> Vec<usize> {
    let pixels = data.first().map_or(0, |d| d.len() / 3);
    let full = 255 * data.len() as u32;
    let key = |p: usize| -> u32 { data.iter().map(|d| u32::from(d[p * 3 + channel])).sum() };
    let (lo, hi) = (0..pixels)
        .into_par_iter()
        .map(key)
        .filter(|&k| k > 0 && k < full)
        .fold(|| (u32::MAX, 0), |(lo, hi), k| (lo.min(k), hi.max(k)))
        .reduce(|| (u32::MAX, 0), |a, b| (a.0.min(b.0), a.1.max(b.1)));
    if lo > hi || options.count == 0 {
        return Vec::new();
    }
    let span = u64::from(hi - lo) + 1;
    let strata = (options.count as u64).min(span) as usize;
    let per_stratum = options.count.div_ceil(strata);
    let seed = options.seed ^ (channel as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    // Per stratum the `per_stratum` smallest (hash, pixel), ascending.
    let keep = |list: &mut Vec<(u64, usize)>, item: (u64, usize)| {
        if list.len() < per_stratum || item < list[list.len() - 1] {
            let at = list.partition_point(|x| *x < item);
            list.insert(at, item);
            list.truncate(per_stratum);
        }
    };
    let best = (0..pixels)
        .into_par_iter()
        .fold(
            || vec![Vec::new(); strata],
            |mut best: Vec<Vec<(u64, usize)>>, p| {
                let k = key(p);
                if k > 0 && k < full {
                    let stratum = (u64::from(k - lo) * strata as u64 / span) as usize;
                    keep(&mut best[stratum], (mix(seed ^ p as u64), p));
                }
                best
            },
        )
        .reduce(
            || vec![Vec::new(); strata],
            |mut a, b| {
                for (list, other) in a.iter_mut().zip(b) {
                    for item in other {
                        keep(list, item);
                    }
                }
                a
            },
        );
    let mut chosen: Vec<usize> = best.into_iter().flatten().map(|(_, p)| p).collect();
    chosen.sort_unstable();
    chosen
}

/// SplitMix64 finaliser: a well-mixed hash of `x`.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_is_deterministic_spread_and_seeded() {
        // 4096 pixels whose channel-0 value rises with the index in both frames.
        let a: Vec<u8> = (0..4096 * 3).map(|i| (i / 3 / 16) as u8).collect();
        let b: Vec<u8> = a.iter().map(|&v| v / 2).collect();
        let data = [&a[..], &b[..]];
        let options = SampleOptions { count: 64, seed: 1 };
        let chosen = select_pixels(&data, 0, &options);
        assert_eq!(chosen, select_pixels(&data, 0, &options));
        // Pixels 0–15 are 0 in both frames and carry nothing.
        assert!(chosen.iter().all(|&p| p >= 16));
        // One pixel per stratum of the summed bytes: spread over the whole range.
        assert!(chosen.len() >= 60, "{} samples", chosen.len());
        let bins: std::collections::BTreeSet<usize> = chosen.iter().map(|p| p / 512).collect();
        assert_eq!(bins.len(), 8);
        let other = select_pixels(&data, 0, &SampleOptions { count: 64, seed: 2 });
        assert_ne!(chosen, other);
    }
}
