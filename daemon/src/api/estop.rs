//! `POST /api/v1/estop`: stop every axis and switch every lamp off, whatever is in flight, and
//! latch until `POST /api/v1/estop/reset`.

use axum::Json;
use axum::extract::State;
use lumitexel_protocol::{EstopResetResponse, EstopResponse};

use super::AppState;

/// Stop commands go straight to each axis and lamp actor, so a long capture elsewhere never
/// delays them; each device gets 2 s, those that do not confirm are listed with their error.
/// A capture in progress ends within one frame, its folder kept as `aborted`. Until the reset,
/// moves, homing, switching a lamp on and captures answer 409 `estopped`.
#[utoipa::path(post, path = "/api/v1/estop", tag = "rig",
    responses((status = 200, description = "What stopped and what did not answer", body = EstopResponse)))]
pub async fn estop(State(state): State<AppState>) -> Json<EstopResponse> {
    Json(state.rig.emergency_stop("requested over the API").await)
}

/// Release the latched emergency stop; nothing moves or lights up by itself.
#[utoipa::path(post, path = "/api/v1/estop/reset", tag = "rig",
    responses((status = 200, description = "Whether a latched stop was released", body = EstopResetResponse)))]
pub async fn reset(State(state): State<AppState>) -> Json<EstopResetResponse> {
    Json(EstopResetResponse {
        released: state.rig.reset_estop(),
    })
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;
    use lumitexel_protocol::Event;

    use crate::api::test_support::{error_of, post};
    use crate::fake;

    #[tokio::test]
    async fn estop_stops_axes_and_switches_lamps_off_during_a_stalled_capture() {
        let (state, world, _dir) = fake::state(None);
        let mut events = state.events.subscribe();
        post(
            &state,
            "/api/v1/devices/lamp/lamp",
            "{\"on\": true, \"intensity\": 1}",
        )
        .await;
        world.stall("camera");
        let capture = tokio::spawn({
            let state = state.clone();
            async move {
                post(
                    &state,
                    "/api/v1/captures?wait=true",
                    r#"{"camera": "camera", "exposures_s": [0.01]}"#,
                )
                .await
            }
        });
        let (status, body) = post(&state, "/api/v1/estop", "").await;
        world.release("camera");
        assert_eq!(status, StatusCode::OK);
        assert_eq!(
            body,
            serde_json::json!({ "stopped": ["arm", "lamp", "turntable"], "errors": [] })
        );
        assert!(
            !state
                .rig
                .device("lamp")
                .unwrap()
                .lamp()
                .unwrap()
                .lamp_status()
                .await
                .unwrap()
                .on
        );
        let seen: Vec<Event> = std::iter::from_fn(|| events.try_recv().ok()).collect();
        assert!(seen.contains(&Event::EmergencyStop {
            reason: "requested over the API".into()
        }));
        capture.await.unwrap();
    }

    #[tokio::test]
    async fn while_latched_moves_and_lamp_on_are_refused_and_after_reset_the_lamp_keeps_its_intensity()
     {
        let (state, world, _dir) = fake::state(None);
        let lamp = |body: &'static str| post(&state, "/api/v1/devices/lamp/lamp", body);
        lamp("{\"on\": true, \"intensity\": 0.4}").await;
        let (status, _) = post(&state, "/api/v1/estop", "").await;
        assert_eq!(status, StatusCode::OK);
        let (status, body) = lamp("{\"on\": true}").await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::CONFLICT, "estopped")
        );
        assert_eq!(
            body["error"]["message"],
            "device `lamp`: emergency stop is latched; POST /api/v1/estop/reset to release"
        );
        let (status, body) = post(&state, "/api/v1/devices/arm/move", "{\"position\": 0.5}").await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::CONFLICT, "estopped")
        );
        assert_eq!(body["error"]["device"], "arm");
        assert!(world.knobs().moves_started.is_empty());
        let (status, body) = post(&state, "/api/v1/estop/reset", "").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(body, serde_json::json!({ "released": true }));
        let (_, body) = post(&state, "/api/v1/estop/reset", "").await;
        assert_eq!(body, serde_json::json!({ "released": false }));
        let (status, body) = lamp("{\"on\": true}").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(body, serde_json::json!({ "on": true, "intensity": 0.4 }));
    }
}
