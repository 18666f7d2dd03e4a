//! Closest-hit and any-hit ray queries against a mesh through a BVH (obvhs).

use nalgebra::{Point3, Vector3};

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
    bvh: obvhs::bvh2::Bvh2,
}

impl RayCaster {
    pub fn new(mesh: &crate::geometry::Mesh) -> Self {
        let _ = mesh;
        todo!()
    }

    /// First hit with `t` in (0, t_max].
    pub fn closest_hit(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let _ = (ray, t_max, &self.bvh);
        todo!()
    }

    /// Whether anything lies on the ray with `t` in (0, t_max) (shadow rays).
    pub fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        let _ = (ray, t_max);
        todo!()
    }
}
