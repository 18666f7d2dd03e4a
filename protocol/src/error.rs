//! The error body every failing API call answers with.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// `{ "error": { "code": "...", "message": "..." } }`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

/// Machine-readable code plus a message naming the field or device at fault.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ErrorDetail {
    /// Stable code: `bad_request`, `not_found`, `out_of_range`, `timeout`, `busy`, `device_fault`, ...
    pub code: String,
    pub message: String,
    /// The request field that was wrong, where one was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// The device that failed, where one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
}
