//! `/api/v1/sessions`: start an acquisition session (the options of `lumitexel acquire`),
//! follow it, pause, resume and abort it. While one runs it owns the rig: device commands and
//! captures from clients get 409 `busy`; stop and the e-stop always work.

use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use lumitexel_drivers::OperatorAnswer;
use lumitexel_protocol::{
    ErrorBody, ErrorCode, Prompt, PromptAnswer, PromptClosed, SessionOptions, SessionStatus,
};

use super::error::OptionalJson;
use super::{ApiError, AppJson, AppState};
use crate::session::service::SessionsError;

impl From<SessionsError> for ApiError {
    fn from(e: SessionsError) -> Self {
        let message = e.to_string();
        match e {
            SessionsError::NotFound { .. } => {
                ApiError::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, message)
            }
            SessionsError::Invalid { field, .. } => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::Invalid,
                message,
            )
            .field(field),
            SessionsError::State { .. } => {
                ApiError::new(StatusCode::CONFLICT, ErrorCode::NotRunning, message)
            }
            SessionsError::Owned(e) => e.into(),
            SessionsError::Folder(e) => ApiError::internal(e.to_string()),
        }
    }
}

/// Start a session: the options are checked, the folder made and the session started before
/// the answer (202, `Location` to poll); it owns the rig until it ends or pauses.
#[utoipa::path(post, path = "/api/v1/sessions", tag = "sessions",
    request_body = SessionOptions,
    responses((status = 202, description = "Started; poll `Location`", body = SessionStatus,
            headers(("location" = String, description = "`/api/v1/sessions/{id}`"))),
        (status = 400, description = "Malformed body", body = ErrorBody),
        (status = 409, description = "Another session owns the rig (`busy`)", body = ErrorBody),
        (status = 422, description = "Options the rig cannot run (`invalid`, `field` names it)", body = ErrorBody)))]
pub async fn create(
    State(state): State<AppState>,
    AppJson(options): AppJson<SessionOptions>,
) -> Result<Response, ApiError> {
    let status = state.sessions.start(&state.rig, options)?;
    let location = format!("/api/v1/sessions/{}", status.id);
    let mut response = (StatusCode::ACCEPTED, Json(status)).into_response();
    if let Ok(value) = HeaderValue::from_str(&location) {
        response.headers_mut().insert(header::LOCATION, value);
    }
    Ok(response)
}

/// Every session of the data directory, oldest first.
#[utoipa::path(get, path = "/api/v1/sessions", tag = "sessions",
    responses((status = 200, body = Vec<SessionStatus>)))]
pub async fn list(State(state): State<AppState>) -> Json<Vec<SessionStatus>> {
    Json(state.sessions.list())
}

/// A session's state, views done and step.
#[utoipa::path(get, path = "/api/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses((status = 200, body = SessionStatus), (status = 404, body = ErrorBody)))]
pub async fn get_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<SessionStatus>, ApiError> {
    Ok(Json(state.sessions.get(&id)?))
}

/// A session's pictures, updated after every view: `uncertainty.png` (per-texel log10 ‖CoV‖
/// of the planning atlas, blue low to red high, grey below full rank) and `objective.png` (the
/// planner's objective against views); in manual sessions the open prompt's two previews.
#[utoipa::path(get, path = "/api/v1/sessions/{id}/pictures/{name}", tag = "sessions",
    params(("id" = String, Path, description = "Session id"),
        ("name" = String, Path, description = "`uncertainty.png`, `objective.png`, `last_view.png` (the last view's HDR tone-mapped), or the open placement prompt's previews `prompt_camera.png` and `prompt_light.png`")),
    responses((status = 200, description = "PNG", content_type = "image/png"),
        (status = 404, description = "No such session or picture, or none yet", body = ErrorBody)))]
pub async fn picture(
    State(state): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    use crate::session::by_hand::PREVIEWS;
    use crate::session::estimate::{PICTURES, PICTURES_FOLDER};
    let status = state.sessions.get(&id)?;
    let names: Vec<&str> = PICTURES
        .iter()
        .chain(&PREVIEWS)
        .chain(&[crate::session::LAST_VIEW_PICTURE])
        .copied()
        .collect();
    let not_found = || {
        ApiError::new(
            StatusCode::NOT_FOUND,
            ErrorCode::NotFound,
            format!(
                "session `{id}` has no picture `{name}` (yet); pictures: {}",
                names.join(", ")
            ),
        )
    };
    if !names.contains(&name.as_str()) {
        return Err(not_found());
    }
    let path = std::path::Path::new(&status.folder)
        .join(PICTURES_FOLDER)
        .join(&name);
    let bytes = tokio::fs::read(&path).await.map_err(|_| not_found())?;
    Ok((
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        bytes,
    )
        .into_response())
}

/// Pause before the next step (the step under way finishes first).
#[utoipa::path(post, path = "/api/v1/sessions/{id}/pause", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses((status = 202, body = SessionStatus), (status = 404, body = ErrorBody),
        (status = 409, description = "Not running (`not_running`)", body = ErrorBody)))]
pub async fn pause(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<(StatusCode, Json<SessionStatus>), ApiError> {
    Ok((StatusCode::ACCEPTED, Json(state.sessions.pause(&id)?)))
}

/// Go on with a paused session (after a pause, a fault or a released e-stop).
#[utoipa::path(post, path = "/api/v1/sessions/{id}/resume", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses((status = 202, body = SessionStatus), (status = 404, body = ErrorBody),
        (status = 409, description = "Not paused (`not_running`), or another session owns the rig (`busy`)", body = ErrorBody)))]
pub async fn resume(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<(StatusCode, Json<SessionStatus>), ApiError> {
    Ok((
        StatusCode::ACCEPTED,
        Json(state.sessions.resume(&state.rig, &id)?),
    ))
}

/// End the session; its folder stays, and it is never resumed.
#[utoipa::path(post, path = "/api/v1/sessions/{id}/abort", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses((status = 202, body = SessionStatus), (status = 404, body = ErrorBody),
        (status = 409, description = "Ended already (`not_running`)", body = ErrorBody)))]
pub async fn abort(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<(StatusCode, Json<SessionStatus>), ApiError> {
    Ok((StatusCode::ACCEPTED, Json(state.sessions.abort(&id)?)))
}

/// The session's open prompts (a manual session's placement, with its previews), oldest first.
#[utoipa::path(get, path = "/api/v1/sessions/{id}/prompt", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses((status = 200, body = Vec<Prompt>), (status = 404, body = ErrorBody)))]
pub async fn prompts(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Vec<Prompt>>, ApiError> {
    state.sessions.get(&id)?;
    Ok(Json(state.rig.prompts().pending(Some(&id))))
}

/// Confirm the session's placement prompt (`{"done": true}`, also with no body) or decline it
/// (`{"cancel": true}`: the session pauses, and resuming asks again).
#[utoipa::path(post, path = "/api/v1/sessions/{id}/prompt/{prompt_id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id"),
        ("prompt_id" = String, Path, description = "Prompt id")),
    request_body = PromptAnswer,
    responses((status = 200, description = "The prompt, closed", body = PromptClosed),
        (status = 400, description = "Both `done` and `cancel`", body = ErrorBody),
        (status = 404, description = "No such session, or no such open prompt of it", body = ErrorBody)))]
pub async fn confirm(
    State(state): State<AppState>,
    Path((id, prompt_id)): Path<(String, String)>,
    OptionalJson(answer): OptionalJson<PromptAnswer>,
) -> Result<Json<PromptClosed>, ApiError> {
    state.sessions.get(&id)?;
    let queue = state.rig.prompts();
    let prompt = queue.get(&prompt_id)?;
    if prompt.session.as_deref() != Some(id.as_str()) {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            ErrorCode::NotFound,
            format!("prompt `{prompt_id}` is not session `{id}`'s"),
        ));
    }
    let answer = match (answer.done, answer.cancel) {
        (Some(true), Some(true)) => {
            return Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                ErrorCode::BadRequest,
                "answer `done` or `cancel`, not both",
            )
            .field("cancel"));
        }
        (_, Some(true)) => OperatorAnswer::Cancelled,
        _ => OperatorAnswer::Done { reported: None },
    };
    Ok(Json(queue.answer(&prompt_id, answer)?))
}
