//! Assembling lumitexels from registered views: per texel and view, keep the sample where the
//! point is visible and lit, away from depth and shadow edges and grazing angles.

use nalgebra::{Point2, Point3, Vector3};
use rayon::prelude::*;

use crate::atlas::Atlas;
use crate::geometry::{Ray, RayCaster};
use crate::linear_image::LinearImage;
use crate::lumitexel::depth::DepthMap;
use crate::lumitexel::{Lumitexels, RawSample};
use crate::reconstruct::View;

/// What to keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssembleOptions {
    /// Largest angle of the view and of the light from the normal (seed: 80°), radians.
    pub max_angle: f64,
    /// Half width of the box filter of the depth and shadow maps, pixels.
    pub edge_blur_px: u32,
    /// Largest relative difference of a depth map and its blurred copy.
    pub edge_tolerance: f64,
    /// Side of the light's shadow map, pixels.
    pub shadow_map_size: u32,
    /// Relative σ assumed for views without a variance layer (plus a floor of 10⁻³ of the
    /// view's median radiance).
    pub assumed_relative_sigma: f64,
    /// σ of the correspondence between a pixel and its texel (registration, lamp position,
    /// occluders the mesh does not hold), as a share of the median reflectance of all samples:
    /// added to every sample's variance, so a black pixel (the calibration bar in front of the
    /// object), which the camera's noise alone would weigh 10⁷ times a lit one, cannot pull the
    /// whole fit to black.
    pub correspondence_sigma: f64,
}

impl Default for AssembleOptions {
    fn default() -> Self {
        Self {
            max_angle: 80f64.to_radians(),
            edge_blur_px: 2,
            edge_tolerance: 2e-3,
            shadow_map_size: 1024,
            assumed_relative_sigma: 0.01,
            correspondence_sigma: 0.01,
        }
    }
}

/// Per view: what is precomputed once.
struct Prepared<'a> {
    view: &'a View,
    eye: Point3<f64>,
    depth: DepthMap,
    shadow: DepthMap,
    floor_variance: f64,
}

/// Bilinear value of `image` at pixel position `p` (centres at integers); None off the image.
fn bilinear(image: &LinearImage, p: &Point2<f64>) -> Option<[f64; 3]> {
    let (x0, y0) = (p.x.floor(), p.y.floor());
    if x0 < 0.0
        || y0 < 0.0
        || x0 + 1.0 >= f64::from(image.width)
        || y0 + 1.0 >= f64::from(image.height)
    {
        return None;
    }
    let (fx, fy) = (p.x - x0, p.y - y0);
    let (x, y) = (x0 as u32, y0 as u32);
    let mut out = [0.0; 3];
    for (dx, dy, w) in [
        (0, 0, (1.0 - fx) * (1.0 - fy)),
        (1, 0, fx * (1.0 - fy)),
        (0, 1, (1.0 - fx) * fy),
        (1, 1, fx * fy),
    ] {
        let v = image.get(x + dx, y + dy);
        (0..3).for_each(|c| out[c] += w * f64::from(v[c]));
    }
    Some(out)
}

/// What the bilinear value at `p` misses: ½·f_x(1 − f_x)·∂²L/∂x² + ½·f_y(1 − f_y)·∂²L/∂y²
/// (to subtract), with the second derivatives from the second differences around the cell
/// (zero at the image border). Peaked radiance (highlights) is where this matters: bilinear
/// values flatten a peak, which lowers every fitted exponent.
fn interpolation_error(image: &LinearImage, p: &Point2<f64>) -> [f64; 3] {
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (fx, fy) = (p.x - x0, p.y - y0);
    let (x, y) = (x0 as i64, y0 as i64);
    let (w, h) = (i64::from(image.width), i64::from(image.height));
    if x < 1 || y < 1 || x + 2 >= w || y + 2 >= h {
        return [0.0; 3];
    }
    let at = |x: i64, y: i64, c: usize| f64::from(image.get(x as u32, y as u32)[c]);
    [0, 1, 2].map(|c| {
        let mut dxx = 0.0;
        let mut dyy = 0.0;
        for (cx, cy) in [(x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1)] {
            dxx += at(cx - 1, cy, c) - 2.0 * at(cx, cy, c) + at(cx + 1, cy, c);
            dyy += at(cx, cy - 1, c) - 2.0 * at(cx, cy, c) + at(cx, cy + 1, c);
        }
        0.5 * fx * (1.0 - fx) * dxx / 4.0 + 0.5 * fy * (1.0 - fy) * dyy / 4.0
    })
}

/// The bilinear `value` less what it `missed`, kept within a factor 2 of `value` (on either
/// side of zero: a measured radiance below its dark level is negative).
fn corrected(value: f64, missed: f64) -> f64 {
    let (a, b) = (0.5 * value, 2.0 * value);
    (value - missed).clamp(a.min(b), a.max(b))
}

fn masked_in(view: &View, p: &Point2<f64>) -> bool {
    let Some(mask) = &view.mask else { return true };
    let w = view.radiance.width as usize;
    let (x0, y0) = (p.x.floor() as usize, p.y.floor() as usize);
    [(0, 0), (1, 0), (0, 1), (1, 1)]
        .iter()
        .all(|(dx, dy)| mask.get((y0 + dy) * w + x0 + dx).copied().unwrap_or(false))
}

fn median_radiance(image: &LinearImage) -> f64 {
    let mut lit: Vec<f32> = image
        .pixels
        .iter()
        .map(|p| p[1])
        .filter(|v| *v > 0.0 && v.is_finite())
        .collect();
    if lit.is_empty() {
        return 0.0;
    }
    let middle = lit.len() / 2;
    f64::from(*lit.select_nth_unstable_by(middle, f32::total_cmp).1)
}

/// Whether the segment from `point` (offset along `geometric`) to `target` is free.
fn unoccluded(
    caster: &RayCaster,
    point: &Point3<f64>,
    geometric: &Vector3<f64>,
    target: &Point3<f64>,
) -> bool {
    let side = if geometric.dot(&(target - point)) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let origin = point + geometric * (side * caster.epsilon());
    let offset = target - origin;
    let distance = offset.norm();
    !caster.occluded(
        &Ray::new(origin, offset / distance),
        distance - 2.0 * caster.epsilon(),
    )
}

/// The lumitexels of every covered atlas texel that at least one view measured.
pub fn assemble(
    atlas: &Atlas,
    views: &[View],
    options: &AssembleOptions,
    progress: &dyn crate::reconstruct::Progress,
) -> Lumitexels {
    let caster = RayCaster::new(&atlas.mesh);
    let bounds = atlas.mesh.bounds();
    let (centre, radius) = (bounds.centre(), 0.5 * bounds.size().norm());
    progress.stage("visibility", views.len() as u64);
    let prepared: Vec<Prepared> = views
        .iter()
        .map(|view| {
            let eye = view.camera.position();
            let depth = DepthMap::render(&caster, view.camera, options.edge_blur_px);
            let shadow = DepthMap::from_point(
                &caster,
                &view.light_position,
                &centre,
                radius,
                options.shadow_map_size,
                options.edge_blur_px,
            );
            let floor = 1e-3 * median_radiance(&view.radiance);
            progress.advance(1);
            Prepared {
                view,
                eye,
                depth,
                shadow,
                floor_variance: floor * floor,
            }
        })
        .collect();
    let cos_min = options.max_angle.cos();
    progress.stage("lumitexels", atlas.texels.len() as u64);
    let mut per_texel: Vec<Vec<RawSample>> = atlas
        .texels
        .par_iter()
        .map(|texel| {
            let point = texel.position;
            let geometric = atlas
                .mesh
                .surface_point(texel.triangle, texel.barycentric)
                .geometric_normal;
            let normal = texel.normal;
            let mut samples = Vec::new();
            for (k, p) in prepared.iter().enumerate() {
                let to_eye = p.eye - point;
                let to_light = p.view.light_position - point;
                let (de, dl) = (to_eye.norm(), to_light.norm());
                let (v, l) = (to_eye / de, to_light / dl);
                if v.dot(&normal) < cos_min || l.dot(&normal) < cos_min {
                    continue;
                }
                let Some(pixel) = p.view.camera.project(&point) else {
                    continue;
                };
                if !masked_in(p.view, &pixel) {
                    continue;
                }
                let Some(radiance) = bilinear(&p.view.radiance, &pixel) else {
                    continue;
                };
                if !p.depth.is_clear(&point, options.edge_tolerance)
                    || !p.shadow.is_clear(&point, options.edge_tolerance)
                    || !unoccluded(&caster, &point, &geometric, &p.eye)
                    || !unoccluded(&caster, &point, &geometric, &p.view.light_position)
                {
                    continue;
                }
                let variance = match &p.view.variance {
                    Some(image) => match bilinear(image, &pixel) {
                        Some(v) => v,
                        None => continue,
                    },
                    None => radiance
                        .map(|r| (options.assumed_relative_sigma * r).powi(2) + p.floor_variance),
                };
                // The correction keeps its own size as a σ, and stays within a factor 2 of the
                // bilinear value: beside a sharp peak the second differences overshoot.
                let missed = interpolation_error(&p.view.radiance, &pixel);
                let radiance = [0, 1, 2].map(|c| corrected(radiance[c], missed[c]));
                let variance = [0, 1, 2].map(|c| variance[c] + missed[c] * missed[c]);
                if radiance.iter().chain(&variance).any(|x| !x.is_finite())
                    || variance.iter().any(|&x| x <= 0.0)
                {
                    continue;
                }
                let scale = (0..3).map(|c| dl * dl / p.view.light_intensity[c]);
                let scale: Vec<f64> = scale.collect();
                samples.push(RawSample {
                    view: k as u16,
                    to_light: l.cast::<f32>().into(),
                    to_viewer: v.cast::<f32>().into(),
                    reflectance: [0, 1, 2].map(|c| (radiance[c] * scale[c]) as f32),
                    variance: [0, 1, 2].map(|c| (variance[c] * scale[c] * scale[c]) as f32),
                });
            }
            progress.advance(1);
            samples
        })
        .collect();
    add_correspondence_variance(&mut per_texel, options.correspondence_sigma);
    let mut lumitexels = Lumitexels::default();
    lumitexels.start.push(0);
    for (i, samples) in per_texel.iter().enumerate() {
        if !samples.is_empty() {
            lumitexels.push(i as u32, atlas.texels[i].normal.cast::<f32>(), samples);
        }
    }
    lumitexels
}

/// Adds (σ·m)² to every channel's variance of every sample, m the median over the samples that
/// are not black of their reflectance (mean of the channels): one scale for the whole object,
/// so a lumitexel that only hidden views saw (all its samples black) weighs no more than any
/// other, however many samples are black.
fn add_correspondence_variance(per_texel: &mut [Vec<RawSample>], sigma: f64) {
    let mut levels: Vec<f32> = per_texel
        .iter()
        .flatten()
        .map(|s| (s.reflectance[0] + s.reflectance[1] + s.reflectance[2]) / 3.0)
        .filter(|level| *level > 0.0)
        .collect();
    if levels.is_empty() || sigma <= 0.0 {
        return;
    }
    let middle = levels.len() / 2;
    let median = f64::from(*levels.select_nth_unstable_by(middle, f32::total_cmp).1);
    let floor = (sigma * median.max(0.0)).powi(2) as f32;
    for s in per_texel.iter_mut().flatten() {
        for v in &mut s.variance {
            *v += floor;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrected_bilinear_values_keep_a_highlight_peak() {
        // A Gaussian highlight of σ 1.2 px, sampled off the pixel grid around its peak.
        let (cx, cy, sigma) = (10.3, 9.6, 1.2);
        let peak =
            |x: f64, y: f64| (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * sigma * sigma)).exp();
        let mut image = LinearImage::new(20, 20);
        for y in 0..20 {
            for x in 0..20 {
                image.pixels[(y * 20 + x) as usize] = [peak(f64::from(x), f64::from(y)) as f32; 3];
            }
        }
        let (mut plain, mut fixed) = (0.0, 0.0);
        for k in 0..100 {
            let p = Point2::new(8.0 + 0.047 * f64::from(k), 11.5 - 0.041 * f64::from(k));
            let truth = peak(p.x, p.y);
            let value = bilinear(&image, &p).unwrap()[0];
            let missed = interpolation_error(&image, &p)[0];
            plain += value - truth;
            fixed += corrected(value, missed) - truth;
        }
        assert!(
            plain < -1.0,
            "bilinear values flatten the peak: mean bias {}",
            plain / 100.0
        );
        assert!(
            fixed.abs() < 0.25 * plain.abs(),
            "bias {fixed} against {plain}"
        );
    }

    /// A measurement below its dark level (negative after dark subtraction) is corrected
    /// within the same factor as a positive one.
    #[test]
    fn negative_values_are_corrected_within_a_factor_two() {
        assert_eq!(corrected(-1e-6, 0.0), -1e-6);
        assert_eq!(corrected(-1.0, 5.0), -2.0);
        assert_eq!(corrected(-1.0, -5.0), -0.5);
        assert_eq!(corrected(1.0, -5.0), 2.0);
        assert_eq!(corrected(0.0, 1.0), 0.0);
    }

    /// Views assembled one at a time and merged give what assembling them together gives.
    #[test]
    fn merged_views_equal_views_assembled_together() {
        use crate::atlas::{AtlasOptions, build};
        use crate::reconstruct::NoProgress;
        use crate::reconstruct::simulated::{Placement, SimulatedViews};
        let object = crate::objects::builtin("sphere5").unwrap();
        let setup = SimulatedViews {
            views: 3,
            width: 120,
            height: 90,
            noise: 0.01,
            placement: Placement::AllAround,
            seed: 5,
        };
        let views: Vec<_> = setup.render(&object).into_iter().map(|v| v.view).collect();
        let atlas = build(&object.mesh, 24, &AtlasOptions::default()).unwrap();
        let options = AssembleOptions::default();
        let together = assemble(&atlas, &views, &options, &NoProgress);
        let parts: Vec<_> = views
            .iter()
            .map(|v| assemble(&atlas, std::slice::from_ref(v), &options, &NoProgress))
            .collect();
        let merged = Lumitexels::merge(&parts);
        assert!(together.sample_count() > 100);
        assert_eq!(merged.texel, together.texel);
        assert_eq!(merged.start, together.start);
        assert_eq!(merged.view, together.view);
        assert_eq!(merged.reflectance, together.reflectance);
    }
}
