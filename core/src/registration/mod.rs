//! Registration of a photo to the mesh by its silhouette (seed chapter 5): segmentation,
//! a scan-line silhouette rasteriser, XOR and blurred-silhouette similarity, an annealing
//! downhill simplex, the automatic start over 48 orientations and the field-of-view search.

mod contour;
mod error;
mod pose_search;
mod raster;
mod silhouette;
mod similarity;
pub mod simplex;
pub mod simulated;

pub use error::RegistrationError;
pub use pose_search::{Registration, RegistrationOptions, Start, StartKind, register};
pub use raster::{Coverage, RasterScratch, SilhouetteMesh};
pub use silhouette::Silhouette;
pub use similarity::{Score, SimilarityScratch, Target};
pub use simplex::{SimplexOptions, SimplexResult, minimise};
