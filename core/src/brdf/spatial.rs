//! Spatially varying BRDFs: what a surface point reflects, and its true normal.

use nalgebra::Vector3;

use crate::brdf::Lafortune;
use crate::geometry::SurfacePoint;

/// Ground-truth (or fitted) reflectance over a surface.
pub trait SpatialBrdf: Send + Sync {
    /// BRDF at the point.
    fn brdf_at(&self, point: &SurfacePoint) -> Lafortune;
    /// Unit normal the BRDF is evaluated against; may carry detail absent from the mesh.
    fn normal_at(&self, point: &SurfacePoint) -> Vector3<f64> {
        point.shading_normal
    }
    /// Index of the material the point belongs to, into `material_names`.
    fn material_at(&self, point: &SurfacePoint) -> usize;
    fn material_names(&self) -> Vec<String>;
}
