//! What must never happen around a capture, tried on purpose: frames after an e-stop, a
//! capture while it is latched, a move or lamp switch in the middle of one, an unmarked
//! half-written folder, a master dark from a capture that did not finish.

use axum::http::StatusCode;
use lumitexel_protocol::{CaptureRecord, DarkOrigin, Event};

use crate::api::test_support::*;
use crate::fake;
use crate::storage::{INCOMPLETE_FILE, RECORD_FILE};

const TWENTY_EXPOSURES: &str = r#"{"camera": "camera", "exposures_s": [0.001, 0.0011, 0.0012, 0.0013, 0.0014, 0.0015, 0.0016, 0.0017, 0.0018, 0.0019, 0.002, 0.0021, 0.0022, 0.0023, 0.0024, 0.0025, 0.0026, 0.0027, 0.0028, 0.0029]}"#;

fn frames_on_disk(folder: &std::path::Path) -> usize {
    std::fs::read_dir(folder)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name().into_string().unwrap();
            name.starts_with("frame_") && name.ends_with(".png")
        })
        .count()
}

fn only_folder(root: &std::path::Path) -> std::path::PathBuf {
    let folders: Vec<_> = std::fs::read_dir(root.join("captures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(folders.len(), 1, "{folders:?}");
    folders[0].clone()
}

/// A twenty-frame capture (`?wait=true`) in a task of its own, once frame `index` is stored.
async fn twenty_frames_until(
    state: &crate::api::AppState,
    index: u32,
) -> tokio::task::JoinHandle<(StatusCode, serde_json::Value)> {
    let mut events = state.events.subscribe();
    let capturing = tokio::spawn({
        let state = state.clone();
        async move { post(&state, "/api/v1/captures?wait=true", TWENTY_EXPOSURES).await }
    });
    loop {
        if let Event::FrameStored { index: stored, .. } = events.recv().await.unwrap()
            && stored == index
        {
            return capturing;
        }
    }
}

#[tokio::test]
async fn an_estop_ends_a_twenty_frame_capture_within_one_frame_and_marks_it_aborted() {
    let (state, _world, dir) = fake::state(None);
    // E-stop through the API once the fifth frame is stored.
    let capturing = twenty_frames_until(&state, 4).await;
    let (status, _) = post(&state, "/api/v1/estop", "").await;
    assert_eq!(status, StatusCode::OK);
    let folder = only_folder(dir.path());
    let at_estop = frames_on_disk(&folder);
    let (status, body) = capturing.await.unwrap();
    assert_eq!(
        (status, error_of(&body).0.as_str()),
        (StatusCode::CONFLICT, "aborted"),
        "{body}"
    );
    let taken = frames_on_disk(&folder);
    assert!(
        taken <= at_estop + 1 && taken < 20,
        "{taken} frames on disk, {at_estop} when the e-stop answered"
    );
    assert!(!folder.join(RECORD_FILE).exists());
    let (_, listed) = get(&state, "/api/v1/captures").await;
    assert_eq!(listed, serde_json::json!([]));
    let (_, incomplete) = get(&state, "/api/v1/captures/incomplete").await;
    assert_eq!(incomplete[0]["state"], "aborted", "{incomplete}");
    assert!(
        incomplete[0]["reason"]
            .as_str()
            .unwrap()
            .contains("emergency stop"),
        "{incomplete}"
    );
    assert_eq!(
        incomplete[0]["files"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|f| {
                let name = f["name"].as_str().unwrap();
                name.starts_with("frame_") && name.ends_with(".png")
            })
            .count(),
        taken
    );

    // Latched: no capture, no move, no lamp on; and no folder is made for the refusal.
    let (status, body) = post(&state, "/api/v1/captures?wait=true", TWENTY_EXPOSURES).await;
    assert_eq!(
        (status, error_of(&body).0.as_str()),
        (StatusCode::CONFLICT, "estopped"),
        "{body}"
    );
    let (status, body) = post(
        &state,
        "/api/v1/devices/turntable/move",
        r#"{"position": 1.0}"#,
    )
    .await;
    assert_eq!(
        (status, error_of(&body).0.as_str()),
        (StatusCode::CONFLICT, "estopped")
    );
    let (status, body) = post(&state, "/api/v1/devices/lamp/lamp", r#"{"on": true}"#).await;
    assert_eq!(
        (status, error_of(&body).0.as_str()),
        (StatusCode::CONFLICT, "estopped")
    );
    assert_eq!(
        std::fs::read_dir(dir.path().join("captures"))
            .unwrap()
            .count(),
        1
    );

    let (status, _) = post(&state, "/api/v1/estop/reset", "").await;
    assert_eq!(status, StatusCode::OK);
    let (status, body) = post(
        &state,
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01]}"#,
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
}

/// What `stalled_capture` hands back: the state, the world, the data folder, the capture.
type Stalled = (
    crate::api::AppState,
    std::sync::Arc<fake::FakeWorld>,
    tempfile::TempDir,
    tokio::task::JoinHandle<(StatusCode, serde_json::Value)>,
);

/// A capture of `body` (with `?wait=true`) held inside its first exposure by a stalled camera,
/// patient enough to outlast the stall; release it with `world.release("camera")`.
async fn stalled_capture(body: &'static str) -> Stalled {
    let rig = fake::FAKE_RIG_TOML.replacen("timeout_s = 0.5", "timeout_s = 60", 1);
    let (state, world, dir) = fake::state_of(&rig, None);
    world.stall("camera");
    let capturing = tokio::spawn({
        let state = state.clone();
        async move { post(&state, "/api/v1/captures?wait=true", body).await }
    });
    while world.blocked("camera") == 0 {
        tokio::task::yield_now().await;
    }
    (state, world, dir, capturing)
}

#[tokio::test]
async fn an_estop_while_the_camera_exposes_discards_that_frame() {
    let (state, world, dir, capturing) =
        stalled_capture(r#"{"camera": "camera", "exposures_s": [0.01, 0.02]}"#).await;
    state.rig.emergency_stop("test").await;
    world.release("camera");
    let (status, body) = capturing.await.unwrap();
    assert_eq!(
        (status, error_of(&body).0.as_str()),
        (StatusCode::CONFLICT, "aborted"),
        "{body}"
    );
    assert_eq!(frames_on_disk(&only_folder(dir.path())), 0);
}

#[tokio::test]
async fn moves_and_lamp_switches_during_a_capture_are_refused_and_do_not_spoil_it() {
    let (state, world, _dir, capturing) =
        stalled_capture(r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
    for (uri, body) in [
        ("/api/v1/devices/turntable/move", r#"{"position": 1.0}"#),
        ("/api/v1/devices/arm/home", "{}"),
        ("/api/v1/devices/lamp/lamp", r#"{"on": true}"#),
    ] {
        let (status, answer) = post(&state, uri, body).await;
        assert_eq!(
            (status, error_of(&answer).0.as_str()),
            (StatusCode::CONFLICT, "busy"),
            "{uri}: {answer}"
        );
    }
    let (_, incomplete) = get(&state, "/api/v1/captures/incomplete").await;
    assert_eq!(incomplete[0]["state"], "running");
    let id = incomplete[0]["id"].as_str().unwrap().to_string();
    let (status, _) = delete(&state, &format!("/api/v1/captures/{id}")).await;
    assert_eq!(
        status,
        StatusCode::CONFLICT,
        "a running capture is not removed"
    );
    world.release("camera");
    let (status, body) = capturing.await.unwrap();
    assert_eq!(status, StatusCode::CREATED, "{body}");
    assert!(world.knobs().moves_started.is_empty());
    let (_, incomplete) = get(&state, "/api/v1/captures/incomplete").await;
    assert_eq!(incomplete, serde_json::json!([]));
}

#[tokio::test]
async fn unfinished_copied_and_failed_folders_are_listed_and_removed_on_request() {
    let (state, world, dir) = fake::state(None);
    let (status, body) = post(
        &state,
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01]}"#,
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let record: CaptureRecord = serde_json::from_value(body).unwrap();
    let captures = dir.path().join("captures");
    let complete = captures.join(&record.id);
    assert!(
        !complete.join(INCOMPLETE_FILE).exists(),
        "the marker goes once the record is in"
    );

    // A copy of a complete folder under another name is not a second capture.
    let copy = captures.join("20990101-000000-000");
    std::fs::create_dir(&copy).unwrap();
    for entry in std::fs::read_dir(&complete).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), copy.join(entry.file_name())).unwrap();
    }
    // A folder a killed daemon left: its marker says running, a file is half written.
    let killed = captures.join("20990101-000000-001");
    std::fs::create_dir(&killed).unwrap();
    std::fs::write(
        killed.join(INCOMPLETE_FILE),
        r#"{"state": "running", "camera": "camera", "started_unix_s": 1.0}"#,
    )
    .unwrap();
    std::fs::write(killed.join(".part-frame_000.png"), [0u8; 10]).unwrap();
    // A capture that fails on the rig changing.
    world.knobs().nudge_on_frame = Some(("turntable".into(), 0.1));
    let (status, _) = post(
        &state,
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01]}"#,
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT);

    let (_, listed) = get(&state, "/api/v1/captures").await;
    assert_eq!(listed.as_array().unwrap().len(), 1, "{listed}");
    assert_eq!(listed[0]["id"], record.id.as_str());
    let (status, copied) = get(&state, "/api/v1/captures/20990101-000000-000").await;
    assert_eq!(
        (status, &copied["state"]),
        (StatusCode::OK, &"damaged".into())
    );
    assert!(copied["record"].is_null(), "{copied}");
    let (_, incomplete) = get(&state, "/api/v1/captures/incomplete").await;
    let states: Vec<(&str, &str)> = incomplete
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["id"].as_str().unwrap(), c["state"].as_str().unwrap()))
        .collect();
    assert_eq!(states.len(), 3, "{incomplete}");
    assert!(
        states.contains(&("20990101-000000-000", "damaged")),
        "{states:?}"
    );
    assert!(
        states.contains(&("20990101-000000-001", "interrupted")),
        "{states:?}"
    );
    assert!(states.iter().any(|(_, s)| *s == "failed"), "{states:?}");
    let killed_entry = incomplete
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["id"] == "20990101-000000-001")
        .unwrap();
    assert_eq!(killed_entry["files"][0]["partial"], true, "{killed_entry}");
    assert_eq!(
        killed_entry["bytes"],
        10 + killed.join(INCOMPLETE_FILE).metadata().unwrap().len()
    );

    let (status, body) = delete(&state, &format!("/api/v1/captures/{}", record.id)).await;
    assert_eq!(
        (status, error_of(&body).0.as_str()),
        (StatusCode::CONFLICT, "complete")
    );
    for (id, _) in &states {
        let (status, body) = delete(&state, &format!("/api/v1/captures/{id}")).await;
        assert_eq!(status, StatusCode::NO_CONTENT, "{id}: {body}");
    }
    let (_, incomplete) = get(&state, "/api/v1/captures/incomplete").await;
    assert_eq!(incomplete, serde_json::json!([]));
    assert_eq!(std::fs::read_dir(&captures).unwrap().count(), 1);
    let (status, _) = delete(&state, "/api/v1/captures/nope").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn a_capture_that_does_not_finish_adds_no_master_to_the_dark_library() {
    let (state, world, dir) = fake::state(None);
    let body = r#"{"camera": "camera", "exposures_s": [0.01, 0.1], "darks": 2, "hdr": true}"#;
    // The rig changes during the capture: its darks are taken, but it fails.
    world.knobs().nudge_on_frame = Some(("turntable".into(), 0.1));
    let (status, answer) = post(&state, "/api/v1/captures?wait=true", body).await;
    assert_eq!(
        (status, error_of(&answer).0.as_str()),
        (StatusCode::CONFLICT, "rig_changed"),
        "{answer}"
    );
    let library = dir.path().join("darks/camera");
    let staged: Vec<_> = std::fs::read_dir(&library)
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.file_name()).collect())
        .unwrap_or_default();
    assert!(
        staged
            .iter()
            .all(|n| !n.to_string_lossy().ends_with(".exr")),
        "the failed capture's masters are removed again: {staged:?}"
    );
    let index = library.join("index.json");
    if let Ok(text) = std::fs::read_to_string(&index) {
        let parsed: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(parsed["masters"], serde_json::json!([]), "{text}");
    }
    world.knobs().nudge_on_frame = None;
    let (status, answer) = post(&state, "/api/v1/captures?wait=true", body).await;
    assert_eq!(status, StatusCode::CREATED, "{answer}");
    let record: CaptureRecord = serde_json::from_value(answer).unwrap();
    let library = record.dark_library.unwrap();
    assert!(
        library
            .masters
            .iter()
            .all(|m| m.origin == DarkOrigin::Taken),
        "nothing of the failed capture is reused: {:?}",
        library.masters
    );
    // Once complete, its masters serve the next capture.
    let (_, answer) = post(&state, "/api/v1/captures?wait=true", body).await;
    let record: CaptureRecord = serde_json::from_value(answer).unwrap();
    assert!(
        record
            .dark_library
            .unwrap()
            .masters
            .iter()
            .all(|m| m.origin == DarkOrigin::Reused)
    );
}

/// Poll `GET /api/v1/captures/{id}` until the capture has ended.
async fn until_ended(state: &crate::api::AppState, id: &str) -> serde_json::Value {
    loop {
        let (status, job) = get(state, &format!("/api/v1/captures/{id}")).await;
        assert_eq!(status, StatusCode::OK, "{job}");
        if job["state"] != "running" {
            return job;
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
}

#[tokio::test]
async fn a_capture_is_a_job_answered_at_once_with_progress_then_the_record() {
    let (state, _world, dir) = fake::state(None);
    let request = axum::http::Request::post("/api/v1/captures")
        .header("content-type", "application/json")
        .body(axum::body::Body::from(TWENTY_EXPOSURES))
        .unwrap();
    let (status, headers, body) = send(&state, request).await;
    assert_eq!(status, StatusCode::ACCEPTED);
    let job: serde_json::Value = serde_json::from_slice(&body).unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(
        headers["location"],
        format!("/api/v1/captures/{id}").as_str()
    );
    assert_eq!(job["state"], "running");
    assert_eq!(job["frames_total"], 20);
    let mut seen_progress = Vec::new();
    let ended = loop {
        let (_, job) = get(&state, &format!("/api/v1/captures/{id}")).await;
        seen_progress.push(job["frames_done"].as_u64().unwrap());
        if job["state"] != "running" {
            break job;
        }
        tokio::time::sleep(std::time::Duration::from_millis(2)).await;
    };
    assert_eq!(ended["state"], "complete", "{ended}");
    assert_eq!(ended["frames_done"], 20);
    assert_eq!(ended["record"]["frames"].as_array().unwrap().len(), 20);
    assert!(
        seen_progress.windows(2).all(|w| w[0] <= w[1]),
        "{seen_progress:?}"
    );
    // After a restart the job is gone; the folder still answers as complete.
    let reopened = crate::api::AppState::new(
        state.rig.clone(),
        std::sync::Arc::new(crate::storage::Storage::open(dir.path()).unwrap()),
        None,
    );
    let (_, again) = get(&reopened, &format!("/api/v1/captures/{id}")).await;
    assert_eq!(again["state"], "complete");
    assert_eq!(again["record"], ended["record"]);
    let (status, _) = post(&state, &format!("/api/v1/captures/{id}/cancel"), "").await;
    assert_eq!(
        status,
        StatusCode::CONFLICT,
        "an ended capture is not cancelled"
    );
}

#[tokio::test]
async fn a_cancelled_capture_stops_between_frames_and_is_kept_as_aborted() {
    let (state, _world, dir) = fake::state(None);
    let mut events = state.events.subscribe();
    let (status, job) = post(&state, "/api/v1/captures", TWENTY_EXPOSURES).await;
    assert_eq!(status, StatusCode::ACCEPTED, "{job}");
    let id = job["id"].as_str().unwrap().to_string();
    loop {
        if let Event::FrameStored { index: 2, .. } = events.recv().await.unwrap() {
            break;
        }
    }
    let (status, job) = post(&state, &format!("/api/v1/captures/{id}/cancel"), "").await;
    assert_eq!(status, StatusCode::ACCEPTED, "{job}");
    let ended = until_ended(&state, &id).await;
    assert_eq!(ended["state"], "aborted", "{ended}");
    assert_eq!(ended["error"]["code"], "aborted");
    let taken = frames_on_disk(&dir.path().join("captures").join(&id));
    assert!(
        (3..=4).contains(&taken),
        "{taken} frames after a cancel at the third"
    );
    assert_eq!(ended["frames_done"].as_u64().unwrap() as usize, taken);
    let (_, incomplete) = get(&state, "/api/v1/captures/incomplete").await;
    assert_eq!(incomplete[0]["state"], "aborted");
    // The rig is free again.
    let (status, body) = post(
        &state,
        "/api/v1/devices/turntable/move",
        r#"{"position": 0.5}"#,
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
}

#[tokio::test]
async fn an_estop_released_at_once_still_ends_the_capture() {
    let (state, _world, dir) = fake::state(None);
    let capturing = twenty_frames_until(&state, 1).await;
    state.rig.emergency_stop("test").await;
    assert!(state.rig.reset_estop());
    let (status, body) = capturing.await.unwrap();
    assert_eq!(
        (status, error_of(&body).0.as_str()),
        (StatusCode::CONFLICT, "aborted"),
        "{body}"
    );
    let taken = frames_on_disk(&only_folder(dir.path()));
    assert!(taken <= 4, "{taken} frames after an e-stop at the second");
}
