//! `POST /api/v1/estop`: stop every axis and switch every lamp off, whatever is in flight.

use axum::Json;
use axum::extract::State;
use lumitexel_protocol::EstopResponse;

use super::AppState;

/// Stop commands go straight to each axis and lamp actor, so a long capture elsewhere never
/// delays them; devices that do not confirm are listed with their error.
#[utoipa::path(post, path = "/api/v1/estop", tag = "rig",
    responses((status = 200, description = "What stopped and what did not answer", body = EstopResponse)))]
pub async fn estop(State(state): State<AppState>) -> Json<EstopResponse> {
    Json(state.rig.emergency_stop("requested over the API").await)
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;
    use lumitexel_protocol::Event;

    use crate::api::test_support::post;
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
                    "/api/v1/captures",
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
}
