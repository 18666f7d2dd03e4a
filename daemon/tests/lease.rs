//! Control leases against a served small simulated rig: while a client holds the lease, other
//! clients' commands and sessions get 409 naming it, its own commands (with the lease id in
//! `x-lumitexel-lease`) go through, the e-stop still works; the lease lapses when it is not
//! renewed, and is gone once released.

mod common;

use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{get, post, request, request_with, serve_with, small_rig};
use serde_json::Value;

/// A POST carrying `lease` in `x-lumitexel-lease`: status and body.
fn post_with_lease(address: &str, path: &str, body: &str, lease: &str) -> (u16, String) {
    request_with(address, "POST", path, body, &[("x-lumitexel-lease", lease)])
}

#[test]
fn a_lease_holds_the_rig_for_its_client_until_it_lapses_or_is_released() {
    let dir = tempfile::tempdir().unwrap();
    let rig = small_rig(dir.path(), 64, 48);
    let served = serve_with(&dir.path().join("data"), &["--config", &rig], Stdio::null());
    let address = served.address.as_str();
    let (status, body) = post(
        address,
        "/api/v1/lease",
        r#"{"client": "bench laptop", "ttl_s": 2}"#,
    );
    assert_eq!(status, 201, "{body}");
    let lease: Value = serde_json::from_str(&body).unwrap();
    let id = lease["id"].as_str().unwrap().to_owned();
    assert_eq!(lease["client"], "bench laptop");

    let turn = r#"{"position": 0.2}"#;
    let (status, body) = post(address, "/api/v1/devices/turntable/move", turn);
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("bench laptop"), "{body}");
    let (status, body) = post(address, "/api/v1/lease", r#"{"client": "other"}"#);
    assert_eq!(status, 409, "a second lease: {body}");
    let (status, body) = post(address, "/api/v1/sessions", r#"{"views": 1}"#);
    assert_eq!(status, 409, "a session under a lease: {body}");
    let (status, body) = post_with_lease(address, "/api/v1/devices/turntable/move", turn, &id);
    assert_eq!(status, 200, "the holder's move: {body}");
    let (status, body) = post(address, "/api/v1/devices/turntable/stop", "");
    assert_eq!(status, 200, "stop is never refused: {body}");

    // Renewed within its time to live it holds; left alone it lapses.
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(500));
        let (status, body) = post(address, &format!("/api/v1/lease/{id}"), "");
        assert_eq!(status, 200, "{body}");
    }
    let (status, _) = post(address, "/api/v1/devices/turntable/move", turn);
    assert_eq!(status, 409, "renewed, still held");
    std::thread::sleep(Duration::from_millis(2300));
    let (status, body) = post(address, "/api/v1/devices/turntable/move", turn);
    assert_eq!(status, 200, "lapsed: {body}");
    let (status, _) = get(address, "/api/v1/lease");
    assert_eq!(status, 404);
    let (status, _) = post(address, &format!("/api/v1/lease/{id}"), "");
    assert_eq!(status, 404, "a lapsed lease is not renewed");

    // Released, the rig is free at once.
    let (_, body) = post(address, "/api/v1/lease", r#"{"ttl_s": 60}"#);
    let id: String = serde_json::from_str::<Value>(&body).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let (status, body) = post(address, "/api/v1/lease", r#"{"ttl_s": 60}"#);
    assert_eq!(status, 409, "{body}");
    let (status, _) = request(address, "DELETE", &format!("/api/v1/lease/{id}"), "");
    assert_eq!(status, 204);
    let (status, body) = post(address, "/api/v1/lease", r#"{"ttl_s": 6000}"#);
    assert_eq!(status, 422, "ttl_s out of bounds: {body}");
    let (status, body) = post(address, "/api/v1/devices/turntable/move", turn);
    assert_eq!(status, 200, "released: {body}");
}
