//! Absolute scale and white balance from a gray card of known reflectance in a merged HDR (seed
//! 6.2): the card's region should read the radiance it reflects (albedo/π · E for a Lambertian
//! card); per channel, scale = expected / measured median. Works on any linear image, so 8-bit
//! and RAW captures calibrate alike once merged (user need 10).

use super::error::HdrError;
use super::merged::MergedHdr;
use crate::linear_image::LinearImage;

/// A rectangle of pixels: columns x..x + width, rows y..y + height.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

/// Per-channel median of the finite values of `image` in `region`.
pub fn region_median(image: &LinearImage, region: &Region) -> Result<[f64; 3], HdrError> {
    let inside = region.width > 0
        && region.height > 0
        && u64::from(region.x) + u64::from(region.width) <= u64::from(image.width)
        && u64::from(region.y) + u64::from(region.height) <= u64::from(image.height);
    if !inside {
        return Err(HdrError::Region {
            x: region.x,
            y: region.y,
            width: region.width,
            height: region.height,
            image_width: image.width,
            image_height: image.height,
        });
    }
    let mut medians = [0.0; 3];
    for (c, m) in medians.iter_mut().enumerate() {
        let mut values: Vec<f64> = (region.y..region.y + region.height)
            .flat_map(|y| (region.x..region.x + region.width).map(move |x| (x, y)))
            .map(|(x, y)| f64::from(image.get(x, y)[c]))
            .filter(|v| v.is_finite())
            .collect();
        *m = if values.is_empty() {
            f64::NAN
        } else {
            super::noise::median(&mut values)
        };
    }
    Ok(medians)
}

/// Radiance of a Lambertian card of `albedo` under a point lamp of `intensity_w_sr` at
/// `distance_m`, lit at `cos_incidence`: albedo/π · I · cos θ / d², W m⁻² sr⁻¹.
pub fn lambertian_radiance(
    albedo: f64,
    intensity_w_sr: f64,
    distance_m: f64,
    cos_incidence: f64,
) -> f64 {
    albedo / std::f64::consts::PI * intensity_w_sr * cos_incidence / (distance_m * distance_m)
}

/// Factors from merged units to calibrated radiance: channel c is multiplied by
/// `scale · white_balance[c]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrayCardCalibration {
    /// Expected radiance over the card's green median.
    pub scale: f64,
    /// Gains that make the card neutral, green = 1.
    pub white_balance: [f64; 3],
}

impl GrayCardCalibration {
    /// From the card's region in a merged image and the radiance a neutral card there reflects
    /// in every channel.
    pub fn from_gray_card(
        image: &LinearImage,
        card: &Region,
        expected_radiance: f64,
    ) -> Result<Self, HdrError> {
        if !(expected_radiance.is_finite() && expected_radiance > 0.0) {
            return Err(HdrError::Parameter {
                name: "expected card radiance",
                value: expected_radiance,
                expected: "a positive number",
            });
        }
        let medians = region_median(image, card)?;
        if let Some((channel, &value)) = medians
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v > 0.0))
        {
            return Err(HdrError::CardValue { channel, value });
        }
        Ok(Self {
            scale: expected_radiance / medians[1],
            white_balance: medians.map(|m| medians[1] / m),
        })
    }

    /// The factor of each channel: scale · white balance.
    pub fn factors(&self) -> [f64; 3] {
        self.white_balance.map(|w| w * self.scale)
    }

    /// Calibrate a merged image in place: radiance times the factors, variance times their squares.
    pub fn apply(&self, merged: &mut MergedHdr) {
        let f = self.factors().map(|f| f as f32);
        for (r, v) in merged
            .radiance
            .pixels
            .iter_mut()
            .zip(merged.variance.pixels.iter_mut())
        {
            for c in 0..3 {
                r[c] *= f[c];
                v[c] *= f[c] * f[c];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    use super::*;
    use crate::hdr::merged::merge_rows;
    use crate::hdr::test_sensor::normal;

    /// A 40×30 merge whose card (10..30, 5..20) reads `card` per channel with 2 % noise, the
    /// rest dark with a few saturated (infinite variance) spots.
    fn merged(card: [f64; 3]) -> MergedHdr {
        let mut rng = Pcg64::seed_from_u64(3);
        let noise: Vec<f64> = (0..40 * 30 * 3).map(|_| normal(&mut rng)).collect();
        merge_rows(
            40,
            30,
            || (),
            |_, y, radiance, variance, _| {
                for (j, (r, v)) in radiance.iter_mut().zip(variance).enumerate() {
                    let (x, c) = (j / 3, j % 3);
                    let on_card = (10..30).contains(&x) && (5..20).contains(&y);
                    let base = if on_card { card[c] } else { 0.1 * card[c] };
                    *r = (base * (1.0 + 0.02 * noise[(y * 40 + x) * 3 + c])) as f32;
                    *v = (0.02 * base).powi(2) as f32;
                }
                (0, 0)
            },
        )
    }

    #[test]
    fn card_reads_the_expected_radiance_and_neutral_after_calibration() {
        let card = Region {
            x: 10,
            y: 5,
            width: 20,
            height: 15,
        };
        let mut image = merged([900.0, 1200.0, 1500.0]);
        // An 18 % card 1.5 m from a 20 W/sr lamp, lit 30° off its normal.
        let expected = lambertian_radiance(0.18, 20.0, 1.5, (30f64).to_radians().cos());
        assert!((expected - 0.18 / std::f64::consts::PI * 20.0 * 0.866_025 / 2.25).abs() < 1e-6);
        let calibration =
            GrayCardCalibration::from_gray_card(&image.radiance, &card, expected).unwrap();
        // Green = 1; red and blue gains undo the 900 : 1200 : 1500 cast.
        let wb = calibration.white_balance;
        assert!(
            (wb[0] - 1200.0 / 900.0).abs() < 0.01 && wb[1] == 1.0 && (wb[2] - 0.8).abs() < 0.01
        );
        let before = image.variance.get(20, 10)[2];
        calibration.apply(&mut image);
        let after = region_median(&image.radiance, &card).unwrap();
        for (c, m) in after.iter().enumerate() {
            // The median of 300 values with 2 % noise lands within 0.5 % of the truth.
            assert!(
                (m / expected - 1.0).abs() < 0.005,
                "channel {c}: {m} vs {expected}"
            );
        }
        let f = calibration.factors()[2] as f32;
        assert!((image.variance.get(20, 10)[2] / (before * f * f) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn regions_off_the_image_or_off_the_card_are_refused() {
        let image = merged([1.0, 1.0, 1.0]);
        let outside = Region {
            x: 30,
            y: 0,
            width: 20,
            height: 5,
        };
        assert_eq!(
            region_median(&image.radiance, &outside)
                .unwrap_err()
                .to_string(),
            "region at (30, 0) of 20×5 is empty or outside the 40×30 image"
        );
        let mut dark = image.clone();
        dark.radiance.pixels.iter_mut().for_each(|p| p[2] = 0.0);
        let card = Region {
            x: 0,
            y: 0,
            width: 4,
            height: 4,
        };
        assert!(matches!(
            GrayCardCalibration::from_gray_card(&dark.radiance, &card, 1.0),
            Err(HdrError::CardValue { channel: 2, .. })
        ));
        assert!(GrayCardCalibration::from_gray_card(&image.radiance, &card, -1.0).is_err());
    }
}
