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

    /// Compare a rendered silhouette of this size with the photo's.
    pub fn compare(&self, model: &Coverage, scratch: &mut SimilarityScratch) -> Score {
        let (w, h) = (self.width() as usize, self.height() as usize);
        debug_assert_eq!(model.values.len(), w * h);
        let radius = self.kernel.len() / 2;
        // Outside the union of both boxes, grown by the kernel, both images are zero.
        let x0 = (self.bounds.0.min(model.bounds.0) as usize).saturating_sub(radius);
        let y0 = (self.bounds.1.min(model.bounds.1) as usize).saturating_sub(radius);
        let x1 = (self.bounds.2.max(model.bounds.2) as usize + radius).min(w);
        let y1 = (self.bounds.3.max(model.bounds.3) as usize + radius).min(h);
        if x0 >= x1 || y0 >= y1 {
            return Score {
                xor: 0.0,
                blurred: 0.0,
            };
        }
        let (rw, rh) = (x1 - x0, y1 - y0);
        scratch.difference.clear();
        scratch.difference.resize(rw * rh, 0.0);
        let mut xor = 0.0f64;
        for y in y0..y1 {
            let photo = &self.silhouette.coverage[y * w + x0..y * w + x1];
            let rendered = &model.values[y * w + x0..y * w + x1];
            let out = &mut scratch.difference[(y - y0) * rw..(y - y0 + 1) * rw];
            let mut row_xor = 0.0f32;
            match &self.silhouette.ignore {
                None => {
                    for ((o, &p), &m) in out.iter_mut().zip(photo).zip(rendered) {
                        *o = m - p;
                        row_xor += o.abs();
                    }
                }
                Some(ignore) => {
                    let ignore = &ignore[y * w + x0..y * w + x1];
                    for (((o, &p), &m), &skip) in
                        out.iter_mut().zip(photo).zip(rendered).zip(ignore)
                    {
                        *o = if skip { 0.0 } else { m - p };
                        row_xor += o.abs();
                    }
                }
            }
            xor += f64::from(row_xor);
        }
        // blur(model) − blur(photo) = blur(model − photo): blur the difference once.
        scratch.horizontal.clear();
        scratch.horizontal.resize(rw * rh, 0.0);
        for (src, dst) in scratch
            .difference
            .chunks(rw)
            .zip(scratch.horizontal.chunks_mut(rw))
        {
            if src.iter().all(|&v| v == 0.0) {
                continue;
            }
            for (x, &v) in src.iter().enumerate() {
                if v == 0.0 {
                    continue;
                }
                let lo = x.saturating_sub(radius);
                let hi = (x + radius + 1).min(rw);
                let k0 = lo + radius - x;
                for (d, &k) in dst[lo..hi].iter_mut().zip(&self.kernel[k0..]) {
                    *d += v * k;
                }
            }
        }
        let nonzero: Vec<bool> = scratch
            .horizontal
            .chunks(rw)
            .map(|row| row.iter().any(|&v| v != 0.0))
            .collect();
        let mut blurred = 0.0f64;
        let mut accumulated = vec![0.0f32; rw];
        for y in 0..rh {
            let lo = y.saturating_sub(radius);
            let hi = (y + radius + 1).min(rh);
            if !nonzero[lo..hi].iter().any(|&n| n) {
                continue;
            }
            accumulated.fill(0.0);
            for (yy, &k) in (lo..hi).zip(&self.kernel[lo + radius - y..]) {
                if !nonzero[yy] {
                    continue;
                }
                let row = &scratch.horizontal[yy * rw..(yy + 1) * rw];
                for (a, &v) in accumulated.iter_mut().zip(row) {
                    *a += v * k;
                }
            }
            blurred += f64::from(accumulated.iter().map(|v| v * v).sum::<f32>());
        }
        Score { xor, blurred }
    }
}
