//! Ray-casting throughput (primary closest-hit plus shadow rays) and a full shadowed frame.
//!
//! The object is a procedural displaced icosphere of 81 920 triangles, the size of the built-in
//! figurine; `object_mesh` is the one line to change to bench the figurine itself.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rayon::prelude::*;

use lumitexel_core::brdf::{Lafortune, LafortuneChannel, Lobe, SpatialBrdf};
use lumitexel_core::camera::{Camera, Intrinsics};
use lumitexel_core::geometry::{Mesh, Ray, RayCaster, SurfacePoint};
use lumitexel_core::render::renderer::{RenderOptions, render};
use lumitexel_core::render::scene::{Background, PointLight, Scene, SceneObject};

const WIDTH: u32 = 1024;
const HEIGHT: u32 = 768;
/// Focal length in pixel widths: the object fills about half the frame, as in acquisition.
const FOCAL_PER_WIDTH: f64 = 2.2;

/// The mesh both benches trace.
fn object_mesh() -> Mesh {
    bench_mesh(6)
}

/// An icosphere subdivided `levels` times (20·4^levels triangles), radius 0.1 m with a ±8 %
/// bumpy displacement, resting on z = 0.
fn bench_mesh(levels: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut vertices: Vec<Vector3<f64>> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|&v| Vector3::from(v).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut midpoints = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, vertices: &mut Vec<Vector3<f64>>| {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                vertices.push((vertices[a as usize] + vertices[b as usize]).normalize());
                vertices.len() as u32 - 1
            })
        };
        triangles = triangles
            .iter()
            .flat_map(|&[a, b, c]| {
                let ab = midpoint(a, b, &mut vertices);
                let bc = midpoint(b, c, &mut vertices);
                let ca = midpoint(c, a, &mut vertices);
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    let positions = vertices
        .iter()
        .map(|v| {
            let bump = 1.0 + 0.08 * (7.0 * v.x).sin() * (5.0 * v.y).cos() * (9.0 * v.z + 1.0).sin();
            let p = v * 0.1 * bump;
            Point3::new(p.x, p.y, p.z + 0.1).cast::<f32>()
        })
        .collect();
    Mesh::new(positions, triangles).expect("the icosphere is a valid mesh")
}

/// Pinhole rays of a `WIDTH`×`HEIGHT` camera 0.6 m from the object, looking at its centre.
fn camera_rays() -> Vec<Ray> {
    let eye = Point3::new(0.45, -0.3, 0.35);
    let target = Point3::new(0.0, 0.0, 0.1);
    let forward = (target - eye).normalize();
    let right = forward.cross(&Vector3::z()).normalize();
    let down = forward.cross(&right);
    let focal = FOCAL_PER_WIDTH * f64::from(WIDTH);
    (0..HEIGHT)
        .flat_map(|y| (0..WIDTH).map(move |x| (x, y)))
        .map(|(x, y)| {
            let u = (f64::from(x) - f64::from(WIDTH - 1) / 2.0) / focal;
            let v = (f64::from(y) - f64::from(HEIGHT - 1) / 2.0) / focal;
            Ray::new(eye, (forward + right * u + down * v).normalize())
        })
        .collect()
}

/// Closest hit per ray, then a shadow ray from the hit towards the light; returns lit hits.
fn cast_frame(mesh: &Mesh, caster: &RayCaster, rays: &[Ray], light: &Point3<f64>) -> usize {
    rays.par_chunks(WIDTH as usize)
        .map(|row| {
            row.iter()
                .filter(|ray| {
                    caster.closest_hit(ray, f64::INFINITY).is_some_and(|hit| {
                        let sp = mesh.surface_point(hit.triangle, hit.barycentric);
                        let to_light = light - sp.position;
                        let side = to_light.dot(&sp.geometric_normal).signum();
                        let origin = sp.position + sp.geometric_normal * (side * caster.epsilon());
                        !caster.occluded(&Ray::new(origin, to_light), 1.0)
                    })
                })
                .count()
        })
        .sum()
}

fn rays_per_second(c: &mut Criterion) {
    let mesh = object_mesh();
    let caster = RayCaster::new(&mesh);
    let rays = camera_rays();
    let light = Point3::new(-0.3, -0.5, 0.8);
    let hits = rays
        .iter()
        .filter(|r| caster.closest_hit(r, f64::INFINITY).is_some())
        .count();
    let mut group = c.benchmark_group("raycast");
    group.throughput(Throughput::Elements((rays.len() + hits) as u64));
    group.bench_function("primary+shadow 1024x768", |b| {
        b.iter(|| black_box(cast_frame(&mesh, &caster, &rays, &light)))
    });
    group.finish();
}

/// Uniform grey plastic: diffuse plus one Phong-like lobe.
struct Plastic(Lafortune);

impl SpatialBrdf for Plastic {
    fn brdf_at(&self, _point: &SurfacePoint) -> Lafortune {
        self.0.clone()
    }
    fn material_at(&self, _point: &SurfacePoint) -> usize {
        0
    }
    fn material_names(&self) -> Vec<String> {
        vec!["plastic".into()]
    }
}

fn full_frame(c: &mut Criterion) {
    let mesh = Arc::new(object_mesh());
    let channel = |rho_d| LafortuneChannel {
        rho_d,
        lobes: vec![Lobe {
            cxy: -0.9,
            cz: 0.9,
            n: 40.0,
        }],
    };
    let object = SceneObject {
        caster: Arc::new(RayCaster::new(&mesh)),
        mesh,
        brdf: Arc::new(Plastic(Lafortune {
            channels: [channel(0.2), channel(0.15), channel(0.1)],
        })),
        object_to_world: Isometry3::rotation(Vector3::z() * 0.3),
    };
    let scene = Scene {
        object: Some(object),
        props: vec![],
        background: Background::BlackFelt,
    };
    let intrinsics = Intrinsics::from_fov(WIDTH, HEIGHT, 2.0 * (0.5 / FOCAL_PER_WIDTH).atan());
    let camera = Camera::look_at(
        intrinsics,
        &Point3::new(0.45, -0.3, 0.35),
        &Point3::new(0.0, 0.0, 0.1),
        &Vector3::z(),
    );
    let lights = [PointLight {
        position: Point3::new(-0.3, -0.5, 0.8),
        intensity: [1.0; 3],
        radius: 0.01,
    }];
    let options = RenderOptions {
        shadows: true,
        samples_per_axis: 1,
    };
    assert!(
        camera
            .project(&Point3::new(0.0, 0.0, 0.1))
            .is_some_and(|p: Point2<f64>| p.x > 0.0)
    );
    let mut group = c.benchmark_group("render");
    group.sample_size(10);
    group.bench_function("shadowed frame 1024x768", |b| {
        b.iter(|| black_box(render(&scene, &camera, &lights, &options)))
    });
    group.finish();
}

criterion_group!(benches, rays_per_second, full_frame);
criterion_main!(benches);
