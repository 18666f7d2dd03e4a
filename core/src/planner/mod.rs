//! The uncertainty planner (seed chapter 7): per-texel accumulated Hessians of the one-lobe
//! monochrome Lafortune model and the rank-aware uncertainty they give (`hessian.rs`).

pub mod hessian;

pub use hessian::{LobeParams, TexelHessian, Uncertainty, uncertainty};
