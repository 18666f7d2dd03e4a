//! The OpenAPI document's frame: title, version, bearer-token security; the paths come from
//! the `#[utoipa::path]` of each handler through `OpenApiRouter`.

use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "lumitexel",
        version = env!("CARGO_PKG_VERSION"),
        description = "Runs appearance-acquisition rigs: devices, captures, events. Units are SI (seconds, metres, radians)."
    ),
    modifiers(&BearerToken),
    security(("token" = [])),
    tags(
        (name = "health", description = "Liveness"),
        (name = "devices", description = "Cameras, axes and lamps"),
        (name = "captures", description = "Frames, darks and HDR stored under the data directory"),
        (name = "rig", description = "Rig-wide commands"),
        (name = "prompts", description = "What a person is asked to do (manual placement), and their answers"),
        (name = "events", description = "Typed events over a WebSocket"),
    )
)]
struct Frame;

/// Declares the `Authorization: Bearer` scheme required when the daemon runs with a token.
struct BearerToken;

impl Modify for BearerToken {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "token",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The document before the routes add their paths.
pub fn base() -> utoipa::openapi::OpenApi {
    Frame::openapi()
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;

    use crate::api::test_support::get;
    use crate::fake;

    #[tokio::test]
    async fn the_document_lists_every_fixed_point() {
        let (state, _world, _dir) = fake::state(None);
        let (status, doc) = get(&state, "/api/v1/openapi.json").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(doc["info"]["title"], "lumitexel");
        assert_eq!(doc["info"]["version"], env!("CARGO_PKG_VERSION"));
        let paths = [
            ("/api/v1/health", "get"),
            ("/api/v1/devices", "get"),
            ("/api/v1/devices/{id}", "get"),
            ("/api/v1/devices/{id}/move", "post"),
            ("/api/v1/devices/{id}/home", "post"),
            ("/api/v1/devices/{id}/stop", "post"),
            ("/api/v1/devices/{id}/lamp", "post"),
            ("/api/v1/devices/{id}/faults", "post"),
            ("/api/v1/devices/{id}/faults", "delete"),
            ("/api/v1/captures", "post"),
            ("/api/v1/captures", "get"),
            ("/api/v1/captures/{id}", "get"),
            ("/api/v1/captures/{id}/files/{name}", "get"),
            ("/api/v1/estop", "post"),
            ("/api/v1/estop/reset", "post"),
            ("/api/v1/events", "get"),
            ("/api/v1/prompts", "get"),
            ("/api/v1/prompts/{id}", "post"),
        ];
        for (path, method) in paths {
            assert!(
                doc["paths"][path][method].is_object(),
                "{method} {path} missing"
            );
        }
        let move_body = &doc["paths"]["/api/v1/devices/{id}/move"]["post"]["requestBody"];
        assert_eq!(
            move_body["content"]["application/json"]["schema"]["$ref"],
            "#/components/schemas/MoveRequest"
        );
        for action in ["home", "stop"] {
            let body =
                &doc["paths"][format!("/api/v1/devices/{{id}}/{action}")]["post"]["requestBody"];
            assert_eq!(
                body["content"]["application/json"]["schema"]["oneOf"][0]["$ref"],
                "#/components/schemas/WaitRequest",
                "{action} takes `wait` in its body, as move does"
            );
            assert_ne!(body["required"], true, "{action}: the body may be left out");
        }
        for schema in [
            "CaptureRecord",
            "CaptureRequest",
            "RegisterRequest",
            "CaptureRegistration",
            "RegistrationResult",
            "DeviceDescription",
            "ErrorBody",
            "Event",
            "EstopResponse",
            "EstopResetResponse",
            "WaitRequest",
            "Prompt",
            "PromptAnswer",
            "PromptClosed",
        ] {
            assert!(
                doc["components"]["schemas"][schema].is_object(),
                "schema {schema} missing"
            );
        }
        assert_eq!(
            doc["components"]["securitySchemes"]["token"]["scheme"],
            "bearer"
        );
    }
}
