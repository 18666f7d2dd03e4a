//! `report.json`: the figures of a reconstruction under DESIGN.md's keys, and for simulated
//! objects the errors against the truth.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::reconstruct::pipeline::StageRms;

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub object: String,
    /// Views used in the fit.
    pub views: usize,
    pub timings_s: BTreeMap<String, f64>,
    pub rms: StageRms,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heldout: Option<Heldout>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<Truth>,
    pub atlas_size: u32,
    pub lumitexels: usize,
    pub samples: usize,
    pub samples_per_lumitexel: f64,
    pub clusters: Vec<ClusterReport>,
    /// χ² per sample and channel of the clustering subset after each split.
    pub chi2_history: Vec<f64>,
    /// Lumitexels whose own samples could not choose between clusters; they took the cluster
    /// of the nearest decisive texel of their chart.
    pub ambiguous_lumitexels: usize,
}

/// Views left out of the fit: the model relit through their cameras under their lamps against
/// their noise-free renderings, over the object's pixels: √(Σ(relit − truth)² / Σ truth²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Heldout {
    pub views: usize,
    pub relative_rms: f64,
    /// Object pixels compared, over all held-out views.
    pub pixels: usize,
    /// Simulated objects only: the same figure for the truth itself sampled at the atlas's
    /// texels (true BRDF and true normal per texel) and relit the same way: the floor any model
    /// at this atlas resolution reaches, set by surface detail finer than a texel.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub atlas_floor_relative_rms: Option<f64>,
}

/// Errors against the simulated object's ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Truth {
    /// The seed's figure (section 6.10): |ρ_d − ρ_d,true| / ρ_d,true of each cluster's BRDF
    /// against its majority true material, median over clusters and channels.
    pub kd_rel_error_median: f64,
    /// |N − N_true| / N_true of each cluster's green first lobe against its majority material's.
    pub exponent_rel_error_median: f64,
    /// Per measured texel: k_d = Σ t_k ρ_d,k of its weighted basis against its true k_d.
    pub texel_kd_rel_error_median: f64,
    /// Per measured texel: its cluster's green lobe exponent against its true one, over texels
    /// whose true lobe reaches at least a tenth of the diffuse value in the mirror direction.
    pub texel_exponent_rel_error_median: f64,
    /// Angle of the model's normal from the true one, over texels with at least 4 samples.
    pub normal_error_deg_median: f64,
    pub normal_error_texels: usize,
    /// The same for the mesh's interpolated normal, what the fit started from.
    pub mesh_normal_error_deg_median: f64,
    /// Clusters whose decisive texels are at least 95 % of one true material, a different one each.
    pub pure_clusters: usize,
    pub true_materials: usize,
    /// Angle between the registered and the true camera rotation, 95th percentile over views.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotation_error_deg_p95: Option<f64>,
    /// |t − t_true| / |t_true| of the registered camera, 95th percentile over views.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub translation_error_rel_p95: Option<f64>,
    /// Distance of the light position used from the true one over the true lamp distance from
    /// the object's centre, 95th percentile over views.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub light_position_error_rel_p95: Option<f64>,
}

/// One cluster's fitted BRDF with its standard deviations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClusterReport {
    pub lumitexels: usize,
    pub rho_d: [f64; 3],
    pub rho_d_sigma: [f64; 3],
    pub exponent: [f64; 3],
    pub exponent_sigma: [f64; 3],
    /// For simulated objects: the true material most of its texels belong to, and that share.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub true_material: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub purity: Option<f64>,
}
