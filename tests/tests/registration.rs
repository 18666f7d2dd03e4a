//! Registration of captures on the simulated rig: the pose stored in `registration.json`
//! against the simulator's true camera, a capture without a silhouette recorded with its frames,
//! and requests naming inputs that are not there refused before anything is taken.

use lumitexel_core::camera::Camera;
use lumitexel_core::camera_file::PoseFile;
use lumitexel_core::registration::simulated::PoseErrors;
use lumitexel_protocol::{CaptureRecord, Event, RegistrationResult, RegistrationStart};
use lumitexel_simulator::world::lock;
use lumitexel_tests::{TestDaemon, default_rig, small_rig};
use serde_json::{Value, json};

fn place(daemon: &TestDaemon, axis: &str, position: f64) {
    daemon.post_ok(
        &format!("/api/v1/devices/{axis}/move"),
        json!({"position": position, "wait": true}),
    );
}

/// A bracket that measures the figurine from its highlights to its dim rims under the lamp.
const BRACKET: [f64; 3] = [0.004, 0.032, 0.25];

#[test]
fn a_registered_capture_stores_the_true_camera_pose_of_the_simulated_rig() {
    // The camera further out than the built-in rig's 1 m, so a wrong arm geometry shows.
    let daemon = TestDaemon::start({
        let mut rig = default_rig();
        rig["simulation"]
            .as_table_mut()
            .unwrap()
            .insert("camera_distance_m".into(), 1.25.into());
        rig
    });
    let mut events = daemon.events.subscribe();
    let elevation = 20f64.to_radians();
    place(&daemon, "turntable", 35f64.to_radians());
    place(&daemon, "camera_arc", elevation);
    // The lamp right behind the camera, as the seed's ring flash: it lights all the camera sees.
    place(&daemon, "lamp_elevation", elevation);
    daemon.post_ok(
        "/api/v1/devices/lamp/lamp",
        json!({"on": true, "intensity": 1.0}),
    );
    let body = daemon.post_ok(
        "/api/v1/captures?wait=true",
        json!({"camera": "camera", "exposures_s": BRACKET, "register": {}}),
    );
    let record: CaptureRecord = serde_json::from_value(body).unwrap();
    let announced: Vec<Event> = std::iter::from_fn(|| events.try_recv().ok()).collect();
    let registering = announced
        .iter()
        .position(|e| matches!(e, Event::CaptureRegistering { capture } if *capture == record.id));
    let done = announced
        .iter()
        .position(|e| matches!(e, Event::CaptureDone { .. }));
    assert!(
        matches!((registering, done), (Some(r), Some(d)) if r < d),
        "{announced:?}"
    );
    assert!(
        record.hdr.is_some() && record.request.hdr,
        "register implies hdr"
    );
    let registration = record.registration.as_ref().expect("a registration");
    assert_eq!(registration.error, None);
    assert_eq!(registration.mesh, "simulated object figurine");
    assert_eq!(registration.intrinsics, "simulated camera camera");
    let result = registration.result.as_ref().expect("a pose");
    assert_eq!(result.start, RegistrationStart::Commanded);
    // The stored file is the record's result, and downloads like every listed file.
    let file = registration.file.as_ref().expect("registration.json");
    assert_eq!(file.name, "registration.json");
    let (status, _, bytes) = daemon.get_raw(&file.url, &[]);
    assert_eq!(status, 200);
    let stored: RegistrationResult = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(&stored, result);
    let job = daemon.get(&format!("/api/v1/captures/{}", record.id)).body;
    assert_eq!(job["state"], "complete");
    let listed: CaptureRecord = serde_json::from_value(job["record"].clone()).unwrap();
    assert_eq!(listed.registration, record.registration);
    // Against the simulator's true camera (the axes miss their targets by up to 0.05°).
    let intrinsics = daemon.intrinsics();
    let truth = lock(&daemon.world).object_camera(&intrinsics);
    let found = Camera {
        intrinsics,
        world_to_camera: PoseFile {
            r: result.r,
            t: result.t,
        }
        .isometry()
        .unwrap(),
    };
    let errors = PoseErrors::between(&found, &truth);
    // The start came from the commanded axis positions: off the truth by the axes' placement
    // errors (0.02° and 0.05° in the default rig), where a wrong arm geometry is degrees off.
    let commanded = registration.commanded.as_ref().expect("a commanded pose");
    let nominal = Camera {
        intrinsics,
        world_to_camera: PoseFile {
            r: commanded.r,
            t: commanded.t,
        }
        .isometry()
        .unwrap(),
    };
    let placed = PoseErrors::between(&nominal, &truth);
    assert!(
        placed.rotation_deg < 0.2 && placed.translation_rel < 2e-3,
        "{placed:?}"
    );
    assert!(
        errors.rotation_deg <= 0.1 && errors.translation_rel <= 1e-3,
        "{errors:?}, residual {} px, confidence {}",
        result.residual,
        result.confidence
    );
    assert!(result.confidence >= 0.5, "{result:?}");
    assert!((result.fx - intrinsics.fx).abs() < 1e-9);
}

/// A capture of one short frame asking for `register`, stored with a registration that found no
/// pose: its error has `code` and names `field`.
fn failed_registration(
    daemon: &TestDaemon,
    register: Value,
    code: &str,
    field: &str,
) -> CaptureRecord {
    let body = daemon.post_ok(
        "/api/v1/captures?wait=true",
        json!({"camera": "camera", "exposures_s": [0.01], "register": register}),
    );
    let record: CaptureRecord = serde_json::from_value(body).unwrap();
    let registration = record.registration.as_ref().expect("a registration");
    let error = registration.error.as_ref().expect("a registration error");
    assert_eq!(
        (error.code.as_str(), error.field.as_str()),
        (code, field),
        "{error:?}"
    );
    record
}

#[test]
fn a_capture_without_a_silhouette_keeps_its_frames_and_records_why() {
    let daemon = TestDaemon::start(small_rig(160, 120));
    let record = failed_registration(&daemon, json!({"start": "auto"}), "no_silhouette", "hdr");
    let registration = record.registration.as_ref().unwrap();
    assert!(registration.result.is_none() && registration.file.is_none());
    let folder = daemon.capture_dir(&serde_json::to_value(&record).unwrap());
    assert!(folder.join("frame_000.png").is_file() && folder.join("hdr.exr").is_file());
    assert!(!folder.join("registration.json").exists());
    let listed = daemon.get("/api/v1/captures").body;
    assert_eq!(listed.as_array().unwrap().len(), 1);
}

#[test]
fn registration_inputs_that_are_not_there_are_refused_naming_the_field() {
    let daemon = TestDaemon::start(small_rig(160, 120));
    let missing = daemon.data_dir().join("no-such-mesh.obj");
    let intrinsics = daemon.data_dir().join("intrinsics.json");
    std::fs::write(
        &intrinsics,
        r#"{"width": 1000, "height": 660, "fx": 900, "fy": 900, "cx": 500, "cy": 330}"#,
    )
    .unwrap();
    let not_a_mesh = daemon.data_dir().join("notes.obj");
    std::fs::write(&not_a_mesh, "this is no mesh\n").unwrap();
    let no_focal_length = daemon.data_dir().join("no-focal-length.json");
    std::fs::write(
        &no_focal_length,
        r#"{"width": 160, "height": 120, "fx": 0, "fy": 150, "cx": 80, "cy": 60}"#,
    )
    .unwrap();
    let a_point = daemon.data_dir().join("point.obj");
    std::fs::write(&a_point, "v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n").unwrap();
    for (register, field) in [
        (json!({"mesh": missing}), "register.mesh"),
        (json!({"mesh": not_a_mesh}), "register.mesh"),
        (json!({"mesh": a_point}), "register.mesh"),
        (
            json!({"intrinsics": daemon.data_dir().join("none.json")}),
            "register.intrinsics",
        ),
        (json!({"intrinsics": intrinsics}), "register.intrinsics"),
        (
            json!({"intrinsics": no_focal_length}),
            "register.intrinsics",
        ),
    ] {
        let body = json!({"camera": "camera", "exposures_s": [0.01], "register": register});
        let reply = daemon.post("/api/v1/captures?wait=true", &body.to_string());
        assert_eq!(reply.status, 422, "{body}: {:?}", reply.body);
        assert_eq!(reply.body["error"]["field"], field, "{:?}", reply.body);
    }
    let body = json!({"camera": "camera", "exposures_s": [0.01], "register": {"intrinsics": no_focal_length}});
    let reply = daemon.post("/api/v1/captures?wait=true", &body.to_string());
    assert!(reply.error_message().contains("fx"), "{:?}", reply.body);
    let reply = daemon.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01], "register": {"meshh": "x.obj"}}"#,
    );
    assert_eq!(reply.status, 400, "{:?}", reply.body);
    assert!(reply.error_message().contains("meshh"), "{:?}", reply.body);
    let empty = TestDaemon::start({
        let mut rig = small_rig(160, 120);
        rig["simulation"]
            .as_table_mut()
            .unwrap()
            .insert("object".into(), "none".into());
        rig
    });
    let reply = empty.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01], "register": {}}"#,
    );
    assert_eq!(
        (reply.status, &reply.body["error"]["field"]),
        (422, &json!("register.mesh")),
        "{:?}",
        reply.body
    );
    assert_eq!(daemon.get("/api/v1/captures").body, json!([]));
    assert!(
        !daemon.data_dir().join("captures").exists()
            || std::fs::read_dir(daemon.data_dir().join("captures"))
                .unwrap()
                .next()
                .is_none(),
        "nothing was taken"
    );
}

#[test]
fn a_commanded_start_without_the_arms_position_is_refused_not_quietly_automatic() {
    let daemon = TestDaemon::start(small_rig(160, 120));
    daemon.post_ok(
        "/api/v1/devices/turntable/faults",
        json!({"fault": "disconnect"}),
    );
    let record = failed_registration(
        &daemon,
        json!({"start": "commanded"}),
        "invalid",
        "register.start",
    );
    let registration = record.registration.as_ref().unwrap();
    let error = registration.error.as_ref().unwrap();
    assert!(error.message.contains("position"), "{error:?}");
    assert!(registration.result.is_none() && registration.commanded.is_none());
}
