//! Depth maps and their blurred copies (seed section 6.4.2): a sample is kept only where the
//! depth map and its box-filtered copy agree, away from depth discontinuities and shadow edges.

use nalgebra::{Point2, Point3, Vector3};
use rayon::prelude::*;

use crate::camera::{Camera, Intrinsics};
use crate::geometry::RayCaster;

/// Distances along the rays of a pinhole (infinite where they miss), and the box-blurred copy.
pub struct DepthMap {
    pub camera: Camera,
    depth: Vec<f32>,
    blurred: Vec<f32>,
}

impl DepthMap {
    /// Depth map through `camera` of the mesh behind `caster`, blurred over (2r+1)² pixels.
    pub fn render(caster: &RayCaster, camera: Camera, radius: u32) -> Self {
        let (w, h) = (
            camera.intrinsics.width as usize,
            camera.intrinsics.height as usize,
        );
        let mut depth = vec![f32::INFINITY; w * h];
        depth
            .par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(y, row)| {
                for (x, d) in row.iter_mut().enumerate() {
                    let ray = camera.ray(&Point2::new(x as f64, y as f64));
                    if let Some(hit) = caster.closest_hit(&ray, f64::INFINITY) {
                        *d = hit.t as f32;
                    }
                }
            });
        let blurred = box_blur(&depth, w, h, radius as usize);
        Self {
            camera,
            depth,
            blurred,
        }
    }

    /// A pinhole at `eye` looking at a sphere (`centre`, `radius`), `size`² pixels, wide enough
    /// to hold the sphere: the light's view for a shadow map.
    pub fn from_point(
        caster: &RayCaster,
        eye: &Point3<f64>,
        centre: &Point3<f64>,
        radius: f64,
        size: u32,
        blur: u32,
    ) -> Self {
        let distance = (centre - eye).norm().max(radius * 1.001);
        let half = (radius / distance).asin() * 1.05;
        let intrinsics = Intrinsics::from_fov(size, size, 2.0 * half.min(1.5));
        let camera = Camera::look_at(intrinsics, eye, centre, &up_for(&(centre - eye)));
        Self::render(caster, camera, blur)
    }

    /// Whether the depth at `point`'s pixel is finite and agrees with its blurred copy within
    /// `tolerance` (relative): false near depth discontinuities, silhouettes and off the map.
    pub fn is_clear(&self, point: &Point3<f64>, tolerance: f64) -> bool {
        let Some(pixel) = self.camera.project(point) else {
            return false;
        };
        let (w, h) = (
            i64::from(self.camera.intrinsics.width),
            i64::from(self.camera.intrinsics.height),
        );
        let (x, y) = (pixel.x.round() as i64, pixel.y.round() as i64);
        if x < 0 || y < 0 || x >= w || y >= h {
            return false;
        }
        let i = (y * w + x) as usize;
        let (d, b) = (f64::from(self.depth[i]), f64::from(self.blurred[i]));
        d.is_finite() && b.is_finite() && (b - d).abs() <= tolerance * d
    }
}

fn up_for(forward: &Vector3<f64>) -> Vector3<f64> {
    if forward.normalize().z.abs() > 0.9 {
        Vector3::x()
    } else {
        Vector3::z()
    }
}

/// Separable box filter over (2r+1)²; any infinite value in the window makes the result infinite.
fn box_blur(values: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let mean = |len: usize, k: usize, at: &dyn Fn(usize) -> f32| {
        let (lo, hi) = (k.saturating_sub(r), (k + r).min(len - 1));
        let sum: f64 = (lo..=hi).map(|j| f64::from(at(j))).sum();
        (sum / (hi - lo + 1) as f64) as f32
    };
    let mut rows = vec![0.0f32; values.len()];
    for y in 0..h {
        for x in 0..w {
            rows[y * w + x] = mean(w, x, &|j| values[y * w + j]);
        }
    }
    let mut out = vec![0.0f32; values.len()];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = mean(h, y, &|j| rows[j * w + x]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_blur_keeps_flat_regions_and_spreads_infinity() {
        let (w, h) = (7, 5);
        let mut v = vec![2.0f32; w * h];
        v[3 * w + 6] = f32::INFINITY;
        let b = box_blur(&v, w, h, 1);
        assert_eq!(b[w + 1], 2.0);
        assert!(b[2 * w + 5].is_infinite());
        assert!(b[w + 3].is_finite());
    }

    #[test]
    fn a_ray_through_a_unit_quad_sees_it_clearly_but_not_at_its_edge() {
        let mesh = crate::geometry::Mesh::new(
            vec![
                Point3::new(-0.1, -0.1, 0.0),
                Point3::new(0.1, -0.1, 0.0),
                Point3::new(0.1, 0.1, 0.0),
                Point3::new(-0.1, 0.1, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let caster = RayCaster::new(&mesh);
        let camera = Camera::look_at(
            Intrinsics::from_fov(64, 64, 0.8),
            &Point3::new(0.0, 0.0, 0.5),
            &Point3::origin(),
            &Vector3::y(),
        );
        let map = DepthMap::render(&caster, camera, 2);
        assert!(map.is_clear(&Point3::new(0.0, 0.0, 0.0), 1e-3));
        assert!(!map.is_clear(&Point3::new(0.0995, 0.0, 0.0), 1e-3));
        // Off the map, and past the quad where rays miss.
        assert!(!map.is_clear(&Point3::new(2.0, 0.0, 0.0), 1e-3));
        assert!(!map.is_clear(&Point3::new(0.15, 0.0, 0.0), 1e-3));
    }
}
