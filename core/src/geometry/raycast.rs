//! Closest-hit and any-hit ray queries against a mesh through a BVH (obvhs).
//!
//! A binary BVH (obvhs' Bvh2: PLOC build, reinsertion, leaves of up to 8 triangles; on an 82k
//! triangle object it traced 3.7 M rays/s per core against 3.0 for obvhs' CWBVH) over f32
//! triangles stored in BVH order; queries allocate nothing. Triangles are tested with the watertight algorithm of Woop,
//! Benthin and Wald (2013), double-sided, so rays through shared edges never slip between two
//! triangles; the winning triangle is re-intersected in f64 for `t` and the barycentrics.

use std::time::Duration;

use glam::{Vec3A, Vec3Swizzles};
use nalgebra::{Point3, Vector3};
use obvhs::BvhBuildParams;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::builder::build_bvh2_from_tris;
use obvhs::ray::RayHit;
use obvhs::triangle::Triangle;

use crate::geometry::Mesh;

/// A ray; `direction` need not be unit length, `t` is measured in its units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Point3<f64>,
    pub direction: Vector3<f64>,
}

/// Where a ray first met a triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub t: f64,
    pub triangle: u32,
    /// Weights of the triangle's second and third vertex.
    pub barycentric: [f64; 2],
}

/// A BVH over one mesh's triangles, built once, queried from many threads.
pub struct RayCaster {
    bvh: Bvh2,
    /// Triangles in the BVH's primitive order: x, y and z of the three vertices, one vector each.
    triangles: Vec<[Vec3A; 3]>,
    /// Mesh triangle index of each BVH primitive.
    mesh_index: Vec<u32>,
    /// Offset that lifts a ray origin off the surface it starts on, in metres.
    epsilon: f64,
}

impl Ray {
    pub fn new(origin: Point3<f64>, direction: Vector3<f64>) -> Self {
        Ray { origin, direction }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f64) -> Point3<f64> {
        self.origin + self.direction * t
    }
}

impl RayCaster {
    pub fn new(mesh: &Mesh) -> Self {
        let vertex = |i: u32| {
            let p = mesh.positions[i as usize];
            Vec3A::new(p.x, p.y, p.z)
        };
        let triangles: Vec<Triangle> = mesh
            .triangles
            .iter()
            .map(|&[a, b, c]| Triangle {
                v0: vertex(a),
                v1: vertex(b),
                v2: vertex(c),
            })
            .collect();
        let bvh = if triangles.is_empty() {
            Bvh2::default()
        } else {
            build_bvh2_from_tris(
                &triangles,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        };
        let mesh_index = bvh.primitive_indices.clone();
        let triangles = mesh_index
            .iter()
            .map(|&i| triangles[i as usize])
            .map(|t: Triangle| {
                let axis = |k: usize| Vec3A::new(t.v0[k], t.v1[k], t.v2[k]);
                [axis(0), axis(1), axis(2)]
            })
            .collect();
        RayCaster {
            bvh,
            triangles,
            mesh_index,
            epsilon: surface_epsilon(mesh),
        }
    }

    /// Distance to move a ray origin off a surface of this mesh before casting from it, so that
    /// f32 rounding does not make the ray hit the triangle it starts on.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// First hit with `t` in (0, t_max].
    pub fn closest_hit(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let query = to_obvhs(ray, t_max)?;
        let shear = Shear::new(&query);
        let mut hit = RayHit::none();
        if !self.bvh.ray_traverse(query, &mut hit, |r, id| {
            shear.intersect(&self.triangles[id], r)
        }) {
            return None;
        }
        let slot = hit.primitive_id as usize;
        let (t, barycentric) =
            refine(&self.triangles[slot], ray).unwrap_or((f64::from(hit.t), [1.0 / 3.0; 2]));
        Some(Hit {
            t: t.clamp(f64::MIN_POSITIVE, t_max),
            triangle: self.mesh_index[slot],
            barycentric,
        })
    }

    /// Whether anything lies on the ray with `t` in (0, t_max) (shadow rays).
    pub fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        let Some(query) = to_obvhs(ray, t_max) else {
            return false;
        };
        let shear = Shear::new(&query);
        !self
            .bvh
            .ray_traverse_miss(query, |r, id| shear.intersect(&self.triangles[id], r))
    }

    /// Closest hits of many rays with a shared `t_max`, written to `hits` (same length).
    pub fn closest_hits(&self, rays: &[Ray], t_max: f64, hits: &mut [Option<Hit>]) {
        for (ray, hit) in rays.iter().zip(hits) {
            *hit = self.closest_hit(ray, t_max);
        }
    }
}

/// The ray in f32 for obvhs with t in (0, t_max]; None when it cannot hit anything.
fn to_obvhs(ray: &Ray, t_max: f64) -> Option<obvhs::ray::Ray> {
    let o = ray.origin.cast::<f32>();
    // Adding +0 turns -0 into +0: obvhs takes the sign of a zero component for its octant.
    let d = ray.direction.cast::<f32>().map(|c| c + 0.0);
    let valid =
        t_max > 0.0 && o.iter().chain(d.iter()).all(|c| c.is_finite()) && d != Vector3::zeros();
    valid.then(|| {
        obvhs::ray::Ray::new(
            Vec3A::new(o.x, o.y, o.z),
            Vec3A::new(d.x, d.y, d.z),
            f32::MIN_POSITIVE,
            t_max as f32,
        )
    })
}

/// Per-ray constants of the watertight test: the dominant direction axis becomes z and the
/// direction is sheared onto it, so each edge function depends only on the two vertices of its
/// edge and neighbouring triangles agree exactly. Double-sided, so handedness is moot.
struct Shear {
    /// Permuted axes: `axes[2]` is the dominant direction component.
    axes: [usize; 3],
    /// Origin coordinates in the permuted axes, each splat over three lanes.
    origin: [Vec3A; 3],
    /// `d_x/d_z`, `d_y/d_z`, `1/d_z` in the permuted axes.
    s: [f32; 3],
}

impl Shear {
    fn new(ray: &obvhs::ray::Ray) -> Self {
        let d = ray.direction;
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let axes = [(kz + 1) % 3, (kz + 2) % 3, kz];
        Shear {
            axes,
            origin: axes.map(|k| Vec3A::splat(ray.origin[k])),
            s: [d[axes[0]] / d[kz], d[axes[1]] / d[kz], 1.0 / d[kz]],
        }
    }

    /// Distance along the ray to the triangle within the ray's interval, else infinity.
    /// `tri` holds the x, y and z coordinates of the three vertices, one vector per axis.
    #[inline(always)]
    fn intersect(&self, tri: &[Vec3A; 3], ray: &obvhs::ray::Ray) -> f32 {
        let [kx, ky, kz] = self.axes;
        let [sx, sy, sz] = self.s;
        let z = tri[kz] - self.origin[2];
        // Sheared vertex coordinates, lanes (a, b, c).
        let x = tri[kx] - self.origin[0] - z * sx;
        let y = tri[ky] - self.origin[1] - z * sy;
        // Edge functions (u, v, w) = (c×b, a×c, b×a) in 2D.
        let uvw = x.zxy() * y.yzx() - y.zxy() * x.yzx();
        let det = uvw.element_sum();
        // Outside when the edge functions disagree in sign (zeros count as either side).
        if uvw.cmplt(Vec3A::ZERO).any() & uvw.cmpgt(Vec3A::ZERO).any() | (det == 0.0) {
            return f32::INFINITY;
        }
        let t = uvw.dot(z * sz) / det;
        if t >= ray.tmin && t <= ray.tmax {
            t
        } else {
            f32::INFINITY
        }
    }
}

/// `t` and barycentrics (b1, b2) of the ray against the triangle in f64 (Möller–Trumbore).
fn refine(tri: &[Vec3A; 3], ray: &Ray) -> Option<(f64, [f64; 2])> {
    let v = |k: usize| Vector3::new(tri[0][k], tri[1][k], tri[2][k]).cast::<f64>();
    let p0 = v(0);
    let e1 = v(1) - p0;
    let e2 = v(2) - p0;
    let p = ray.direction.cross(&e2);
    let det = e1.dot(&p);
    if det == 0.0 {
        return None;
    }
    let s = ray.origin.coords - p0;
    let b1 = s.dot(&p) / det;
    let q = s.cross(&e1);
    let b2 = ray.direction.dot(&q) / det;
    let t = e2.dot(&q) / det;
    // The f32 traversal already decided the hit; keep the weights inside the triangle.
    let b1 = b1.clamp(0.0, 1.0);
    let b2 = b2.clamp(0.0, 1.0 - b1);
    Some((t, [b1, b2]))
}

/// Offset for rays leaving the surface: well above f32 rounding at the mesh's coordinates.
fn surface_epsilon(mesh: &Mesh) -> f64 {
    let reach = mesh
        .positions
        .iter()
        .map(|p| p.coords.amax())
        .fold(0.0f32, f32::max);
    let size = if mesh.positions.is_empty() {
        0.0
    } else {
        mesh.bounds().size().norm()
    };
    (1e-5 * size).max(f64::from(reach) * 1e-6).max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn triangle() -> Mesh {
        let p = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(0.0, 2.0, 0.0),
        ];
        Mesh::new(p, vec![[0, 1, 2]]).unwrap()
    }

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray::new(Point3::from(o), Vector3::from(d))
    }

    #[test]
    fn hit_on_triangle_has_exact_t_and_barycentrics() {
        let caster = RayCaster::new(&triangle());
        // (0.5, 0.25) = 0.25·v1 + 0.125·v2; direction not unit: t in its units.
        let hit = caster
            .closest_hit(&ray([0.5, 0.25, 3.0], [0.0, 0.0, -2.0]), f64::INFINITY)
            .unwrap();
        assert_eq!(hit.triangle, 0);
        assert!((hit.t - 1.5).abs() < 1e-9, "t {}", hit.t);
        assert!(
            (hit.barycentric[0] - 0.25).abs() < 1e-9 && (hit.barycentric[1] - 0.125).abs() < 1e-9,
            "{hit:?}"
        );
        // Double-sided: from below as well.
        let below = caster
            .closest_hit(&ray([0.5, 0.25, -1.0], [0.0, 0.0, 1.0]), f64::INFINITY)
            .unwrap();
        assert!((below.t - 1.0).abs() < 1e-9);
        // Outside the triangle, behind the origin, and beyond t_max: no hit.
        assert!(
            caster
                .closest_hit(&ray([1.5, 1.5, 1.0], [0.0, 0.0, -1.0]), f64::INFINITY)
                .is_none()
        );
        assert!(
            caster
                .closest_hit(&ray([0.5, 0.25, -1.0], [0.0, 0.0, -1.0]), f64::INFINITY)
                .is_none()
        );
        assert!(
            caster
                .closest_hit(&ray([0.5, 0.25, 3.0], [0.0, 0.0, -1.0]), 2.5)
                .is_none()
        );
    }

    #[test]
    fn cube_hits_nearest_face() {
        let mesh = Mesh::cube([0.0, 0.0, 0.0], 1.0);
        let caster = RayCaster::new(&mesh);
        let hit = caster
            .closest_hit(&ray([0.3, 0.6, 5.0], [0.0, 0.0, -1.0]), f64::INFINITY)
            .unwrap();
        assert!((hit.t - 4.0).abs() < 1e-9);
        let sp = mesh.surface_point(hit.triangle, hit.barycentric);
        assert!(
            (sp.position - Point3::new(0.3, 0.6, 1.0)).norm() < 1e-9,
            "{sp:?}"
        );
        assert!((sp.geometric_normal - Vector3::z()).norm() < 1e-12);
        // A slanted ray entering through x = 0.
        let d = Vector3::new(1.0, 0.2, 0.1);
        let hit = caster
            .closest_hit(&ray([-1.0, 0.2, 0.3], d.into()), f64::INFINITY)
            .unwrap();
        let sp = mesh.surface_point(hit.triangle, hit.barycentric);
        assert!((hit.t - 1.0).abs() < 1e-9);
        assert!((sp.position - Point3::new(0.0, 0.4, 0.4)).norm() < 1e-9);
        assert!((sp.geometric_normal + Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn occlusion_respects_the_interval() {
        let caster = RayCaster::new(&Mesh::cube([0.0, 0.0, 0.0], 1.0));
        let r = ray([0.5, 0.5, 3.0], [0.0, 0.0, -1.0]);
        assert!(caster.occluded(&r, 2.5));
        assert!(!caster.occluded(&r, 1.9));
        assert!(!caster.occluded(&ray([2.0, 0.5, 3.0], [0.0, 0.0, -1.0]), 100.0));
        // Leaving the top face after an epsilon offset: free; going inwards: blocked by the bottom.
        let top = Point3::new(0.5, 0.5, 1.0 + caster.epsilon());
        assert!(!caster.occluded(&Ray::new(top, Vector3::new(0.3, 0.1, 1.0)), 10.0));
        let inside = Point3::new(0.5, 0.5, 1.0 - caster.epsilon());
        assert!(caster.occluded(&Ray::new(inside, -Vector3::z()), 10.0));
    }

    #[test]
    fn rays_through_shared_edges_and_vertices_hit() {
        // A 20×20 grid of unit squares split on their diagonals, struck on every edge and vertex.
        let n = 20u32;
        let positions = (0..=n)
            .flat_map(|y| (0..=n).map(move |x| Point3::new(x as f32 * 0.01, y as f32 * 0.01, 0.0)))
            .collect();
        let id = |x: u32, y: u32| y * (n + 1) + x;
        let triangles = (0..n)
            .flat_map(|y| {
                (0..n).flat_map(move |x| {
                    [
                        [id(x, y), id(x + 1, y), id(x + 1, y + 1)],
                        [id(x, y), id(x + 1, y + 1), id(x, y + 1)],
                    ]
                })
            })
            .collect();
        let caster = RayCaster::new(&Mesh::new(positions, triangles).unwrap());
        let eye = Point3::new(0.1, 0.1, 1.3);
        for i in 1..2 * n {
            for j in 1..2 * n {
                let target = Point3::new(f64::from(i) * 0.005, f64::from(j) * 0.005, 0.0);
                let r = Ray::new(eye, target - eye);
                let hit = caster.closest_hit(&r, f64::INFINITY);
                assert!(
                    hit.is_some_and(|h| (h.t - 1.0).abs() < 1e-9),
                    "ray to {target:?}: {hit:?}"
                );
                assert!(caster.occluded(&r, 2.0));
            }
        }
    }

    #[test]
    fn batch_matches_single_queries() {
        let caster = RayCaster::new(&Mesh::cube([0.0, 0.0, 0.0], 1.0));
        let rays: Vec<Ray> = (0..50)
            .map(|i| ray([-0.2 + 0.03 * f64::from(i), 0.5, 3.0], [0.01, 0.0, -1.0]))
            .collect();
        let mut hits = vec![None; rays.len()];
        caster.closest_hits(&rays, f64::INFINITY, &mut hits);
        for (r, h) in rays.iter().zip(&hits) {
            assert_eq!(*h, caster.closest_hit(r, f64::INFINITY));
        }
        assert!(hits.iter().any(Option::is_some) && hits.iter().any(Option::is_none));
    }
}
