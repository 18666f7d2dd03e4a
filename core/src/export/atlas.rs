//! Baking the ground truth into the UV atlas, one plane per map, at the surface point each texel
//! centre shows (rasterised by `crate::atlas`).

use rayon::prelude::*;

use crate::atlas::raster::{dilate_cells, rasterise};
use crate::brdf::Lafortune;
use crate::export::layout::{LobeParam, MapKind};
use crate::objects::BuiltinObject;

/// How far (texels) the maps are extended past the chart borders, against bleeding when filtered.
pub const DILATE_TEXELS: usize = 2;

/// The ground truth at one surface point, as the maps hold it.
struct Truth {
    brdf: Lafortune,
    normal: [f32; 3],
    material: f32,
}

impl Truth {
    fn value(&self, kind: MapKind) -> [f32; 3] {
        match kind {
            MapKind::RhoD => self.brdf.rho_d().map(|v| v as f32),
            MapKind::Lobe { lobe, param } => self.brdf.channels.each_ref().map(|c| {
                c.lobes.get(lobe).map_or(0.0, |l| match param {
                    LobeParam::Cxy => l.cxy as f32,
                    LobeParam::Cz => l.cz as f32,
                    LobeParam::N => l.n as f32,
                })
            }),
            MapKind::Normal => self.normal,
            MapKind::Material => [self.material; 3],
        }
    }
}

/// One `size`² plane per map in `maps`, row by row: the ground truth at every covered texel
/// (evaluated once per texel, rows in parallel), dilated past the charts, empty elsewhere.
pub(crate) fn bake(object: &BuiltinObject, size: u32, maps: &[MapKind]) -> Vec<Vec<[f32; 3]>> {
    let n = size as usize;
    let mut cover = rasterise(&object.mesh, size);
    dilate_cells(&mut cover, n, None, DILATE_TEXELS as u32);
    let mut planes: Vec<Vec<[f32; 3]>> = maps.iter().map(|k| vec![k.empty(); n * n]).collect();
    let mut rows: Vec<Vec<&mut [[f32; 3]]>> = (0..n).map(|_| Vec::new()).collect();
    for plane in &mut planes {
        for (row, chunk) in rows.iter_mut().zip(plane.chunks_mut(n)) {
            row.push(chunk);
        }
    }
    rows.into_par_iter()
        .zip(cover.par_chunks(n))
        .for_each(|(mut row, samples)| {
            for (x, sample) in samples.iter().enumerate() {
                let Some((triangle, barycentric)) = sample else {
                    continue;
                };
                let point = object.mesh.surface_point(*triangle, *barycentric);
                let normal = object.brdf.normal_at(&point);
                let truth = Truth {
                    brdf: object.brdf.brdf_at(&point),
                    normal: [normal.x, normal.y, normal.z].map(|v| v as f32),
                    material: object.brdf.material_at(&point) as f32,
                };
                for (plane_row, kind) in row.iter_mut().zip(maps) {
                    plane_row[x] = truth.value(*kind);
                }
            }
        });
    planes
}

#[cfg(test)]
mod tests {
    use nalgebra::Point2;

    use super::*;
    use crate::atlas::raster::uv_to_texel;
    use crate::export::layout::NO_MATERIAL;
    use crate::objects::builtin;

    #[test]
    fn rasterised_atlas_covers_the_charts() {
        // sphere5's one chart is the whole square: every texel centre is on the surface, but for
        // the half of each pole quad whose triangle collapsed to a point.
        let sphere = builtin("sphere5").expect("sphere5");
        let cover = rasterise(&sphere.mesh, 64);
        let pole_row = 1.0 / 80.0;
        for (k, sample) in cover.iter().enumerate() {
            let v = 1.0 - ((k / 64) as f64 + 0.5) / 64.0;
            if v > pole_row && v < 1.0 - pole_row {
                assert!(sample.is_some(), "texel {k} (v = {v}) is not covered");
            }
        }
        // The tile's six charts cover part of the atlas, the gutters stay empty.
        let tile = builtin("tile").expect("tile");
        let cover = rasterise(&tile.mesh, 200);
        let covered = cover.iter().filter(|c| c.is_some()).count() as f64 / cover.len() as f64;
        assert!((0.2..0.95).contains(&covered), "covered {covered}");
        for (k, sample) in cover.iter().enumerate() {
            if let Some((t, [b1, b2])) = *sample {
                let tri = tile.mesh.triangles[t as usize]
                    .map(|i| uv_to_texel(&tile.mesh.uvs[i as usize], 200));
                let q = tri[0] + b1 * (tri[1] - tri[0]) + b2 * (tri[2] - tri[0]);
                assert!((q - Point2::new((k % 200) as f64, (k / 200) as f64)).norm() < 1e-6);
            }
        }
    }

    #[test]
    fn baked_planes_hold_the_truth_and_are_empty_far_from_the_charts() {
        let tile = builtin("tile").expect("tile");
        let size = 96;
        let maps = MapKind::all(1);
        let planes = bake(&tile, size, &maps);
        assert_eq!(planes.len(), maps.len());
        let mut cover = rasterise(&tile.mesh, size);
        let covered: Vec<bool> = cover.iter().map(Option::is_some).collect();
        dilate_cells(&mut cover, size as usize, None, DILATE_TEXELS as u32);
        let material = maps.iter().position(|k| *k == MapKind::Material).unwrap();
        let cz = maps
            .iter()
            .position(|k| {
                *k == MapKind::Lobe {
                    lobe: 0,
                    param: LobeParam::Cz,
                }
            })
            .unwrap();
        let (mut empty, mut dilated) = (0, 0);
        for (k, sample) in cover.iter().enumerate() {
            match sample {
                None => {
                    empty += 1;
                    assert_eq!(planes[material][k], [NO_MATERIAL; 3]);
                    assert_eq!(planes[cz][k], [0.0; 3]);
                }
                Some((t, b)) => {
                    dilated += usize::from(!covered[k]);
                    let point = tile.mesh.surface_point(*t, *b);
                    let truth = tile.brdf.brdf_at(&point);
                    for (stored, channel) in planes[cz][k].iter().zip(&truth.channels) {
                        assert!((stored - channel.lobes[0].cz as f32).abs() < 1e-6);
                    }
                    assert_eq!(planes[material][k][0], tile.brdf.material_at(&point) as f32);
                }
            }
        }
        assert!(empty > 0 && dilated > 0, "{empty} empty, {dilated} dilated");
    }
}
