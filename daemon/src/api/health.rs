//! `GET /api/v1/health`: the liveness probe.

use axum::Json;
use lumitexel_protocol::Health;

/// The daemon answers; devices are not consulted.
#[utoipa::path(get, path = "/api/v1/health", tag = "health",
    responses((status = 200, description = "The daemon is up", body = Health)))]
pub async fn health() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
        version: env!("CARGO_PKG_VERSION").into(),
    })
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;

    use crate::api::test_support::get;
    use crate::fake;

    #[tokio::test]
    async fn health_reports_ok_and_the_version() {
        let (state, _world, _dir) = fake::state(None);
        let (status, body) = get(&state, "/api/v1/health").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(
            body,
            serde_json::json!({ "status": "ok", "version": env!("CARGO_PKG_VERSION") })
        );
    }
}
