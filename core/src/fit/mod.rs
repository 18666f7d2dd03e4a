//! Fitting reflectance to measurements: the one-lobe Lafortune model by Levenberg–Marquardt with
//! its covariance (seed section 6.5), and non-negative least squares for basis weights (6.7).

pub mod lafortune_fit;
pub mod nnls;

pub use lafortune_fit::{BrdfFit, ChannelFit, FitSample, fit_brdf, sample_chi2};
pub use nnls::{Nnls, nnls};
