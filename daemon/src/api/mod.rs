//! The HTTP API under `/api/v1` (one file per resource), the OpenAPI document, the events
//! WebSocket and the dashboard, behind token auth, error shaping and request tracing.

pub mod auth;
pub mod captures;
pub mod dashboard;
pub mod devices;
pub mod error;
pub mod estop;
pub mod events;
pub mod health;
pub mod lease;
pub mod openapi;
pub mod previews;
pub mod prompts;
mod range;
pub mod sessions;

use std::sync::Arc;

use axum::Router;
use axum::http::{Request, header};
use axum::routing::get;
use lumitexel_protocol::Event;
use tokio::sync::broadcast;
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use error::{ApiError, AppJson};

use crate::rig::Rig;
use crate::storage::Storage;

/// Largest request body accepted.
pub const BODY_LIMIT: usize = 1 << 20;

/// What every handler shares: the rig, the data directory, the event channel, the token.
#[derive(Clone)]
pub struct AppState {
    pub rig: Arc<Rig>,
    pub storage: Arc<Storage>,
    pub events: broadcast::Sender<Event>,
    /// When set, every request must carry it.
    pub token: Option<Arc<str>>,
    /// Captures started over the API.
    pub jobs: Arc<crate::jobs::Jobs>,
    /// Acquisition sessions under `DATA/sessions/`.
    pub sessions: Arc<crate::session::service::Sessions>,
    /// The last events sent, for pages that open later.
    pub recent_events: Arc<events::RecentEvents>,
}

impl AppState {
    pub fn new(rig: Arc<Rig>, storage: Arc<Storage>, token: Option<String>) -> Self {
        let recent_events = events::RecentEvents::follow(rig.events());
        let sessions = Arc::new(crate::session::service::Sessions::new(
            storage.root().join("sessions"),
            String::new(),
        ));
        Self::with_sessions(rig, storage, token, (sessions, recent_events))
    }

    /// The state with `sessions` and the `recent_events` kept since the rig opened.
    pub fn with_sessions(
        rig: Arc<Rig>,
        storage: Arc<Storage>,
        token: Option<String>,
        (sessions, recent_events): (
            Arc<crate::session::service::Sessions>,
            Arc<events::RecentEvents>,
        ),
    ) -> Self {
        Self {
            events: rig.events().clone(),
            rig,
            storage,
            token: token.map(Arc::from),
            jobs: Arc::default(),
            sessions,
            recent_events,
        }
    }
}

/// The whole HTTP service.
pub fn router(state: AppState) -> Router {
    let (api, document) = OpenApiRouter::with_openapi(openapi::base())
        .routes(routes!(health::health))
        .routes(routes!(devices::list))
        .routes(routes!(devices::get_one))
        .routes(routes!(devices::move_axis))
        .routes(routes!(devices::home))
        .routes(routes!(devices::stop))
        .routes(routes!(devices::reconnect))
        .routes(routes!(devices::lamp))
        .routes(routes!(devices::inject_fault, devices::clear_faults))
        .routes(routes!(captures::create, captures::list))
        .routes(routes!(captures::incomplete))
        .routes(routes!(captures::cancel))
        .routes(routes!(captures::get_one, captures::remove))
        .routes(routes!(captures::file))
        .routes(routes!(previews::preview))
        .routes(routes!(estop::estop))
        .routes(routes!(estop::reset))
        .routes(routes!(prompts::list))
        .routes(routes!(prompts::answer))
        .routes(routes!(sessions::create, sessions::list))
        .routes(routes!(sessions::get_one))
        .routes(routes!(sessions::picture))
        .routes(routes!(sessions::prompts))
        .routes(routes!(sessions::confirm))
        .routes(routes!(sessions::pause))
        .routes(routes!(sessions::resume))
        .routes(routes!(sessions::abort))
        .routes(routes!(lease::take, lease::current))
        .routes(routes!(lease::renew, lease::release))
        .routes(routes!(events::events))
        .routes(routes!(events::recent))
        .split_for_parts();
    let mut document = document;
    openapi::add_shared_statuses(&mut document);
    let document = Arc::new(document.to_pretty_json().unwrap_or_default());
    api.route(
        "/api/v1/openapi.json",
        get(move || {
            let document = document.clone();
            async move {
                (
                    [(header::CONTENT_TYPE, "application/json")],
                    document.as_str().to_owned(),
                )
            }
        }),
    )
    .route("/", get(dashboard::page))
    .fallback(|| async {
        ApiError::new(
            axum::http::StatusCode::NOT_FOUND,
            lumitexel_protocol::ErrorCode::NotFound,
            "no such route",
        )
    })
    .layer(axum::middleware::from_fn_with_state(
        state.clone(),
        auth::require_token,
    ))
    .layer(RequestBodyLimitLayer::new(BODY_LIMIT))
    .layer(axum::middleware::from_fn(error::shape_errors))
    .layer(
        TraceLayer::new_for_http()
            .make_span_with(request_span)
            .on_response(DefaultOnResponse::new().level(tracing::Level::DEBUG))
            .on_failure(()),
    )
    .with_state(state)
}

/// The span of a request: method and path only, so a `?token=` never reaches the logs.
fn request_span<B>(request: &Request<B>) -> tracing::Span {
    tracing::info_span!(
        "request",
        method = %request.method(),
        path = %request.uri().path()
    )
}

#[cfg(test)]
pub(crate) mod test_support {
    //! Requests through `router(state).oneshot(..)` and their JSON answers.

    use axum::body::Body;
    use axum::http::{Request, StatusCode};
    use tower::ServiceExt;

    use super::*;

    pub async fn send(
        state: &AppState,
        request: Request<Body>,
    ) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
        let response = router(state.clone()).oneshot(request).await.unwrap();
        let (parts, body) = response.into_parts();
        let bytes = axum::body::to_bytes(body, usize::MAX).await.unwrap();
        (parts.status, parts.headers, bytes.to_vec())
    }

    pub async fn get(state: &AppState, uri: &str) -> (StatusCode, serde_json::Value) {
        let (status, _, body) = send(state, Request::get(uri).body(Body::empty()).unwrap()).await;
        (
            status,
            serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null),
        )
    }

    pub async fn post(state: &AppState, uri: &str, body: &str) -> (StatusCode, serde_json::Value) {
        let request = Request::post(uri)
            .header("content-type", "application/json")
            .body(Body::from(body.to_string()));
        let (status, _, body) = send(state, request.unwrap()).await;
        (
            status,
            serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null),
        )
    }

    pub async fn delete(state: &AppState, uri: &str) -> (StatusCode, serde_json::Value) {
        let request = Request::delete(uri).body(Body::empty()).unwrap();
        let (status, _, body) = send(state, request).await;
        (
            status,
            serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null),
        )
    }

    thread_local! {
        static RECORDED: std::cell::RefCell<Option<Vec<String>>> =
            const { std::cell::RefCell::new(None) };
    }

    /// Records every span opened and event logged on this thread while it lives, as
    /// `LEVEL field=value ...` lines (spans as `SPAN name ...`). One global subscriber serves
    /// all tests, so that per-thread subscribers cannot race on tracing's callsite cache.
    pub struct LogRecording;

    impl LogRecording {
        pub fn start() -> Self {
            static INSTALLED: std::sync::OnceLock<()> = std::sync::OnceLock::new();
            INSTALLED.get_or_init(|| {
                use tracing_subscriber::layer::SubscriberExt;
                let subscriber = tracing_subscriber::registry().with(Recorder);
                let _ = tracing::subscriber::set_global_default(subscriber);
            });
            RECORDED.with(|r| *r.borrow_mut() = Some(Vec::new()));
            Self
        }

        pub fn lines(&self) -> Vec<String> {
            RECORDED.with(|r| r.borrow().clone().unwrap_or_default())
        }
    }

    impl Drop for LogRecording {
        fn drop(&mut self) {
            RECORDED.with(|r| *r.borrow_mut() = None);
        }
    }

    fn record(line: String) {
        RECORDED.with(|r| {
            if let Some(lines) = r.borrow_mut().as_mut() {
                lines.push(line);
            }
        });
    }

    struct Recorder;

    #[derive(Default)]
    struct Fields(String);

    impl tracing::field::Visit for Fields {
        fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
            self.0.push_str(&format!(" {}={value:?}", field.name()));
        }
    }

    impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for Recorder {
        fn on_new_span(
            &self,
            attrs: &tracing::span::Attributes<'_>,
            _id: &tracing::span::Id,
            _ctx: tracing_subscriber::layer::Context<'_, S>,
        ) {
            let mut fields = Fields::default();
            attrs.record(&mut fields);
            record(format!("SPAN {}{}", attrs.metadata().name(), fields.0));
        }

        fn on_event(
            &self,
            event: &tracing::Event<'_>,
            _ctx: tracing_subscriber::layer::Context<'_, S>,
        ) {
            let mut fields = Fields::default();
            event.record(&mut fields);
            record(format!("{}{}", event.metadata().level(), fields.0));
        }
    }

    /// Assert the error shape and return (code, field).
    pub fn error_of(body: &serde_json::Value) -> (String, Option<String>) {
        let error = &body["error"];
        assert!(
            error["message"].as_str().is_some_and(|m| !m.is_empty()),
            "no message in {body}"
        );
        (
            error["code"].as_str().unwrap().to_string(),
            error["field"].as_str().map(str::to_string),
        )
    }
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;

    use super::test_support::*;
    use crate::fake;

    #[tokio::test]
    async fn unknown_routes_and_methods_answer_in_the_error_shape() {
        let (state, _world, _dir) = fake::state(None);
        let (status, body) = get(&state, "/api/v1/nothing").await;
        assert_eq!(status, StatusCode::NOT_FOUND);
        assert_eq!(error_of(&body).0, "not_found");
        let (status, body) = post(&state, "/api/v1/health", "{}").await;
        assert_eq!(status, StatusCode::METHOD_NOT_ALLOWED);
        assert_eq!(error_of(&body).0, "method_not_allowed");
    }

    #[tokio::test]
    async fn oversized_bodies_are_refused_in_the_error_shape() {
        let (state, _world, _dir) = fake::state(None);
        let big = format!(
            "{{\"position\": 0.1, \"pad\": \"{}\"}}",
            "x".repeat(super::BODY_LIMIT)
        );
        let (status, body) = post(&state, "/api/v1/devices/arm/move", &big).await;
        assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
        assert_eq!(error_of(&body).0, "payload_too_large");
    }

    #[tokio::test]
    async fn the_dashboard_is_served_at_the_root() {
        let (state, _world, _dir) = fake::state(None);
        let request = axum::http::Request::get("/")
            .body(axum::body::Body::empty())
            .unwrap();
        let (status, headers, body) = send(&state, request).await;
        assert_eq!(status, StatusCode::OK);
        assert!(
            headers["content-type"]
                .to_str()
                .unwrap()
                .starts_with("text/html")
        );
        let html = String::from_utf8(body).unwrap();
        assert!(
            html.contains("/api/v1/devices")
                && html.contains("/api/v1/events")
                && html.contains("/api/v1/prompts")
        );
    }

    #[tokio::test]
    async fn request_spans_record_the_path_without_the_query() {
        let (state, _world, _dir) = fake::state(Some("s3cret"));
        let recording = LogRecording::start();
        let request = axum::http::Request::get("/?token=s3cret")
            .body(axum::body::Body::empty())
            .unwrap();
        assert_eq!(send(&state, request).await.0, StatusCode::OK);
        let lines = recording.lines();
        let span = lines
            .iter()
            .find(|l| l.starts_with("SPAN request"))
            .expect("a request span");
        assert_eq!(span, "SPAN request method=GET path=/");
        assert!(
            lines.iter().all(|l| !l.contains("s3cret")),
            "the token leaked: {lines:?}"
        );
    }

    #[tokio::test]
    async fn a_device_error_is_logged_once_where_it_happens() {
        let (state, world, _dir) = fake::state(None);
        let recording = LogRecording::start();
        world.stall("arm");
        let (status, _) = post(&state, "/api/v1/devices/arm/move", "{\"position\": 0.5}").await;
        world.release("arm");
        assert_eq!(status, StatusCode::GATEWAY_TIMEOUT);
        let (status, _) = post(
            &state,
            "/api/v1/devices/lamp/faults",
            "{\"fault\": \"busy\"}",
        )
        .await;
        assert_eq!(status, StatusCode::CONFLICT);
        let lines = recording.lines();
        let about = |words: &str| -> Vec<&str> {
            lines
                .iter()
                .filter(|l| l.contains(words) && !l.starts_with("SPAN"))
                .map(|l| l.split(' ').next().unwrap_or(""))
                .collect()
        };
        assert_eq!(about("no answer to `status`"), ["WARN"], "{lines:?}");
        assert_eq!(about("has no fault injection"), ["DEBUG"], "{lines:?}");
    }
}
