//! `figurine`: a non-convex, asymmetric figure built from closed parametric parts (base, body
//! with a deep fold, head with a snout and two unequal ears, a handle loop, a reaching arm and a
//! tail), with five materials that vary smoothly and fine normal detail absent from the mesh.

use std::f64::consts::PI;
use std::ops::Range;
use std::sync::Arc;

use nalgebra::{Point3, Vector3};

use crate::brdf::{Lafortune, LafortuneChannel, Lobe, SpatialBrdf};
use crate::geometry::SurfacePoint;
use crate::objects::BuiltinObject;
use crate::objects::parametric::{Grid, MeshBuilder, Rect, pack_charts};

/// Material indices of the figurine.
pub const TERRACOTTA: usize = 0;
pub const BRASS: usize = 1;
pub const STONE: usize = 2;
pub const ENAMEL: usize = 3;
pub const LACQUER: usize = 4;

/// Relative amplitude of the smooth modulation of `rho_d` inside a material.
pub const RHO_D_VARIATION: f64 = 0.15;
/// Relative amplitude of the smooth modulation of the exponents inside a material.
pub const EXPONENT_VARIATION: f64 = 0.05;

/// Engraved grooves on the body: period and depth amplitude (m), and the axis they ring.
const GROOVE_PERIOD: f64 = 0.003;
const GROOVE_AMPLITUDE: f64 = 0.0001;
/// Hammered dimples on the head: period and amplitude (m).
const DIMPLE_PERIOD: f64 = 0.005;
const DIMPLE_AMPLITUDE: f64 = 0.00012;

/// Shading detail of a part, as a height field over the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Detail {
    Smooth,
    Grooves,
    Dimples,
}

struct Part {
    grid: Grid,
    material: usize,
    detail: Detail,
}

/// Where a part ended up in the mesh and the atlas.
#[derive(Debug, Clone)]
struct PartInfo {
    chart: Rect,
    triangles: Range<u32>,
    material: usize,
    detail: Detail,
}

/// The ground truth of the figurine.
struct FigurineBrdf {
    materials: Vec<(String, Lafortune)>,
    parts: Vec<PartInfo>,
}

/// The five base materials, by index: distinct diffuse colours and lobes from nearly diffuse
/// (stone) to strongly specular (brass, whose lobe differs per channel).
pub fn materials() -> Vec<(String, Lafortune)> {
    let phong_like = |n: f64, specular_albedo: f64| {
        Lobe::mirror_peak(n, specular_albedo * (n + 2.0) / (2.0 * PI))
    };
    let brass = Lafortune {
        channels: [(0.06, 0.95), (0.045, 0.75), (0.015, 0.35)].map(|(rho_d, albedo)| {
            LafortuneChannel {
                rho_d,
                lobes: vec![phong_like(180.0, albedo)],
            }
        }),
    };
    vec![
        (
            "terracotta-glaze".into(),
            Lafortune::grey_lobes([0.22, 0.085, 0.05], vec![phong_like(25.0, 0.3)]),
        ),
        ("polished-brass".into(), brass),
        (
            "matte-stone".into(),
            Lafortune::grey_lobes([0.16, 0.155, 0.14], vec![phong_like(2.0, 0.03)]),
        ),
        (
            "blue-enamel".into(),
            Lafortune::grey_lobes([0.025, 0.05, 0.14], vec![phong_like(60.0, 0.5)]),
        ),
        (
            "dark-lacquer".into(),
            Lafortune::grey_lobes([0.03, 0.025, 0.02], vec![phong_like(12.0, 0.2)]),
        ),
    ]
}

/// Smooth noise in [−1, 1] with wavelengths of 6–13 cm: a fixed sum of plane waves.
fn smooth_noise(p: &Point3<f64>, waves: &[([f64; 3], f64, f64); 4]) -> f64 {
    let total: f64 = waves.iter().map(|w| w.2).sum();
    waves
        .iter()
        .map(|(k, phase, a)| a * (k[0] * p.x + k[1] * p.y + k[2] * p.z + phase).sin())
        .sum::<f64>()
        / total
}

/// Wave vectors (rad/m), phases and amplitudes of the two noise fields.
const RHO_NOISE: [([f64; 3], f64, f64); 4] = [
    ([62.0, -31.0, 18.0], 0.4, 1.0),
    ([-25.0, 70.0, 40.0], 1.9, 0.8),
    ([44.0, 52.0, -66.0], 4.1, 0.6),
    ([-90.0, 12.0, 35.0], 2.7, 0.4),
];
const EXPONENT_NOISE: [([f64; 3], f64, f64); 4] = [
    ([-48.0, 20.0, 57.0], 5.3, 1.0),
    ([33.0, -61.0, 29.0], 0.8, 0.7),
    ([71.0, 45.0, 14.0], 3.3, 0.5),
    ([-15.0, -38.0, -83.0], 1.1, 0.4),
];

/// The same lobe with exponent `n`, scaled so its value in its peak direction stays the same.
fn with_exponent(lobe: &Lobe, n: f64) -> Lobe {
    let scale = lobe.cz.abs().max(lobe.cxy.abs()).powf(lobe.n / n - 1.0);
    Lobe {
        cxy: lobe.cxy * scale,
        cz: lobe.cz * scale,
        n,
    }
}

fn groove_axis() -> Vector3<f64> {
    Vector3::new(0.25, -0.2, 1.0).normalize()
}

/// Gradient of the detail height field (m/m) at `p`.
fn detail_gradient(detail: Detail, p: &Point3<f64>) -> Vector3<f64> {
    match detail {
        Detail::Smooth => Vector3::zeros(),
        Detail::Grooves => {
            let k = 2.0 * PI / GROOVE_PERIOD;
            let axis = groove_axis();
            GROOVE_AMPLITUDE * k * (k * p.coords.dot(&axis)).cos() * axis
        }
        Detail::Dimples => {
            let k = 2.0 * PI / DIMPLE_PERIOD;
            let (s, c) = (
                [p.x, p.y, p.z].map(|x| (k * x).sin()),
                [p.x, p.y, p.z].map(|x| (k * x).cos()),
            );
            DIMPLE_AMPLITUDE
                * k
                * Vector3::new(c[0] * s[1] * s[2], s[0] * c[1] * s[2], s[0] * s[1] * c[2])
        }
    }
}

impl FigurineBrdf {
    fn part(&self, point: &SurfacePoint) -> &PartInfo {
        let by_uv = point
            .uv
            .and_then(|uv| self.parts.iter().find(|p| p.chart.contains(&uv)));
        by_uv
            .or_else(|| {
                self.parts
                    .iter()
                    .find(|p| p.triangles.contains(&point.triangle))
            })
            .unwrap_or(&self.parts[0])
    }
}

impl SpatialBrdf for FigurineBrdf {
    fn brdf_at(&self, point: &SurfacePoint) -> Lafortune {
        let base = &self.materials[self.part(point).material].1;
        let rho_scale = 1.0 + RHO_D_VARIATION * smooth_noise(&point.position, &RHO_NOISE);
        let n_scale = 1.0 + EXPONENT_VARIATION * smooth_noise(&point.position, &EXPONENT_NOISE);
        Lafortune {
            channels: base.channels.each_ref().map(|c| LafortuneChannel {
                rho_d: c.rho_d * rho_scale,
                lobes: c
                    .lobes
                    .iter()
                    .map(|lobe| with_exponent(lobe, lobe.n * n_scale))
                    .collect(),
            }),
        }
    }

    fn normal_at(&self, point: &SurfacePoint) -> Vector3<f64> {
        let n = point.shading_normal;
        let gradient = detail_gradient(self.part(point).detail, &point.position);
        let tangential = gradient - gradient.dot(&n) * n;
        (n - tangential).try_normalize(1e-300).unwrap_or(n)
    }

    fn material_at(&self, point: &SurfacePoint) -> usize {
        self.part(point).material
    }

    fn material_names(&self) -> Vec<String> {
        self.materials
            .iter()
            .map(|(name, _)| name.clone())
            .collect()
    }
}

fn cubic(p: [[f64; 3]; 4], t: f64) -> Point3<f64> {
    let s = 1.0 - t;
    let w = [s * s * s, 3.0 * s * s * t, 3.0 * s * t * t, t * t * t];
    let mut out = Point3::origin();
    for (pk, wk) in p.iter().zip(w) {
        out += wk * Vector3::from(*pk);
    }
    out
}

/// Rounds a tube's ends: 1 in the middle, falling to 0 at t = 0 and t = 1.
fn cap(t: f64) -> f64 {
    (1.0 - (2.0 * t - 1.0).powi(8)).max(0.0).sqrt()
}

fn gauss(d: &Vector3<f64>, towards: Vector3<f64>, width2: f64) -> f64 {
    (-(d - towards.normalize()).norm_squared() / width2).exp()
}

/// Profile of the base (rounded slab), from the bottom centre to the top centre: (r, z) in m.
fn base_profile(t: f64) -> (f64, f64) {
    let (radius, height, edge) = (0.08, 0.02, 0.006);
    let arc = 0.5 * PI * edge;
    let lengths = [radius - edge, arc, height - 2.0 * edge, arc, radius - edge];
    let mut s = t * lengths.iter().sum::<f64>();
    for (k, len) in lengths.iter().enumerate() {
        if s <= *len || k == lengths.len() - 1 {
            let f = (s / len).clamp(0.0, 1.0);
            return match k {
                0 => (f * (radius - edge), 0.0),
                1 => {
                    let a = -0.5 * PI + f * 0.5 * PI;
                    (radius - edge + edge * a.cos(), edge + edge * a.sin())
                }
                2 => (radius, edge + f * (height - 2.0 * edge)),
                3 => {
                    let a = f * 0.5 * PI;
                    (
                        radius - edge + edge * a.cos(),
                        height - edge + edge * a.sin(),
                    )
                }
                _ => ((1.0 - f) * (radius - edge), height),
            };
        }
        s -= len;
    }
    (0.0, height)
}

fn parts() -> Vec<Part> {
    let base = Grid::new(128, 40, |s, t| {
        let theta = 2.0 * PI * s;
        let (r, z) = base_profile(t);
        Point3::new(r * theta.cos(), 0.85 * r * theta.sin(), z)
    });
    let body = Grid::over_sphere(160, 112, |d| {
        let fold_coordinate = d.z + 0.25 * (d.x * 0.7f64.cos() + d.y * 0.7f64.sin());
        let fold = 1.0 - 0.16 * (-((fold_coordinate - 0.15) / 0.09).powi(2)).exp();
        let belly = 1.0 + 0.12 * gauss(d, Vector3::new(0.9, -0.3, -0.3), 0.25);
        let hump = 1.0 + 0.08 * gauss(d, Vector3::new(-0.8, 0.4, 0.45), 0.15);
        let r = fold * belly * hump;
        Point3::new(0.0, 0.0, 0.088) + r * Vector3::new(0.048 * d.x, 0.040 * d.y, 0.070 * d.z)
    });
    let head = Grid::over_sphere(96, 64, |d| {
        let snout = 1.0 + 0.35 * gauss(d, Vector3::new(1.0, 0.25, -0.15), 0.12);
        Point3::new(0.012, 0.006, 0.17)
            + snout * Vector3::new(0.031 * d.x, 0.027 * d.y, 0.026 * d.z)
    });
    let quadratic = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        move |t: f64| {
            let s = 1.0 - t;
            Point3::from(
                s * s * Vector3::from(a)
                    + 2.0 * s * t * Vector3::from(b)
                    + t * t * Vector3::from(c),
            )
        }
    };
    let ear_a = Grid::tube(
        24,
        24,
        quadratic(
            [0.0, 0.012, 0.183],
            [-0.004, 0.02, 0.213],
            [-0.014, 0.03, 0.226],
        ),
        |t| 0.007 * (1.0 - 0.8 * t) * cap(t),
    );
    let ear_b = Grid::tube(
        24,
        24,
        quadratic(
            [0.006, -0.014, 0.183],
            [0.008, -0.02, 0.2],
            [0.002, -0.03, 0.21],
        ),
        |t| 0.006 * (1.0 - 0.8 * t) * cap(t),
    );
    let handle_curve = [
        [0.004, -0.028, 0.132],
        [0.012, -0.105, 0.145],
        [-0.006, -0.105, 0.045],
        [-0.004, -0.03, 0.052],
    ];
    let handle = Grid::tube(32, 96, |t| cubic(handle_curve, t), |t| 0.0085 * cap(t));
    let arm_curve = [
        [0.0, 0.026, 0.128],
        [0.02, 0.075, 0.125],
        [0.065, 0.06, 0.108],
        [0.08, 0.012, 0.118],
    ];
    let arm = Grid::tube(
        32,
        96,
        |t| cubic(arm_curve, t),
        |t| (0.0075 + 0.003 * ((t - 0.7) / 0.3).clamp(0.0, 1.0).powi(2)) * cap(t),
    );
    let tail_curve = [
        [-0.03, 0.0, 0.07],
        [-0.085, 0.005, 0.075],
        [-0.09, -0.035, 0.035],
        [-0.05, -0.04, 0.03],
    ];
    let tail = Grid::tube(
        28,
        64,
        |t| cubic(tail_curve, t),
        |t| 0.011 * (1.0 - 0.7 * t) * cap(t),
    );
    let part = |grid, material, detail| Part {
        grid,
        material,
        detail,
    };
    vec![
        part(base, STONE, Detail::Smooth),
        part(body, TERRACOTTA, Detail::Grooves),
        part(head, ENAMEL, Detail::Dimples),
        part(ear_a, LACQUER, Detail::Smooth),
        part(ear_b, LACQUER, Detail::Smooth),
        part(handle, BRASS, Detail::Smooth),
        part(arm, BRASS, Detail::Smooth),
        part(tail, LACQUER, Detail::Smooth),
    ]
}

pub fn build() -> BuiltinObject {
    let mut parts = parts();
    // Centre the bounding box on the z axis with the bottom on z = 0.
    let (mut min, mut max) = (Point3::from([f64::MAX; 3]), Point3::from([f64::MIN; 3]));
    for p in parts.iter().flat_map(|part| &part.grid.points) {
        min = min.inf(p);
        max = max.sup(p);
    }
    let offset = Vector3::new(-0.5 * (min.x + max.x), -0.5 * (min.y + max.y), -min.z);
    for part in &mut parts {
        part.grid.translate(&offset);
    }
    let charts = pack_charts(
        &parts.iter().map(|p| p.grid.extent()).collect::<Vec<_>>(),
        0.01,
    );
    let mut builder = MeshBuilder::default();
    let infos = parts
        .iter()
        .zip(&charts)
        .map(|(part, chart)| PartInfo {
            chart: *chart,
            triangles: builder.add(&part.grid, chart),
            material: part.material,
            detail: part.detail,
        })
        .collect();
    let materials = materials();
    let brdf = FigurineBrdf {
        materials: materials.clone(),
        parts: infos,
    };
    BuiltinObject {
        name: "figurine",
        mesh: builder.finish(),
        brdf: Arc::new(brdf),
        materials,
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use nalgebra::Point2;

    use super::*;
    use crate::objects::tests::{bounds, check_common, surface_point};

    /// Fraction of `points` mapped by `transform` farther than `tolerance` from every point.
    fn mismatch(
        points: &[Point3<f64>],
        transform: impl Fn(&Point3<f64>) -> Point3<f64>,
        tolerance: f64,
    ) -> f64 {
        let cell = |p: &Point3<f64>| [p.x, p.y, p.z].map(|c| (c / tolerance).floor() as i64);
        let mut grid: HashMap<[i64; 3], Vec<Point3<f64>>> = HashMap::new();
        for p in points {
            grid.entry(cell(p)).or_default().push(*p);
        }
        let far = points
            .iter()
            .filter(|p| {
                let q = transform(p);
                let c = cell(&q);
                let near = (-1..=1).any(|dx| {
                    (-1..=1).any(|dy| {
                        (-1..=1).any(|dz| {
                            grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz])
                                .is_some_and(|v| v.iter().any(|o| (o - q).norm() < tolerance))
                        })
                    })
                });
                !near
            })
            .count();
        far as f64 / points.len() as f64
    }

    #[test]
    fn figurine_is_big_and_well_formed() {
        let object = build();
        check_common(&object, 50_000, 4);
        let b = bounds(&object.mesh);
        assert!(
            b.size().z > 0.2 && b.size().x.max(b.size().y) > 0.15,
            "size {:?}",
            b.size()
        );
        assert_eq!(object.materials.len(), 5);
        assert_eq!(parts().len(), 8);
    }

    #[test]
    fn figurine_has_no_mirror_or_rotational_symmetry() {
        let object = build();
        let points: Vec<Point3<f64>> = object
            .mesh
            .positions
            .iter()
            .step_by(3)
            .map(|p| p.cast())
            .collect();
        // A symmetric mesh maps onto itself within a vertex spacing (about 2 mm): demand that
        // more than 5 % of the points land farther than 4 mm from the mesh's vertices.
        let tolerance = 0.004;
        for k in 0..36 {
            let angle = PI * k as f64 / 36.0;
            let axis = Vector3::new(angle.cos(), angle.sin(), 0.0);
            let mirrored = mismatch(&points, |p| p - 2.0 * p.coords.dot(&axis) * axis, tolerance);
            assert!(
                mirrored > 0.05,
                "mirror plane at {:.0}°: only {mirrored:.3} differs",
                angle.to_degrees()
            );
            let turn = 2.0 * PI * (k + 1) as f64 / 37.0;
            let rotation = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), turn);
            let rotated = mismatch(&points, |p| rotation * p, tolerance);
            assert!(
                rotated > 0.05,
                "rotation by {:.0}°: only {rotated:.3} differs",
                turn.to_degrees()
            );
        }
        // The measure finds no difference where there is none: the identity, and the mirror
        // symmetry of the sphere.
        assert!(mismatch(&points, |p| *p, tolerance) == 0.0);
        let sphere = crate::objects::sphere5::build();
        let sphere_points: Vec<Point3<f64>> =
            sphere.mesh.positions.iter().map(|p| p.cast()).collect();
        let flip_y = |p: &Point3<f64>| Point3::new(p.x, -p.y, p.z);
        assert!(mismatch(&sphere_points, flip_y, tolerance) == 0.0);
    }

    #[test]
    fn materials_differ_in_diffuse_and_specular_parts() {
        let m = materials();
        for (i, a) in m.iter().enumerate() {
            for b in &m[i + 1..] {
                let colour_distance: f64 = (0..3)
                    .map(|c| (a.1.rho_d()[c] - b.1.rho_d()[c]).abs())
                    .sum();
                assert!(colour_distance > 0.03, "{} and {}", a.0, b.0);
                assert_ne!(a.1.channels[1].lobes[0].n, b.1.channels[1].lobes[0].n);
            }
        }
        let peak = |brdf: &Lafortune| {
            let l = Vector3::new(0.3, 0.0, 0.91f64.sqrt());
            brdf.eval(&l, &Vector3::new(-l.x, -l.y, l.z))[1] - brdf.channels[1].rho_d
        };
        assert!(peak(&m[BRASS].1) > 10.0, "brass is strongly specular");
        assert!(
            peak(&m[STONE].1) < 0.2 * m[STONE].1.channels[1].rho_d,
            "stone is nearly diffuse"
        );
        assert_ne!(
            m[BRASS].1.channels[0].lobes[0],
            m[BRASS].1.channels[2].lobes[0]
        );
    }

    #[test]
    fn every_part_has_its_material_and_brdfs_vary_smoothly() {
        let object = build();
        let mut seen = [0usize; 5];
        let mut ratios: Vec<f64> = Vec::new();
        for t in (0..object.mesh.triangles.len() as u32).step_by(7) {
            let p = surface_point(&object.mesh, t, [0.25, 0.5]);
            let m = object.brdf.material_at(&p);
            seen[m] += 1;
            let brdf = object.brdf.brdf_at(&p);
            let base = &object.materials[m].1;
            let ratio = brdf.channels[1].rho_d / base.channels[1].rho_d;
            assert!((1.0 - RHO_D_VARIATION - 1e-9..=1.0 + RHO_D_VARIATION + 1e-9).contains(&ratio));
            let n_ratio = brdf.channels[0].lobes[0].n / base.channels[0].lobes[0].n;
            assert!((n_ratio - 1.0).abs() <= EXPONENT_VARIATION + 1e-9);
            ratios.push(ratio);
            // Smooth: a point 0.5 mm away changes rho_d by well under 1 %.
            let mut q = p;
            q.position += Vector3::new(0.0005, 0.0, 0.0);
            let nearby = object.brdf.brdf_at(&q).channels[1].rho_d / base.channels[1].rho_d;
            assert!((nearby - ratio).abs() < 0.01);
        }
        assert!(seen.iter().all(|&c| c > 50), "{seen:?}");
        let (lo, hi) = ratios
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), r| (lo.min(*r), hi.max(*r)));
        assert!(lo < 0.93 && hi > 1.07, "rho_d varies over [{lo}, {hi}]");
        // Exponent variation keeps the lobe's peak value.
        let lobe = Lafortune::phong_lobe(40.0);
        let varied = with_exponent(&lobe, 42.0);
        assert!(
            (varied.cz.powf(42.0) - lobe.cz.powf(40.0)).abs() < 1e-9 && varied.cxy == -varied.cz
        );
    }

    #[test]
    fn true_normals_carry_detail_absent_from_the_mesh() {
        let object = build();
        let angle =
            |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).clamp(-1.0, 1.0).acos().to_degrees();
        let mut max_angle = 0.0f64;
        let mut detailed = 0;
        for t in (0..object.mesh.triangles.len() as u32).step_by(5) {
            let p = surface_point(&object.mesh, t, [0.3, 0.3]);
            let n = object.brdf.normal_at(&p);
            assert!((n.norm() - 1.0).abs() < 1e-9);
            let a = angle(&n, &p.shading_normal);
            max_angle = max_angle.max(a);
            if a > 3.0 {
                detailed += 1;
                assert!(matches!(object.brdf.material_at(&p), TERRACOTTA | ENAMEL));
            }
        }
        assert!(max_angle > 10.0, "largest deviation {max_angle}°");
        assert!(detailed > 1000, "{detailed} points with detail");
        // Smooth: moving the point 0.02 mm at a time along the groove axis turns the normal by
        // under 1° per step, while over one groove period (3 mm) it tilts back and forth.
        let body = (0..object.mesh.triangles.len() as u32)
            .map(|t| surface_point(&object.mesh, t, [0.3, 0.3]))
            .find(|p| {
                object.brdf.material_at(p) == TERRACOTTA
                    && p.shading_normal.dot(&groove_axis()).abs() < 0.5
            })
            .expect("a body point");
        let step = 0.00002 * groove_axis();
        let mut q = body;
        let (mut lowest, mut highest) = (f64::MAX, f64::MIN);
        let mut previous = object.brdf.normal_at(&q);
        for _ in 0..150 {
            q.position += step;
            let n = object.brdf.normal_at(&q);
            assert!(angle(&n, &previous) < 1.0);
            let tilt = n.dot(&groove_axis());
            lowest = lowest.min(tilt);
            highest = highest.max(tilt);
            previous = n;
        }
        assert!(highest - lowest > 0.25, "tilt range {lowest}..{highest}");
    }

    #[test]
    fn material_lookup_by_uv_and_by_triangle_agree() {
        let object = build();
        for t in (0..object.mesh.triangles.len() as u32).step_by(101) {
            let p = surface_point(&object.mesh, t, [0.2, 0.2]);
            let without_uv = SurfacePoint { uv: None, ..p };
            assert_eq!(
                object.brdf.material_at(&p),
                object.brdf.material_at(&without_uv)
            );
            let far_uv = SurfacePoint {
                uv: Some(Point2::new(5.0, 5.0)),
                ..p
            };
            assert_eq!(
                object.brdf.material_at(&far_uv),
                object.brdf.material_at(&without_uv)
            );
        }
    }
}
