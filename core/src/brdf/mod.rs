//! Reflectance models and spatially varying BRDFs.

pub mod lafortune;
pub mod spatial;

pub use lafortune::{Lafortune, LafortuneChannel, Lobe};
pub use spatial::SpatialBrdf;
