//! `/api/v1/prompts`: what the rig's manual devices ask a person to do, and their answers.
//! A reported position is checked against the axis's travel before the prompt closes.

use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use lumitexel_drivers::OperatorAnswer;
use lumitexel_protocol::{DeviceKind, ErrorBody, Prompt, PromptAnswer, PromptClosed};

use super::{ApiError, AppJson, AppState};
use crate::motion::{self, MotionError};
use crate::prompts::PromptError;
use lumitexel_protocol::ErrorCode;

/// The open prompts, oldest first.
#[utoipa::path(get, path = "/api/v1/prompts", tag = "prompts",
    responses((status = 200, body = Vec<Prompt>)))]
pub async fn list(State(state): State<AppState>) -> Json<Vec<Prompt>> {
    Json(state.rig.prompts().pending(None))
}

/// Answer a prompt: `{"done": true}` (with `reported_position` in radians or metres where the
/// person measured one) or `{"cancel": true}`; the command that asked then goes on or fails.
#[utoipa::path(post, path = "/api/v1/prompts/{id}", tag = "prompts",
    params(("id" = String, Path, description = "Prompt id")),
    request_body = PromptAnswer,
    responses((status = 200, description = "The prompt, closed", body = PromptClosed),
        (status = 400, description = "Neither or both of `done` and `cancel`", body = ErrorBody),
        (status = 404, description = "No such open prompt", body = ErrorBody),
        (status = 422, description = "Reported position outside the axis's travel", body = ErrorBody)))]
pub async fn answer(
    State(state): State<AppState>,
    Path(id): Path<String>,
    AppJson(request): AppJson<PromptAnswer>,
) -> Result<Json<PromptClosed>, ApiError> {
    let queue = state.rig.prompts();
    let prompt = queue.get(&id)?;
    let bad = |field: &str, message: &str| {
        ApiError::new(StatusCode::BAD_REQUEST, ErrorCode::BadRequest, message).field(field)
    };
    let answer = match (request.done, request.cancel) {
        (Some(true), Some(true)) => {
            return Err(bad("cancel", "answer `done` or `cancel`, not both"));
        }
        (_, Some(true)) if request.reported_position.is_some() => {
            return Err(bad(
                "reported_position",
                "a cancelled prompt reports no position",
            ));
        }
        (_, Some(true)) => OperatorAnswer::Cancelled,
        (Some(true), _) => OperatorAnswer::Done {
            reported: request.reported_position,
        },
        _ => {
            return Err(bad(
                "done",
                "send `{\"done\": true}` or `{\"cancel\": true}`",
            ));
        }
    };
    if let Some(position) = request.reported_position {
        check_reported(&state, &prompt, position)?;
    }
    Ok(Json(queue.answer(&id, answer)?))
}

/// A reported position must be a position of the axis the prompt is about.
fn check_reported(state: &AppState, prompt: &Prompt, position: f64) -> Result<(), ApiError> {
    let axis = prompt
        .device
        .as_deref()
        .and_then(|id| state.rig.device(id).ok())
        .filter(|d| d.kind() == DeviceKind::Axis)
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                ErrorCode::BadRequest,
                format!("prompt `{}` is not about an axis position", prompt.id),
            )
            .field("reported_position")
        })?;
    motion::check_position(axis, position).map_err(|e| match e {
        MotionError::OutOfRange { .. } => ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::OutOfRange,
            format!("reported_position: {e}"),
        )
        .field("reported_position")
        .device(axis.id()),
        other => other.into(),
    })
}

impl From<PromptError> for ApiError {
    fn from(e: PromptError) -> Self {
        ApiError::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, e.to_string())
    }
}
