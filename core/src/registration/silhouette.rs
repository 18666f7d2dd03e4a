//! Silhouette images: segmentation of a photo taken against a dark background by a threshold
//! directly after the histogram's first peak (seed section 5.4.1), an optional mask of pixels to
//! ignore (the support, anything not in the mesh), and a resolution pyramid.

use crate::linear_image::LinearImage;
use crate::registration::error::RegistrationError;

/// Per-pixel object coverage in [0, 1], row-major; `ignore` marks pixels left out of comparisons.
#[derive(Debug, Clone, PartialEq)]
pub struct Silhouette {
    pub width: u32,
    pub height: u32,
    pub coverage: Vec<f32>,
    pub ignore: Option<Vec<bool>>,
}

/// Bins of the luminance histogram used to find the background peak.
const HISTOGRAM_BINS: usize = 1024;
/// Quantile of the luminance that spans the histogram's range (keeps highlights from squashing it).
const HISTOGRAM_TOP_QUANTILE: f64 = 0.995;
/// A histogram maximum counts as the first peak when it holds at least this fraction of the
/// tallest bin, so that isolated noise bins below the background do not.
const PEAK_FRACTION: f64 = 0.05;
/// Past the peak, the threshold is where the count has fallen below this fraction of it.
const TAIL_FRACTION: f64 = 0.01;
/// Fewest object pixels a usable silhouette has.
const MIN_OBJECT_PIXELS: usize = 64;

fn luminance(rgb: &[f32; 3]) -> f32 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

impl Silhouette {
    /// A silhouette from a mask image: pixels brighter than half its maximum are the object.
    pub fn from_mask(mask: &LinearImage) -> Result<Self, RegistrationError> {
        let values: Vec<f32> = mask.pixels.iter().map(luminance).collect();
        let max = values.iter().copied().fold(0.0f32, f32::max);
        let coverage = values
            .iter()
            .map(|&v| if max > 0.0 && v > 0.5 * max { 1.0 } else { 0.0 })
            .collect();
        Self::checked(mask.width, mask.height, coverage)
    }

    /// Segment a photo of the object in front of a dark background (seed section 5.4.1).
    pub fn segment(image: &LinearImage) -> Result<Self, RegistrationError> {
        let values: Vec<f32> = image.pixels.iter().map(luminance).collect();
        let threshold = threshold_after_first_peak(&values).ok_or_else(|| {
            RegistrationError::EmptySilhouette("the image is uniform: no object to segment".into())
        })?;
        let mut object: Vec<bool> = values.iter().map(|&v| v > threshold).collect();
        let (w, h) = (image.width as usize, image.height as usize);
        remove_specks(&mut object, w, h);
        grow_into_dim_rim(&mut object, &values, w, h);
        let coverage = object.iter().map(|&o| if o { 1.0 } else { 0.0 }).collect();
        Self::checked(image.width, image.height, coverage)
    }

    fn checked(width: u32, height: u32, coverage: Vec<f32>) -> Result<Self, RegistrationError> {
        let silhouette = Self {
            width,
            height,
            coverage,
            ignore: None,
        };
        let object = silhouette.coverage.iter().filter(|&&c| c >= 0.5).count();
        if object < MIN_OBJECT_PIXELS {
            return Err(RegistrationError::EmptySilhouette(format!(
                "only {object} object pixels (at least {MIN_OBJECT_PIXELS} needed)"
            )));
        }
        if object == silhouette.coverage.len() {
            return Err(RegistrationError::EmptySilhouette(
                "every pixel is object: no background to segment against".into(),
            ));
        }
        Ok(silhouette)
    }

    /// Leave out of every comparison the pixels where `mask` is bright (support, clamps).
    pub fn with_ignore_mask(mut self, mask: &LinearImage) -> Result<Self, RegistrationError> {
        if (mask.width, mask.height) != (self.width, self.height) {
            return Err(RegistrationError::SizeMismatch {
                what: "the ignore mask",
                width: self.width,
                height: self.height,
                got_width: mask.width,
                got_height: mask.height,
            });
        }
        let max = mask.pixels.iter().map(luminance).fold(0.0f32, f32::max);
        self.ignore = Some(
            mask.pixels
                .iter()
                .map(|p| max > 0.0 && luminance(p) > 0.5 * max)
                .collect(),
        );
        Ok(self)
    }

    /// Object area in pixels.
    pub fn area(&self) -> f64 {
        self.coverage.iter().map(|&c| f64::from(c)).sum()
    }

    /// Centroid of the coverage in pixel coordinates.
    pub fn centroid(&self) -> (f64, f64) {
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for (y, row) in self.coverage.chunks(self.width as usize).enumerate() {
            for (x, &c) in row.iter().enumerate() {
                let c = f64::from(c);
                sx += c * x as f64;
                sy += c * y as f64;
                s += c;
            }
        }
        if s > 0.0 {
            (sx / s, sy / s)
        } else {
            (0.0, 0.0)
        }
    }

    /// Length of the outline in pixels: object pixels with a background 4-neighbour.
    pub fn outline_length(&self) -> usize {
        let (w, h) = (self.width as usize, self.height as usize);
        let inside = |x: usize, y: usize| self.coverage[y * w + x] >= 0.5;
        let mut count = 0;
        for y in 0..h {
            for x in 0..w {
                if inside(x, y)
                    && ((x > 0 && !inside(x - 1, y))
                        || (x + 1 < w && !inside(x + 1, y))
                        || (y > 0 && !inside(x, y - 1))
                        || (y + 1 < h && !inside(x, y + 1)))
                {
                    count += 1;
                }
            }
        }
        count
    }

    /// Fraction of the image border's pixels that are object: above zero, the object is cut off.
    pub fn border_fraction(&self) -> f64 {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut border = Vec::with_capacity(2 * (w + h));
        border.extend((0..w).map(|x| self.coverage[x]));
        border.extend((0..w).map(|x| self.coverage[(h - 1) * w + x]));
        border.extend((0..h).map(|y| self.coverage[y * w]));
        border.extend((0..h).map(|y| self.coverage[y * w + w - 1]));
        border.iter().filter(|&&c| c >= 0.5).count() as f64 / border.len() as f64
    }

    /// Box-filtered to 1/`factor` of the resolution; a coarse pixel is ignored when most of its
    /// fine pixels are.
    pub fn downsampled(&self, factor: u32) -> Self {
        if factor <= 1 {
            return self.clone();
        }
        let (w, h) = (self.width.div_ceil(factor), self.height.div_ceil(factor));
        let mut coverage = vec![0.0f32; (w * h) as usize];
        let mut ignored = vec![0u32; (w * h) as usize];
        let mut counts = vec![0u32; (w * h) as usize];
        for y in 0..self.height {
            for x in 0..self.width {
                let fine = (y * self.width + x) as usize;
                let coarse = ((y / factor) * w + x / factor) as usize;
                coverage[coarse] += self.coverage[fine];
                counts[coarse] += 1;
                if self.ignore.as_ref().is_some_and(|m| m[fine]) {
                    ignored[coarse] += 1;
                }
            }
        }
        for (c, &n) in coverage.iter_mut().zip(&counts) {
            *c /= n as f32;
        }
        let ignore = self.ignore.as_ref().map(|_| {
            ignored
                .iter()
                .zip(&counts)
                .map(|(&i, &n)| 2 * i > n)
                .collect()
        });
        Self {
            width: w,
            height: h,
            coverage,
            ignore,
        }
    }
}

/// Object components smaller than this fraction of the largest are noise, not object.
const SPECK_FRACTION: usize = 100;
/// Background components enclosed by the object and at most this many pixels are noise.
const HOLE_PIXELS: usize = 16;

/// Drop noise: object specks apart from the silhouette and tiny enclosed background holes.
/// A connected object projects to one connected silhouette; real holes (handles) are larger.
fn remove_specks(object: &mut [bool], width: usize, height: usize) {
    for value in [true, false] {
        let components = components_of(object, width, height, value);
        let largest = components.iter().map(|c| c.pixels.len()).max().unwrap_or(0);
        for component in &components {
            let noise = if value {
                component.pixels.len() * SPECK_FRACTION < largest
            } else {
                !component.touches_border && component.pixels.len() <= HOLE_PIXELS
            };
            if noise {
                component.pixels.iter().for_each(|&i| object[i] = !value);
            }
        }
    }
}

/// Background noise levels above the background's median at which a pixel touching the object
/// joins it: dim rims (grazing light) lie between this and the peak threshold.
const RIM_NOISE_SIGMAS: f32 = 2.0;
/// Rings of rim pixels the object may grow by.
const RIM_GROWTH_PX: usize = 2;

/// Hysteresis: pixels 4-adjacent to the object and brighter than the background by
/// `RIM_NOISE_SIGMAS` join it, up to `RIM_GROWTH_PX` rings. The peak threshold alone cuts off
/// rims lit at grazing angles and so shrinks the silhouette where the object is dark.
fn grow_into_dim_rim(object: &mut [bool], values: &[f32], width: usize, height: usize) {
    let mut background: Vec<f32> = values
        .iter()
        .zip(object.iter())
        .filter(|&(v, &o)| !o && v.is_finite())
        .map(|(&v, _)| v)
        .collect();
    if background.is_empty() {
        return;
    }
    let median = median_of(&mut background);
    let mut deviations: Vec<f32> = background.iter().map(|v| (v - median).abs()).collect();
    let sigma = 1.4826 * median_of(&mut deviations);
    let floor = median + RIM_NOISE_SIGMAS * sigma;
    for _ in 0..RIM_GROWTH_PX {
        let joining: Vec<usize> = (0..object.len())
            .filter(|&i| !object[i] && values[i] > floor)
            .filter(|&i| {
                let (x, y) = (i % width, i / width);
                (x > 0 && object[i - 1])
                    || (x + 1 < width && object[i + 1])
                    || (y > 0 && object[i - width])
                    || (y + 1 < height && object[i + width])
            })
            .collect();
        if joining.is_empty() {
            break;
        }
        joining.into_iter().for_each(|i| object[i] = true);
    }
}

fn median_of(values: &mut [f32]) -> f32 {
    let middle = values.len() / 2;
    *values.select_nth_unstable_by(middle, f32::total_cmp).1
}

/// A 4-connected region of equal pixels.
struct Component {
    pixels: Vec<usize>,
    touches_border: bool,
}

/// The 4-connected components of pixels equal to `value`.
fn components_of(mask: &[bool], width: usize, height: usize, value: bool) -> Vec<Component> {
    let mut seen = vec![false; mask.len()];
    let mut components = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if seen[start] || mask[start] != value {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut component = Component {
            pixels: Vec::new(),
            touches_border: false,
        };
        while let Some(i) = stack.pop() {
            component.pixels.push(i);
            let (x, y) = (i % width, i / width);
            component.touches_border |= x == 0 || y == 0 || x + 1 == width || y + 1 == height;
            let neighbours = [
                (x > 0).then(|| i - 1),
                (x + 1 < width).then(|| i + 1),
                (y > 0).then(|| i - width),
                (y + 1 < height).then(|| i + width),
            ];
            for n in neighbours.into_iter().flatten() {
                if !seen[n] && mask[n] == value {
                    seen[n] = true;
                    stack.push(n);
                }
            }
        }
        components.push(component);
    }
    components
}

/// The luminance just past the first significant histogram peak: the dark background's.
fn threshold_after_first_peak(values: &[f32]) -> Option<f32> {
    let mut sorted: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if sorted.is_empty() {
        return None;
    }
    sorted.sort_unstable_by(f32::total_cmp);
    let low = sorted[0];
    let top_index = ((sorted.len() - 1) as f64 * HISTOGRAM_TOP_QUANTILE) as usize;
    let mut high = sorted[top_index];
    if high <= low {
        high = *sorted.last()?;
    }
    if high <= low {
        return None;
    }
    let bin_width = (high - low) / HISTOGRAM_BINS as f32;
    let mut histogram = vec![0usize; HISTOGRAM_BINS];
    for &v in &sorted {
        let bin = (((v - low) / bin_width) as usize).min(HISTOGRAM_BINS - 1);
        histogram[bin] += 1;
    }
    let smoothed: Vec<f64> = (0..HISTOGRAM_BINS)
        .map(|i| {
            let lo = i.saturating_sub(1);
            let hi = (i + 1).min(HISTOGRAM_BINS - 1);
            histogram[lo..=hi].iter().sum::<usize>() as f64 / (hi - lo + 1) as f64
        })
        .collect();
    let tallest = smoothed.iter().copied().fold(0.0, f64::max);
    let peak = (0..HISTOGRAM_BINS).find(|&i| {
        let left = if i == 0 { 0.0 } else { smoothed[i - 1] };
        let right = smoothed.get(i + 1).copied().unwrap_or(0.0);
        smoothed[i] >= PEAK_FRACTION * tallest && smoothed[i] >= left && smoothed[i] >= right
    })?;
    let floor = TAIL_FRACTION * smoothed[peak];
    let mut end = peak;
    while end + 1 < HISTOGRAM_BINS
        && smoothed[end + 1] > floor
        && smoothed[end + 1] <= smoothed[end]
    {
        end += 1;
    }
    Some(low + bin_width * (end + 1) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc_image(
        width: u32,
        height: u32,
        radius: f64,
        background: f32,
        object: f32,
    ) -> LinearImage {
        let mut image = LinearImage::new(width, height);
        let (cx, cy) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
        for y in 0..height {
            for x in 0..width {
                let d = ((f64::from(x) - cx).powi(2) + (f64::from(y) - cy).powi(2)).sqrt();
                // Deterministic "noise" on the background, a shaded object.
                let v = if d < radius {
                    object * (0.2 + 0.8 * (1.0 - d / radius) as f32)
                } else {
                    background * (((x * 7 + y * 13) % 11) as f32 / 10.0)
                };
                image.set(x, y, [v; 3]);
            }
        }
        image
    }

    /// A disc whose outer 1.5-pixel ring is lit at grazing angles: darker than the peak
    /// threshold, brighter than the background's noise. Without the rim growth the disc
    /// shrinks by its rim.
    #[test]
    fn a_dim_rim_joins_the_silhouette() {
        let (width, height, radius) = (120u32, 80u32, 25.0);
        let mut image = disc_image(width, height, radius, 0.002, 1.0);
        let (cx, cy) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
        let mut rim = 0usize;
        for y in 0..height {
            for x in 0..width {
                let d = ((f64::from(x) - cx).powi(2) + (f64::from(y) - cy).powi(2)).sqrt();
                if d < radius && d >= radius - 1.5 {
                    image.set(x, y, [0.0032; 3]);
                    rim += 1;
                }
            }
        }
        let values: Vec<f32> = image.pixels.iter().map(luminance).collect();
        let peak_threshold = threshold_after_first_peak(&values).unwrap();
        assert!(
            peak_threshold > 0.0032,
            "the rim must be below {peak_threshold}"
        );
        let silhouette = Silhouette::segment(&image).unwrap();
        let disc = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                ((f64::from(x) - cx).powi(2) + (f64::from(y) - cy).powi(2)).sqrt() < radius
            })
            .count();
        assert!(rim > 150, "{rim}");
        assert!(
            (silhouette.area() - disc as f64).abs() <= 0.02 * rim as f64,
            "area {} of a disc of {disc} pixels with a rim of {rim}",
            silhouette.area()
        );
    }

    #[test]
    fn segments_a_shaded_disc_on_a_noisy_dark_background() {
        let image = disc_image(120, 80, 25.0, 0.002, 1.0);
        let silhouette = Silhouette::segment(&image).unwrap();
        let expected = std::f64::consts::PI * 25.0 * 25.0;
        assert!(
            (silhouette.area() - expected).abs() < 0.03 * expected,
            "{}",
            silhouette.area()
        );
        let (cx, cy) = silhouette.centroid();
        assert!(
            (cx - 60.0).abs() < 0.5 && (cy - 40.0).abs() < 0.5,
            "{cx} {cy}"
        );
        assert_eq!(silhouette.border_fraction(), 0.0);
    }

    #[test]
    fn a_uniform_or_black_image_is_an_error() {
        assert!(Silhouette::segment(&LinearImage::new(50, 40)).is_err());
        let mut tiny = LinearImage::new(50, 40);
        tiny.set(3, 3, [1.0; 3]);
        assert!(matches!(
            Silhouette::segment(&tiny),
            Err(RegistrationError::EmptySilhouette(_))
        ));
    }

    #[test]
    fn downsampling_keeps_area_and_centroid() {
        let silhouette = Silhouette::segment(&disc_image(120, 80, 25.0, 0.0, 1.0)).unwrap();
        let coarse = silhouette.downsampled(4);
        assert_eq!((coarse.width, coarse.height), (30, 20));
        assert!((coarse.area() * 16.0 - silhouette.area()).abs() < 1e-3 * silhouette.area());
        let (fx, fy) = silhouette.centroid();
        let (cx, cy) = coarse.centroid();
        assert!(
            ((cx + 0.5) * 4.0 - 0.5 - fx).abs() < 0.05
                && ((cy + 0.5) * 4.0 - 0.5 - fy).abs() < 0.05
        );
    }
}
