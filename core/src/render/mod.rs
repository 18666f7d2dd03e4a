//! The renderer: radiance per pixel of a scene under point lights, with hard shadows.

#[cfg(test)]
mod fixtures;
mod prop_shading;
pub mod props;
pub mod renderer;
pub mod scene;
mod shading;
mod trace;
