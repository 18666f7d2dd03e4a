//! The supertrait shared by every device.

use std::time::Duration;

use lumitexel_protocol::{Capabilities, DeviceKind};

use crate::{DeviceError, FaultInjection};

/// Identity of an opened device.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Id from the configuration, unique in a rig.
    pub id: String,
    pub kind: DeviceKind,
    /// Driver name (`sim`, `gphoto2`, ...).
    pub driver: String,
    /// Model or port as the device describes itself.
    pub model: String,
}

/// Common to all devices: who it is and what it can do.
pub trait Device: Send {
    fn info(&self) -> &DeviceInfo;
    fn capabilities(&self) -> Capabilities;
    /// Cheap liveness check; drivers that can, talk to the device.
    fn ping(&mut self) -> Result<(), DeviceError> {
        Ok(())
    }
    /// For devices a person operates (manual placement): how long a command may wait for
    /// their answer, so the daemon's own timeouts allow for it.
    fn operator_wait(&self) -> Option<Duration> {
        None
    }
    /// The device's fault injection, where it has one.
    fn as_fault_injection(&mut self) -> Option<&mut dyn FaultInjection> {
        None
    }
}
