//! The reconstructed material model (seed sections 6.6–6.9): per-cluster basis BRDFs, per-texel
//! cluster index, non-negative weights over that cluster's basis, normal and uncertainty.

mod files;
#[cfg(test)]
pub(crate) mod fixtures;
mod gltf;
mod relight;

use nalgebra::Vector3;

use crate::brdf::Lafortune;

pub use files::{MODEL_JSON, StoredModel, read_model, write_model};
pub use gltf::write_gltf;
pub use relight::relight;

/// Why a model folder or export could not be written or read; names the file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error(
        "{dir}: no {MODEL_JSON}, so the model folder is incomplete (its writing stopped); write the model again"
    )]
    Incomplete { dir: String },
    #[error("model does not fit its atlas: {message}")]
    Mismatch { message: String },
}

impl ModelError {
    pub(crate) fn file(path: &std::path::Path, message: impl std::fmt::Display) -> Self {
        ModelError::File {
            path: path.display().to_string(),
            message: message.to_string(),
        }
    }
}

/// One cluster: its fitted BRDF first, then the rest of its basis (seed section 6.7.1).
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterBasis {
    pub name: String,
    /// `basis[0]` is the BRDF fitted to the cluster; every basis BRDF has one lobe per channel.
    pub basis: Vec<Lafortune>,
}

/// Per-texel data of the model, parallel to the atlas's `texels`.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialModel {
    /// Atlas side in texels.
    pub atlas_size: u32,
    pub clusters: Vec<ClusterBasis>,
    /// Most basis BRDFs of any cluster: the stride of `weights`.
    pub max_basis: usize,
    /// Per texel: cell (x, y) in the atlas.
    pub cells: Vec<[u32; 2]>,
    /// Per texel: cluster index.
    pub cluster: Vec<u32>,
    /// Per texel: `max_basis` non-negative weights over its cluster's basis (unused ones 0).
    pub weights: Vec<f32>,
    /// Per texel: unit normal in object coordinates (the fitted one where the normal fit ran).
    pub normals: Vec<Vector3<f32>>,
    /// Per texel: reflectance samples the fit used (0: never measured, the cluster's BRDF only).
    pub samples: Vec<u32>,
    /// Per texel: rank of the weights' covariance (0 where unmeasured).
    pub covariance_rank: Vec<u8>,
    /// Per texel: log10 of the Frobenius norm of the weights' covariance (+inf where unmeasured).
    pub log_covariance_norm: Vec<f32>,
}

impl MaterialModel {
    pub fn texel_count(&self) -> usize {
        self.cluster.len()
    }

    /// The texel's weights over its cluster's basis.
    pub fn texel_weights(&self, texel: usize) -> &[f32] {
        &self.weights[texel * self.max_basis..(texel + 1) * self.max_basis]
    }

    /// RGB BRDF value `Σ_k t_k f_k(l, v)` of texel `texel` for unit object-frame directions
    /// towards light and viewer about the texel's normal; zero below the surface.
    pub fn eval(
        &self,
        texel: usize,
        to_light: &Vector3<f64>,
        to_viewer: &Vector3<f64>,
    ) -> [f64; 3] {
        self.eval_about(
            texel,
            to_light,
            to_viewer,
            &self.normals[texel].cast::<f64>(),
        )
    }

    /// π·Σ_k t_k ρ_d,k per channel: the texel's diffuse albedo (its colour under uniform light).
    pub fn diffuse_albedo(&self, texel: usize) -> [f32; 3] {
        let basis = &self.clusters[self.cluster[texel] as usize].basis;
        let mut albedo = [0.0; 3];
        for (brdf, &t) in basis.iter().zip(self.texel_weights(texel)) {
            let rho_d = brdf.rho_d();
            (0..3).for_each(|c| albedo[c] += std::f64::consts::PI * f64::from(t) * rho_d[c]);
        }
        albedo.map(|a| a as f32)
    }

    /// As [`Self::eval`], about another unit `normal` (a blend of neighbouring texels').
    pub fn eval_about(
        &self,
        texel: usize,
        to_light: &Vector3<f64>,
        to_viewer: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> [f64; 3] {
        let basis = &self.clusters[self.cluster[texel] as usize].basis;
        let mut sum = [0.0; 3];
        for (brdf, &t) in basis.iter().zip(self.texel_weights(texel)) {
            if t == 0.0 {
                continue;
            }
            let f = brdf.eval_world(to_light, to_viewer, normal);
            (0..3).for_each(|c| sum[c] += f64::from(t) * f[c]);
        }
        sum
    }
}
