//! A person asked to do something the rig cannot, and their answer.

use std::time::Duration;

use crate::DeviceError;

/// What the operator is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorRequest {
    /// Prompt id, unique per session.
    pub id: String,
    /// Sentence for the person, units named (`put the lamp at azimuth 40°`).
    pub message: String,
    /// Device the prompt stands in for, where one does.
    pub device: Option<String>,
    /// Target the device would have moved to, in its SI unit.
    pub target: Option<f64>,
}

/// What the operator answered.
#[derive(Debug, Clone, PartialEq)]
pub enum OperatorAnswer {
    /// Done; the position the person reports, when they measured one.
    Done {
        reported: Option<f64>,
    },
    Cancelled,
}

/// Someone who can be asked to place things and confirm.
pub trait Operator: Send {
    /// Ask and wait up to `timeout` for the answer.
    fn ask(
        &mut self,
        request: &OperatorRequest,
        timeout: Duration,
    ) -> Result<OperatorAnswer, DeviceError>;
}
