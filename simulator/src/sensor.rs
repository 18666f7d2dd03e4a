//! The simulated image sensor: turns received radiance into a RAW-like or 8-bit frame with
//! photon shot noise, dark current, fixed hot pixels (seed section 4.6), read noise, ISO gain,
//! black and white levels and full-well saturation. Pure and deterministic for a seed.
//!
//! Per pixel and channel: electrons λ = L·t·`SENSITIVITY` + (dark + hot)·t, drawn Poisson
//! (normal approximation from `POISSON_NORMAL_LIMIT_E`), clipped at `FULL_WELL_E`, plus
//! Gaussian read noise; DN = black + e⁻ / (e⁻ per DN at the ISO), rounded and clipped to
//! [0, white]. At ISO 100 the ADC spans `ADC_FULL_SCALE_E`, a little below the full well, so
//! saturated pixels sit exactly at the white level; e⁻/DN scales with 100/ISO.

use lumitexel_core::linear_image::LinearImage;
use lumitexel_drivers::{ExposureSettings, Frame, FrameData};
use lumitexel_protocol::{FrameSettings, PixelFormat};
use rand::RngExt;
use rand_distr::{Distribution, Poisson, StandardNormal};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;

use crate::response::ResponseCurve;
use crate::rng;

/// Electrons per (W m⁻² sr⁻¹ · s) per pixel and channel: a white Lambertian surface 1 m from a
/// 20 W/sr lamp (L = 20/π) reaches the white level in 1/46 s at ISO 100.
pub const SENSITIVITY: f64 = 3.2e5;
/// Full-well capacity, electrons.
pub const FULL_WELL_E: f64 = 45_000.0;
/// Electrons between the black and the white level at ISO 100.
pub const ADC_FULL_SCALE_E: f64 = 44_000.0;
/// Read noise, electrons RMS.
pub const READ_NOISE_E: f64 = 3.0;
/// Dark current of ordinary pixels at `REFERENCE_TEMPERATURE_C`, e⁻/s.
pub const DARK_CURRENT_E_S: f64 = 0.5;
pub const REFERENCE_TEMPERATURE_C: f64 = 25.0;
/// Dark current (ordinary and hot pixels) doubles for every this many °C.
pub const DARK_DOUBLING_C: f64 = 6.0;
/// Fraction of pixels that are hot, at positions fixed by the camera seed.
pub const HOT_PIXEL_FRACTION: f64 = 0.001;
/// Dark current of a hot pixel at the reference temperature, e⁻/s, drawn log-uniformly per
/// channel from this range: 36–1100 DN at 1 s and ISO 100, far above the read noise.
pub const HOT_PIXEL_RATE_E_S: (f64, f64) = (100.0, 3000.0);
/// Above this mean the Poisson draw is replaced by its normal approximation.
pub const POISSON_NORMAL_LIMIT_E: f64 = 400.0;

/// Why the sensor cannot expose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensorError {
    #[error("bit depth {0} not supported; use 12 or 14")]
    BitDepth(u32),
    #[error("sensor size {width}×{height} must be at least 1×1")]
    Size { width: u32, height: u32 },
    #[error("radiance image is {got_width}×{got_height}, sensor is {width}×{height}")]
    RadianceSize {
        width: u32,
        height: u32,
        got_width: u32,
        got_height: u32,
    },
    #[error("exposure {0} s must be a positive number of seconds")]
    Exposure(f64),
    #[error("iso {0} must be positive")]
    Iso(u32),
}

/// Size, depth, seed and temperature of a sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorConfig {
    pub width: u32,
    pub height: u32,
    /// 12 or 14.
    pub bit_depth: u32,
    /// Fixes the hot-pixel map and, with the frame sequence, all noise.
    pub seed: u64,
    pub temperature_c: f64,
}

/// A pixel with a dark current of its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HotPixel {
    pub x: u32,
    pub y: u32,
    /// Dark current per channel at the reference temperature, e⁻/s.
    pub rate_e_s: [f64; 3],
}

/// A sensor with its hot-pixel map.
#[derive(Debug, Clone)]
pub struct Sensor {
    config: SensorConfig,
    black_level: f64,
    white_level: f64,
    /// Sorted by pixel index (row-major).
    hot: Vec<HotPixel>,
    response: ResponseCurve,
}

impl Sensor {
    pub fn new(config: SensorConfig) -> Result<Self, SensorError> {
        let (black_level, white_level) = match config.bit_depth {
            14 => (256.0, 16383.0),
            12 => (64.0, 4095.0),
            other => return Err(SensorError::BitDepth(other)),
        };
        if config.width == 0 || config.height == 0 {
            return Err(SensorError::Size {
                width: config.width,
                height: config.height,
            });
        }
        let hot = hot_pixel_map(&config);
        Ok(Self {
            config,
            black_level,
            white_level,
            hot,
            response: ResponseCurve::default(),
        })
    }

    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// RAW value of no light, DN.
    pub fn black_level(&self) -> f64 {
        self.black_level
    }

    /// Largest RAW value, DN.
    pub fn white_level(&self) -> f64 {
        self.white_level
    }

    /// The curve of 8-bit frames.
    pub fn response(&self) -> &ResponseCurve {
        &self.response
    }

    /// Electrons per DN at `iso`: the ADC range covers `ADC_FULL_SCALE_E` at ISO 100.
    pub fn electrons_per_dn(&self, iso: u32) -> f64 {
        ADC_FULL_SCALE_E / (self.white_level - self.black_level) * 100.0 / f64::from(iso)
    }

    /// Factor on every dark current at the sensor's temperature.
    pub fn temperature_factor(&self) -> f64 {
        2f64.powf((self.config.temperature_c - REFERENCE_TEMPERATURE_C) / DARK_DOUBLING_C)
    }

    /// Dark current of ordinary pixels at the sensor's temperature, e⁻/s.
    pub fn dark_current_e_s(&self) -> f64 {
        DARK_CURRENT_E_S * self.temperature_factor()
    }

    /// The hot pixels, row-major.
    pub fn hot_pixels(&self) -> &[HotPixel] {
        &self.hot
    }

    /// Mean RAW value (before clipping at the white level and rounding) of an ordinary pixel
    /// receiving `radiance` for `exposure_s` at `iso`.
    pub fn predicted_dn(&self, radiance: f64, exposure_s: f64, iso: u32) -> f64 {
        let electrons =
            radiance.max(0.0) * exposure_s * SENSITIVITY + self.dark_current_e_s() * exposure_s;
        self.black_level + electrons.min(FULL_WELL_E) / self.electrons_per_dn(iso)
    }

    /// Expose one frame: `radiance` (W m⁻² sr⁻¹, the sensor's size) or `None` with the lens
    /// capped. `sequence` keys the noise, so equal inputs give equal frames.
    pub fn expose(
        &self,
        radiance: Option<&LinearImage>,
        settings: &ExposureSettings,
        sequence: u64,
    ) -> Result<Frame, SensorError> {
        let (width, height) = (self.config.width, self.config.height);
        if let Some(image) = radiance
            && (image.width != width || image.height != height)
        {
            return Err(SensorError::RadianceSize {
                width,
                height,
                got_width: image.width,
                got_height: image.height,
            });
        }
        if !(settings.exposure_s.is_finite() && settings.exposure_s > 0.0) {
            return Err(SensorError::Exposure(settings.exposure_s));
        }
        if settings.iso == 0 {
            return Err(SensorError::Iso(settings.iso));
        }
        let (black, white) = (self.black_level, self.white_level);
        let data = match settings.format {
            PixelFormat::RawLinear => {
                let mut data = vec![0u16; width as usize * height as usize * 3];
                self.fill(&mut data, radiance, settings, sequence, |dn| {
                    dn.round().clamp(0.0, white) as u16
                });
                FrameData::U16(data)
            }
            PixelFormat::Rgb8 => {
                let curve = self.response;
                let mut data = vec![0u8; width as usize * height as usize * 3];
                self.fill(&mut data, radiance, settings, sequence, |dn| {
                    curve.to_byte((dn - black) / (white - black))
                });
                FrameData::U8(data)
            }
        };
        let (bit_depth, black_level, white_level) = match settings.format {
            PixelFormat::RawLinear => (self.config.bit_depth, black, white),
            PixelFormat::Rgb8 => (8, 0.0, 255.0),
        };
        Ok(Frame {
            width,
            height,
            data,
            settings: FrameSettings {
                exposure_s: settings.exposure_s,
                iso: settings.iso,
                format: settings.format,
                bit_depth,
                black_level,
                white_level,
                temperature_c: Some(self.config.temperature_c),
                lens_capped: radiance.is_none(),
            },
            sequence,
            reference_radiance: radiance
                .map(|image| image.pixels.iter().flatten().copied().collect()),
            original: None,
        })
    }

    /// Fill `out` (row-major RGB) row by row in parallel with `convert(DN before rounding)`.
    fn fill<T: Send>(
        &self,
        out: &mut [T],
        radiance: Option<&LinearImage>,
        settings: &ExposureSettings,
        sequence: u64,
        convert: impl Fn(f64) -> T + Sync,
    ) {
        let width = self.config.width as usize;
        let t = settings.exposure_s;
        let gain = self.electrons_per_dn(settings.iso);
        let dark = self.dark_current_e_s();
        let tf = self.temperature_factor();
        let seed = self.config.seed;
        out.par_chunks_mut(width * 3)
            .enumerate()
            .for_each(|(y, row)| {
                let mut rng = rng::stream(seed, rng::DOMAIN_FRAME_NOISE, sequence, y as u64);
                let start = self.hot.partition_point(|h| (h.y as usize) < y);
                let mut hot = self.hot[start..]
                    .iter()
                    .take_while(|h| h.y as usize == y)
                    .peekable();
                for x in 0..width {
                    let hot_here = hot.next_if(|h| h.x as usize == x);
                    for c in 0..3 {
                        let l =
                            radiance.map_or(0.0, |image| f64::from(image.pixels[y * width + x][c]));
                        let l = if l.is_finite() { l.max(0.0) } else { 0.0 };
                        let rate = dark + hot_here.map_or(0.0, |h| h.rate_e_s[c] * tf);
                        let electrons =
                            shot(&mut rng, l * t * SENSITIVITY + rate * t).min(FULL_WELL_E);
                        let read: f64 = rng.sample(StandardNormal);
                        row[x * 3 + c] =
                            convert(self.black_level + (electrons + READ_NOISE_E * read) / gain);
                    }
                }
            });
    }
}

/// One Poisson draw of mean `lambda` electrons (normal approximation for large means).
fn shot(rng: &mut Pcg64Mcg, lambda: f64) -> f64 {
    if lambda.is_nan() || lambda <= 0.0 {
        0.0
    } else if lambda < POISSON_NORMAL_LIMIT_E {
        Poisson::new(lambda).map_or(lambda, |p| p.sample(rng))
    } else {
        let z: f64 = rng.sample(StandardNormal);
        (lambda + lambda.sqrt() * z).max(0.0)
    }
}

/// `HOT_PIXEL_FRACTION` of the pixels (at least one), at distinct positions drawn from the seed.
fn hot_pixel_map(config: &SensorConfig) -> Vec<HotPixel> {
    let pixels = config.width as u64 * config.height as u64;
    let count = ((pixels as f64 * HOT_PIXEL_FRACTION).ceil() as u64).clamp(1, pixels);
    let mut rng = rng::stream(config.seed, rng::DOMAIN_HOT_PIXELS, 0, 0);
    let mut indices = std::collections::BTreeMap::new();
    let (lo, hi) = (HOT_PIXEL_RATE_E_S.0.ln(), HOT_PIXEL_RATE_E_S.1.ln());
    while (indices.len() as u64) < count {
        let index = rng.random_range(0..pixels);
        let rate_e_s: [f64; 3] =
            std::array::from_fn(|_| (lo + rng.random::<f64>() * (hi - lo)).exp());
        indices.entry(index).or_insert(rate_e_s);
    }
    indices
        .into_iter()
        .map(|(index, rate_e_s)| HotPixel {
            x: (index % u64::from(config.width)) as u32,
            y: (index / u64::from(config.width)) as u32,
            rate_e_s,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: u32 = 256;
    const H: u32 = 256;

    fn sensor(seed: u64) -> Sensor {
        Sensor::new(SensorConfig {
            width: W,
            height: H,
            bit_depth: 14,
            seed,
            temperature_c: 25.0,
        })
        .unwrap()
    }

    fn flat(value: f32) -> LinearImage {
        LinearImage {
            width: W,
            height: H,
            pixels: vec![[value; 3]; (W * H) as usize],
        }
    }

    fn settings(exposure_s: f64, iso: u32, format: PixelFormat) -> ExposureSettings {
        ExposureSettings {
            exposure_s,
            iso,
            format,
        }
    }

    /// Values of every ordinary (not hot) pixel and channel.
    fn ordinary_values(s: &Sensor, frame: &Frame) -> Vec<f64> {
        let mut hot = vec![false; (W * H) as usize];
        for h in s.hot_pixels() {
            hot[(h.y * W + h.x) as usize] = true;
        }
        let mut values = Vec::new();
        for y in 0..H {
            for x in 0..W {
                if !hot[(y * W + x) as usize] {
                    values.extend((0..3).map(|c| frame.value(x, y, c)));
                }
            }
        }
        values
    }

    fn mean_and_variance(values: &[f64]) -> (f64, f64) {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        (
            mean,
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0),
        )
    }

    #[test]
    fn flat_frame_mean_matches_the_prediction() {
        let s = sensor(1);
        for (radiance, exposure, iso) in [
            (2.0f32, 0.01, 100u32),
            (0.5, 0.01, 400),
            (0.05, 0.002, 1600),
        ] {
            let frame = s
                .expose(
                    Some(&flat(radiance)),
                    &settings(exposure, iso, PixelFormat::RawLinear),
                    3,
                )
                .unwrap();
            let (mean, variance) = mean_and_variance(&ordinary_values(&s, &frame));
            // Independent: e⁻ = L·t·3.2e5 + 0.5·t; DN = 256 + e⁻ / (44000/16127 · 100/iso).
            let electrons = f64::from(radiance) * exposure * 3.2e5 + 0.5 * exposure;
            let expected = 256.0 + electrons / (44000.0 / 16127.0 * 100.0 / f64::from(iso));
            assert!((s.predicted_dn(f64::from(radiance), exposure, iso) - expected).abs() < 1e-9);
            let standard_error = (variance / ordinary_values(&s, &frame).len() as f64).sqrt();
            assert!(
                (mean - expected).abs() < 5.0 * standard_error + 0.01,
                "mean {mean} vs {expected} at iso {iso}"
            );
        }
    }

    #[test]
    fn variance_is_shot_plus_read_noise() {
        let s = sensor(2);
        // 6400 e⁻ and 640 e⁻ (normal approximation), 160 e⁻ (Poisson draws).
        for (radiance, iso) in [(2.0f32, 100u32), (0.2, 800), (0.05, 1600)] {
            let exposure = 0.01;
            let frame = s
                .expose(
                    Some(&flat(radiance)),
                    &settings(exposure, iso, PixelFormat::RawLinear),
                    1,
                )
                .unwrap();
            let values = ordinary_values(&s, &frame);
            let (_, variance) = mean_and_variance(&values);
            let gain = 44000.0 / 16127.0 * 100.0 / f64::from(iso);
            let electrons = f64::from(radiance) * exposure * 3.2e5 + 0.5 * exposure;
            let expected = (electrons + 9.0) / (gain * gain) + 1.0 / 12.0;
            // The sample variance of n normal values has relative standard error sqrt(2/n) ≈ 0.33 %.
            assert!(
                (variance / expected - 1.0).abs() < 0.02,
                "variance {variance} vs {expected} at iso {iso}"
            );
        }
    }

    #[test]
    fn saturation_clips_at_the_white_level() {
        let s = sensor(3);
        let frame = s
            .expose(
                Some(&flat(100.0)),
                &settings(0.5, 100, PixelFormat::RawLinear),
                0,
            )
            .unwrap();
        let FrameData::U16(data) = &frame.data else {
            panic!("raw frame expected")
        };
        assert!(data.iter().all(|&v| f64::from(v) == 16383.0));
        assert_eq!(frame.settings.white_level, 16383.0);
        // At ISO 1600 the ADC clips long before the full well.
        let frame = s
            .expose(
                Some(&flat(1.0)),
                &settings(0.01, 1600, PixelFormat::RawLinear),
                1,
            )
            .unwrap();
        assert!(ordinary_values(&s, &frame).iter().all(|&v| v == 16383.0));
    }

    #[test]
    fn hot_pixels_are_fixed_and_grow_linearly_with_exposure() {
        let s = sensor(4);
        assert!(s.hot_pixels().len() as f64 >= 0.0005 * f64::from(W * H));
        let dark = |exposure: f64, sequence: u64| {
            s.expose(
                None,
                &settings(exposure, 100, PixelFormat::RawLinear),
                sequence,
            )
            .unwrap()
        };
        let (one, four, other_one) = (dark(1.0, 10), dark(4.0, 11), dark(1.0, 12));
        let gain = s.electrons_per_dn(100);
        let (mut sum1, mut sum4) = (0.0, 0.0);
        for h in s.hot_pixels() {
            for c in 0..3 {
                let expected = h.rate_e_s[c] / gain;
                let v1 = one.value(h.x, h.y, c) - 256.0;
                // Visible at 1 s: at least 36 DN against a read noise near 1 DN, in both darks.
                assert!(v1 > 20.0 && other_one.value(h.x, h.y, c) - 256.0 > 20.0);
                assert!((v1 - expected).abs() < 5.0 * (h.rate_e_s[c] + 9.0).sqrt() / gain + 1.0);
                sum1 += v1;
                sum4 += four.value(h.x, h.y, c) - 256.0;
            }
        }
        let slope = sum4 / sum1;
        assert!(
            (slope - 4.0).abs() < 0.05,
            "hot pixels grew by {slope} from 1 s to 4 s"
        );
        // The same seed puts them in the same places; another seed elsewhere.
        assert_eq!(sensor(4).hot_pixels(), s.hot_pixels());
        assert_ne!(sensor(5).hot_pixels(), s.hot_pixels());
    }

    #[test]
    fn dark_frame_holds_black_level_plus_dark_current() {
        let s = sensor(6);
        let frame = s
            .expose(None, &settings(10.0, 100, PixelFormat::RawLinear), 0)
            .unwrap();
        assert!(frame.settings.lens_capped);
        assert!(frame.reference_radiance.is_none());
        let (mean, _) = mean_and_variance(&ordinary_values(&s, &frame));
        let expected = 256.0 + 0.5 * 10.0 / s.electrons_per_dn(100);
        assert!(
            (mean - expected).abs() < 0.02,
            "dark mean {mean} vs {expected}"
        );
        // Six degrees warmer doubles the dark current.
        let warm = Sensor::new(SensorConfig {
            width: W,
            height: H,
            bit_depth: 14,
            seed: 6,
            temperature_c: 31.0,
        })
        .unwrap();
        assert!((warm.dark_current_e_s() - 1.0).abs() < 1e-12);
        assert_eq!(
            warm.expose(None, &settings(1.0, 100, PixelFormat::RawLinear), 0)
                .unwrap()
                .settings
                .temperature_c,
            Some(31.0)
        );
    }

    #[test]
    fn same_seed_and_sequence_give_identical_frames() {
        let image = flat(0.7);
        let raw = settings(0.01, 200, PixelFormat::RawLinear);
        let a = sensor(7).expose(Some(&image), &raw, 42).unwrap();
        let b = sensor(7).expose(Some(&image), &raw, 42).unwrap();
        let c = sensor(7).expose(Some(&image), &raw, 43).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.data, c.data);
        assert_eq!(
            a.reference_radiance.as_deref().map(<[f32]>::len),
            Some((W * H * 3) as usize)
        );
    }

    #[test]
    fn twelve_bit_levels() {
        let s = Sensor::new(SensorConfig {
            width: 8,
            height: 8,
            bit_depth: 12,
            seed: 1,
            temperature_c: 25.0,
        })
        .unwrap();
        assert_eq!((s.black_level(), s.white_level()), (64.0, 4095.0));
        assert!((s.electrons_per_dn(100) - 44000.0 / 4031.0).abs() < 1e-9);
        let frame = s
            .expose(None, &settings(0.01, 100, PixelFormat::RawLinear), 0)
            .unwrap();
        assert_eq!(frame.settings.bit_depth, 12);
        assert!(
            Sensor::new(SensorConfig {
                width: 8,
                height: 8,
                bit_depth: 10,
                seed: 1,
                temperature_c: 25.0
            })
            .is_err()
        );
    }

    #[test]
    fn eight_bit_frames_follow_the_response_curve() {
        let s = sensor(8);
        let curve = ResponseCurve::default();
        let mut previous = -1.0;
        for exposure in [0.0005, 0.001, 0.002, 0.004, 0.008, 0.016] {
            let frame = s
                .expose(
                    Some(&flat(2.0)),
                    &settings(exposure, 100, PixelFormat::Rgb8),
                    1,
                )
                .unwrap();
            assert_eq!(
                (frame.settings.bit_depth, frame.settings.white_level),
                (8, 255.0)
            );
            let (mean, _) = mean_and_variance(&ordinary_values(&s, &frame));
            let x = (s.predicted_dn(2.0, exposure, 100) - 256.0) / 16127.0;
            let expected = 255.0 * curve.apply(x);
            // Noise and rounding shift the mean of the curved response by well under one level.
            assert!(
                (mean - expected).abs() < 0.6,
                "exposure {exposure}: mean {mean}, curve {expected}"
            );
            assert!(mean > previous);
            previous = mean;
        }
    }

    #[test]
    fn wrong_radiance_size_is_an_error() {
        let small = LinearImage::new(4, 4);
        let err = sensor(1)
            .expose(
                Some(&small),
                &settings(0.01, 100, PixelFormat::RawLinear),
                0,
            )
            .unwrap_err();
        assert!(matches!(
            err,
            SensorError::RadianceSize { got_width: 4, .. }
        ));
        assert!(
            sensor(1)
                .expose(None, &settings(0.0, 100, PixelFormat::RawLinear), 0)
                .is_err()
        );
    }
}
