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

/// Someone who can be asked to place things and confirm; shared by every device a person
/// operates, so several prompts may be open at once.
pub trait Operator: Send + Sync {
    /// Ask and wait up to `timeout` for the answer; a `Timeout` error names the device.
    fn ask(
        &self,
        request: &OperatorRequest,
        timeout: Duration,
    ) -> Result<OperatorAnswer, DeviceError>;
    /// Take back the prompt `id` while it waits (the move was stopped); its `ask` then answers
    /// `Cancelled`. Operators that answer at once have nothing to take back.
    fn withdraw(&self, _id: &str) {}
}
