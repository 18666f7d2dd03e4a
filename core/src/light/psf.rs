//! Rendering highlights as a lens images them: bright spots found in an ordinary render, and
//! where each light shows in each mirror sphere (an image too small for the ordinary render
//! to hit), are rendered again on a fine grid, blurred by a Gaussian point-spread function and integrated
//! over each pixel, so their centroids carry the sub-pixel position a real camera records.

use nalgebra::Point3;
use rayon::prelude::*;

use crate::camera::{Camera, Intrinsics};
use crate::linear_image::LinearImage;
use crate::render::renderer::{RenderOptions, render};
use crate::render::scene::{PointLight, Scene};

/// Spread of the blur kernel, in standard deviations.
const KERNEL_SIGMAS: f64 = 4.0;

/// How highlights are rendered: what counts as one, the lens blur, the fine grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HighlightRendering {
    /// Samples per pixel along each axis of the ordinary render.
    pub samples_per_axis: u32,
    /// Brightness (mean of the channels) above which a pixel belongs to a highlight.
    pub bright: f64,
    /// Standard deviation of the point-spread function, px.
    pub sigma_px: f64,
    /// Fine samples per pixel along each axis inside highlights.
    pub fine: u32,
}

/// A window of pixels x0..x1, y0..y1 (ends excluded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Window {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

/// Render `scene`, then replace every highlight and its surroundings by its lens-blurred image.
pub fn render_highlights(
    scene: &Scene,
    camera: &Camera,
    lights: &[PointLight],
    how: &HighlightRendering,
) -> LinearImage {
    let ordinary = RenderOptions {
        shadows: true,
        samples_per_axis: how.samples_per_axis,
    };
    let mut image = render(scene, camera, lights, &ordinary);
    let margin = (KERNEL_SIGMAS * how.sigma_px).ceil() as u32 + 1;
    let known = mirror_windows(scene, camera, lights, margin);
    let windows = windows(&image, how.bright, margin, known);
    let sharp: Vec<(Window, Vec<[f32; 3]>)> = windows
        .par_iter()
        .map(|w| (*w, blurred_window(scene, camera, lights, how, w)))
        .collect();
    for (w, pixels) in sharp {
        let width = (w.x1 - w.x0) as usize;
        for (k, value) in pixels.into_iter().enumerate() {
            image.set(w.x0 + (k % width) as u32, w.y0 + (k / width) as u32, value);
        }
    }
    image
}

/// Boxes of `margin` pixels about where each light shows in each of the scene's mirror
/// spheres: the sphere's point whose normal halves the angle between the camera and the light
/// (exact in the limit of a small sphere; the margin takes up the rest).
fn mirror_windows(
    scene: &Scene,
    camera: &Camera,
    lights: &[PointLight],
    margin: u32,
) -> Vec<Window> {
    let i = &camera.intrinsics;
    let eye = camera
        .world_to_camera
        .inverse_transform_point(&Point3::origin());
    let mut found = Vec::new();
    for prop in &scene.props {
        let crate::render::props::Prop::MirrorSphere { centre, radius, .. } = prop else {
            continue;
        };
        for light in lights {
            let normal = ((eye - centre).normalize() + (light.position - centre).normalize())
                .try_normalize(1e-12);
            let Some(pixel) = normal.and_then(|n| camera.project(&(centre + n * *radius))) else {
                continue;
            };
            let reach = f64::from(margin) + 1.0;
            let clip = |v: f64, end: u32| v.clamp(0.0, f64::from(end)) as u32;
            let w = Window {
                x0: clip((pixel.x - reach).floor(), i.width),
                y0: clip((pixel.y - reach).floor(), i.height),
                x1: clip((pixel.x + reach).ceil() + 1.0, i.width),
                y1: clip((pixel.y + reach).ceil() + 1.0, i.height),
            };
            if w.x1 > w.x0 && w.y1 > w.y0 {
                found.push(w);
            }
        }
    }
    found
}

/// Boxes around the bright pixels and the boxes `known`, grown by `margin` and merged where
/// they overlap.
fn windows(image: &LinearImage, bright: f64, margin: u32, known: Vec<Window>) -> Vec<Window> {
    let (width, height) = (image.width, image.height);
    let mut found: Vec<Window> = known;
    for (i, p) in image.pixels.iter().enumerate() {
        let value = (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0;
        if value > bright {
            let (x, y) = ((i % width as usize) as u32, (i / width as usize) as u32);
            found.push(Window {
                x0: x.saturating_sub(margin),
                y0: y.saturating_sub(margin),
                x1: (x + margin + 1).min(width),
                y1: (y + margin + 1).min(height),
            });
        }
    }
    let overlap = |a: &Window, b: &Window| a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;
    let mut merged: Vec<Window> = Vec::new();
    while let Some(mut w) = found.pop() {
        while let Some(k) = found
            .iter()
            .chain(merged.iter())
            .position(|other| overlap(&w, other))
        {
            let other = if k < found.len() {
                found.swap_remove(k)
            } else {
                merged.swap_remove(k - found.len())
            };
            w = Window {
                x0: w.x0.min(other.x0),
                y0: w.y0.min(other.y0),
                x1: w.x1.max(other.x1),
                y1: w.y1.max(other.y1),
            };
        }
        merged.push(w);
    }
    merged
}

/// The window's pixels: rendered `fine` times finer, then each pixel weighs the fine samples by
/// the point-spread function integrated over its area (separable, one axis at a time).
fn blurred_window(
    scene: &Scene,
    camera: &Camera,
    lights: &[PointLight],
    how: &HighlightRendering,
    w: &Window,
) -> Vec<[f32; 3]> {
    let k = how.fine.max(1);
    let kf = f64::from(k);
    let i = &camera.intrinsics;
    // Fine pixel (a, b) has its centre at coarse (x0 − ½ + (a + ½)/k, y0 − ½ + (b + ½)/k).
    let fine_camera = Camera {
        intrinsics: Intrinsics {
            width: (w.x1 - w.x0) * k,
            height: (w.y1 - w.y0) * k,
            fx: i.fx * kf,
            fy: i.fy * kf,
            cx: (i.cx - f64::from(w.x0) + 0.5) * kf - 0.5,
            cy: (i.cy - f64::from(w.y0) + 0.5) * kf - 0.5,
            distortion: i.distortion,
        },
        world_to_camera: camera.world_to_camera,
    };
    let sharp = RenderOptions {
        shadows: true,
        samples_per_axis: 1,
    };
    let fine = render(scene, &fine_camera, lights, &sharp);
    let weights = &PixelWeights::new(how.sigma_px * kf, k);
    let (width, height) = ((w.x1 - w.x0) as usize, (w.y1 - w.y0) as usize);
    let fine_width = fine.width as usize;
    // Along x: every fine row reduced to the window's columns.
    let rows: Vec<[f64; 3]> = (0..fine.height as usize)
        .flat_map(|row| {
            let samples = &fine.pixels[row * fine_width..(row + 1) * fine_width];
            (0..width).map(move |x| weights.apply(x, samples.iter().map(|p| p.map(f64::from))))
        })
        .collect();
    // Along y: every column of those reduced to the window's rows.
    (0..width * height)
        .map(|p| {
            let (x, y) = (p % width, p / width);
            let column = (0..fine.height as usize).map(|row| rows[row * width + x]);
            weights.apply(y, column).map(|v| v as f32)
        })
        .collect()
}

/// Weight of fine sample s for coarse pixel X along one axis: the discrete Gaussian (fine units,
/// summing to 1) averaged over the k fine positions of pixel X, a function of X·k − s alone.
struct PixelWeights {
    k: usize,
    /// Smallest X·k − s with a weight; `table[m − first]` is the weight of offset m.
    first: i64,
    table: Vec<f64>,
}

impl PixelWeights {
    fn new(sigma: f64, k: u32) -> Self {
        let radius = (KERNEL_SIGMAS * sigma).ceil() as i64;
        let gauss = |d: i64| (-0.5 * (d as f64 / sigma).powi(2)).exp();
        let total: f64 = (-radius..=radius).map(gauss).sum();
        let k = k as i64;
        let first = -radius - (k - 1);
        let table = (first..=radius)
            .map(|m| {
                (0..k)
                    .map(|i| m + i)
                    .filter(|d| d.abs() <= radius)
                    .map(|d| gauss(d) / total)
                    .sum::<f64>()
                    / k as f64
            })
            .collect();
        Self {
            k: k as usize,
            first,
            table,
        }
    }

    /// Σ_s samples[s]·weight(X·k − s) for coarse pixel `x`.
    fn apply(&self, x: usize, samples: impl Iterator<Item = [f64; 3]>) -> [f64; 3] {
        let centre = (x * self.k) as i64;
        let mut sum = [0.0; 3];
        for (s, v) in samples.enumerate() {
            let m = centre - s as i64 - self.first;
            if let Some(w) = usize::try_from(m).ok().and_then(|m| self.table.get(m)) {
                (0..3).for_each(|c| sum[c] += w * v[c]);
            }
        }
        sum
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point2, Point3, Vector3};

    use super::*;
    use crate::render::props::Prop;
    use crate::render::scene::Background;

    /// A highlight's centroid through the blurred render lands on the specular point's pixel to a
    /// hundredth of a pixel (a plain render, however finely sampled, is not), and its energy is that of a finely supersampled plain render.
    #[test]
    fn blurred_highlight_centroid_is_the_specular_point() {
        let centre = Point3::new(0.013, -0.004, 0.8);
        let scene = Scene {
            object: None,
            props: vec![Prop::MirrorSphere {
                centre,
                radius: 0.02,
                reflectance: 0.6,
            }],
            background: Background::BlackFelt,
        };
        let camera = Camera {
            intrinsics: Intrinsics::from_fov(64, 48, 0.1),
            world_to_camera: nalgebra::Isometry3::identity(),
        };
        let lamp = PointLight {
            position: Point3::new(0.7, -0.4, -0.6),
            intensity: [1.0; 3],
            radius: 0.06,
        };
        let spot =
            crate::light::mirror::specular_point(&centre, 0.02, &Point3::origin(), &lamp.position)
                .unwrap();
        let truth = camera.project(&spot).unwrap();
        let how = HighlightRendering {
            samples_per_axis: 2,
            bright: 1.0,
            sigma_px: 0.8,
            fine: 16,
        };
        let centroid = |image: &LinearImage| {
            let (mut e, mut s) = (0.0, Vector3::zeros());
            for y in 0..image.height {
                for x in 0..image.width {
                    let v = f64::from(image.get(x, y)[1]);
                    e += v;
                    s += Vector3::new(f64::from(x), f64::from(y), 0.0) * v;
                }
            }
            (Point2::new(s.x / e, s.y / e), e)
        };
        let (blurred, energy) = centroid(&render_highlights(&scene, &camera, &[lamp], &how));
        let plain = render(
            &scene,
            &camera,
            &[lamp],
            &RenderOptions {
                shadows: true,
                samples_per_axis: 16,
            },
        );
        let (sharp, plain_energy) = centroid(&plain);
        assert!((blurred - truth).norm() < 0.01, "{blurred} vs {truth}");
        // Without the blur the sub-pixel highlight is locked to its pixel: 0.23 px off here.
        assert!((sharp - truth).norm() > 0.1, "{sharp} vs {truth}");
        assert!(
            (energy / plain_energy - 1.0).abs() < 0.02,
            "{energy} vs {plain_energy}"
        );
    }
}
