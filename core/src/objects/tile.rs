//! `tile`: a flat square tile whose pattern differs from the background only in the specular
//! lobe, like the bathroom tile of the seed's Fig. 6.15.

use std::sync::Arc;

use nalgebra::Point3;

use crate::brdf::spatial::MaterialTable;
use crate::brdf::{Lafortune, Lobe};
use crate::geometry::SurfacePoint;
use crate::objects::BuiltinObject;
use crate::objects::parametric::{Grid, MeshBuilder, pack_charts};

/// Side of the square tile (m).
pub const SIDE: f64 = 0.2;
/// Thickness (m): the top face is at z = THICKNESS.
pub const THICKNESS: f64 = 0.01;
/// Diffuse value shared by both materials.
pub const RHO_D: [f64; 3] = [0.17, 0.15, 0.12];
/// Inner and outer radius of the ring of the pattern (m).
pub const RING: (f64, f64) = (0.045, 0.07);

/// Whether (x, y) of the top face lies in the pattern: a ring around the centre and an "L"
/// inside it (which makes the tile's orientation visible in highlights).
pub fn in_pattern(x: f64, y: f64) -> bool {
    let r = x.hypot(y);
    let ring = (RING.0..=RING.1).contains(&r);
    let stem = (-0.02..=-0.01).contains(&x) && (-0.025..=0.025).contains(&y);
    let foot = (-0.02..=0.02).contains(&x) && (-0.025..=-0.015).contains(&y);
    ring || stem || foot
}

/// Background (0): a broad weak lobe (N = 6, specular albedo about 0.3); pattern (1): a narrow
/// strong one (N = 120, about 0.8); the same `rho_d`.
pub fn materials() -> Vec<(String, Lafortune)> {
    let background = Lobe::mirror_peak(6.0, 0.3 * 8.0 / (2.0 * std::f64::consts::PI));
    let pattern = Lobe::mirror_peak(120.0, 0.8 * 122.0 / (2.0 * std::f64::consts::PI));
    vec![
        (
            "background-broad".to_string(),
            Lafortune::grey_lobes(RHO_D, vec![background]),
        ),
        (
            "pattern-narrow".to_string(),
            Lafortune::grey_lobes(RHO_D, vec![pattern]),
        ),
    ]
}

fn material_of_position(p: &Point3<f64>) -> usize {
    usize::from(p.z > 0.5 * THICKNESS && in_pattern(p.x, p.y))
}

pub fn build() -> BuiltinObject {
    let (h, t) = (0.5 * SIDE, THICKNESS);
    let lerp = |a: f64, b: f64, s: f64| a + (b - a) * s;
    // Six faces, each with ∂s × ∂t pointing outwards.
    let faces = [
        Grid::new(64, 64, |s, u| {
            Point3::new(lerp(-h, h, s), lerp(-h, h, u), t)
        }),
        Grid::new(16, 16, |s, u| {
            Point3::new(lerp(-h, h, u), lerp(-h, h, s), 0.0)
        }),
        Grid::new(64, 2, |s, u| {
            Point3::new(h, lerp(-h, h, s), lerp(0.0, t, u))
        }),
        Grid::new(2, 64, |s, u| {
            Point3::new(-h, lerp(-h, h, u), lerp(0.0, t, s))
        }),
        Grid::new(2, 64, |s, u| {
            Point3::new(lerp(-h, h, u), h, lerp(0.0, t, s))
        }),
        Grid::new(64, 2, |s, u| {
            Point3::new(lerp(-h, h, s), -h, lerp(0.0, t, u))
        }),
    ];
    let charts = pack_charts(&faces.iter().map(Grid::extent).collect::<Vec<_>>(), 0.01);
    let mut builder = MeshBuilder::default();
    for (face, chart) in faces.iter().zip(&charts) {
        builder.add(face, chart);
    }
    let materials = materials();
    let brdf = MaterialTable::new(materials.clone(), |p: &SurfacePoint| {
        material_of_position(&p.position)
    });
    BuiltinObject {
        name: "tile",
        mesh: builder.finish(),
        brdf: Arc::new(brdf),
        materials,
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::objects::tests::{bounds, check_common, surface_point};

    #[test]
    fn tile_is_a_flat_box_with_top_upwards() {
        let object = build();
        check_common(&object, 8_000, 2);
        let b = bounds(&object.mesh);
        assert!((b.size() - Vector3::new(SIDE, SIDE, THICKNESS)).norm() < 1e-6);
        let top = surface_point(&object.mesh, 0, [0.3, 0.3]);
        assert!((top.position.z - THICKNESS).abs() < 1e-6 && top.geometric_normal.z > 0.999999);
        assert!((top.shading_normal - Vector3::z()).norm() < 1e-6);
    }

    #[test]
    fn pattern_differs_only_in_the_specular_lobe() {
        let m = materials();
        assert_eq!(m[0].1.rho_d(), m[1].1.rho_d());
        let (broad, narrow) = (m[0].1.channels[1].lobes[0], m[1].1.channels[1].lobes[0]);
        assert!(narrow.n > 10.0 * broad.n);
        // Near the mirror direction the pattern is brighter, away from it the background.
        let l = Vector3::new(0.5, 0.0, 0.75f64.sqrt());
        let mirror = Vector3::new(-0.5, 0.0, 0.75f64.sqrt());
        let off = Vector3::new(-0.2, 0.3, 0.86).normalize();
        assert!(m[1].1.eval(&l, &mirror)[1] > 5.0 * m[0].1.eval(&l, &mirror)[1]);
        assert!(m[0].1.eval(&l, &off)[1] > 2.0 * m[1].1.eval(&l, &off)[1]);
        assert!(m[0].1.eval(&l, &mirror)[1] < 1.0, "background lobe is weak");
    }

    #[test]
    fn material_follows_the_pattern_on_the_top_face_only() {
        let object = build();
        let mut counts = [0usize; 2];
        for t in 0..object.mesh.triangles.len() as u32 {
            let p = surface_point(&object.mesh, t, [1.0 / 3.0, 1.0 / 3.0]);
            let m = object.brdf.material_at(&p);
            counts[m] += 1;
            assert_eq!(
                m == 1,
                p.position.z > 0.5 * THICKNESS && in_pattern(p.position.x, p.position.y)
            );
            assert_eq!(object.brdf.brdf_at(&p), object.materials[m].1);
        }
        assert!(counts[0] > 1000 && counts[1] > 500, "{counts:?}");
        assert!(
            in_pattern(0.0, 0.06)
                && in_pattern(-0.015, 0.0)
                && !in_pattern(0.0, 0.0)
                && !in_pattern(0.09, 0.09)
        );
        assert!(
            !in_pattern(0.015, 0.0),
            "the L is not mirror symmetric about x = 0"
        );
    }
}
