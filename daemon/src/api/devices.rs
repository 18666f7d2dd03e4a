//! `/api/v1/devices`: list and describe devices, move, home and stop axes, switch lamps,
//! inject and clear faults. Input is checked before any device is told anything. Move, home
//! and stop take `wait` in their JSON body (default true; `false` answers once started).

use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use lumitexel_protocol::{
    AxisStatus, DeviceDescription, DeviceKind, DeviceStatus, ErrorBody, FaultRequest, LampRequest,
    LampStatus, MoveRequest, WaitRequest,
};

use super::error::OptionalJson;
use super::lease::Leaseholder;
use super::{ApiError, AppJson, AppState};
use crate::motion;
use lumitexel_protocol::ErrorCode;

/// Every device with its last known state.
#[utoipa::path(get, path = "/api/v1/devices", tag = "devices",
    responses((status = 200, body = Vec<DeviceDescription>)))]
pub async fn list(State(state): State<AppState>) -> Json<Vec<DeviceDescription>> {
    Json(state.rig.devices().iter().map(|d| d.describe()).collect())
}

/// One device; axes and lamps are polled first so the status is current.
#[utoipa::path(get, path = "/api/v1/devices/{id}", tag = "devices",
    params(("id" = String, Path, description = "Device id (`camera`, `turntable`, `lamp`, … on the built-in rig)", example = "camera")),
    responses((status = 200, body = DeviceDescription),
        (status = 404, description = "No such device", body = ErrorBody),
        (status = 504, description = "The device did not answer", body = ErrorBody)))]
pub async fn get_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<DeviceDescription>, ApiError> {
    let device = state.rig.device(&id)?;
    match device.kind() {
        DeviceKind::Axis => {
            device.axis()?.axis_status().await?;
        }
        DeviceKind::Lamp => {
            device.lamp()?.lamp_status().await?;
        }
        DeviceKind::Camera => {}
    }
    Ok(Json(device.describe()))
}

/// Move an axis to `position` (radians or metres), checked against its travel first.
#[utoipa::path(post, path = "/api/v1/devices/{id}/move", tag = "devices",
    params(("id" = String, Path, description = "Axis id (`turntable` on the built-in rig)", example = "turntable")),
    request_body = MoveRequest,
    responses((status = 200, description = "Where the axis is now", body = AxisStatus),
        (status = 400, description = "Malformed body", body = ErrorBody),
        (status = 404, description = "No such device", body = ErrorBody),
        (status = 409, description = "Not an axis, busy, e-stop latched (`estopped`), or stopped short of the target (`interrupted`)", body = ErrorBody),
        (status = 422, description = "Position outside the travel", body = ErrorBody),
        (status = 504, description = "The axis did not answer or arrive", body = ErrorBody)))]
pub async fn move_axis(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Leaseholder(lease): Leaseholder,
    AppJson(request): AppJson<MoveRequest>,
) -> Result<Json<AxisStatus>, ApiError> {
    state.rig.check_control(lease.as_deref())?;
    let device = state.rig.device(&id)?.clone();
    let wait = request.wait.unwrap_or(true);
    detached(async move { motion::move_to(&device, request.position, wait).await }).await
}

/// Home an axis; the body (`{"wait": false}`) may be left out.
#[utoipa::path(post, path = "/api/v1/devices/{id}/home", tag = "devices",
    params(("id" = String, Path, description = "Axis id (`turntable` on the built-in rig)", example = "turntable")),
    request_body(content = Option<WaitRequest>, description = "Optional; empty means wait until homed"),
    responses((status = 200, description = "Where the axis is now", body = AxisStatus),
        (status = 400, description = "Malformed body", body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 409, description = "Not an axis, busy, e-stop latched (`estopped`), or stopped before homed (`interrupted`)", body = ErrorBody),
        (status = 504, body = ErrorBody)))]
pub async fn home(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Leaseholder(lease): Leaseholder,
    OptionalJson(request): OptionalJson<WaitRequest>,
) -> Result<Json<AxisStatus>, ApiError> {
    state.rig.check_control(lease.as_deref())?;
    let device = state.rig.device(&id)?.clone();
    let wait = request.wait.unwrap_or(true);
    detached(async move { motion::home(&device, wait).await }).await
}

/// Stop an axis where it is, whoever moves it; the body (`{"wait": false}`) may be left out.
#[utoipa::path(post, path = "/api/v1/devices/{id}/stop", tag = "devices",
    params(("id" = String, Path, description = "Axis id (`turntable` on the built-in rig)", example = "turntable")),
    request_body(content = Option<WaitRequest>, description = "Optional; empty means wait until the axis stands"),
    responses((status = 200, description = "Where the axis is now", body = AxisStatus),
        (status = 400, description = "Malformed body", body = ErrorBody),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody), (status = 504, body = ErrorBody)))]
pub async fn stop(
    State(state): State<AppState>,
    Path(id): Path<String>,
    OptionalJson(request): OptionalJson<WaitRequest>,
) -> Result<Json<AxisStatus>, ApiError> {
    let device = state.rig.device(&id)?.clone();
    let wait = request.wait.unwrap_or(true);
    detached(async move { motion::stop(&device, wait).await }).await
}

/// Close the device and open it again from the configuration (after its port vanished, or
/// when it could not be opened at start); the daemon also retries gone devices by itself.
#[utoipa::path(post, path = "/api/v1/devices/{id}/reconnect", tag = "devices",
    params(("id" = String, Path, description = "Device id (`camera`, `turntable`, `lamp`, … on the built-in rig)", example = "camera")),
    responses((status = 200, description = "The reopened device", body = DeviceDescription),
        (status = 404, body = ErrorBody),
        (status = 409, description = "Not reopenable (manual devices stay open), or held by a move or capture (`busy`)", body = ErrorBody),
        (status = 503, description = "Still not there", body = ErrorBody),
        (status = 504, body = ErrorBody)))]
pub async fn reconnect(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Leaseholder(lease): Leaseholder,
) -> Result<Json<DeviceDescription>, ApiError> {
    state.rig.check_control(lease.as_deref())?;
    let device = state.rig.device(&id)?.clone();
    detached(async move {
        device.reconnect().await?;
        if device.kind() == DeviceKind::Axis {
            device.axis()?.axis_status().await?;
        }
        Ok::<_, ApiError>(device.describe())
    })
    .await
}

/// Switch a lamp on or off; `intensity` (0..1) stays as it was when absent.
#[utoipa::path(post, path = "/api/v1/devices/{id}/lamp", tag = "devices",
    params(("id" = String, Path, description = "Lamp id (`lamp` on the built-in rig)", example = "lamp")),
    request_body = LampRequest,
    responses((status = 200, description = "What the lamp reports", body = LampStatus),
        (status = 400, body = ErrorBody), (status = 404, body = ErrorBody),
        (status = 409, description = "Not a lamp, switching on while the e-stop is latched (`estopped`), or while a capture holds the lamp (`busy`)", body = ErrorBody),
        (status = 422, description = "Intensity outside 0..1", body = ErrorBody)))]
pub async fn lamp(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Leaseholder(lease): Leaseholder,
    AppJson(request): AppJson<LampRequest>,
) -> Result<Json<LampStatus>, ApiError> {
    state.rig.check_control(lease.as_deref())?;
    let device = state.rig.device(&id)?;
    if device.kind() != DeviceKind::Lamp {
        return Err(wrong_kind(&id, device.kind(), "a lamp"));
    }
    if let Some(i) = request
        .intensity
        .filter(|i| !(i.is_finite() && (0.0..=1.0).contains(i)))
    {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::OutOfRange,
            format!("intensity {i} outside 0..1 (fraction of full power)"),
        )
        .field("intensity")
        .device(id));
    }
    let intensity = match (request.intensity, device.last_status()) {
        (Some(i), _) => i,
        (None, Some(DeviceStatus::Lamp(s))) => s.intensity,
        (None, _) => device.lamp()?.lamp_status().await?.intensity,
    };
    // Switching off is always allowed, like stop; switching on waits for no capture.
    let _claim = if request.on {
        Some(device.try_claim().ok_or_else(|| {
            ApiError::new(
                StatusCode::CONFLICT,
                ErrorCode::Busy,
                format!("lamp `{id}` is held by a capture; wait for it to end"),
            )
            .device(&id)
        })?)
    } else {
        None
    };
    Ok(Json(device.lamp()?.lamp_set(request.on, intensity).await?))
}

/// Inject a fault into a device that supports it (simulated devices, emulators).
#[utoipa::path(post, path = "/api/v1/devices/{id}/faults", tag = "devices",
    params(("id" = String, Path, description = "Device id (`camera`, `turntable`, `lamp`, … on the built-in rig)", example = "camera")),
    request_body = FaultRequest,
    responses((status = 204, description = "Fault armed"),
        (status = 400, body = ErrorBody), (status = 404, body = ErrorBody),
        (status = 409, description = "The device has no fault injection", body = ErrorBody),
        (status = 422, body = ErrorBody)))]
pub async fn inject_fault(
    State(state): State<AppState>,
    Path(id): Path<String>,
    AppJson(request): AppJson<FaultRequest>,
) -> Result<StatusCode, ApiError> {
    let device = state.rig.device(&id)?;
    let invalid = |field: &str, message: String| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::OutOfRange,
            message,
        )
        .field(field)
        .device(id.clone())
    };
    if request.count == Some(0) {
        return Err(invalid(
            "count",
            "count 0: a fault affects at least one command".into(),
        ));
    }
    if let Some(d) = request
        .duration_s
        .filter(|d| !(d.is_finite() && *d > 0.0 && *d <= 3600.0))
    {
        return Err(invalid(
            "duration_s",
            format!("duration {d} s outside (0, 3600] s"),
        ));
    }
    device.inject_fault(request).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Clear every injected fault (and reconnect a device disconnected by one); a stall in
/// progress on a simulated device ends at once.
#[utoipa::path(delete, path = "/api/v1/devices/{id}/faults", tag = "devices",
    params(("id" = String, Path, description = "Device id (`camera`, `turntable`, `lamp`, … on the built-in rig)", example = "camera")),
    responses((status = 204, description = "Faults cleared"),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody),
        (status = 504, description = "The device did not answer", body = ErrorBody)))]
pub async fn clear_faults(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    let device = state.rig.device(&id)?;
    device.clear_faults().await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Run a device command in a task of its own, so a client that goes away cannot cut it off
/// (between starting an axis and handing it to the task that settles it, or mid-reopen).
async fn detached<T: Send + 'static, E: Into<ApiError> + Send + 'static>(
    command: impl Future<Output = Result<T, E>> + Send + 'static,
) -> Result<Json<T>, ApiError> {
    let answer = tokio::spawn(command)
        .await
        .map_err(|e| ApiError::internal(format!("device task: {e}")))?;
    Ok(Json(answer.map_err(Into::into)?))
}

fn wrong_kind(id: &str, kind: DeviceKind, wanted: &str) -> ApiError {
    ApiError::new(
        StatusCode::CONFLICT,
        ErrorCode::WrongKind,
        format!("device `{id}` is a {kind}, not {wanted}"),
    )
    .device(id)
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;
    use lumitexel_protocol::{DeviceState, FaultKind};

    use crate::api::test_support::*;
    use crate::fake;

    #[tokio::test]
    async fn devices_are_listed_with_kind_driver_state_and_capabilities() {
        let (state, _world, _dir) = fake::state(None);
        let (status, body) = get(&state, "/api/v1/devices").await;
        assert_eq!(status, StatusCode::OK);
        let ids: Vec<&str> = body
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d["id"].as_str().unwrap())
            .collect();
        assert_eq!(ids, ["arm", "camera", "lamp", "turntable"]);
        let camera = &body[1];
        assert_eq!(camera["kind"], "camera");
        assert_eq!(camera["driver"], "fake");
        assert_eq!(camera["state"], "idle");
        assert_eq!(camera["capabilities"]["type"], "camera");
        assert_eq!(camera["capabilities"]["width"], fake::WIDTH);
        assert_eq!(body[3]["capabilities"]["max"], std::f64::consts::TAU);
    }

    #[tokio::test]
    async fn unknown_devices_are_404_naming_the_id() {
        let (state, _world, _dir) = fake::state(None);
        for (status, body) in [
            get(&state, "/api/v1/devices/laser").await,
            post(&state, "/api/v1/devices/laser/move", "{\"position\": 0}").await,
        ] {
            assert_eq!(status, StatusCode::NOT_FOUND);
            assert_eq!(error_of(&body).0, "not_found");
            assert_eq!(body["error"]["device"], "laser");
            assert!(
                body["error"]["message"]
                    .as_str()
                    .unwrap()
                    .contains("`laser`")
            );
        }
    }

    #[tokio::test]
    async fn malformed_bodies_are_400_and_move_nothing() {
        let (state, world, _dir) = fake::state(None);
        for (body, field) in [
            ("{\"position\": ", None),
            ("{\"position\": \"far\"}", Some("position")),
            ("{\"wait\": true}", Some("position")),
            ("{\"position\": 0.5, \"speed\": 1}", Some("speed")),
        ] {
            let (status, answer) = post(&state, "/api/v1/devices/arm/move", body).await;
            assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
            assert_eq!(
                error_of(&answer),
                ("bad_request".to_string(), field.map(str::to_string)),
                "{body}"
            );
        }
        assert!(world.knobs().moves_started.is_empty());
    }

    #[tokio::test]
    async fn a_move_beyond_the_limits_names_position_and_moves_nothing() {
        let (state, world, _dir) = fake::state(None);
        let (status, body) = post(
            &state,
            "/api/v1/devices/turntable/move",
            "{\"position\": 7.0}",
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(
            error_of(&body),
            ("out_of_range".into(), Some("position".into()))
        );
        let message = body["error"]["message"].as_str().unwrap();
        assert!(
            message.contains("6.283185307179586") && message.contains("360.0°"),
            "{message}"
        );
        assert!(world.knobs().moves_started.is_empty());
        let (_, turntable) = get(&state, "/api/v1/devices/turntable").await;
        assert_eq!(turntable["status"]["position"], 0.0);
    }

    #[tokio::test]
    async fn a_move_waits_for_arrival_and_reports_the_measured_position() {
        let (state, _world, _dir) = fake::state(None);
        let (status, body) = post(
            &state,
            "/api/v1/devices/turntable/move",
            "{\"position\": -1.0}",
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{body}");
        assert_eq!(body["position"], -1.0);
        assert_eq!(body["moving"], false);
        let (status, body) = post(
            &state,
            "/api/v1/devices/turntable/move",
            "{\"position\": 1.0, \"wait\": false}",
        )
        .await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(body["moving"], true);
        let (status, body) = post(&state, "/api/v1/devices/turntable/stop", "").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(body["moving"], false);
        let (status, body) = post(&state, "/api/v1/devices/turntable/home", "").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(
            (body["position"].as_f64(), body["homed"].as_bool()),
            (Some(0.0), Some(true))
        );
    }

    #[tokio::test]
    async fn commands_for_another_kind_are_409() {
        let (state, _world, _dir) = fake::state(None);
        let (status, body) = post(&state, "/api/v1/devices/camera/move", "{\"position\": 0}").await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::CONFLICT, "wrong_kind")
        );
        let (status, body) = post(&state, "/api/v1/devices/arm/lamp", "{\"on\": true}").await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::CONFLICT, "wrong_kind")
        );
    }

    #[tokio::test]
    async fn lamp_intensity_is_checked_and_kept_when_absent() {
        let (state, _world, _dir) = fake::state(None);
        let (status, body) = post(
            &state,
            "/api/v1/devices/lamp/lamp",
            "{\"on\": true, \"intensity\": 1.5}",
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(
            error_of(&body),
            ("out_of_range".into(), Some("intensity".into()))
        );
        let (status, body) = post(
            &state,
            "/api/v1/devices/lamp/lamp",
            "{\"on\": true, \"intensity\": 0.25}",
        )
        .await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(body, serde_json::json!({ "on": true, "intensity": 0.25 }));
        let (_, body) = post(&state, "/api/v1/devices/lamp/lamp", "{\"on\": false}").await;
        assert_eq!(body, serde_json::json!({ "on": false, "intensity": 0.25 }));
    }

    #[tokio::test]
    async fn a_stalled_device_times_out_while_the_rest_answer() {
        let (state, world, _dir) = fake::state(None);
        world.stall("arm");
        let (status, body) = post(&state, "/api/v1/devices/arm/move", "{\"position\": 0.5}").await;
        assert_eq!(status, StatusCode::GATEWAY_TIMEOUT, "{body}");
        assert_eq!(error_of(&body).0, "timeout");
        assert_eq!(body["error"]["device"], "arm");
        let (status, _) = get(&state, "/api/v1/health").await;
        assert_eq!(status, StatusCode::OK);
        let (status, body) = post(
            &state,
            "/api/v1/devices/turntable/move",
            "{\"position\": 0.5}",
        )
        .await;
        assert_eq!(
            (status, body["position"].as_f64()),
            (StatusCode::OK, Some(0.5))
        );
        let (_, devices) = get(&state, "/api/v1/devices").await;
        assert_eq!(devices[0]["state"], "faulted");
        assert!(devices[0]["fault"].as_str().unwrap().contains("no answer"));
        world.release("arm");
        let (status, body) = post(&state, "/api/v1/devices/arm/move", "{\"position\": 0.5}").await;
        assert_eq!(
            (status, body["position"].as_f64()),
            (StatusCode::OK, Some(0.5))
        );
        assert_eq!(state.rig.device("arm").unwrap().state(), DeviceState::Idle);
    }

    #[tokio::test]
    async fn faults_are_injected_where_supported_and_refused_elsewhere() {
        let (state, world, _dir) = fake::state(None);
        let body = "{\"fault\": \"busy\", \"count\": 2}";
        let (status, _) = post(&state, "/api/v1/devices/camera/faults", body).await;
        assert_eq!(status, StatusCode::NO_CONTENT);
        assert_eq!(world.knobs().injected.len(), 1);
        assert_eq!(world.knobs().injected[0].1.fault, FaultKind::Busy);
        let (status, body) = post(
            &state,
            "/api/v1/devices/lamp/faults",
            "{\"fault\": \"busy\"}",
        )
        .await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::CONFLICT, "unsupported")
        );
        let (status, body) = post(
            &state,
            "/api/v1/devices/camera/faults",
            "{\"fault\": \"stall\", \"duration_s\": -1}",
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(error_of(&body).1.as_deref(), Some("duration_s"));
        let request = axum::http::Request::delete("/api/v1/devices/camera/faults")
            .body(axum::body::Body::empty());
        let (status, _, _) = send(&state, request.unwrap()).await;
        assert_eq!(status, StatusCode::NO_CONTENT);
        assert!(world.knobs().injected.is_empty());
    }

    #[tokio::test]
    async fn home_and_stop_take_wait_in_an_optional_body_like_move() {
        let (state, _world, _dir) = fake::state(None);
        post(&state, "/api/v1/devices/arm/move", "{\"position\": 1.0}").await;
        let (status, body) = post(&state, "/api/v1/devices/arm/home", "{\"wait\": false}").await;
        assert_eq!(status, StatusCode::OK, "{body}");
        assert_eq!(body["moving"], true, "answered once homing started");
        let (status, body) = post(&state, "/api/v1/devices/arm/stop", "{\"wait\": true}").await;
        assert_eq!(
            (status, &body["moving"]),
            (StatusCode::OK, &serde_json::json!(false))
        );
        let (status, body) = post(&state, "/api/v1/devices/arm/home", "").await;
        assert_eq!(
            (status, &body["homed"]),
            (StatusCode::OK, &serde_json::json!(true))
        );
        assert_eq!(body["position"], 0.0);
        let (status, body) = post(&state, "/api/v1/devices/arm/stop", "{\"wiat\": true}").await;
        assert_eq!(status, StatusCode::BAD_REQUEST);
        assert_eq!(error_of(&body).1.as_deref(), Some("wiat"));
        // The document allows a `null` body where the body is optional.
        for action in ["home", "stop"] {
            let (status, body) =
                post(&state, &format!("/api/v1/devices/arm/{action}"), "null").await;
            assert_eq!(status, StatusCode::OK, "{action}: {body}");
        }
    }

    #[tokio::test]
    async fn a_stalled_simulated_device_is_cleared_at_once() {
        let (state, _dir) = fake::sim_state();
        let (status, _) = post(
            &state,
            "/api/v1/devices/turntable/faults",
            "{\"fault\": \"stall\", \"count\": 2, \"duration_s\": 3600}",
        )
        .await;
        assert_eq!(status, StatusCode::NO_CONTENT);
        let (status, body) = post(
            &state,
            "/api/v1/devices/turntable/move",
            "{\"position\": 0.2}",
        )
        .await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::GATEWAY_TIMEOUT, "timeout")
        );
        let request = axum::http::Request::delete("/api/v1/devices/turntable/faults")
            .body(axum::body::Body::empty());
        let (status, _, body) = send(&state, request.unwrap()).await;
        assert_eq!(
            status,
            StatusCode::NO_CONTENT,
            "{}",
            String::from_utf8_lossy(&body)
        );
        let (status, body) = post(
            &state,
            "/api/v1/devices/turntable/move",
            "{\"position\": 0.2}",
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{body}");
        assert!((body["position"].as_f64().unwrap() - 0.2).abs() < 1e-9);
    }
}
