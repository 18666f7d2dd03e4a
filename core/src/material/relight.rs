//! Relighting the model: the radiance a camera sees of the modelled object under one point light,
//! to compare with held-out captures or the renderer.

use nalgebra::{Point2, Point3, Vector3};
use rayon::prelude::*;

use crate::atlas::Atlas;
use crate::atlas::raster::uv_to_texel;
use crate::camera::Camera;
use crate::geometry::{Ray, RayCaster};
use crate::linear_image::LinearImage;
use crate::material::MaterialModel;

/// Shortest offset lifting a shadow ray off the surface (m), as the renderer's.
const MIN_EPSILON: f64 = 1e-9;

/// Radiance (RGB, W m⁻² sr⁻¹ for `light_intensity` in W/sr) through every pixel of `camera`,
/// the object in world coordinates = object coordinates, black background; rows in parallel.
/// At the camera ray's hit, the normal is the mesh's interpolated one tilted by the bilinear
/// blend of the surrounding texels' tilts (model normal − atlas normal), and the radiance
/// `f·I·cosθ/d²` of those texels' weights about that normal is blended bilinearly over the
/// covered ones among the four; a hit none of them covers takes the nearest covered texel
/// within 2 cells, or stays black. `caster` must be built on
/// `atlas.mesh`; with `shadows`, an occlusion ray towards the light darkens the hit.
pub fn relight(
    atlas: &Atlas,
    model: &MaterialModel,
    caster: &RayCaster,
    camera: &Camera,
    light_position: Point3<f64>,
    light_intensity: [f64; 3],
    shadows: bool,
) -> LinearImage {
    let (width, height) = (camera.intrinsics.width, camera.intrinsics.height);
    let mut image = LinearImage::new(width, height);
    if width == 0 {
        return image;
    }
    let light = Light {
        position: light_position,
        intensity: light_intensity,
        epsilon: caster.epsilon().max(MIN_EPSILON),
    };
    image
        .pixels
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, pixel) in row.iter_mut().enumerate() {
                let ray = camera.ray(&Point2::new(x as f64, y as f64));
                let radiance = shade(atlas, model, caster, &light, &ray, shadows);
                *pixel = radiance.map(|c| c as f32);
            }
        });
    image
}

struct Light {
    position: Point3<f64>,
    intensity: [f64; 3],
    epsilon: f64,
}

/// Radiance back along `ray`; black on a miss, in shadow, or where no texel is near.
fn shade(
    atlas: &Atlas,
    model: &MaterialModel,
    caster: &RayCaster,
    light: &Light,
    ray: &Ray,
    shadows: bool,
) -> [f64; 3] {
    let Some(hit) = caster.closest_hit(ray, f64::INFINITY) else {
        return [0.0; 3];
    };
    let point = atlas.mesh.surface_point(hit.triangle, hit.barycentric);
    let Some(uv) = point.uv else {
        return [0.0; 3];
    };
    let offset = light.position - point.position;
    let distance = offset.norm();
    if distance <= 0.0 || !distance.is_finite() {
        return [0.0; 3];
    }
    let to_light = offset / distance;
    let to_viewer = -ray.direction.normalize();
    if shadows {
        let geometric = point.geometric_normal;
        let side = geometric.dot(&to_light).signum();
        let origin = point.position + geometric * (side * light.epsilon);
        let shadow = Ray::new(origin, to_light);
        if caster.occluded(&shadow, distance - 2.0 * light.epsilon) {
            return [0.0; 3];
        }
    }
    let uv = Point2::new(uv.x as f32, uv.y as f32);
    let p = uv_to_texel(&uv, atlas.size);
    // The mesh's own normal here, tilted as the texels around it tilt theirs: blending the
    // texels' normals themselves would bend thin, curved parts towards their texel centres.
    let tilt = texel_blend(atlas, &p, |t| {
        (model.normals[t].cast::<f64>() - atlas.texels[t].normal).into()
    });
    let normal = (point.shading_normal + Vector3::from(tilt)).normalize();
    let cos = normal.dot(&to_light);
    if cos.is_nan() || cos <= 0.0 {
        return [0.0; 3];
    }
    let scale = cos / (distance * distance);
    texel_blend(atlas, &p, |texel| {
        let f = model.eval_about(texel, &to_light, &to_viewer, &normal);
        [0, 1, 2].map(|c| f[c] * light.intensity[c] * scale)
    })
}

/// Bilinear blend of `value` over the covered texels among the four around pixel position `p`
/// (texel centres at integers), else the nearest covered texel within 2 cells, else black.
fn texel_blend(atlas: &Atlas, p: &Point2<f64>, value: impl Fn(usize) -> [f64; 3]) -> [f64; 3] {
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (fx, fy) = (p.x - x0, p.y - y0);
    let cell = |x: f64, y: f64| {
        (x >= 0.0 && y >= 0.0)
            .then(|| atlas.texel_at(x as u32, y as u32))
            .flatten()
    };
    let mut sum = [0.0; 3];
    let mut total = 0.0;
    for (dx, dy, w) in [
        (0.0, 0.0, (1.0 - fx) * (1.0 - fy)),
        (1.0, 0.0, fx * (1.0 - fy)),
        (0.0, 1.0, (1.0 - fx) * fy),
        (1.0, 1.0, fx * fy),
    ] {
        if let Some(texel) = cell(x0 + dx, y0 + dy).filter(|_| w > 0.0) {
            let v = value(texel);
            (0..3).for_each(|c| sum[c] += w * v[c]);
            total += w;
        }
    }
    if total > 0.0 {
        return sum.map(|s| s / total);
    }
    let (cx, cy) = (p.x.round(), p.y.round());
    let nearest = (-2..=2)
        .flat_map(|dy| (-2..=2).map(move |dx| (f64::from(dx), f64::from(dy))))
        .filter_map(|(dx, dy)| cell(cx + dx, cy + dy).map(|t| (dx * dx + dy * dy, t)))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    nearest.map_or([0.0; 3], |(_, texel)| value(texel))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::material::fixtures::sphere5_model;
    use crate::render::renderer::{RenderOptions, render};
    use crate::render::scene::PointLight;

    /// Quantile `q` of the sorted values.
    fn quantile(sorted: &[f64], q: f64) -> f64 {
        sorted[((sorted.len() - 1) as f64 * q) as usize]
    }

    /// Relative errors of the relit true model of sphere5 on an atlas of `size`² texels
    /// against the renderer, at interior pixels (lit in both images, not on a lit region's
    /// 1-pixel border), sorted.
    fn relit_errors(size: u32) -> Vec<f64> {
        let (object, atlas, model) = sphere5_model(size, 2);
        let intrinsics = Intrinsics::from_fov(160, 160, 0.5);
        let target = Point3::new(0.0, 0.0, 0.1);
        let camera = Camera::look_at(
            intrinsics,
            &Point3::new(0.45, -0.3, 0.35),
            &target,
            &nalgebra::Vector3::z(),
        );
        // Light near the camera, so the highlights of all five exponents are in view.
        let light = PointLight {
            position: Point3::new(0.35, -0.4, 0.45),
            intensity: [2.0, 2.0, 2.0],
            radius: 0.005,
        };
        let scene = object.scene();
        let options = RenderOptions {
            shadows: true,
            samples_per_axis: 1,
        };
        let truth = render(&scene, &camera, &[light], &options);
        let caster = RayCaster::new(&atlas.mesh);
        let relit = relight(
            &atlas,
            &model,
            &caster,
            &camera,
            light.position,
            light.intensity,
            true,
        );
        // Interior pixels: lit in both images and in neither image's 1-pixel border of black.
        let lit = |image: &LinearImage, x: u32, y: u32| image.get(x, y)[1] > 0.0;
        let mut errors = Vec::new();
        for y in 1..truth.height - 1 {
            for x in 1..truth.width - 1 {
                let interior = [(0, 0), (1, 0), (0, 1), (2, 1), (1, 2)]
                    .iter()
                    .all(|(dx, dy)| {
                        lit(&truth, x + dx - 1, y + dy - 1) && lit(&relit, x + dx - 1, y + dy - 1)
                    });
                if interior {
                    let (t, r) = (truth.get(x, y), relit.get(x, y));
                    let sum = |p: [f32; 3]| f64::from(p[0] + p[1] + p[2]);
                    errors.push((sum(r) - sum(t)).abs() / sum(t));
                }
            }
        }
        errors.sort_by(f64::total_cmp);
        errors
    }

    #[test]
    fn relit_true_model_matches_the_renderer() {
        let errors = relit_errors(512);
        let (median, p95) = (quantile(&errors, 0.5), quantile(&errors, 0.95));
        assert!(errors.len() > 5000, "{} interior pixels", errors.len());
        assert!(
            median < 0.01 && p95 < 0.05,
            "relative error median {median}, p95 {p95}"
        );
    }

    #[test]
    fn highlights_stay_in_place_on_texels_larger_than_pixels() {
        // 40² texels over the sphere: several pixels a texel, the normal turning ~4° across one.
        let errors = relit_errors(40);
        let (median, p95) = (quantile(&errors, 0.5), quantile(&errors, 0.95));
        assert!(errors.len() > 5000, "{} interior pixels", errors.len());
        assert!(
            median < 0.01 && p95 < 0.05,
            "relative error median {median}, p95 {p95}"
        );
    }

    #[test]
    fn a_fitted_normal_map_turns_the_surface_as_turned_mesh_normals_do() {
        let (_, atlas, mut model) = sphere5_model(96, 2);
        let turn = nalgebra::Rotation3::from_euler_angles(0.06, -0.04, 0.0);
        let turned = |n: Vector3<f64>| turn * n;
        // The model's normals turned, over the mesh as it is…
        for (t, texel) in atlas.texels.iter().enumerate() {
            model.normals[t] = turned(texel.normal).cast::<f32>();
        }
        // …against the mesh's own normals turned, with the model's normals on them.
        let mut turned_atlas = atlas.clone();
        for n in &mut turned_atlas.mesh.normals {
            *n = turned(n.cast::<f64>()).cast::<f32>();
        }
        for texel in &mut turned_atlas.texels {
            texel.normal = turned(texel.normal);
        }
        let camera = Camera::look_at(
            Intrinsics::from_fov(120, 120, 0.5),
            &Point3::new(0.45, -0.3, 0.35),
            &Point3::new(0.0, 0.0, 0.1),
            &Vector3::z(),
        );
        let light = Point3::new(0.35, -0.4, 0.45);
        let caster = RayCaster::new(&atlas.mesh);
        let relit =
            |atlas: &Atlas| relight(atlas, &model, &caster, &camera, light, [2.0; 3], false);
        let (tilted, reference) = (relit(&atlas), relit(&turned_atlas));
        let untilted = {
            let mut plain = model.clone();
            plain.normals = atlas
                .texels
                .iter()
                .map(|t| t.normal.cast::<f32>())
                .collect();
            relight(&atlas, &plain, &caster, &camera, light, [2.0; 3], false)
        };
        let difference = |a: &LinearImage, b: &LinearImage| {
            let (mut d, mut total) = (0.0, 0.0);
            for (p, q) in a.pixels.iter().zip(&b.pixels) {
                d += f64::from(p[1] - q[1]).powi(2);
                total += f64::from(q[1]).powi(2);
            }
            (d / total).sqrt()
        };
        let (error, turn_effect) = (
            difference(&tilted, &reference),
            difference(&untilted, &reference),
        );
        assert!(
            turn_effect > 0.05,
            "the turn changes the image by only {turn_effect}"
        );
        assert!(error < 0.02 * turn_effect, "{error} against {turn_effect}");
    }
}
