//! The renderer: radiance per pixel of a scene under point lights, with hard shadows.

pub mod props;
pub mod renderer;
pub mod scene;
