//! Bearer-token check: with a token set, every request carries `Authorization: Bearer <token>`
//! (the scheme in any case);
//! `?token=<token>` is accepted only where a browser cannot set the header: GET of the
//! dashboard page `/` and of the events WebSocket.

use axum::extract::{Request, State};
use axum::http::{Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::{ApiError, AppState};

/// The only paths that take the token as a query parameter.
pub const QUERY_TOKEN_PATHS: [&str; 2] = ["/", "/api/v1/events"];

/// Pass the request on when no token is set or the request carries it; 401 otherwise.
pub async fn require_token(State(state): State<AppState>, req: Request, next: Next) -> Response {
    match &state.token {
        Some(token) if !carries(&req, token) => ApiError::unauthorized().into_response(),
        _ => next.run(req).await,
    }
}

fn carries(req: &Request, token: &str) -> bool {
    let bearer = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split_once(' '))
        // The scheme is case-insensitive (RFC 9110 section 11.1).
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .is_some_and(|(_, given)| same(given.trim(), token));
    let query = req.method() == Method::GET
        && QUERY_TOKEN_PATHS.contains(&req.uri().path())
        && req.uri().query().is_some_and(|q| {
            q.split('&')
                .filter_map(|kv| kv.strip_prefix("token="))
                .any(|given| same(given, token))
        });
    bearer || query
}

/// Compare without stopping at the first differing byte.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

#[cfg(test)]
mod tests {
    use axum::body::Body;
    use axum::http::{Request, StatusCode};

    use crate::api::test_support::{error_of, send};
    use crate::fake;

    async fn status_of(request: Request<Body>) -> (StatusCode, Vec<u8>) {
        let (state, _world, _dir) = fake::state(Some("s3cret"));
        let (status, _, body) = send(&state, request).await;
        (status, body)
    }

    #[tokio::test]
    async fn requests_without_the_token_get_401_in_the_error_shape() {
        let (status, body) =
            status_of(Request::get("/api/v1/health").body(Body::empty()).unwrap()).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED);
        assert_eq!(
            error_of(&serde_json::from_slice(&body).unwrap()).0,
            "unauthorized"
        );
        let wrong = Request::get("/api/v1/devices")
            .header("authorization", "Bearer s3cre7")
            .body(Body::empty());
        assert_eq!(status_of(wrong.unwrap()).await.0, StatusCode::UNAUTHORIZED);
        let post_query = Request::post("/api/v1/estop?token=s3cret").body(Body::empty());
        assert_eq!(
            status_of(post_query.unwrap()).await.0,
            StatusCode::UNAUTHORIZED
        );
    }

    #[tokio::test]
    async fn requests_with_the_token_pass() {
        for scheme in ["Bearer", "bearer", "BEARER"] {
            let header = Request::get("/api/v1/health")
                .header("authorization", format!("{scheme} s3cret"))
                .body(Body::empty());
            assert_eq!(
                status_of(header.unwrap()).await.0,
                StatusCode::OK,
                "{scheme}"
            );
        }
        let basic = Request::get("/api/v1/health")
            .header("authorization", "Basic s3cret")
            .body(Body::empty());
        assert_eq!(status_of(basic.unwrap()).await.0, StatusCode::UNAUTHORIZED);
        let page = Request::get("/?token=s3cret").body(Body::empty());
        assert_eq!(status_of(page.unwrap()).await.0, StatusCode::OK);
    }

    #[tokio::test]
    async fn the_query_token_is_refused_beyond_the_dashboard_and_the_websocket() {
        for path in [
            "/api/v1/devices?token=s3cret",
            "/api/v1/health?token=s3cret",
            "/api/v1/captures?token=s3cret",
        ] {
            let request = Request::get(path).body(Body::empty()).unwrap();
            assert_eq!(
                status_of(request).await.0,
                StatusCode::UNAUTHORIZED,
                "{path}"
            );
        }
    }
}
