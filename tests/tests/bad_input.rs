//! Bad requests get a 4xx JSON error naming the field or device, and change nothing.

use lumitexel_simulator::Joint;
use lumitexel_simulator::world::lock;
use lumitexel_tests::{Reply, TestDaemon, small_rig};

fn daemon() -> TestDaemon {
    TestDaemon::start(small_rig(64, 48))
}

fn assert_error(reply: &Reply, status: u16, code: &str, mentions: &[&str]) {
    assert_eq!(reply.status, status, "{:?}", reply.body);
    assert_eq!(reply.error_code(), code, "{:?}", reply.body);
    for word in mentions {
        assert!(
            reply.error_message().contains(word),
            "message {:?} should mention {word}",
            reply.error_message()
        );
    }
}

fn turntable(daemon: &TestDaemon) -> (f64, f64, bool) {
    let world = lock(&daemon.world);
    (
        world.commanded_position(Joint::Turntable),
        world.true_position(Joint::Turntable),
        world.is_moving(Joint::Turntable),
    )
}

fn no_captures(daemon: &TestDaemon) {
    let listed = daemon.get("/api/v1/captures");
    assert_eq!(listed.status, 200);
    assert_eq!(
        listed.body.as_array().map(Vec::len),
        Some(0),
        "{:?}",
        listed.body
    );
    let folder = daemon.data_dir().join("captures");
    let entries = std::fs::read_dir(&folder).map(|d| d.count()).unwrap_or(0);
    assert_eq!(entries, 0, "nothing may be written to {}", folder.display());
}

#[test]
fn malformed_json_is_rejected_and_nothing_moves() {
    let daemon = daemon();
    let before = turntable(&daemon);
    let reply = daemon.post("/api/v1/devices/turntable/move", r#"{"position": 1.0"#);
    assert_error(&reply, 400, "bad_request", &[]);
    let reply = daemon.post("/api/v1/devices/turntable/move", r#"{"position": "far"}"#);
    assert_error(&reply, 400, "bad_request", &["position"]);
    assert_eq!(reply.body["error"]["field"], "position");
    assert_eq!(turntable(&daemon), before);
}

#[test]
fn an_unknown_device_is_named_in_a_404() {
    let daemon = daemon();
    let reply = daemon.post("/api/v1/devices/rotator/move", r#"{"position": 1.0}"#);
    assert_error(&reply, 404, "not_found", &["rotator"]);
    let reply = daemon.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "webcam", "exposures_s": [0.01]}"#,
    );
    assert_eq!(reply.status, 404, "{:?}", reply.body);
    assert!(reply.error_message().contains("webcam"));
    no_captures(&daemon);
}

#[test]
fn a_target_beyond_the_limits_names_the_field_and_moves_nothing() {
    let daemon = daemon();
    let before = turntable(&daemon);
    let reply = daemon.post("/api/v1/devices/turntable/move", r#"{"position": 100.0}"#);
    assert_error(&reply, 422, "out_of_range", &["position"]);
    assert_eq!(reply.body["error"]["field"], "position");
    assert_eq!(turntable(&daemon), before);
    let arc = lock(&daemon.world).commanded_position(Joint::CameraElevation);
    let reply = daemon.post("/api/v1/devices/camera_arc/move", r#"{"position": -0.5}"#);
    assert_error(&reply, 422, "out_of_range", &["position"]);
    assert_eq!(
        lock(&daemon.world).commanded_position(Joint::CameraElevation),
        arc
    );
}

#[test]
fn a_negative_exposure_names_the_field_and_captures_nothing() {
    let daemon = daemon();
    let reply = daemon.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01, -0.5]}"#,
    );
    assert!(
        reply.status == 400 || reply.status == 422,
        "{:?}",
        reply.body
    );
    assert_eq!(
        reply.body["error"]["field"], "exposures_s[1]",
        "{:?}",
        reply.body
    );
    let reply = daemon.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [100.0]}"#,
    );
    assert!(
        reply.status == 400 || reply.status == 422,
        "{:?}",
        reply.body
    );
    no_captures(&daemon);
}

#[test]
fn a_lamp_intensity_out_of_range_changes_nothing() {
    let daemon = daemon();
    let before = lock(&daemon.world).lamp();
    let reply = daemon.post(
        "/api/v1/devices/lamp/lamp",
        r#"{"on": true, "intensity": 1.5}"#,
    );
    assert!(
        reply.status == 400 || reply.status == 422,
        "{:?}",
        reply.body
    );
    assert_eq!(reply.body["error"]["field"], "intensity");
    assert_eq!(lock(&daemon.world).lamp(), before);
}

#[test]
fn a_token_is_required_once_set() {
    let daemon = TestDaemon::start_with_token(small_rig(64, 48), Some("s3cret"));
    let reply = daemon.get("/api/v1/health");
    assert_eq!(reply.status, 401, "{:?}", reply.body);
    assert_eq!(reply.error_code(), "unauthorized");
    let (status, _, _) = daemon.get_raw("/api/v1/health", &[("authorization", "Bearer s3cret")]);
    assert_eq!(status, 200);
    let (status, _, _) = daemon.get_raw("/api/v1/health", &[("authorization", "Bearer wrong")]);
    assert_eq!(status, 401);
}
