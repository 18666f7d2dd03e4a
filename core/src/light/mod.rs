//! Light-source calibration from the bar of six mirror spheres (seed section 6.3): a ring-flash
//! image gives the spheres' centres, a lamp image the reflected rays that meet at the lamp.

pub mod bar;
pub mod calibrate;
pub mod highlights;
pub mod lamp;
pub mod mirror;
pub mod psf;
pub mod shadowing;
pub mod simulated;
mod solve;

pub use bar::{BarFit, triangulate_bar};
pub use calibrate::{
    CalibrationOptions, FoundBar, LightCalibration, calibrate, calibrate_lamp, find_bar,
};
pub use highlights::{
    Disc, Highlight, PixelRect, bar_highlights, highlight_per_disc, highlights_in_discs,
};
pub use lamp::{LampFit, MIN_LAMP_SPHERES, locate_lamp, locate_lamp_from};
pub use shadowing::BarPlace;

/// Spheres on the bar.
pub const BAR_SPHERES: usize = 6;

/// The bar as manufactured: distance between neighbouring centres and the spheres' radius, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarSpec {
    pub spacing: f64,
    pub radius: f64,
}

/// Which of the two images an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shot {
    /// The spheres lit by the ring flash on the camera.
    Flash,
    /// The spheres lit by the lamp being calibrated.
    Lamp,
}

impl std::fmt::Display for Shot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Shot::Flash => "flash image",
            Shot::Lamp => "lamp image",
        })
    }
}

/// Why the light could not be calibrated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LightError {
    #[error("bar {field} {value} m must be positive and finite")]
    InvalidBar { field: &'static str, value: f64 },
    #[error("bar spacing {spacing} m must exceed the sphere diameter {diameter} m")]
    OverlappingSpheres { spacing: f64, diameter: f64 },
    #[error(
        "{shot} is {width}×{height}, the intrinsics are for {expected_width}×{expected_height}"
    )]
    ImageSize {
        shot: Shot,
        width: u32,
        height: u32,
        expected_width: u32,
        expected_height: u32,
    },
    #[error(
        "{shot}: found {found} highlights, the bar has 6; check that every sphere is in view and lit"
    )]
    TooFewHighlights { shot: Shot, found: usize },
    #[error(
        "{shot}: {found} highlights of similar strength, the bar has 6; give the region the bar is in"
    )]
    AmbiguousHighlights { shot: Shot, found: usize },
    #[error(
        "{shot}: the six highlights are not on a line (one is {deviation_px:.1} px off it, {gap_px:.1} px between spheres); give the region the bar is in"
    )]
    NotCollinear {
        shot: Shot,
        deviation_px: f64,
        gap_px: f64,
    },
    #[error("{shot}: no highlight on sphere {sphere}; is the lamp on and in front of the bar?")]
    MissingHighlight { shot: Shot, sphere: usize },
    #[error("{shot}: {found} highlights on sphere {sphere}; shield other lights")]
    AmbiguousHighlight {
        shot: Shot,
        sphere: usize,
        found: usize,
    },
    #[error("{shot}: the highlight of sphere {sphere} at ({u:.1}, {v:.1}) is off the sphere")]
    OffSphere {
        shot: Shot,
        sphere: usize,
        u: f64,
        v: f64,
    },
    #[error("cannot solve for the {what}: {reason}")]
    Degenerate {
        what: &'static str,
        reason: &'static str,
    },
}

impl BarSpec {
    /// Check that spacing and radius are positive and the spheres do not overlap.
    pub fn validate(&self) -> Result<(), LightError> {
        for (field, value) in [("spacing", self.spacing), ("radius", self.radius)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(LightError::InvalidBar { field, value });
            }
        }
        if self.spacing <= 2.0 * self.radius {
            return Err(LightError::OverlappingSpheres {
                spacing: self.spacing,
                diameter: 2.0 * self.radius,
            });
        }
        Ok(())
    }
}
