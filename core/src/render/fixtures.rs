//! Surfaces, meshes, lights and comparisons shared by the renderer's tests.

use std::f64::consts::PI;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Vector3};

use crate::brdf::{Lafortune, LafortuneChannel, SpatialBrdf};
use crate::geometry::{Mesh, SurfacePoint};
use crate::render::renderer::RenderOptions;
use crate::render::scene::{PointLight, SceneObject};

/// A uniform Lambertian surface of albedo `rho` per channel.
pub struct Lambert(pub [f64; 3]);

impl SpatialBrdf for Lambert {
    fn brdf_at(&self, _point: &SurfacePoint) -> Lafortune {
        Lafortune {
            channels: self.0.map(|rho| LafortuneChannel {
                rho_d: rho / PI,
                lobes: vec![],
            }),
        }
    }
    fn material_at(&self, _point: &SurfacePoint) -> usize {
        0
    }
    fn material_names(&self) -> Vec<String> {
        vec!["lambert".into()]
    }
}

pub const ALBEDO: [f64; 3] = [0.8, 0.5, 0.2];
pub const SHADOWS: RenderOptions = RenderOptions {
    shadows: true,
    samples_per_axis: 1,
};

pub fn object(mesh: Mesh, object_to_world: Isometry3<f64>) -> SceneObject {
    SceneObject::new(Arc::new(mesh), Arc::new(Lambert(ALBEDO)), object_to_world)
}

/// A latitude-longitude sphere of radius `r` about `centre`.
pub fn uv_sphere(centre: [f32; 3], r: f32, slices: u32, stacks: u32) -> Mesh {
    let mut positions = vec![Point3::new(centre[0], centre[1], centre[2] + r)];
    for i in 1..stacks {
        let theta = PI * f64::from(i) / f64::from(stacks);
        for j in 0..slices {
            let phi = 2.0 * PI * f64::from(j) / f64::from(slices);
            let d = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            )
            .cast::<f32>();
            positions.push(Point3::from(centre) + d * r);
        }
    }
    positions.push(Point3::new(centre[0], centre[1], centre[2] - r));
    let ring = |i: u32, j: u32| 1 + (i - 1) * slices + j % slices;
    let south = positions.len() as u32 - 1;
    let mut triangles = Vec::new();
    for j in 0..slices {
        triangles.push([0, ring(1, j), ring(1, j + 1)]);
        triangles.push([south, ring(stacks - 1, j + 1), ring(stacks - 1, j)]);
        for i in 1..stacks - 1 {
            triangles.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            triangles.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    Mesh::new(positions, triangles).unwrap()
}

/// The square [-h, h]² at height z, facing +z.
pub fn square(h: f32, z: f32) -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
    let p = vec![
        Point3::new(-h, -h, z),
        Point3::new(h, -h, z),
        Point3::new(h, h, z),
        Point3::new(-h, h, z),
    ];
    (p, vec![[0, 1, 2], [0, 2, 3]])
}

pub fn light(position: [f64; 3], intensity: f64) -> PointLight {
    PointLight {
        position: Point3::from(position),
        intensity: [intensity; 3],
        radius: 0.01,
    }
}

pub fn close(got: [f64; 3], expected: [f64; 3], relative: f64) -> bool {
    got.iter()
        .zip(&expected)
        .all(|(g, e)| (g - e).abs() <= relative * e.abs().max(1e-12))
}
