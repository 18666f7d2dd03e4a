//! The uncertainty planner (seed chapter 7): per-texel accumulated Hessians of the one-lobe
//! monochrome Lafortune model and the rank-aware uncertainty they give (`hessian.rs`), the
//! planning state that updates them from views and evaluates proposed ones (`state.rs`), and
//! the search, baselines and stopping rule (`search.rs`), and its pictures (`pictures.rs`).

pub mod hessian;
pub mod pictures;
pub mod search;
pub mod state;

pub use hessian::{LobeParams, TexelHessian, Uncertainty, uncertainty};
pub use search::{
    LampBar, PlanRun, Planner, RunLimits, SearchOptions, StopReason, Workspace, plan_run,
};
pub use state::{PlanningState, ViewPose};

use crate::atlas::Atlas;
use crate::brdf::LafortuneChannel;
use crate::material::MaterialModel;
use crate::objects::BuiltinObject;

/// A channel's first lobe as the planner's monochrome model.
fn lobe_params(channel: &LafortuneChannel) -> LobeParams {
    let lobe = channel.lobes.first();
    LobeParams {
        rho_d: channel.rho_d,
        cxy: lobe.map_or(0.0, |l| l.cxy),
        cz: lobe.map_or(0.0, |l| l.cz),
        n: lobe.map_or(1.0, |l| l.n),
    }
}

/// Each texel's one-lobe monochrome estimate from `object`'s truth (its green channel), for
/// planning against a simulated object before any fit exists.
pub fn truth_params(atlas: &Atlas, object: &BuiltinObject) -> Vec<LobeParams> {
    atlas
        .texels
        .iter()
        .map(|t| {
            let point = atlas.mesh.surface_point(t.triangle, t.barycentric);
            lobe_params(&object.brdf.brdf_at(&point).channels[1])
        })
        .collect()
}

/// Each planning texel's estimate from the current material model (on the fine atlas `fine`):
/// the green channel of the cluster BRDF of the nearest model texel facing the same way, or
/// `fallback` where none is near (section 7.6: the Hessians are evaluated at the current
/// per-cluster estimate).
pub fn model_params(
    planning: &Atlas,
    fine: &Atlas,
    model: &MaterialModel,
    fallback: LobeParams,
) -> Vec<LobeParams> {
    let grid = state::TexelGrid::new(fine);
    planning
        .texels
        .iter()
        .map(|t| {
            grid.nearest(fine, &t.position, &t.normal)
                .and_then(|f| model.clusters.get(model.cluster[f] as usize))
                .and_then(|c| c.basis.first())
                .map_or(fallback, |brdf| lobe_params(&brdf.channels[1]))
        })
        .collect()
}
