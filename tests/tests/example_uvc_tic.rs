//! `examples/uvc-tic-turntable.toml` parses, its driver options are valid, and opening it says
//! what is missing: the `v4l` feature (or, with it, the camera); its turntable runs on the
//! emulated Tic when `usb = "emulator"`.

use lumitexel_daemon::{Rig, config};
use lumitexel_drivers::tic::TicAxisConfig;
use lumitexel_drivers::v4l::V4lCameraConfig;
use lumitexel_drivers::{AnyDevice, DeviceErrorKind, Registry};
use lumitexel_protocol::DeviceKind;

const EXAMPLE: &str = include_str!("../../examples/uvc-tic-turntable.toml");

#[test]
fn the_example_parses_and_its_options_are_valid() {
    let rig = config::parse(EXAMPLE, "uvc-tic-turntable.toml").expect("example parses");
    let camera = rig.devices.iter().find(|d| d.spec.id == "camera").unwrap();
    let turntable = rig
        .devices
        .iter()
        .find(|d| d.spec.id == "turntable")
        .unwrap();
    assert_eq!(
        (camera.spec.kind, camera.spec.driver.as_str()),
        (DeviceKind::Camera, "v4l")
    );
    assert_eq!(
        (turntable.spec.kind, turntable.spec.driver.as_str()),
        (DeviceKind::Axis, "tic")
    );
    assert_eq!(rig.kinematics.turntable.as_deref(), Some("turntable"));
    let cam = V4lCameraConfig::from_options(&camera.spec.options).expect("v4l options");
    assert_eq!(cam.iso_values(), vec![100, 200, 400]);
    let tt = TicAxisConfig::from_options(&turntable.spec.options).expect("tic options");
    assert!(tt.rotary && (tt.steps_per_unit - 9600.0 / std::f64::consts::TAU).abs() < 1e-9);
}

#[test]
fn opening_the_example_names_what_is_missing() {
    let rig = config::parse(EXAMPLE, "uvc-tic-turntable.toml").unwrap();
    let (events, _) = tokio::sync::broadcast::channel(16);
    let err = match Rig::open_configured(&rig, events) {
        Ok(_) => panic!("the example opened without a camera"),
        Err(e) => e,
    };
    let lumitexel_daemon::rig::RigError::Open { id, source } = err else {
        panic!("expected an open error, got {err}");
    };
    assert_eq!(id, "camera");
    if cfg!(feature = "v4l") {
        assert_eq!(source.kind, DeviceErrorKind::Disconnected, "{source}");
    } else {
        assert_eq!(source.kind, DeviceErrorKind::Unsupported);
        assert!(source.message.contains("`v4l` feature"), "{source}");
    }
}

#[test]
fn the_turntable_runs_on_the_emulated_tic() {
    let text = EXAMPLE.replace("# usb = \"emulator\"", "usb = \"emulator\"");
    let rig = config::parse(&text, "uvc-tic-turntable.toml").unwrap();
    let turntable = rig
        .devices
        .iter()
        .find(|d| d.spec.id == "turntable")
        .unwrap();
    let mut registry = Registry::with_builtin_drivers();
    for factory in lumitexel_simulator::emulator_factories() {
        registry.replace(factory);
    }
    let AnyDevice::Axis(mut axis) = registry.open(&turntable.spec).expect("emulated Tic opens")
    else {
        panic!("a turntable is an axis");
    };
    let limits = axis.limits();
    assert!((limits.max - 4.0 * std::f64::consts::PI).abs() < 1e-12);
    // The option's 1 rad/s is what the Tic was set to (to its 1/10000 step/s resolution).
    assert!((limits.max_speed - 1.0).abs() < 1e-4, "{limits:?}");
    axis.start_move(0.05).unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    loop {
        let status = axis.status().unwrap();
        if !status.moving {
            assert!((status.position - 0.05).abs() < 1e-3, "{status:?}");
            break;
        }
        assert!(std::time::Instant::now() < deadline, "{status:?}");
    }
}
