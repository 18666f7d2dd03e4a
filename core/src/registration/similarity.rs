//! How well a rendered silhouette matches the photo's (seed sections 5.4.2–5.4.3): the XOR area
//! of sharp silhouettes, and the sum of squared differences of Gaussian-blurred ones, which grows
//! quadratically with small displacements and so guides the simplex faster.

use crate::registration::raster::Coverage;
use crate::registration::silhouette::Silhouette;

/// The photo's silhouette at one resolution, prepared for comparisons.
#[derive(Debug, Clone)]
pub struct Target {
    pub silhouette: Silhouette,
    /// Box holding every object pixel (x0, y0, x1, y1), exclusive ends.
    bounds: (u32, u32, u32, u32),
    kernel: Vec<f32>,
}

/// Both measures of one comparison, in pixels of this resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Σ |model − photo| over compared pixels: the XOR area for sharp silhouettes.
    pub xor: f64,
    /// Σ (blur(model) − blur(photo))².
    pub blurred: f64,
}

/// Reusable buffers of one comparison; one per thread.
#[derive(Debug, Default)]
pub struct SimilarityScratch {
    difference: Vec<f32>,
    horizontal: Vec<f32>,
    /// The last blurred difference, over the region it was computed on.
    pub blurred: Vec<f32>,
}

impl Target {
    /// Prepare `silhouette` for comparisons with a Gaussian blur of `sigma_px` pixels.
    pub fn new(silhouette: Silhouette, sigma_px: f64) -> Self {
        let radius = (3.0 * sigma_px).ceil().max(1.0) as i64;
        let mut kernel: Vec<f32> = (-radius..=radius)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma_px * sigma_px)).exp() as f32)
            .collect();
        let sum: f32 = kernel.iter().sum();
        kernel.iter_mut().for_each(|k| *k /= sum);
        let w = silhouette.width as usize;
        let mut bounds = (u32::MAX, u32::MAX, 0, 0);
        for (i, &c) in silhouette.coverage.iter().enumerate() {
            if c > 0.0 {
                let (x, y) = ((i % w) as u32, (i / w) as u32);
                bounds = (
                    bounds.0.min(x),
                    bounds.1.min(y),
                    bounds.2.max(x + 1),
                    bounds.3.max(y + 1),
                );
            }
        }
        if bounds.0 > bounds.2 {
            bounds = (0, 0, 0, 0);
        }
        Self {
            silhouette,
            bounds,
            kernel,
        }
    }

    pub fn width(&self) -> u32 {
        self.silhouette.width
    }

    pub fn height(&self) -> u32 {
        self.silhouette.height
    }

    /// The box outside which both silhouettes, blurred, are zero: the union of their boxes grown
    /// by the kernel and `margin` pixels, clipped to the image.
    pub fn region(&self, model: &Coverage, margin: usize) -> Region {
        let (w, h) = (self.width() as usize, self.height() as usize);
        let grow = self.kernel.len() / 2 + margin;
        let (mut bx0, mut by0, mut bx1, mut by1) = self.bounds;
        if model.bounds.2 > model.bounds.0 {
            bx0 = bx0.min(model.bounds.0);
            by0 = by0.min(model.bounds.1);
            bx1 = bx1.max(model.bounds.2);
            by1 = by1.max(model.bounds.3);
        }
        Region {
            x0: (bx0 as usize).saturating_sub(grow),
            y0: (by0 as usize).saturating_sub(grow),
            x1: (bx1 as usize + grow).min(w),
            y1: (by1 as usize + grow).min(h),
        }
    }

    /// Compare a rendered silhouette of this size with the photo's.
    pub fn compare(&self, model: &Coverage, scratch: &mut SimilarityScratch) -> Score {
        let region = self.region(model, 0);
        let xor = self.blurred_difference(model, &region, scratch);
        let blurred = scratch.blurred.iter().map(|&v| f64::from(v * v)).sum();
        Score { xor, blurred }
    }

    /// blur(model − photo) over `region` into `scratch.blurred` (row-major, region-sized);
    /// returns Σ |model − photo| there, the XOR area.
    pub fn blurred_difference(
        &self,
        model: &Coverage,
        region: &Region,
        scratch: &mut SimilarityScratch,
    ) -> f64 {
        let w = self.width() as usize;
        debug_assert_eq!(model.values.len(), w * self.height() as usize);
        let radius = self.kernel.len() / 2;
        let (x0, y0, x1, y1) = (region.x0, region.y0, region.x1, region.y1);
        let (rw, rh) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
        scratch.difference.clear();
        scratch.difference.resize(rw * rh, 0.0);
        scratch.horizontal.clear();
        scratch.horizontal.resize(rw * rh, 0.0);
        scratch.blurred.clear();
        scratch.blurred.resize(rw * rh, 0.0);
        if rw == 0 || rh == 0 {
            return 0.0;
        }
        let mut xor = 0.0f64;
        for y in y0..y1 {
            let photo = &self.silhouette.coverage[y * w + x0..y * w + x1];
            let rendered = &model.values[y * w + x0..y * w + x1];
            let out = &mut scratch.difference[(y - y0) * rw..(y - y0 + 1) * rw];
            let ignore = self
                .silhouette
                .ignore
                .as_ref()
                .map(|m| &m[y * w + x0..y * w + x1]);
            for (i, (o, (&p, &m))) in out.iter_mut().zip(photo.iter().zip(rendered)).enumerate() {
                *o = if ignore.is_some_and(|skip| skip[i]) {
                    0.0
                } else {
                    m - p
                };
            }
            xor += f64::from(out.iter().map(|v| v.abs()).sum::<f32>());
        }
        // blur(model) − blur(photo) = blur(model − photo): blur the difference once, skipping
        // the zeros that most of the region holds.
        for (src, dst) in scratch
            .difference
            .chunks(rw)
            .zip(scratch.horizontal.chunks_mut(rw))
        {
            for (x, &v) in src.iter().enumerate() {
                if v == 0.0 {
                    continue;
                }
                let lo = x.saturating_sub(radius);
                let hi = (x + radius + 1).min(rw);
                for (d, &k) in dst[lo..hi].iter_mut().zip(&self.kernel[lo + radius - x..]) {
                    *d += v * k;
                }
            }
        }
        let nonzero: Vec<bool> = scratch
            .horizontal
            .chunks(rw)
            .map(|row| row.iter().any(|&v| v != 0.0))
            .collect();
        for (y, out) in scratch.blurred.chunks_mut(rw).enumerate() {
            let lo = y.saturating_sub(radius);
            let hi = (y + radius + 1).min(rh);
            for (yy, &k) in (lo..hi).zip(&self.kernel[lo + radius - y..]) {
                if !nonzero[yy] {
                    continue;
                }
                let row = &scratch.horizontal[yy * rw..(yy + 1) * rw];
                for (a, &v) in out.iter_mut().zip(row) {
                    *a += v * k;
                }
            }
        }
        xor
    }
}

/// A pixel box (x0, y0) to (x1, y1), exclusive ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}
