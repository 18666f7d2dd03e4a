//! Test fixtures: an atlas over sphere5's own texture coordinates and the model that holds its
//! ground truth, one cluster per true material.

use crate::atlas::raster::rasterise;
use crate::atlas::{Atlas, AtlasTexel, EMPTY};
use crate::brdf::Lafortune;
use crate::material::{ClusterBasis, MaterialModel};
use crate::objects::{BuiltinObject, builtin};

/// sphere5's atlas of side `size`: every rasterised texel centre, row by row.
pub fn sphere5_atlas(size: u32) -> (BuiltinObject, Atlas) {
    let object = builtin("sphere5").expect("sphere5");
    let mut texels = Vec::new();
    let mut index = vec![EMPTY; (size * size) as usize];
    for (cell, sample) in rasterise(&object.mesh, size).into_iter().enumerate() {
        let Some((triangle, barycentric)) = sample else {
            continue;
        };
        let point = object.mesh.surface_point(triangle, barycentric);
        index[cell] = texels.len() as u32;
        texels.push(AtlasTexel {
            x: cell as u32 % size,
            y: cell as u32 / size,
            triangle,
            barycentric,
            position: point.position,
            normal: point.shading_normal,
        });
    }
    let atlas = Atlas {
        size,
        mesh: object.mesh.clone(),
        texels,
        index,
        texel_size: None,
        chart_of: Vec::new(),
    };
    (object, atlas)
}

/// The true model of sphere5: cluster k is material k with basis `[truth, extra Lambertian
/// BRDFs…]` (`basis` BRDFs in all), weight 1 on the truth, the true normals, and made-up
/// uncertainty (every seventh texel unmeasured).
pub fn sphere5_model(size: u32, basis: usize) -> (BuiltinObject, Atlas, MaterialModel) {
    let (object, atlas) = sphere5_atlas(size);
    let clusters = object
        .materials
        .iter()
        .map(|(name, brdf)| ClusterBasis {
            name: name.clone(),
            basis: std::iter::once(brdf.clone())
                .chain((1..basis).map(|k| Lafortune::lambertian([0.1 * k as f64; 3])))
                .collect(),
        })
        .collect();
    let mut model = MaterialModel {
        atlas_size: size,
        clusters,
        max_basis: basis,
        cells: Vec::new(),
        cluster: Vec::new(),
        weights: Vec::new(),
        normals: Vec::new(),
        samples: Vec::new(),
        covariance_rank: Vec::new(),
        log_covariance_norm: Vec::new(),
    };
    for (k, texel) in atlas.texels.iter().enumerate() {
        let point = object.mesh.surface_point(texel.triangle, texel.barycentric);
        let measured = k % 7 != 0;
        model.cells.push([texel.x, texel.y]);
        model.cluster.push(object.brdf.material_at(&point) as u32);
        model
            .weights
            .extend((0..basis).map(|b| if b == 0 { 1.0 } else { 0.0 }));
        model
            .normals
            .push(object.brdf.normal_at(&point).cast::<f32>());
        model
            .samples
            .push(if measured { (k % 50) as u32 + 1 } else { 0 });
        model
            .covariance_rank
            .push(if measured { (k % 4) as u8 } else { 0 });
        model.log_covariance_norm.push(if measured {
            -3.0 + (k % 100) as f32 * 0.01
        } else {
            f32::INFINITY
        });
    }
    (object, atlas, model)
}
