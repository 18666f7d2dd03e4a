//! The uncertainty planner (seed chapter 7): per-texel accumulated Hessians of the one-lobe
//! monochrome Lafortune model and the rank-aware uncertainty they give (`hessian.rs`), the
//! planning state that updates them from views and evaluates proposed ones (`state.rs`), and
//! the search, baselines and stopping rule (`search.rs`), and its pictures (`pictures.rs`).

pub mod hessian;
pub mod pictures;
pub mod search;
pub mod state;

pub use hessian::{LobeParams, TexelHessian, Uncertainty, uncertainty};
pub use search::{PlanRun, Planner, RunLimits, SearchOptions, StopReason, Workspace, plan_run};
pub use state::{PlanningState, ViewPose};

use crate::atlas::Atlas;
use crate::objects::BuiltinObject;

/// Each texel's one-lobe monochrome estimate from `object`'s truth (its green channel), for
/// planning against a simulated object before any fit exists.
pub fn truth_params(atlas: &Atlas, object: &BuiltinObject) -> Vec<LobeParams> {
    atlas
        .texels
        .iter()
        .map(|t| {
            let point = atlas.mesh.surface_point(t.triangle, t.barycentric);
            let green = &object.brdf.brdf_at(&point).channels[1];
            let lobe = green.lobes.first();
            LobeParams {
                rho_d: green.rho_d,
                cxy: lobe.map_or(0.0, |l| l.cxy),
                cz: lobe.map_or(0.0, |l| l.cz),
                n: lobe.map_or(1.0, |l| l.n),
            }
        })
        .collect()
}
