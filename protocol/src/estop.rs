//! The answer of the emergency stop.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Answer of `POST /api/v1/estop`: what stopped, and which devices failed to.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct EstopResponse {
    /// Ids of the axes stopped and the lamps switched off.
    pub stopped: Vec<String>,
    /// Devices that did not confirm; check them by hand.
    pub errors: Vec<DeviceFailure>,
}

/// A device command that failed, as reported in rig-wide answers.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct DeviceFailure {
    pub device: String,
    /// Stable code, as in error bodies (`timeout`, `disconnected`, ...).
    pub code: crate::ErrorCode,
    pub message: String,
}

/// Answer of `POST /api/v1/estop/reset`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct EstopResetResponse {
    /// Whether a latched stop was released (false when none was latched).
    pub released: bool,
}
