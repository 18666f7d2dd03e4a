//! Synthetic sensors for the HDR tests, written apart from the code they test: a RAW sensor with
//! shot noise (seeded normal approximation), dark current, hot pixels, read noise, black and white
//! levels and a full well; an 8-bit camera with the simulator's curve y = 1.6·u/(u + 0.6),
//! u = x^(1/2.2). Scene values are radiance in ISO-100 DN per second.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

use super::frames::{ExposureFrame, FrameValues};
use super::noise::SensorNoise;

/// One standard normal draw (Box–Muller).
pub(crate) fn normal(rng: &mut Pcg64) -> f64 {
    let u: f64 = rng.random::<f64>().max(1e-300);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// `width`×`height` RGB of one value.
pub(crate) fn flat_scene(width: u32, height: u32, value: f64) -> Vec<f64> {
    vec![value; width as usize * height as usize * 3]
}

/// Radiance log-uniform over [lo, hi], a different value per channel, fixed by `seed`.
pub(crate) fn log_scene(width: u32, height: u32, lo: f64, hi: f64, seed: u64) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let n = width as usize * height as usize * 3;
    (0..n)
        .map(|_| (lo.ln() + rng.random::<f64>() * (hi / lo).ln()).exp())
        .collect()
}

/// A 14-bit RAW sensor with the simulator's constants.
pub(crate) struct RawSensor {
    pub width: u32,
    pub height: u32,
    pub noise: SensorNoise,
    pub black: f64,
    pub white: f64,
    pub full_well_e: f64,
    /// Value index (pixel · 3 + channel) and dark current, e⁻/s.
    pub hot: Vec<(usize, f64)>,
    seed: u64,
}

impl RawSensor {
    /// 44000 e⁻ over 16127 DN at ISO 100, 3 e⁻ read noise, 0.5 e⁻/s dark current, 0.5 % of the
    /// values hot at 100–3000 e⁻/s.
    pub fn new(width: u32, height: u32, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x5eed);
        let n = width as usize * height as usize * 3;
        let mut hot: Vec<(usize, f64)> = (0..n / 200)
            .map(|_| {
                let index = rng.random_range(0..n);
                (
                    index,
                    (100f64.ln() + rng.random::<f64>() * 30f64.ln()).exp(),
                )
            })
            .collect();
        hot.sort_by_key(|h| h.0);
        hot.dedup_by_key(|h| h.0);
        Self {
            width,
            height,
            noise: SensorNoise {
                electrons_per_dn_iso100: 44_000.0 / 16_127.0,
                read_noise_e: 3.0,
                dark_current_e_s: 0.5,
            },
            black: 256.0,
            white: 16_383.0,
            full_well_e: 45_000.0,
            hot,
            seed,
        }
    }

    /// Dark current of value `index`, e⁻/s.
    pub fn dark_rate(&self, index: usize) -> f64 {
        let hot = self
            .hot
            .binary_search_by_key(&index, |h| h.0)
            .map_or(0.0, |k| self.hot[k].1);
        self.noise.dark_current_e_s + hot
    }

    /// Noise-free value above black (before clipping) of `radiance` at value `index`, DN.
    pub fn mean_dn(&self, radiance: f64, index: usize, exposure_s: f64, iso: u32) -> f64 {
        let electrons =
            (radiance * self.noise.electrons_per_dn_iso100 + self.dark_rate(index)) * exposure_s;
        electrons.min(self.full_well_e) / self.noise.electrons_per_dn(iso)
    }

    /// One frame of `scene` (one radiance per value); `sequence` keys the noise.
    pub fn expose(&self, scene: &[f64], exposure_s: f64, iso: u32, sequence: u64) -> Vec<u16> {
        let mut rng = Pcg64::seed_from_u64(self.seed.wrapping_mul(1_000_003) ^ sequence);
        let g100 = self.noise.electrons_per_dn_iso100;
        let g = self.noise.electrons_per_dn(iso);
        scene
            .iter()
            .enumerate()
            .map(|(i, &radiance)| {
                let mean = (radiance * g100 + self.dark_rate(i)) * exposure_s;
                let electrons =
                    (mean + mean.sqrt() * normal(&mut rng)).clamp(0.0, self.full_well_e);
                let read = self.noise.read_noise_e * normal(&mut rng);
                (self.black + (electrons + read) / g)
                    .round()
                    .clamp(0.0, self.white) as u16
            })
            .collect()
    }

    /// A dark frame (lens capped).
    pub fn dark(&self, exposure_s: f64, iso: u32, sequence: u64) -> Vec<u16> {
        let scene = flat_scene(self.width, self.height, 0.0);
        self.expose(&scene, exposure_s, iso, sequence)
    }

    pub fn frame<'a>(&self, values: &'a [u16], exposure_s: f64, iso: u32) -> ExposureFrame<'a> {
        ExposureFrame {
            width: self.width,
            height: self.height,
            values: FrameValues::U16(values),
            exposure_s,
            iso,
            black_level: self.black,
            white_level: self.white,
            temperature_c: Some(25.0),
        }
    }
}

/// The simulator's 8-bit curve: normalised exposure x ∈ [0, 1] to y ∈ [0, 1].
pub(crate) fn curve(x: f64) -> f64 {
    let u = x.clamp(0.0, 1.0).powf(1.0 / 2.2);
    1.6 * u / (u + 0.6)
}

/// The exposure x whose response is y: the truth a recovered curve is compared with.
pub(crate) fn inverse_curve(y: f64) -> f64 {
    let u = 0.6 * y / (1.6 - y);
    u.powf(2.2)
}

/// 8-bit frames of `scene` (normalised exposure per second per value) for `exposure_s`: noise of a
/// 44000 e⁻ full-scale sensor with 3 e⁻ read noise in the linear domain, then the curve and
/// rounding.
pub(crate) fn expose_bytes(scene: &[f64], exposure_s: f64, seed: u64) -> Vec<u8> {
    let mut rng = Pcg64::seed_from_u64(seed);
    scene
        .iter()
        .map(|&x| {
            let electrons = x * exposure_s * 44_000.0;
            let noisy = electrons + (electrons + 9.0).sqrt() * normal(&mut rng);
            (255.0 * curve(noisy / 44_000.0)).round() as u8
        })
        .collect()
}

/// An 8-bit frame over `values`.
pub(crate) fn byte_frame(
    width: u32,
    height: u32,
    values: &[u8],
    exposure_s: f64,
) -> ExposureFrame<'_> {
    ExposureFrame {
        width,
        height,
        values: FrameValues::U8(values),
        exposure_s,
        iso: 100,
        black_level: 0.0,
        white_level: 255.0,
        temperature_c: None,
    }
}
