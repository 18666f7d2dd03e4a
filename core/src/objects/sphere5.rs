//! `sphere5`: the seed's synthetic test (section 6.10), a sphere with five materials of the same
//! diffuse colour and modified-Phong lobes of different exponents.

use std::f64::consts::PI;
use std::sync::Arc;

use nalgebra::Point3;

use crate::brdf::Lafortune;
use crate::brdf::spatial::MaterialTable;
use crate::geometry::SurfacePoint;
use crate::objects::BuiltinObject;
use crate::objects::parametric::{Grid, MeshBuilder, Rect};

/// Radius of the sphere (m); it rests on z = 0 with its centre at z = RADIUS.
pub const RADIUS: f64 = 0.1;
/// The seed's diffuse colour, used as `rho_d` of every material.
pub const RHO_D: [f64; 3] = [0.15, 0.3, 0.1];
/// The seed's exponents, one per material.
pub const EXPONENTS: [f64; 5] = [36.2, 42.2, 48.2, 54.2, 60.2];
/// Latitude bands of equal area, from the bottom up.
pub const BANDS: usize = 5;
/// Longitude sectors, from azimuth −π.
pub const SECTORS: usize = 10;

const COLUMNS: usize = 160;
const ROWS: usize = 80;

/// Material of a point in object coordinates: the patches form a checker of `BANDS` equal-area
/// latitude bands by `SECTORS` longitude sectors, material (band + sector) mod 5, so every
/// material appears in every band and every 72° of azimuth.
pub fn material_of_position(p: &Point3<f64>) -> usize {
    let d = (p - Point3::new(0.0, 0.0, RADIUS))
        .try_normalize(1e-300)
        .unwrap_or_else(nalgebra::Vector3::z);
    let band = ((0.5 * (d.z + 1.0) * BANDS as f64) as usize).min(BANDS - 1);
    let azimuth = d.y.atan2(d.x);
    let sector = (((azimuth + PI) / (2.0 * PI) * SECTORS as f64) as usize).min(SECTORS - 1);
    (band + sector) % EXPONENTS.len()
}

/// The five materials: name `phong-N`, `rho_d` = (0.15, 0.3, 0.1), one modified Phong lobe.
pub fn materials() -> Vec<(String, Lafortune)> {
    EXPONENTS
        .iter()
        .map(|&n| {
            (
                format!("phong-{n:.1}"),
                Lafortune::grey_lobes(RHO_D, vec![Lafortune::phong_lobe(n)]),
            )
        })
        .collect()
}

pub fn build() -> BuiltinObject {
    let centre = Point3::new(0.0, 0.0, RADIUS);
    let grid = Grid::over_sphere(COLUMNS, ROWS, |d| centre + RADIUS * d);
    let mut builder = MeshBuilder::default();
    builder.add(&grid, &Rect::UNIT);
    let materials = materials();
    let brdf = MaterialTable::new(materials.clone(), |p: &SurfacePoint| {
        material_of_position(&p.position)
    });
    BuiltinObject {
        name: "sphere5",
        mesh: builder.finish(),
        brdf: Arc::new(brdf),
        materials,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::tests::{check_common, surface_point};

    #[test]
    fn sphere5_is_the_seed_sphere() {
        let object = build();
        check_common(&object, 20_000, 5);
        let b = crate::objects::tests::bounds(&object.mesh);
        assert!((b.max.z - 2.0 * RADIUS).abs() < 1e-6 && b.min.z.abs() < 1e-6);
        for p in &object.mesh.positions {
            assert!((p.cast::<f64>() - Point3::new(0.0, 0.0, RADIUS)).norm() - RADIUS < 1e-6);
        }
    }

    #[test]
    fn region_brdfs_are_the_seeds() {
        let object = build();
        for (k, (name, brdf)) in object.materials.iter().enumerate() {
            let n = EXPONENTS[k];
            let c = ((n + 2.0) / (2.0 * PI)).powf(1.0 / n);
            assert_eq!(name, &format!("phong-{n:.1}"));
            for (ch, rho_d) in brdf.channels.iter().zip([0.15, 0.3, 0.1]) {
                assert_eq!(ch.rho_d, rho_d);
                assert_eq!(ch.lobes.len(), 1);
                assert!((ch.lobes[0].cz - c).abs() < 1e-15 && (ch.lobes[0].cxy + c).abs() < 1e-15);
                assert_eq!(ch.lobes[0].n, n);
            }
        }
        assert_eq!(RHO_D, [0.15, 0.3, 0.1]);
        assert_eq!(EXPONENTS, [36.2, 42.2, 48.2, 54.2, 60.2]);
    }

    #[test]
    fn every_material_is_seen_in_every_band_and_quarter() {
        let object = build();
        // Count materials of triangle centres per latitude band and per azimuth quarter.
        let mut per_band = [[0usize; 5]; BANDS];
        let mut per_quarter = [[0usize; 5]; 4];
        for t in 0..object.mesh.triangles.len() as u32 {
            let point = surface_point(&object.mesh, t, [1.0 / 3.0, 1.0 / 3.0]);
            let m = object.brdf.material_at(&point);
            assert_eq!(object.brdf.brdf_at(&point), object.materials[m].1);
            let d = (point.position - Point3::new(0.0, 0.0, RADIUS)).normalize();
            let band = ((0.5 * (d.z + 1.0) * BANDS as f64) as usize).min(BANDS - 1);
            let quarter = (((d.y.atan2(d.x) + PI) / (0.5 * PI)) as usize).min(3);
            per_band[band][m] += 1;
            per_quarter[quarter][m] += 1;
        }
        for counts in per_band.iter().chain(&per_quarter) {
            assert!(counts.iter().all(|&c| c > 100), "{counts:?}");
        }
        // Constant within a patch: points around the middle of band 2, sector 5 all give material 2.
        for (dlat, dlon) in [(0.0, 0.0), (0.01, 0.0), (-0.01, 0.02), (0.02, -0.02)] {
            let (lat, lon) = (0.05f64 + dlat, 0.3f64 + dlon);
            let p = Point3::new(0.0, 0.0, RADIUS)
                + RADIUS
                    * nalgebra::Vector3::new(
                        lat.cos() * lon.cos(),
                        lat.cos() * lon.sin(),
                        lat.sin(),
                    );
            assert_eq!(material_of_position(&p), 2);
        }
    }
}
