//! The one API error: a status plus `{ "error": { "code", "message", "field"?, "device"? } }`;
//! the JSON body extractors that answer in that shape; and the middleware that logs errors
//! once and puts every other error response (no route, body too large) in the same shape.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use lumitexel_drivers::{DeviceError, DeviceErrorKind};
use lumitexel_protocol::{ErrorBody, ErrorCode, ErrorDetail};
use serde::de::DeserializeOwned;

use crate::actor::{self, CommandError};
use crate::capture::CaptureError;
use crate::motion::MotionError;
use crate::rig::RigError;
use crate::storage::StorageError;

/// An error answer of the API.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub detail: ErrorDetail,
    /// Already logged where it happened (a failing device, by its actor); not logged again.
    pub logged: bool,
}

/// Marks a response whose error was logged before it became a response.
#[derive(Debug, Clone, Copy)]
struct AlreadyLogged;

impl ApiError {
    pub fn new(status: StatusCode, code: ErrorCode, message: impl Into<String>) -> Self {
        Self {
            status,
            detail: ErrorDetail {
                code,
                message: message.into(),
                field: None,
                device: None,
            },
            logged: false,
        }
    }

    /// Name the request field at fault.
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.detail.field = Some(field.into());
        self
    }

    /// Name the device at fault.
    pub fn device(mut self, device: impl Into<String>) -> Self {
        self.detail.device = Some(device.into());
        self
    }

    pub fn unauthorized() -> Self {
        Self::new(
            StatusCode::UNAUTHORIZED,
            ErrorCode::Unauthorized,
            "missing or wrong token; send `Authorization: Bearer <token>` (`?token=<token>` works only for the dashboard and the events WebSocket)",
        )
    }

    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            ErrorCode::Internal,
            message,
        )
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = ErrorBody {
            error: self.detail.clone(),
        };
        let mut response =
            (self.status, axum::Extension(self.detail), axum::Json(body)).into_response();
        if self.logged {
            response.extensions_mut().insert(AlreadyLogged);
        }
        response
    }
}

impl From<DeviceError> for ApiError {
    fn from(e: DeviceError) -> Self {
        let status = match e.kind {
            DeviceErrorKind::Timeout => StatusCode::GATEWAY_TIMEOUT,
            DeviceErrorKind::Disconnected | DeviceErrorKind::PermissionDenied => {
                StatusCode::SERVICE_UNAVAILABLE
            }
            DeviceErrorKind::Busy
            | DeviceErrorKind::Unsupported
            | DeviceErrorKind::NotHomed
            | DeviceErrorKind::Cancelled => StatusCode::CONFLICT,
            DeviceErrorKind::OutOfRange => StatusCode::UNPROCESSABLE_ENTITY,
            _ => StatusCode::BAD_GATEWAY,
        };
        let mut error = Self::new(status, e.kind.error_code(), e.to_string()).device(e.device);
        error.logged = actor::is_failure(e.kind);
        error
    }
}

impl From<CommandError> for ApiError {
    fn from(e: CommandError) -> Self {
        let message = e.to_string();
        match e {
            CommandError::Estopped { device } => estopped(message, device),
            CommandError::Device(e) => e.into(),
        }
    }
}

fn estopped(message: String, device: String) -> ApiError {
    ApiError::new(StatusCode::CONFLICT, ErrorCode::Estopped, message).device(device)
}

impl From<RigError> for ApiError {
    fn from(e: RigError) -> Self {
        match &e {
            RigError::UnknownDevice { id, .. } => {
                Self::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, e.to_string())
                    .device(id.clone())
            }
            RigError::Owned { .. } | RigError::Leased { .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Busy, e.to_string())
            }
            _ => Self::internal(e.to_string()),
        }
    }
}

impl From<MotionError> for ApiError {
    fn from(e: MotionError) -> Self {
        let message = e.to_string();
        match e {
            MotionError::OutOfRange { device, .. } => Self::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::OutOfRange,
                message,
            )
            .field("position")
            .device(device),
            MotionError::NotAnAxis { device, .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::WrongKind, message).device(device)
            }
            MotionError::Busy { device } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Busy, message).device(device)
            }
            MotionError::Estopped { device } => estopped(message, device),
            MotionError::Stuck { device, .. } => {
                Self::new(StatusCode::GATEWAY_TIMEOUT, ErrorCode::Timeout, message).device(device)
            }
            MotionError::Interrupted { device, .. }
            | MotionError::HomingInterrupted { device, .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Interrupted, message).device(device)
            }
            MotionError::Internal(_) => Self::internal(message),
            MotionError::Device(e) => e.into(),
        }
    }
}

impl From<StorageError> for ApiError {
    fn from(e: StorageError) -> Self {
        let message = e.to_string();
        match e {
            StorageError::NoCapture { .. } | StorageError::NoFile { .. } => {
                Self::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, message)
            }
            StorageError::BadName { .. } => {
                Self::new(StatusCode::BAD_REQUEST, ErrorCode::BadRequest, message)
            }
            StorageError::Running { .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Busy, message)
            }
            StorageError::Complete { .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Complete, message)
            }
            _ => Self::internal(message),
        }
    }
}

impl From<CaptureError> for ApiError {
    fn from(e: CaptureError) -> Self {
        let message = e.to_string();
        match e {
            CaptureError::Invalid {
                field,
                code,
                message,
            } => Self::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                code,
                format!("{field}: {message}"),
            )
            .field(field),
            CaptureError::UnknownDevice(e) => ApiError::from(e).field("camera"),
            CaptureError::NotACamera { device, .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::WrongKind, message)
                    .field("camera")
                    .device(device)
            }
            CaptureError::Busy { camera } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Busy, message).device(camera)
            }
            CaptureError::DeviceBusy { device, .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Busy, message).device(device)
            }
            CaptureError::Estopped { camera } => estopped(message, camera),
            CaptureError::Aborted { .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::Aborted, message)
            }
            CaptureError::Device(e) => e.into(),
            CaptureError::LensUncovered { camera, .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::LensUncovered, message).device(camera)
            }
            CaptureError::Verify { camera, .. } => {
                Self::new(StatusCode::BAD_GATEWAY, ErrorCode::VerifyFailed, message).device(camera)
            }
            CaptureError::RigChanged { .. } => {
                Self::new(StatusCode::CONFLICT, ErrorCode::RigChanged, message)
            }
            CaptureError::Storage(e) => e.into(),
            CaptureError::Hdr(_) => Self::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::Invalid,
                message,
            )
            .field("hdr"),
            CaptureError::Internal(_) => Self::internal(message),
        }
    }
}

/// A JSON request body whose rejections are `ApiError`s naming the field.
#[derive(Debug, Clone, Copy, Default)]
pub struct AppJson<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequest<S> for AppJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        if let Some(kind) = req.headers().get(header::CONTENT_TYPE) {
            let kind = kind.to_str().unwrap_or("");
            let essence = kind.split(';').next().unwrap_or("").trim();
            if !(essence == "application/json" || essence.ends_with("+json")) {
                return Err(ApiError::new(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    ErrorCode::UnsupportedMediaType,
                    format!("body of type `{kind}`; send `application/json`"),
                ));
            }
        }
        let bytes = Bytes::from_request(req, state)
            .await
            .map_err(|e| ApiError::new(e.status(), code_for(e.status()), e.body_text()))?;
        parse_json(&bytes).map(AppJson)
    }
}

/// A JSON request body that may be left out: an empty body (or `null`, as the document's
/// optional body allows) gives `T::default()`.
#[derive(Debug, Clone, Copy, Default)]
pub struct OptionalJson<T>(pub T);

impl<T: DeserializeOwned + Default, S: Send + Sync> FromRequest<S> for OptionalJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let (parts, body) = req.into_parts();
        let bytes = Bytes::from_request(Request::from_parts(parts.clone(), body), state)
            .await
            .map_err(|e| ApiError::new(e.status(), code_for(e.status()), e.body_text()))?;
        let text = String::from_utf8_lossy(&bytes);
        if text.trim().is_empty() || text.trim() == "null" {
            return Ok(Self(T::default()));
        }
        let request = Request::from_parts(parts, axum::body::Body::from(bytes));
        AppJson::<T>::from_request(request, state)
            .await
            .map(|AppJson(value)| Self(value))
    }
}

/// Parse a JSON body, naming the field for wrong types, missing and unknown fields.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let bad =
        |message: String| ApiError::new(StatusCode::BAD_REQUEST, ErrorCode::BadRequest, message);
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(bad("the body is empty; send a JSON object".into()));
    }
    let mut deserializer = serde_json::Deserializer::from_slice(bytes);
    let value = match serde_path_to_error::deserialize::<_, T>(&mut deserializer) {
        Ok(value) => value,
        Err(err) => {
            let path = err.path().to_string();
            let inner = err.into_inner();
            if !inner.is_data() {
                return Err(bad(format!("malformed JSON body: {inner}")));
            }
            let text = inner.to_string();
            // serde_path_to_error's path ends at an unknown field but stops above a missing one.
            let field = match named_field(&text).filter(|_| text.starts_with("missing field")) {
                Some(name) if path == "." => name.to_string(),
                Some(name) => format!("{path}.{name}"),
                None => path,
            };
            return Err(if field == "." {
                bad(format!("body: {text}"))
            } else {
                bad(format!("{field}: {text}")).field(field)
            });
        }
    };
    deserializer
        .end()
        .map_err(|e| bad(format!("malformed JSON body: {e}")))?;
    Ok(value)
}

/// The name in serde's "missing field `x`" and "unknown field `x`" messages.
fn named_field(message: &str) -> Option<&str> {
    let start = message.find('`')? + 1;
    let end = start + message[start..].find('`')?;
    Some(&message[start..end])
}

/// Log each error answer once, inside the request span (4xx at debug, 5xx at error), and give
/// error answers not made by `ApiError` (unknown route, wrong method, body limit) its shape.
pub async fn shape_errors(req: Request, next: Next) -> Response {
    let route = format!("{} {}", req.method(), req.uri().path());
    let response = next.run(req).await;
    let status = response.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let logged = response.extensions().get::<AlreadyLogged>().is_some();
    let (response, detail) = match response.extensions().get::<ErrorDetail>().cloned() {
        Some(detail) => (response, detail),
        None => {
            let (mut parts, body) = response.into_parts();
            let text = axum::body::to_bytes(body, 4096)
                .await
                .map(|b| String::from_utf8_lossy(&b).trim().to_string())
                .unwrap_or_default();
            let message = match status {
                StatusCode::NOT_FOUND if text.is_empty() => format!("no route `{route}`"),
                StatusCode::METHOD_NOT_ALLOWED => format!("method not allowed for `{route}`"),
                _ if text.is_empty() => status.canonical_reason().unwrap_or("error").to_string(),
                _ => text,
            };
            let error = ApiError::new(status, code_for(status), message);
            let mut reshaped = error.clone().into_response();
            parts.headers.remove(header::CONTENT_LENGTH);
            parts.headers.insert(
                header::CONTENT_TYPE,
                HeaderValue::from_static("application/json"),
            );
            for (name, value) in parts.headers.drain().filter_map(|(n, v)| n.map(|n| (n, v))) {
                reshaped.headers_mut().insert(name, value);
            }
            (reshaped, error.detail)
        }
    };
    if logged {
        return response;
    }
    if status.is_server_error() {
        tracing::error!(status = status.as_u16(), code = %detail.code, "{}", detail.message);
    } else {
        tracing::debug!(status = status.as_u16(), code = %detail.code, "{}", detail.message);
    }
    response
}

fn code_for(status: StatusCode) -> ErrorCode {
    match status {
        StatusCode::NOT_FOUND => ErrorCode::NotFound,
        StatusCode::METHOD_NOT_ALLOWED => ErrorCode::MethodNotAllowed,
        StatusCode::PAYLOAD_TOO_LARGE => ErrorCode::PayloadTooLarge,
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ErrorCode::UnsupportedMediaType,
        StatusCode::UNAUTHORIZED => ErrorCode::Unauthorized,
        StatusCode::RANGE_NOT_SATISFIABLE => ErrorCode::RangeNotSatisfiable,
        s if s.is_server_error() => ErrorCode::Internal,
        _ => ErrorCode::BadRequest,
    }
}

#[cfg(test)]
mod tests {
    use lumitexel_protocol::{CaptureRequest, MoveRequest};

    use super::*;

    /// Parse `body` as `T` and expect a 400 naming `field` with a message containing `words`.
    fn check<T: DeserializeOwned + std::fmt::Debug>(body: &str, field: Option<&str>, words: &str) {
        let err = parse_json::<T>(body.as_bytes()).unwrap_err();
        assert_eq!(err.status, StatusCode::BAD_REQUEST, "{body}");
        assert_eq!(
            err.detail.field.as_deref(),
            field,
            "{body}: {}",
            err.detail.message
        );
        assert!(
            err.detail.message.contains(words),
            "{body}: `{}` lacks `{words}`",
            err.detail.message
        );
    }

    #[test]
    fn bodies_are_rejected_naming_the_field() {
        check::<MoveRequest>("{\"position\": \"far\"}", Some("position"), "invalid type");
        check::<MoveRequest>("{}", Some("position"), "missing field `position`");
        check::<MoveRequest>(
            "{\"position\": 1, \"speed\": 2}",
            Some("speed"),
            "unknown field `speed`",
        );
        check::<CaptureRequest>(
            "{\"camera\": \"c\", \"exposures_s\": [0.1, \"x\"]}",
            Some("exposures_s[1]"),
            "invalid type",
        );
        check::<MoveRequest>("{\"position\": 1", None, "malformed JSON");
        check::<MoveRequest>("{\"position\": 1} trailing", None, "malformed JSON");
        check::<MoveRequest>("", None, "empty");
        check::<MoveRequest>("1", None, "body: invalid type");
    }

    #[test]
    fn device_errors_map_to_status_and_code() {
        let cases = [
            (
                DeviceErrorKind::Timeout,
                StatusCode::GATEWAY_TIMEOUT,
                "timeout",
            ),
            (
                DeviceErrorKind::Disconnected,
                StatusCode::SERVICE_UNAVAILABLE,
                "disconnected",
            ),
            (DeviceErrorKind::Busy, StatusCode::CONFLICT, "busy"),
            (
                DeviceErrorKind::Unsupported,
                StatusCode::CONFLICT,
                "unsupported",
            ),
            (
                DeviceErrorKind::OutOfRange,
                StatusCode::UNPROCESSABLE_ENTITY,
                "out_of_range",
            ),
            (
                DeviceErrorKind::Fault,
                StatusCode::BAD_GATEWAY,
                "device_fault",
            ),
        ];
        for (kind, status, code) in cases {
            let e = ApiError::from(DeviceError::new(kind, "cam", "it broke"));
            assert_eq!((e.status, e.detail.code.as_str()), (status, code));
            assert_eq!(e.detail.device.as_deref(), Some("cam"));
            assert_eq!(e.detail.message, "cam: it broke");
        }
    }
}
