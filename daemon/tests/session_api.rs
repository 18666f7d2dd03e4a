//! Sessions over the API against a served small simulated rig: a session owns the rig (a
//! client's move gets 409), the e-stop still works and pauses it, a camera lost in the middle
//! of a bracket is retried and then pauses it with the fault, and each time resume completes
//! it; a daemon restarted under an unfinished session goes on with it.

mod common;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{Served, get, post, request, serve_with, small_rig};
use serde_json::Value;

const SESSION: &str =
    r#"{"views": 3, "planning_atlas": 32, "model_atlas": 64, "heldout": 1, "seed": 2}"#;

fn json(body: &str) -> Value {
    serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body}"))
}

fn session(served: &Served, id: &str) -> Value {
    let (status, body) = get(&served.address, &format!("/api/v1/sessions/{id}"));
    assert_eq!(status, 200, "{body}");
    json(&body)
}

/// Poll the session until `done` says so; panics with its last state after `limit`.
fn wait_until(served: &Served, id: &str, limit: Duration, done: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + limit;
    loop {
        let s = session(served, id);
        if done(&s) {
            return s;
        }
        assert!(Instant::now() < deadline, "gave up waiting: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A daemon on a small simulated rig in `dir` with a session started: it and the session's id.
fn served_session(dir: &Path) -> (Served, String) {
    let rig = small_rig(dir, 320, 240);
    let served = serve_with(&dir.join("data"), &["--config", &rig], Stdio::null());
    let (status, body) = post(&served.address, "/api/v1/sessions", SESSION);
    assert_eq!(status, 202, "{body}");
    let id = json(&body)["id"].as_str().unwrap().to_owned();
    (served, id)
}

fn capturing(s: &Value) -> bool {
    s["step"]
        .as_str()
        .is_some_and(|step| step.contains("capturing"))
}

#[test]
fn a_session_owns_the_rig_pauses_on_estop_and_faults_and_completes_on_resume() {
    let dir = tempfile::tempdir().unwrap();
    let (served, id) = served_session(dir.path());
    assert_eq!(session(&served, &id)["views"], 3);

    // Another client's move and capture are refused while the session runs; stop is not.
    wait_until(&served, &id, Duration::from_secs(60), capturing);
    let (status, body) = post(
        &served.address,
        "/api/v1/devices/turntable/move",
        r#"{"position": 0.5}"#,
    );
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("owns the rig"), "{body}");
    let (status, body) = post(
        &served.address,
        "/api/v1/captures",
        r#"{"camera": "camera", "exposures_s": [0.01]}"#,
    );
    assert_eq!(status, 409, "{body}");
    let (status, body) = post(&served.address, "/api/v1/sessions", SESSION);
    assert_eq!(status, 409, "a second session: {body}");

    // The e-stop works and pauses the session with a fault saying so.
    let (status, body) = post(&served.address, "/api/v1/estop", "");
    assert!(status == 200 || status == 202, "{status} {body}");
    let paused = wait_until(&served, &id, Duration::from_secs(60), |s| {
        s["state"] == "paused"
    });
    assert!(
        paused["fault"].as_str().unwrap().contains("e-stop"),
        "{paused}"
    );
    let (status, body) = post(
        &served.address,
        "/api/v1/sessions/{id}/resume".replace("{id}", &id).as_str(),
        "",
    );
    assert_eq!(
        status, 202,
        "resume while latched starts, and pauses again: {body}"
    );
    wait_until(&served, &id, Duration::from_secs(60), |s| {
        s["state"] == "paused"
    });
    let (status, body) = post(&served.address, "/api/v1/estop/reset", "");
    assert!(status < 300, "{status} {body}");
    let (status, body) = post(
        &served.address,
        &format!("/api/v1/sessions/{id}/resume"),
        "",
    );
    assert_eq!(status, 202, "{body}");

    // The camera disconnects in the middle of a bracket: retried, then paused naming it.
    wait_until(&served, &id, Duration::from_secs(60), capturing);
    let (status, body) = post(
        &served.address,
        "/api/v1/devices/camera/faults",
        r#"{"fault": "disconnect"}"#,
    );
    assert_eq!(status, 204, "{body}");
    let paused = wait_until(&served, &id, Duration::from_secs(120), |s| {
        s["state"] == "paused"
    });
    let fault = paused["fault"].as_str().unwrap();
    assert!(
        fault.contains("camera") && fault.contains("retries"),
        "{paused}"
    );
    let (status, body) = request(
        &served.address,
        "DELETE",
        "/api/v1/devices/camera/faults",
        "",
    );
    assert!(status < 300, "{status} {body}");
    // Plugged back in: reopened at once rather than at the reconnector's next try.
    let (status, body) = post(&served.address, "/api/v1/devices/camera/reconnect", "");
    assert_eq!(status, 200, "{body}");
    let (status, body) = post(
        &served.address,
        &format!("/api/v1/sessions/{id}/resume"),
        "",
    );
    assert_eq!(status, 202, "{body}");
    let done = wait_until(&served, &id, Duration::from_secs(300), |s| {
        s["state"] == "done" || s["state"] == "failed"
    });
    assert_eq!(done["state"], "done", "{done}");
    assert_eq!(done["views_done"], 3);
    let folder = Path::new(done["folder"].as_str().unwrap());
    let report: Value =
        serde_json::from_slice(&std::fs::read(folder.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["views_captured"], 3);
    assert_eq!(report["views_registered"], 3, "{report}");
    let journal = std::fs::read_to_string(folder.join("journal.jsonl")).unwrap();
    assert_eq!(journal.matches("\"step\":\"captured\"").count(), 3);

    // (HEAD: the PNG's bytes are no text for this client.)
    let (status, body) = request(
        &served.address,
        "HEAD",
        &format!("/api/v1/sessions/{id}/pictures/uncertainty.png"),
        "",
    );
    assert_eq!(status, 200, "{body}");
    let (status, _) = get(
        &served.address,
        &format!("/api/v1/sessions/{id}/pictures/../report.json"),
    );
    assert_eq!(status, 404);

    // With the session done the rig is free again.
    let (status, body) = post(
        &served.address,
        "/api/v1/devices/turntable/move",
        r#"{"position": 0.5}"#,
    );
    assert_eq!(status, 200, "{body}");
}

/// Killed with a session under way, a restarted daemon lists it and completes it.
#[test]
fn a_restarted_daemon_goes_on_with_an_unfinished_session() {
    let dir = tempfile::tempdir().unwrap();
    let (served, id) = served_session(dir.path());
    wait_until(&served, &id, Duration::from_secs(120), |s| {
        s["views_done"].as_u64().unwrap_or(0) >= 1
    });
    drop(served); // SIGKILL
    let rig = dir.path().join("rig.toml").display().to_string();
    let served = serve_with(&dir.path().join("data"), &["--config", &rig], Stdio::null());
    let (status, body) = get(&served.address, "/api/v1/sessions");
    assert_eq!(status, 200, "{body}");
    assert!(body.contains(&id), "{body}");
    let done = wait_until(&served, &id, Duration::from_secs(300), |s| {
        s["state"] == "done" || s["state"] == "failed"
    });
    assert_eq!(done["state"], "done", "{done}");
    assert_eq!(done["views_done"], 3);
}

/// The session's open prompts, once there is one (bounded wait).
fn open_prompt(served: &Served, id: &str, limit: Duration) -> Value {
    let deadline = Instant::now() + limit;
    loop {
        let (status, body) = get(&served.address, &format!("/api/v1/sessions/{id}/prompt"));
        assert_eq!(status, 200, "{body}");
        let prompts = json(&body);
        if let Some(first) = prompts.as_array().and_then(|p| p.first()) {
            return first.clone();
        }
        let s = session(served, id);
        assert!(Instant::now() < deadline, "no prompt came: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A manual session over the API: its placement waits at `/sessions/{id}/prompt` with the two
/// previews written; a pause withdraws the prompt and pauses the session; resumed, the same
/// placement is asked again; confirming each one (no body needed) takes the session to done.
#[test]
fn a_manual_session_waits_for_confirmation_pauses_while_asking_and_completes() {
    let dir = tempfile::tempdir().unwrap();
    let rig = small_rig(dir.path(), 320, 240);
    let served = serve_with(&dir.path().join("data"), &["--config", &rig], Stdio::null());
    let (status, body) = post(
        &served.address,
        "/api/v1/sessions",
        r#"{"views": 2, "simulated_operator": true}"#,
    );
    assert_eq!(
        status, 422,
        "a simulated person without a manual session: {body}"
    );
    assert!(body.contains("simulated_operator"), "{body}");
    let options = r#"{"views": 2, "planning_atlas": 32, "model_atlas": 64, "heldout": 1, "seed": 4, "manual": true}"#;
    let (status, body) = post(&served.address, "/api/v1/sessions", options);
    assert_eq!(status, 202, "{body}");
    let id = json(&body)["id"].as_str().unwrap().to_owned();
    let folder = std::path::PathBuf::from(json(&body)["folder"].as_str().unwrap());

    let first = open_prompt(&served, &id, Duration::from_secs(60));
    let placement = &first["placement"];
    assert_eq!(placement["step"], "silhouette", "{first}");
    assert_eq!(placement["view"], 0);
    assert!(placement["camera"]["distance_m"].as_f64().unwrap() > 0.0);
    assert!(first["message"].as_str().unwrap().contains("azimuth"));
    for name in ["prompt_camera.png", "prompt_light.png"] {
        let bytes = std::fs::read(folder.join("plan").join(name)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{name}");
    }
    assert!(
        session(&served, &id)["step"]
            .as_str()
            .unwrap()
            .contains("waiting for the operator")
    );
    // Not this session's prompt, or none: 404.
    let (status, _) = post(
        &served.address,
        &format!("/api/v1/sessions/{id}/prompt/nothing-open"),
        "",
    );
    assert_eq!(status, 404);

    // Paused while asking: the prompt is withdrawn; resumed, the same placement is asked again.
    let (status, body) = post(&served.address, &format!("/api/v1/sessions/{id}/pause"), "");
    assert_eq!(status, 202, "{body}");
    wait_until(&served, &id, Duration::from_secs(30), |s| {
        s["state"] == "paused"
    });
    let (_, body) = get(&served.address, &format!("/api/v1/sessions/{id}/prompt"));
    assert_eq!(json(&body), Value::Array(vec![]), "withdrawn on pause");
    let (status, body) = post(
        &served.address,
        &format!("/api/v1/sessions/{id}/resume"),
        "",
    );
    assert_eq!(status, 202, "{body}");
    let again = open_prompt(&served, &id, Duration::from_secs(60));
    assert_eq!(again["id"], first["id"]);

    // Each placement confirmed as it comes (nobody moves the simulated rig: registration finds
    // the camera where it stood).
    let deadline = Instant::now() + Duration::from_secs(300);
    let mut confirmed = 0;
    while session(&served, &id)["state"] != "done" {
        assert!(Instant::now() < deadline, "{}", session(&served, &id));
        let (_, body) = get(&served.address, &format!("/api/v1/sessions/{id}/prompt"));
        if let Some(prompt) = json(&body).as_array().and_then(|p| p.first()).cloned() {
            let pid = prompt["id"].as_str().unwrap();
            let (status, body) = post(
                &served.address,
                &format!("/api/v1/sessions/{id}/prompt/{pid}"),
                "",
            );
            assert_eq!(status, 200, "{body}");
            assert_eq!(json(&body)["outcome"], "done");
            confirmed += 1;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(confirmed >= 2, "{confirmed} placements confirmed");
    let report: Value =
        serde_json::from_slice(&std::fs::read(folder.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["views_captured"], 2);
}
