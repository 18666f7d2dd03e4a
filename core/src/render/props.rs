//! Calibration objects placed beside the object: mirror spheres, a checkerboard, a gray card.

use nalgebra::{Isometry3, Point3, Vector3};

/// An analytic calibration object in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prop {
    /// A perfect mirror sphere reflecting `reflectance` of the incoming radiance.
    MirrorSphere { centre: Point3<f64>, radius: f64, reflectance: f64 },
    /// A planar checkerboard of `columns`×`rows` squares in the board's x-y plane from its origin;
    /// squares alternate between Lambertian `dark` and `light` albedo.
    Checkerboard { board_to_world: Isometry3<f64>, columns: u32, rows: u32, square: f64, dark: f64, light: f64 },
    /// A Lambertian card of `albedo` (0.18 for a standard gray card), centred at the board origin.
    GrayCard { card_to_world: Isometry3<f64>, width: f64, height: f64, albedo: f64 },
}

impl Prop {
    /// The seed's bar of six mirror spheres (section 6.3): centres from `start` along `direction`.
    pub fn mirror_sphere_bar(start: &Point3<f64>, direction: &Vector3<f64>, spacing: f64, radius: f64) -> Vec<Prop> {
        let _ = (start, direction, spacing, radius);
        todo!()
    }
}
