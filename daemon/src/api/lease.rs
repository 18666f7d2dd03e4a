//! `/api/v1/lease`: a client's control lease. While one is held, device commands (moves,
//! homing, lamps, reconnects, captures) that do not carry its id in `x-lumitexel-lease` get
//! 409 `busy`, as they do while a session runs; stop and the e-stop are never refused. A lease
//! lapses unless renewed within its time to live.

use std::time::Duration;

use axum::Json;
use axum::extract::{FromRequestParts, Path, State};
use axum::http::StatusCode;
use axum::http::request::Parts;
use lumitexel_protocol::{ErrorBody, ErrorCode, LEASE_HEADER, LeaseRequest, LeaseStatus};

use super::error::OptionalJson;
use super::{ApiError, AppState};
use crate::authority::LeaseError;

/// Time to live of a lease that asks for none, seconds.
pub const DEFAULT_TTL_S: f64 = 30.0;

/// The lease id a request carries in `x-lumitexel-lease`, if any.
pub struct Leaseholder(pub Option<String>);

impl<S: Send + Sync> FromRequestParts<S> for Leaseholder {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(Leaseholder(
            parts
                .headers
                .get(LEASE_HEADER)
                .and_then(|v| v.to_str().ok())
                .map(str::to_owned),
        ))
    }
}

impl From<LeaseError> for ApiError {
    fn from(e: LeaseError) -> Self {
        match e {
            LeaseError::Held(e) => e.into(),
            LeaseError::NotHeld { .. } => {
                ApiError::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, e.to_string())
            }
            LeaseError::Ttl { .. } => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::Invalid,
                e.to_string(),
            )
            .field("ttl_s"),
        }
    }
}

fn ttl(request: &LeaseRequest) -> Result<Option<Duration>, ApiError> {
    request
        .ttl_s
        .map(|s| {
            Duration::try_from_secs_f64(s).map_err(|_| {
                ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    ErrorCode::Invalid,
                    format!("ttl_s: {s} is not a number of seconds"),
                )
                .field("ttl_s")
            })
        })
        .transpose()
}

/// Take the rig's control lease (refused while a session or another lease holds it).
#[utoipa::path(post, path = "/api/v1/lease", tag = "lease",
    request_body = LeaseRequest,
    responses((status = 201, description = "Held; send `id` in `x-lumitexel-lease`", body = LeaseStatus),
        (status = 409, description = "A session or another client holds the rig (`busy`)", body = ErrorBody),
        (status = 422, description = "`ttl_s` outside 1..=600", body = ErrorBody)))]
pub async fn take(
    State(state): State<AppState>,
    OptionalJson(request): OptionalJson<LeaseRequest>,
) -> Result<(StatusCode, Json<LeaseStatus>), ApiError> {
    let ttl = ttl(&request)?.unwrap_or(Duration::from_secs_f64(DEFAULT_TTL_S));
    let client = request.client.as_deref().unwrap_or("a client");
    let lease = state.rig.authority().lease(client, ttl)?;
    Ok((StatusCode::CREATED, Json(lease)))
}

/// The lease holding the rig.
#[utoipa::path(get, path = "/api/v1/lease", tag = "lease",
    responses((status = 200, body = LeaseStatus),
        (status = 404, description = "No lease holds the rig", body = ErrorBody)))]
pub async fn current(State(state): State<AppState>) -> Result<Json<LeaseStatus>, ApiError> {
    state.rig.authority().current().map(Json).ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            ErrorCode::NotFound,
            "no lease holds the rig",
        )
    })
}

/// Renew a lease for its time to live (or a new `ttl_s`).
#[utoipa::path(post, path = "/api/v1/lease/{id}", tag = "lease",
    params(("id" = String, Path, description = "Lease id")),
    request_body = LeaseRequest,
    responses((status = 200, body = LeaseStatus),
        (status = 404, description = "Not the lease holding the rig (it lapsed or was released)", body = ErrorBody),
        (status = 422, description = "`ttl_s` outside 1..=600", body = ErrorBody)))]
pub async fn renew(
    State(state): State<AppState>,
    Path(id): Path<String>,
    OptionalJson(request): OptionalJson<LeaseRequest>,
) -> Result<Json<LeaseStatus>, ApiError> {
    let ttl = ttl(&request)?;
    Ok(Json(state.rig.authority().renew(&id, ttl)?))
}

/// Give a lease up.
#[utoipa::path(delete, path = "/api/v1/lease/{id}", tag = "lease",
    params(("id" = String, Path, description = "Lease id")),
    responses((status = 204, description = "Released"),
        (status = 404, description = "Not the lease holding the rig", body = ErrorBody)))]
pub async fn release(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    state.rig.authority().release(&id)?;
    Ok(StatusCode::NO_CONTENT)
}
