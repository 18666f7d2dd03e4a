//! `lumitexel devices` on the DSLR example's camera lists libgphoto2's virtual camera when the
//! environment selects it (feature `gphoto2`; see `.ci/gphoto2-virtual-camera.sh`). Without
//! that environment the test fails and says how to set it up.
#![cfg(feature = "gphoto2")]

use std::path::Path;
use std::process::Command;

use lumitexel_drivers::gphoto2::virtual_camera_missing;
use serde_json::Value;

const EXAMPLE: &str = "examples/dslr-grbl-manual-lamp.toml";

/// The example with its camera alone: the turntable's controller and the manual lamp are not
/// attached here.
fn camera_only_example(dir: &Path) -> std::path::PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(EXAMPLE);
    let text = std::fs::read_to_string(&path).expect("the DSLR example");
    let mut rig: toml::Table = text.parse().expect("the example is TOML");
    let devices = rig["devices"].as_table_mut().expect("devices");
    devices.retain(|_, d| d.get("driver").and_then(|v| v.as_str()) == Some("gphoto2"));
    assert_eq!(devices.len(), 1, "the example has one gphoto2 camera");
    rig.remove("kinematics");
    let out = dir.join("camera.toml");
    std::fs::write(&out, toml::to_string(&rig).expect("serialises")).expect("write");
    out
}

fn run_devices(config: &Path, json: bool) -> std::process::Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_lumitexel"));
    command.arg("devices").arg("--config").arg(config);
    if json {
        command.arg("--json");
    }
    command.output().expect("lumitexel runs")
}

fn devices(config: &Path, json: bool) -> String {
    let output = run_devices(config, json);
    assert!(
        output.status.success(),
        "lumitexel devices failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).expect("UTF-8")
}

#[test]
fn lumitexel_devices_lists_the_virtual_camera_of_the_dslr_example() {
    if let Some(why) = virtual_camera_missing() {
        panic!("{why}");
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let config = camera_only_example(dir.path());
    let listed: Value = serde_json::from_str(&devices(&config, true)).expect("JSON");
    let camera = &listed[0];
    assert_eq!(camera["id"], "camera");
    assert_eq!(camera["kind"], "camera");
    assert_eq!(camera["driver"], "gphoto2");
    let model = camera["model"].as_str().expect("model");
    assert!(model.contains(" on usb:"), "{model}");
    let caps = &camera["capabilities"];
    assert!(
        caps["exposure_steps_s"]
            .as_array()
            .is_some_and(|s| !s.is_empty()),
        "{caps}"
    );
    let table = devices(&config, false);
    assert!(
        table
            .lines()
            .any(|l| l.starts_with("camera") && l.contains("gphoto2") && l.contains(model)),
        "{table}"
    );
}

/// The whole example: its GRBL controller is not attached here, so `devices` lists the camera
/// and the manual devices, names the turntable with its error and exits non-zero.
#[test]
fn the_whole_dslr_example_lists_the_camera_and_names_the_missing_controller() {
    if let Some(why) = virtual_camera_missing() {
        panic!("{why}");
    }
    let example = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(EXAMPLE);
    let output = run_devices(&example, true);
    assert!(!output.status.success());
    let listed: Value = serde_json::from_slice(&output.stdout).expect("JSON");
    let ids: Vec<&str> = listed
        .as_array()
        .expect("array")
        .iter()
        .filter_map(|d| d["id"].as_str())
        .collect();
    assert!(ids.contains(&"camera") && ids.contains(&"lamp"), "{ids:?}");
    assert!(!ids.contains(&"turntable"), "{ids:?}");
    let camera = listed
        .as_array()
        .and_then(|a| a.iter().find(|d| d["id"] == "camera"))
        .expect("camera");
    assert_eq!(camera["driver"], "gphoto2");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("`turntable`") && stderr.contains("/dev/ttyACM0"),
        "{stderr}"
    );
}
