use lumitexel_core::camera::Camera;
use lumitexel_core::linear_image::LinearImage;
use lumitexel_core::objects;
use lumitexel_core::registration::simulated::{PoseErrors, ViewRange, silhouette_photo};
use lumitexel_core::registration::*;

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn pose_of(c: &Camera, g: &Point3<f64>) -> Isometry3<f64> {
    let r = c.world_to_camera.rotation;
    Isometry3::from_parts(
        Translation3::from(c.world_to_camera.translation.vector + r * g.coords),
        r,
    )
}

fn main() {
    let object = objects::builtin("figurine").unwrap();
    let mesh = SilhouetteMesh::new(&object.mesh);
    let range = ViewRange::standard();
    let mut rng = Pcg64::seed_from_u64(1);
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(6);
    for index in 0..n {
        let truth = range.random_camera(&mesh.centre_of_gravity, mesh.radius, &mut rng);
        let towards = (truth.position() - Point3::origin()).normalize();
        let side = Vector3::new(
            rng.random_range(-0.7..0.7),
            rng.random_range(-0.7..0.7),
            rng.random_range(0.2..0.9),
        );
        let lamp = Point3::from((towards + side).normalize() * rng.random_range(1.0..2.0));
        let photo = silhouette_photo(&object, &truth, &lamp, 0.01, &mut rng);
        // consume commanded rng
        let _ = (
            rng.random_range(-1.0..1.0f64),
            rng.random_range(-1.0..1.0f64),
            rng.random_range(-1.0..1.0f64),
        );
        let seg = Silhouette::segment(&photo).unwrap();
        let clean = silhouette_photo(&object, &truth, &lamp, 0.0, &mut rng.clone());
        let mut lit: Vec<f32> = clean
            .pixels
            .iter()
            .map(|p| p[1])
            .filter(|&v| v > 0.0)
            .collect();
        lit.sort_by(f32::total_cmp);
        let median = lit[lit.len() / 2];
        let mut hist = [0usize; 6];
        let mut scratch = RasterScratch::default();
        let mut cov = Coverage::default();
        mesh.rasterise(
            &pose_of(&truth, &mesh.centre_of_gravity),
            &truth.intrinsics,
            8,
            &mut scratch,
            &mut cov,
        );
        let (mut po, mut mo) = (0.0f64, 0.0f64);
        for (p, c) in seg.coverage.iter().zip(&cov.values) {
            po += f64::from((p - c).max(0.0));
            mo += f64::from((c - p).max(0.0));
        }
        let mut cov1 = Coverage::default();
        mesh.rasterise(
            &pose_of(&truth, &mesh.centre_of_gravity),
            &truth.intrinsics,
            1,
            &mut RasterScratch::default(),
            &mut cov1,
        );
        let zero_hits = cov1
            .values
            .iter()
            .zip(&clean.pixels)
            .filter(|(h, q)| **h > 0.5 && q[1] <= 0.0)
            .count();
        let dim_hits = cov1
            .values
            .iter()
            .zip(&clean.pixels)
            .filter(|(h, q)| **h > 0.5 && q[1] > 0.0 && q[1] < 0.03 * median)
            .count();
        let seg_vs_hit: (usize, usize) = (
            cov1.values
                .iter()
                .zip(&seg.coverage)
                .filter(|(h, p)| **h > 0.5 && **p < 0.5)
                .count(),
            cov1.values
                .iter()
                .zip(&seg.coverage)
                .filter(|(h, p)| **h < 0.5 && **p > 0.5)
                .count(),
        );
        println!(
            "point-sampled hits with zero radiance {zero_hits}, dim (<3%) {dim_hits}; hit-but-not-seg {}, seg-but-not-hit {}",
            seg_vs_hit.0, seg_vs_hit.1
        );
        for ((p, c), q) in seg.coverage.iter().zip(&cov.values).zip(&clean.pixels) {
            if *c > 0.5 && *p < 0.5 {
                let r = q[1] / median;
                let k = if r <= 0.0 {
                    0
                } else if r < 0.01 {
                    1
                } else if r < 0.03 {
                    2
                } else if r < 0.1 {
                    3
                } else if r < 0.3 {
                    4
                } else {
                    5
                };
                hist[k] += 1;
            }
        }
        println!(
            "eroded pixels by clean radiance/median [0, <1%, <3%, <10%, <30%, more]: {hist:?}"
        );
        let mut mask = LinearImage::new(truth.intrinsics.width, truth.intrinsics.height);
        for (px, c) in mask.pixels.iter_mut().zip(&cov.values) {
            *px = [*c; 3];
        }
        let ideal = Silhouette::from_mask(&mask).unwrap();
        let options = RegistrationOptions {
            seed: 1 + index as u64,
            ..RegistrationOptions::default()
        };
        let start = Start::Commanded(truth);
        let a = register(&mesh, &seg, &truth.intrinsics, &start, &options).unwrap();
        let b = register(&mesh, &ideal, &truth.intrinsics, &start, &options).unwrap();
        let ea = PoseErrors::between(&a.camera, &truth);
        let eb = PoseErrors::between(&b.camera, &truth);
        println!(
            "{index}: photo-only {po:.0} model-only {mo:.0} outline {} | seg: rot {:.3} tr {:.5} res {:.3} | ideal: rot {:.3} tr {:.5} res {:.3}",
            seg.outline_length(),
            ea.rotation_deg,
            ea.translation_rel,
            a.residual_px,
            eb.rotation_deg,
            eb.translation_rel,
            b.residual_px
        );
    }
}
