//! Ray-casting throughput (primary closest-hit plus shadow rays) and a full shadowed frame.
//!
//! Both trace the built-in `figurine`, framed as in acquisition (about half the frame).

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rayon::prelude::*;

use lumitexel_core::camera::{Camera, Intrinsics};
use lumitexel_core::geometry::{Mesh, Ray, RayCaster};
use lumitexel_core::objects::{self, BuiltinObject};
use lumitexel_core::render::renderer::{RenderOptions, render};
use lumitexel_core::render::scene::{Background, PointLight, Scene, SceneObject};

const WIDTH: u32 = 1024;
const HEIGHT: u32 = 768;
/// Focal length in pixel widths: the object fills about half the frame, as in acquisition.
const FOCAL_PER_WIDTH: f64 = 2.2;

/// The built-in figurine (75k triangles, concave, self-shadowing) with its true materials.
fn figurine() -> BuiltinObject {
    objects::builtin("figurine").expect("the figurine is built in")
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
    let mesh = figurine().mesh;
    let caster = RayCaster::new(&mesh);
    let rays = camera_rays();
    let light = Point3::new(-0.3, -0.5, 0.8);
    let hits = rays
        .iter()
        .filter(|r| caster.closest_hit(r, f64::INFINITY).is_some())
        .count();
    eprintln!(
        "raycast: {} primary rays, {hits} hit the figurine and cast a shadow ray",
        rays.len()
    );
    let mut group = c.benchmark_group("raycast");
    group.throughput(Throughput::Elements((rays.len() + hits) as u64));
    group.bench_function("primary+shadow 1024x768", |b| {
        b.iter(|| black_box(cast_frame(&mesh, &caster, &rays, &light)))
    });
    group.finish();
}

fn full_frame(c: &mut Criterion) {
    let figurine = figurine();
    let object = SceneObject::new(
        Arc::new(figurine.mesh),
        figurine.brdf,
        Isometry3::rotation(Vector3::z() * 0.3),
    );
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
        intensity: [20.0; 3],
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
