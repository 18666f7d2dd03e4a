//! Rotary and linear axes: start a move and poll, so stop and e-stop get through between polls.

use lumitexel_protocol::{AxisCapabilities, AxisStatus, Capabilities};

use crate::{Device, DeviceError};

/// A motorised (or manually placed) axis. Positions are radians or metres.
pub trait Axis: Device {
    /// Start moving towards `target`; returns at once. Out-of-range targets fail and move nothing.
    fn start_move(&mut self, target: f64) -> Result<(), DeviceError>;
    /// Measured position and whether the axis still moves; commanded is not physical.
    fn status(&mut self) -> Result<AxisStatus, DeviceError>;
    /// Decelerate and stop where the axis is.
    fn stop(&mut self) -> Result<(), DeviceError>;
    /// Start homing; poll `status` until `homed` and not `moving`.
    fn home(&mut self) -> Result<(), DeviceError>;
    /// Travel and speed limits.
    fn limits(&self) -> AxisCapabilities;
    /// Set the cruise speed (units/s); returns the speed actually set.
    fn set_speed(&mut self, speed: f64) -> Result<f64, DeviceError>;
}

/// Reject targets outside the axis's travel, naming the device and the limits.
pub fn check_target(
    device: &str,
    limits: &AxisCapabilities,
    target: f64,
) -> Result<(), DeviceError> {
    if !target.is_finite() || target < limits.min || target > limits.max {
        return Err(DeviceError::out_of_range(
            device,
            format!(
                "target {target} outside travel [{}, {}]",
                limits.min, limits.max
            ),
        ));
    }
    Ok(())
}

/// Capabilities of an axis wrapped for the API.
pub fn axis_capabilities(axis: &dyn Axis) -> Capabilities {
    Capabilities::Axis(axis.limits())
}
