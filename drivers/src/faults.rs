//! Fault injection, an optional ability of simulated devices and protocol emulators.

use std::sync::Arc;

use lumitexel_protocol::FaultRequest;

use crate::DeviceError;

/// A device whose failures can be switched on for tests.
pub trait FaultInjection {
    fn inject(&mut self, fault: &FaultRequest) -> Result<(), DeviceError>;
    /// Remove every pending fault (and reconnect a disconnected device).
    fn clear_faults(&mut self);
    /// A handle that clears faults from any thread, even while the device's own thread is held
    /// by a stall; devices that have one return it.
    fn fault_clearer(&self) -> Option<Arc<dyn FaultClearer>> {
        None
    }
}

/// Clears a device's injected faults without going through the device.
pub trait FaultClearer: Send + Sync {
    fn clear_faults(&self);
}
