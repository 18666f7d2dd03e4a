//! Built-in objects with known spatially varying BRDFs: `sphere5`, `figurine`, `tile`.

use std::sync::Arc;

use crate::brdf::{Lafortune, SpatialBrdf};
use crate::geometry::Mesh;

/// Names accepted by `builtin`.
pub const BUILTIN_NAMES: [&str; 3] = ["sphere5", "figurine", "tile"];

/// A built-in object: mesh in metres (z up, resting on z = 0, centred on the z axis) and its
/// ground-truth reflectance.
#[derive(Clone)]
pub struct BuiltinObject {
    pub name: &'static str,
    pub mesh: Mesh,
    pub brdf: Arc<dyn SpatialBrdf>,
    /// The base BRDF of each material, by material index.
    pub materials: Vec<(String, Lafortune)>,
}

/// The built-in object of that name, or None.
pub fn builtin(name: &str) -> Option<BuiltinObject> {
    let _ = name;
    todo!()
}
