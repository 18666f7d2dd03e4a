//! Lamps: on, off and intensity.

use lumitexel_protocol::LampStatus;

use crate::{Device, DeviceError};

/// A controllable light source.
pub trait Lamp: Device {
    /// Switch on or off at `intensity` (0..1 of full power); returns what the lamp reports.
    fn set(&mut self, on: bool, intensity: f64) -> Result<LampStatus, DeviceError>;
    fn status(&mut self) -> Result<LampStatus, DeviceError>;
}
