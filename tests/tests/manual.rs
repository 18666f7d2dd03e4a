//! Manual placement end to end: a move on a `manual` axis opens a prompt that the test answers
//! over HTTP, as a person at the dashboard would; the move ends with what they reported, a
//! cancel is a typed error, and a prompt nobody answers times out cleanly. A camera that cannot
//! cover its own lens gets its darks with the lens capped by the person, checked to be dark.

use std::time::{Duration, Instant};

use futures_util::StreamExt;
use lumitexel_core::linear_image::LinearImage;
use lumitexel_protocol::{Event, Prompt, PromptOutcome};
use lumitexel_simulator::world::lock;
use lumitexel_tests::{Reply, TestDaemon, small_rig};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

/// A sim camera and lamp-azimuth axis beside a manual turntable and lamp.
fn rig(prompt_timeout_s: f64) -> toml::Table {
    format!(
        r#"
[simulation]
object = "none"
seed = 7
[devices.camera]
kind = "camera"
driver = "sim"
width = 16
height = 12
[devices.lamp_azimuth]
kind = "axis"
driver = "sim"
joint = "lamp_azimuth"
[devices.turntable]
kind = "axis"
driver = "manual"
min_deg = -180
max_deg = 180
prompt_timeout_s = {prompt_timeout_s}
[devices.lamp]
kind = "lamp"
driver = "manual"
label = "the desk lamp"
prompt_timeout_s = {prompt_timeout_s}
"#
    )
    .parse()
    .expect("test rig parses")
}

/// The open prompts, once there are `count` (bounded wait).
fn prompts(daemon: &TestDaemon, count: usize) -> Vec<Prompt> {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let reply = daemon.get("/api/v1/prompts");
        assert_eq!(reply.status, 200, "{:?}", reply.body);
        let open: Vec<Prompt> = serde_json::from_value(reply.body).expect("prompts parse");
        if open.len() == count {
            return open;
        }
        assert!(
            Instant::now() < deadline,
            "expected {count} prompts: {open:?}"
        );
        std::thread::yield_now();
    }
}

fn answer(daemon: &TestDaemon, id: &str, body: Value) -> Reply {
    daemon.post(&format!("/api/v1/prompts/{id}"), &body.to_string())
}

/// Events from the daemon's WebSocket, read on a runtime of the test's own.
struct Events {
    runtime: tokio::runtime::Runtime,
    socket: tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
}

impl Events {
    fn connect(daemon: &TestDaemon) -> Self {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        let url = format!("{}/api/v1/events", daemon.base.replacen("http", "ws", 1));
        let (socket, _) = runtime
            .block_on(tokio_tungstenite::connect_async(url))
            .expect("events socket");
        Self { runtime, socket }
    }

    /// The next event that `pick` takes, skipping others (bounded wait).
    fn next<T>(&mut self, mut pick: impl FnMut(Event) -> Option<T>) -> T {
        self.runtime.block_on(async {
            tokio::time::timeout(Duration::from_secs(10), async {
                loop {
                    let message = self.socket.next().await.expect("open").expect("message");
                    if let Message::Text(text) = message
                        && let Some(found) =
                            pick(serde_json::from_str(&text).expect("events parse"))
                    {
                        return found;
                    }
                }
            })
            .await
            .expect("the event arrived")
        })
    }
}

#[test]
fn a_manual_move_waits_for_the_person_and_reads_back_what_they_reported() {
    let daemon = TestDaemon::start(rig(30.0));
    let mut events = Events::connect(&daemon);
    std::thread::scope(|scope| {
        let moving = scope.spawn(|| {
            daemon.post(
                "/api/v1/devices/turntable/move",
                &json!({ "position": 40f64.to_radians() }).to_string(),
            )
        });
        let prompt = prompts(&daemon, 1).remove(0);
        assert_eq!(prompt.device.as_deref(), Some("turntable"));
        assert!(
            prompt.message.contains("40.0°") && prompt.message.contains("`turntable`"),
            "{}",
            prompt.message
        );
        assert!((prompt.target.unwrap() - 40f64.to_radians()).abs() < 1e-12);
        assert!(prompt.created_unix_ms > 1_600_000_000_000 && prompt.timeout_s == 30.0);
        let opened = events.next(|e| match e {
            Event::PromptOpened { prompt } => Some(prompt),
            _ => None,
        });
        assert_eq!(opened, prompt);

        // Neither other devices nor the server wait for the person.
        let other = daemon.post("/api/v1/devices/lamp_azimuth/move", "{\"position\": 0.2}");
        assert_eq!(other.status, 200, "{:?}", other.body);
        assert_eq!(daemon.get("/api/v1/health").status, 200);

        // Bad answers change nothing.
        for (body, status, field) in [
            (json!({}), 400, "done"),
            (json!({ "done": true, "cancel": true }), 400, "cancel"),
            (
                json!({ "cancel": true, "reported_position": 0.1 }),
                400,
                "reported_position",
            ),
            (
                json!({ "done": true, "reported_position": 4.0 }),
                422,
                "reported_position",
            ),
        ] {
            let reply = answer(&daemon, &prompt.id, body.clone());
            assert_eq!(reply.status, status, "{body}: {:?}", reply.body);
            assert_eq!(reply.body["error"]["field"], field, "{body}");
        }
        assert_eq!(answer(&daemon, "nope", json!({ "done": true })).status, 404);
        assert_eq!(prompts(&daemon, 1)[0].id, prompt.id, "still open");

        let reported = 41.5f64.to_radians();
        let reply = answer(
            &daemon,
            &prompt.id,
            json!({ "done": true, "reported_position": reported }),
        );
        assert_eq!(reply.status, 200, "{:?}", reply.body);
        assert_eq!(reply.body["outcome"], "done");
        let moved = moving.join().expect("move thread");
        assert_eq!(moved.status, 200, "{:?}", moved.body);
        assert_eq!(moved.body["position"].as_f64(), Some(reported));
        assert_eq!(moved.body["moving"], false);
        let closed = events.next(|e| match e {
            Event::PromptClosed { closed } => Some(closed),
            _ => None,
        });
        assert_eq!(
            (closed.id.as_str(), closed.outcome, closed.reported_position),
            (prompt.id.as_str(), PromptOutcome::Done, Some(reported))
        );
    });
    assert!(prompts(&daemon, 0).is_empty());
    let device = daemon.get("/api/v1/devices/turntable");
    assert_eq!(
        device.body["status"]["position"].as_f64(),
        Some(40f64.to_radians() + 1.5f64.to_radians())
    );
    assert_eq!(device.body["state"], "idle");
}

#[test]
fn a_cancelled_prompt_fails_the_move_with_a_typed_error_and_a_lamp_waits_too() {
    let daemon = TestDaemon::start(rig(30.0));
    std::thread::scope(|scope| {
        let moving =
            scope.spawn(|| daemon.post("/api/v1/devices/turntable/move", "{\"position\": 1.0}"));
        let prompt = prompts(&daemon, 1).remove(0);
        assert_eq!(
            answer(&daemon, &prompt.id, json!({ "cancel": true })).status,
            200
        );
        let refused = moving.join().expect("move thread");
        assert_eq!(refused.status, 409, "{:?}", refused.body);
        assert_eq!(refused.error_code(), "cancelled");
        assert_eq!(refused.body["error"]["device"], "turntable");
        assert!(
            refused.error_message().contains(&prompt.id),
            "{}",
            refused.error_message()
        );

        let switching = scope.spawn(|| {
            daemon.post(
                "/api/v1/devices/lamp/lamp",
                "{\"on\": true, \"intensity\": 0.5}",
            )
        });
        let prompt = prompts(&daemon, 1).remove(0);
        assert_eq!(
            prompt.message,
            "switch the desk lamp on at 50 % of full power, then confirm"
        );
        assert_eq!(
            answer(&daemon, &prompt.id, json!({ "done": true })).status,
            200
        );
        let switched = switching.join().expect("lamp thread");
        assert_eq!(switched.body, json!({ "on": true, "intensity": 0.5 }));
    });
    let device = daemon.get("/api/v1/devices/turntable");
    assert_eq!(device.body["state"], "idle", "a cancel is no fault");
    assert_eq!(device.body["status"]["position"].as_f64(), Some(0.0));
}

#[test]
fn an_unanswered_prompt_times_out_naming_the_device_and_the_axis_recovers() {
    let daemon = TestDaemon::start(rig(0.3));
    let mut events = Events::connect(&daemon);
    let late = daemon.post("/api/v1/devices/turntable/move", "{\"position\": 0.5}");
    assert_eq!(late.status, 504, "{:?}", late.body);
    assert_eq!(late.error_code(), "timeout");
    assert_eq!(late.body["error"]["device"], "turntable");
    assert!(
        late.error_message().contains("turntable-1") && late.error_message().contains("0.3 s"),
        "{}",
        late.error_message()
    );
    assert!(prompts(&daemon, 0).is_empty());
    let closed = events.next(|e| match e {
        Event::PromptClosed { closed } => Some(closed),
        _ => None,
    });
    assert_eq!(closed.outcome, PromptOutcome::TimedOut);

    std::thread::scope(|scope| {
        let moving =
            scope.spawn(|| daemon.post("/api/v1/devices/turntable/move", "{\"position\": 0.5}"));
        let prompt = prompts(&daemon, 1).remove(0);
        assert_eq!(
            answer(&daemon, &prompt.id, json!({ "done": true })).status,
            200
        );
        let moved = moving.join().expect("move thread");
        assert_eq!(
            moved.body["position"].as_f64(),
            Some(0.5),
            "{:?}",
            moved.body
        );
    });
    assert_eq!(
        daemon.get("/api/v1/devices/turntable").body["state"],
        "idle"
    );
}

#[test]
fn the_emergency_stop_withdraws_an_open_prompt() {
    let daemon = TestDaemon::start(rig(30.0));
    let started = daemon.post(
        "/api/v1/devices/turntable/move",
        "{\"position\": 1.0, \"wait\": false}",
    );
    assert_eq!(started.status, 200, "{:?}", started.body);
    assert_eq!(started.body["moving"], true, "waiting for the person");
    let prompt = prompts(&daemon, 1).remove(0);
    let stopped = daemon.post("/api/v1/estop", "");
    assert_eq!(stopped.status, 200, "{:?}", stopped.body);
    assert!(
        stopped.body["stopped"]
            .as_array()
            .is_some_and(|s| s.contains(&json!("turntable")) && s.contains(&json!("lamp"))),
        "{:?}",
        stopped.body
    );
    assert!(prompts(&daemon, 0).is_empty(), "withdrawn");
    let late = answer(&daemon, &prompt.id, json!({ "done": true }));
    assert_eq!(late.status, 404, "{:?}", late.body);
    let device = daemon.get("/api/v1/devices/turntable");
    assert_eq!(device.body["status"]["position"].as_f64(), Some(0.0));
    assert_eq!(device.body["status"]["moving"], false);
}

/// The built-in rig, its lamp on, with a camera that like a DSLR cannot cover its own lens.
fn capless_daemon() -> TestDaemon {
    let mut rig = small_rig(64, 48);
    rig["devices"]["camera"]
        .as_table_mut()
        .unwrap()
        .insert("lens_cap".into(), false.into());
    let daemon = TestDaemon::start(rig);
    daemon.post_ok(
        "/api/v1/devices/lamp/lamp",
        json!({"on": true, "intensity": 1.0}),
    );
    daemon
}

/// Mean of an image's first channel, in DN of a range of `white` DN.
fn mean_dn(image: &LinearImage, white: f64) -> f64 {
    let values: Vec<f64> = (0..image.height)
        .flat_map(|y| (0..image.width).map(move |x| (x, y)))
        .map(|(x, y)| f64::from(image.get(x, y)[0]) * white)
        .collect();
    values.iter().sum::<f64>() / values.len() as f64
}

#[test]
fn a_camera_that_cannot_cover_its_lens_has_its_darks_capped_by_the_person() {
    let daemon = capless_daemon();
    let body = json!({"camera": "camera", "exposures_s": [1.0], "darks": 1});
    let mut events = daemon.events.subscribe();
    let reply = std::thread::scope(|scope| {
        let capture = scope.spawn(|| daemon.post("/api/v1/captures?wait=true", &body.to_string()));
        let cover = prompts(&daemon, 1).remove(0);
        assert!(cover.id.ends_with("-cover-lens"), "{cover:?}");
        assert_eq!(cover.device.as_deref(), Some("camera"));
        assert!(
            cover.message.contains("cover the lens"),
            "{}",
            cover.message
        );
        lock(&daemon.world).cover_lens(true);
        assert_eq!(
            answer(&daemon, &cover.id, json!({"done": true})).status,
            200
        );
        let uncover = prompts(&daemon, 1).remove(0);
        assert!(uncover.id.ends_with("uncover-lens"), "{uncover:?}");
        lock(&daemon.world).cover_lens(false);
        assert_eq!(
            answer(&daemon, &uncover.id, json!({"done": true})).status,
            200
        );
        capture.join().unwrap()
    });
    assert_eq!(reply.status, 201, "{:?}", reply.body);
    let announced: Vec<Event> = std::iter::from_fn(|| events.try_recv().ok()).collect();
    let at = |found: &dyn Fn(&Event) -> bool| announced.iter().position(found);
    let dark_stored = at(&|e| matches!(e, Event::FrameStored { index: 1, .. }));
    let uncover_asked =
        at(&|e| matches!(e, Event::PromptOpened { prompt } if prompt.id.ends_with("uncover-lens")));
    assert!(
        matches!((dark_stored, uncover_asked), (Some(d), Some(u)) if d < u),
        "the cap comes off after the dark: {announced:?}"
    );
    let record = reply.body;
    let frames = record["frames"].as_array().unwrap();
    let (light, dark) = (&frames[0], &frames[1]);
    assert_eq!(
        (&light["role"], &dark["role"]),
        (&json!("light"), &json!("dark"))
    );
    assert_eq!(light["settings"]["lens_capped"], false);
    assert_eq!(dark["settings"]["lens_capped"], true);
    let white = dark["settings"]["white_level"].as_f64().unwrap()
        - dark["settings"]["black_level"].as_f64().unwrap();
    let image = |frame: &Value| daemon.read_exr(&record, frame["exr"]["name"].as_str().unwrap());
    let (light, dark) = (image(light), image(dark));
    // The lit figurine in the light frame; in the dark only the sensor's own signal: every hot
    // pixel of the simulated sensor shows, the mean stays at the level of the dark current.
    assert!(
        mean_dn(&light, white) > 0.02 * white,
        "the light frame is lit"
    );
    assert!(
        mean_dn(&dark, white) < 0.002 * white,
        "the dark frame is dark"
    );
    for pixel in daemon.sensor().hot_pixels() {
        let c = (0..3)
            .max_by(|&a, &b| pixel.rate_e_s[a].total_cmp(&pixel.rate_e_s[b]))
            .unwrap();
        let dn = f64::from(dark.get(pixel.x, pixel.y)[c]) * white;
        assert!(
            dn > 20.0,
            "hot pixel ({}, {}) shows {dn} DN",
            pixel.x,
            pixel.y
        );
    }
}

#[test]
fn a_lens_said_to_be_covered_but_not_fails_the_capture_naming_the_camera() {
    let daemon = capless_daemon();
    // A short exposure: the scene is dim, so the dark must be judged against the light frame.
    let body = json!({"camera": "camera", "exposures_s": [0.01], "darks": 1});
    let reply = std::thread::scope(|scope| {
        let capture = scope.spawn(|| daemon.post("/api/v1/captures?wait=true", &body.to_string()));
        let cover = prompts(&daemon, 1).remove(0);
        assert_eq!(
            answer(&daemon, &cover.id, json!({"done": true})).status,
            200
        );
        // The failed dark still ends with the cap off.
        let uncover = prompts(&daemon, 1).remove(0);
        assert!(uncover.id.ends_with("-uncover-lens"), "{uncover:?}");
        assert_eq!(
            answer(&daemon, &uncover.id, json!({"done": true})).status,
            200
        );
        capture.join().unwrap()
    });
    assert_eq!(reply.status, 409, "{:?}", reply.body);
    assert_eq!(reply.error_code(), "lens_uncovered");
    assert!(
        reply.error_message().contains("`camera`") && reply.error_message().contains("covered"),
        "{:?}",
        reply.body
    );
    let folder = std::fs::read_dir(daemon.data_dir().join("captures"))
        .unwrap()
        .next()
        .expect("the failed capture's folder")
        .unwrap()
        .path();
    let light = LinearImage::read_exr(&folder.join("frame_000.exr")).unwrap();
    assert!(
        mean_dn(&light, 1.0) < 0.05,
        "dim enough that a bar on the dark's mean alone would have passed it"
    );
    let cancelled = std::thread::scope(|scope| {
        let capture = scope.spawn(|| daemon.post("/api/v1/captures?wait=true", &body.to_string()));
        let cover = prompts(&daemon, 1).remove(0);
        assert_eq!(
            answer(&daemon, &cover.id, json!({"cancel": true})).status,
            200
        );
        capture.join().unwrap()
    });
    assert_eq!(cancelled.error_code(), "cancelled", "{:?}", cancelled.body);
    assert!(
        prompts(&daemon, 0).is_empty(),
        "nothing was covered, nothing to uncover"
    );
}
