//! Wedge recovery end to end: a simulated camera wedged by fault injection (every command
//! answers "PTP Device Busy" until reset) is reset by the daemon's recovery policy and the
//! capture succeeds without a daemon restart; a wedge that outlasts the resets fails the
//! capture with a typed `busy` error within the policy's bound.

use std::time::{Duration, Instant};

use lumitexel_tests::{TestDaemon, small_rig};
use serde_json::Value;

/// Seconds the camera's commands may take beyond the exposure; recovery waits stay within half.
const TIMEOUT_S: f64 = 4.0;
const RESETS: i64 = 3;

fn daemon() -> TestDaemon {
    let mut rig = small_rig(64, 48);
    let camera = rig["devices"]["camera"]
        .as_table_mut()
        .expect("camera table");
    camera.insert("timeout_s".into(), TIMEOUT_S.into());
    let recovery: toml::Table =
        toml::from_str(&format!("resets = {RESETS}\nbackoff_s = 0.02")).expect("recovery table");
    camera.insert("recovery".into(), recovery.into());
    TestDaemon::start(rig)
}

fn wedge(daemon: &TestDaemon, resets_needed: u32) {
    let reply = daemon.post(
        "/api/v1/devices/camera/faults",
        &format!(r#"{{"fault": "wedge", "count": {resets_needed}}}"#),
    );
    assert!(reply.status < 300, "{reply:?}");
}

const CAPTURE: &str = r#"{"camera": "camera", "exposures_s": [0.01, 0.02]}"#;

#[test]
fn a_wedged_camera_is_reset_and_the_capture_succeeds_without_a_restart() {
    let daemon = daemon();
    let before = daemon.post("/api/v1/captures?wait=true", CAPTURE);
    assert_eq!(before.status, 201, "{:?}", before.body);

    // Two resets bring it back: within the first command's three.
    wedge(&daemon, 2);
    let wedged = daemon.get("/api/v1/devices/camera");
    assert_eq!(wedged.body["driver"], "sim");
    let capture = daemon.post("/api/v1/captures?wait=true", CAPTURE);
    assert_eq!(capture.status, 201, "recovered: {:?}", capture.body);
    let frames = capture.body["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), 2);
    let sequences: Vec<u64> = frames
        .iter()
        .map(|f| f["sequence"].as_u64().expect("sequence"))
        .collect();
    let last_before = before.body["frames"][1]["sequence"]
        .as_u64()
        .expect("sequence");
    assert_eq!(
        sequences,
        [last_before + 1, last_before + 2],
        "the same camera, reset, not re-created"
    );
    assert!(
        frames.iter().all(|f| f.get("retakes").is_none()),
        "recovered inside the command, not by retaking: {frames:?}"
    );
    assert_eq!(
        daemon.get("/api/v1/devices/camera").body["state"],
        "idle",
        "the camera is usable again"
    );

    // A wedge that comes back later is reset again.
    wedge(&daemon, 1);
    let again = daemon.post("/api/v1/captures?wait=true", CAPTURE);
    assert_eq!(again.status, 201, "{:?}", again.body);
}

#[test]
fn a_wedge_that_outlasts_the_resets_fails_with_a_typed_error_in_bounded_time() {
    let daemon = daemon();
    wedge(&daemon, 1000);
    let start = Instant::now();
    let failed = daemon.post("/api/v1/captures?wait=true", CAPTURE);
    let took = start.elapsed();
    assert_eq!(failed.status, 409, "{:?}", failed.body);
    assert_eq!(failed.error_code(), "busy");
    let message = failed.error_message();
    assert!(message.contains("PTP Device Busy"), "{message}");
    assert!(
        message.contains(&format!("still failing after {RESETS} resets")),
        "{message}"
    );
    assert_eq!(
        failed.body["error"]["device"], "camera",
        "{:?}",
        failed.body
    );
    // Bound: the first frame's configure and its one retake, each within half the timeout.
    assert!(
        took < Duration::from_secs_f64(2.0 * TIMEOUT_S),
        "gave up after {took:?}"
    );
    let camera = daemon.get("/api/v1/devices/camera");
    assert_ne!(
        camera.body["state"],
        Value::from("disconnected"),
        "{:?}",
        camera.body
    );

    // The daemon keeps serving; once the camera answers again, captures work.
    assert_eq!(daemon.get("/api/v1/health").status, 200);
    assert!(daemon.delete("/api/v1/devices/camera/faults") < 300);
    let ok = daemon.post("/api/v1/captures?wait=true", CAPTURE);
    assert_eq!(ok.status, 201, "{:?}", ok.body);
}
