//! A daemon rig of `grbl` axes against the GRBL emulator over a pseudo-terminal: moves of two
//! axes on one controller, a move whose status fails, and an alarm shown as the device's fault.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_daemon::actor::DeviceHandle;
use lumitexel_daemon::motion::{self, MotionError};
use lumitexel_daemon::{Rig, config};
use lumitexel_drivers::{DeviceErrorKind, Registry};
use lumitexel_protocol::DeviceState;
use lumitexel_simulator::emulators::{GrblEmulator, GrblEmulatorConfig};
use tokio::sync::broadcast;

/// A stock controller whose X and Y move at 100 mm/s (2 mm/s² ramps do not matter here).
fn emulator() -> (GrblEmulator, String) {
    let mut config = GrblEmulatorConfig::quick();
    for axis in &mut config.axes[..2] {
        axis.max_rate = 6_000.0;
        axis.acceleration = 2_000.0;
    }
    GrblEmulator::start(config).expect("a pseudo-terminal")
}

/// X and Y on one controller, `extra` added to X's options.
fn rig(path: &str, extra: &str) -> Rig {
    let text = format!(
        r#"
[devices.slide]
kind = "axis"
driver = "grbl"
port = "{path}"
axis = "X"
min = 0
max = 300
reply_timeout_s = 0.5
boot_wait_s = 1.0
{extra}
[devices.lift]
kind = "axis"
driver = "grbl"
port = "{path}"
axis = "Y"
min = 0
max = 300
"#
    );
    let config = config::parse(&text, "test rig").expect("rig parses");
    let (events, _) = broadcast::channel(256);
    Rig::open(&config, Registry::with_builtin_drivers(), events).expect("rig opens")
}

fn axis<'a>(rig: &'a Rig, id: &str) -> &'a Arc<DeviceHandle> {
    rig.device(id).expect("configured")
}

#[tokio::test(flavor = "multi_thread")]
async fn two_axes_of_one_controller_move_one_after_the_other_each_within_its_budget() {
    let (emu, path) = emulator();
    let rig = rig(&path, "speed = 2400");
    let (slide, lift) = (axis(&rig, "slide"), axis(&rig, "lift"));
    motion::home(slide, true).await.expect("homes");
    // The slide's 300 mm take 7.5 s at 40 mm/s; the lift's 10 mm have a budget of about 5 s,
    // which waiting behind the slide in GRBL's one planner would overrun.
    let long = {
        let slide = slide.clone();
        tokio::spawn(async move { motion::move_to(&slide, 0.3, true).await })
    };
    tokio::time::sleep(Duration::from_millis(200)).await;
    let short = motion::move_to(lift, 0.01, true)
        .await
        .expect("lift arrives");
    let long = long.await.unwrap().expect("slide arrives");
    assert!((long.position - 0.3).abs() < 1e-5 && (short.position - 0.01).abs() < 1e-5);
    let truth = emu.truth();
    assert!((truth.physical[0] - 300.0).abs() < 1e-9 && (truth.physical[1] - 10.0).abs() < 1e-9);
    assert_eq!(
        (truth.feed_holds, truth.jog_cancels),
        (0, 0),
        "neither move was stopped"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_move_whose_status_fails_is_stopped_on_the_controller() {
    let (emu, path) = emulator();
    let rig = rig(&path, "speed = 600");
    let slide = axis(&rig, "slide");
    motion::home(slide, true).await.expect("homes");
    let moving = {
        let slide = slide.clone();
        tokio::spawn(async move { motion::move_to(&slide, 0.2, true).await })
    };
    let passed = emu.wait_for(Duration::from_secs(5), |t| t.physical[0] > 5.0);
    assert!(passed.is_some(), "the move started: {:?}", emu.truth());
    // Every query of one status goes unanswered; the next ones are answered again.
    emu.lose_status_reports(4);
    let err = moving.await.unwrap().expect_err("the status failed");
    match &err {
        MotionError::Device(e) => assert_eq!(e.kind, DeviceErrorKind::Timeout, "{e}"),
        other => panic!("{other}"),
    }
    let truth = emu
        .wait_for(Duration::from_secs(3), |t| !t.moving)
        .expect("the controller was stopped, not left running");
    assert!(
        truth.jog_cancels >= 1 && truth.physical[0] < 100.0,
        "{truth:?}"
    );
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(
        (emu.truth().physical[0] - truth.physical[0]).abs() < 1e-9,
        "it stays where it stopped"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_controller_alarm_is_the_devices_fault_until_cleared() {
    let (emu, path) = emulator();
    let rig = rig(&path, "");
    let slide = axis(&rig, "slide");
    motion::home(slide, true).await.expect("homes");
    emu.push_alarm(1);
    let status = slide
        .axis()
        .unwrap()
        .axis_status()
        .await
        .expect("a status while GRBL is silent");
    assert!(!status.homed, "a hard limit loses the position");
    let described = slide.describe();
    assert_eq!(described.state, DeviceState::Faulted);
    let fault = described.fault.expect("the alarm is the fault");
    assert!(fault.contains("ALARM:1"), "{fault}");
    motion::stop(slide, true).await.expect("stop resets");
    motion::home(slide, true).await.expect("homing unlocks");
    assert_eq!(slide.describe().state, DeviceState::Idle);
    assert_eq!(slide.describe().fault, None);
}

/// A rig of one axis on `port` (a link that may not exist yet), opened for serving.
fn serving_rig(port: &std::path::Path) -> (Arc<Rig>, usize) {
    let text = format!(
        r#"
[devices.slide]
kind = "axis"
driver = "grbl"
port = "{}"
axis = "X"
min = 0
max = 300
reply_timeout_s = 0.5
boot_wait_s = 1.0
"#,
        port.display()
    );
    let config = config::parse(&text, "test rig").expect("rig parses");
    let (events, _) = broadcast::channel(256);
    let (rig, unopened) = Rig::open_serving(&config, events).expect("the rig opens");
    (Arc::new(rig), unopened.len())
}

/// Wait (bounded) until `done` holds for the slide.
async fn until(slide: &DeviceHandle, what: &str, done: impl Fn(&DeviceHandle) -> bool) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(8);
    while !done(slide) {
        assert!(
            tokio::time::Instant::now() < deadline,
            "never {what}: {:?}",
            slide.describe()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_port_missing_at_start_and_one_that_vanishes_come_back_without_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let port = dir.path().join("ttyGRBL");
    let (rig, unopened) = serving_rig(&port);
    assert_eq!(unopened, 1, "the slide could not be opened");
    let slide = axis(&rig, "slide").clone();
    let described = slide.describe();
    assert_eq!(described.state, DeviceState::Disconnected);
    let fault = described.fault.expect("the reason is shown");
    assert!(fault.contains("ttyGRBL"), "{fault}");
    let err = motion::move_to(&slide, 0.1, true).await.unwrap_err();
    assert_eq!(
        err.code(),
        lumitexel_protocol::ErrorCode::Disconnected,
        "{err}"
    );

    let reconnector = lumitexel_daemon::reconnector::spawn(rig.clone());
    let (emu, pts) = emulator();
    std::os::unix::fs::symlink(&pts, &port).unwrap();
    until(&slide, "reopened", |d| d.not_open().is_none()).await;
    assert!(
        slide.model().contains("GRBL 1.1h axis X"),
        "{}",
        slide.model()
    );
    motion::home(&slide, true).await.expect("homes once open");
    motion::move_to(&slide, 0.05, true).await.expect("moves");
    assert!((emu.truth().physical[0] - 50.0).abs() < 1e-9);

    // The controller goes away (unplugged): the axis fails `disconnected`, then comes back
    // on the controller that answers on the port again, unhomed (its position is unknown).
    drop(emu);
    let err = slide.axis().unwrap().axis_status().await.unwrap_err();
    assert_eq!(err.kind, DeviceErrorKind::Disconnected, "{err}");
    std::fs::remove_file(&port).unwrap();
    let (emu, pts) = emulator();
    std::os::unix::fs::symlink(&pts, &port).unwrap();
    until(&slide, "reopened after vanishing", |d| {
        d.state() != DeviceState::Disconnected && d.not_open().is_none()
    })
    .await;
    let status = slide
        .axis()
        .unwrap()
        .axis_status()
        .await
        .expect("answers again");
    assert!(
        !status.homed,
        "a controller that restarted has lost its position"
    );
    motion::home(&slide, true).await.expect("homes");
    motion::move_to(&slide, 0.02, true).await.expect("moves");
    assert!((emu.truth().physical[0] - 20.0).abs() < 1e-9);
    reconnector.abort();
}
