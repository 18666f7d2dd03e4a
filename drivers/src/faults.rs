//! Fault injection, an optional ability of simulated devices and protocol emulators.

use lumitexel_protocol::FaultRequest;

use crate::DeviceError;

/// A device whose failures can be switched on for tests.
pub trait FaultInjection {
    fn inject(&mut self, fault: &FaultRequest) -> Result<(), DeviceError>;
    /// Remove every pending fault (and reconnect a disconnected device).
    fn clear_faults(&mut self);
}
