//! A single-channel f32 image: the luminance the corner detector works on, with a separable
//! Gaussian blur and bilinear sampling.

use rayon::prelude::*;

use crate::linear_image::LinearImage;

/// Rec. 709 luminance weights of linear RGB.
const LUMINANCE: [f32; 3] = [0.2126, 0.7152, 0.0722];

/// Row-major single-channel linear values.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    pub width: u32,
    pub height: u32,
    pub values: Vec<f32>,
}

impl Plane {
    /// Luminance of a linear RGB image.
    pub fn luminance(image: &LinearImage) -> Self {
        Self {
            width: image.width,
            height: image.height,
            values: image
                .pixels
                .par_iter()
                .map(|p| (0..3).map(|c| LUMINANCE[c] * p[c]).sum())
                .collect(),
        }
    }

    /// Value at pixel (x, y); the caller keeps it inside.
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.values[y * self.width as usize + x]
    }

    /// Bilinear value at (x, y) with pixel centres on integers; None outside the pixel centres.
    pub fn bilinear(&self, x: f64, y: f64) -> Option<f64> {
        let taps = bilinear_taps(self.width, self.height, x, y)?;
        Some(
            taps.iter()
                .map(|&(k, w)| f64::from(self.values[k]) * w)
                .sum(),
        )
    }

    /// Gaussian blur of standard deviation `sigma` pixels, edges clamped; rows in parallel.
    pub fn blurred(&self, sigma: f64) -> Self {
        let kernel = gaussian_kernel(sigma);
        let radius = kernel.len() / 2;
        let (w, h) = (self.width as usize, self.height as usize);
        if w == 0 || h == 0 {
            return self.clone();
        }
        let convolve = |get: &dyn Fn(usize) -> f32, i: usize, n: usize| -> f32 {
            kernel
                .iter()
                .enumerate()
                .map(|(k, weight)| {
                    let j = (i + k).saturating_sub(radius).min(n - 1);
                    weight * get(j)
                })
                .sum()
        };
        let mut across = vec![0.0f32; w * h];
        across.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            let source = &self.values[y * w..(y + 1) * w];
            for (x, out) in row.iter_mut().enumerate() {
                *out = convolve(&|j| source[j], x, w);
            }
        });
        let mut values = vec![0.0f32; w * h];
        values.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                *out = convolve(&|j| across[j * w + x], y, h);
            }
        });
        Self {
            width: self.width,
            height: self.height,
            values,
        }
    }
}

/// Indices and weights of the four pixels around (x, y) in a row-major `width`×`height` image,
/// pixel centres on integers; None outside the pixel centres.
pub(crate) fn bilinear_taps(width: u32, height: u32, x: f64, y: f64) -> Option<[(usize, f64); 4]> {
    let (w, h) = (f64::from(width), f64::from(height));
    if !(x >= 0.0 && y >= 0.0 && x <= w - 1.0 && y <= h - 1.0) {
        return None;
    }
    let (last_x, last_y) = (width as usize - 1, height as usize - 1);
    let (x0, y0) = ((x as usize).min(last_x), (y as usize).min(last_y));
    let (x1, y1) = ((x0 + 1).min(last_x), (y0 + 1).min(last_y));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let row = width as usize;
    Some([
        (y0 * row + x0, (1.0 - fx) * (1.0 - fy)),
        (y0 * row + x1, fx * (1.0 - fy)),
        (y1 * row + x0, (1.0 - fx) * fy),
        (y1 * row + x1, fx * fy),
    ])
}

/// Normalised Gaussian weights over ±3σ (at least ±1 pixel).
fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil().max(1.0) as i64;
    let weights: Vec<f64> = (-radius..=radius)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = weights.iter().sum();
    weights.iter().map(|w| (w / sum) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(width: u32, height: u32) -> Plane {
        Plane {
            width,
            height,
            values: (0..width * height)
                .map(|k| (k % width) as f32 * 2.0 + (k / width) as f32 * 0.5)
                .collect(),
        }
    }

    #[test]
    fn luminance_weights_sum_to_one() {
        let mut image = LinearImage::new(2, 1);
        image.set(0, 0, [0.5; 3]);
        image.set(1, 0, [1.0, 0.0, 0.0]);
        let plane = Plane::luminance(&image);
        assert!((plane.at(0, 0) - 0.5).abs() < 1e-6);
        assert!((plane.at(1, 0) - 0.2126).abs() < 1e-6);
    }

    #[test]
    fn bilinear_is_exact_on_a_ramp_and_none_outside() {
        let plane = ramp(7, 5);
        for (x, y) in [(0.0, 0.0), (2.25, 3.5), (6.0, 4.0), (5.9, 0.1)] {
            let got = plane.bilinear(x, y).unwrap();
            assert!(
                (got - (2.0 * x + 0.5 * y)).abs() < 1e-5,
                "({x}, {y}): {got}"
            );
        }
        assert_eq!(plane.bilinear(-0.1, 1.0), None);
        assert_eq!(plane.bilinear(1.0, 4.01), None);
    }

    #[test]
    fn blur_keeps_a_ramp_inside_and_spreads_an_impulse_with_unit_mass() {
        let plane = ramp(40, 30);
        let blurred = plane.blurred(1.5);
        for (x, y) in [(10, 10), (20, 15), (30, 20)] {
            assert!((blurred.at(x, y) - plane.at(x, y)).abs() < 1e-3);
        }
        let mut impulse = Plane {
            width: 21,
            height: 21,
            values: vec![0.0; 441],
        };
        impulse.values[10 * 21 + 10] = 1.0;
        let spread = impulse.blurred(2.0);
        let mass: f32 = spread.values.iter().sum();
        assert!((mass - 1.0).abs() < 1e-5);
        // Variance along x is σ².
        let var: f32 = (0..21)
            .flat_map(|y| (0..21).map(move |x| (x, y)))
            .map(|(x, y)| spread.at(x, y) * (x as f32 - 10.0).powi(2))
            .sum();
        assert!((var - 4.0).abs() < 0.05, "variance {var}");
    }
}
