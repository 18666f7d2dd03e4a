//! The real `dmx` lamp driver over a pseudo-terminal against the simulator's Enttec DMX USB Pro
//! emulator: levels are checked in the universe the widget received.

use std::time::Duration;

use lumitexel_drivers::dmx::DmxFactory;
use lumitexel_drivers::{AnyDevice, Device, DeviceErrorKind, DeviceSpec, Lamp, Registry};
use lumitexel_protocol::DeviceKind;
use lumitexel_simulator::emulators::{DmxEmulator, DmxTruth};

const WAIT: Duration = Duration::from_secs(5);

fn emulator() -> (DmxEmulator, String) {
    DmxEmulator::start(0x0144).expect("a pseudo-terminal for the emulator")
}

fn options(path: &str, extra: &str) -> toml::Table {
    format!("port = \"{path}\"\nreply_timeout_s = 0.3\n{extra}")
        .parse()
        .expect("test options parse")
}

fn packets(emu: &DmxEmulator, count: u32) -> DmxTruth {
    emu.wait_for(WAIT, |t| t.packets >= count)
        .unwrap_or_else(|| panic!("widget never got {count} packets: {:?}", emu.truth()))
}

#[test]
fn every_level_reaches_its_channel_and_nothing_else() {
    let (emu, path) = emulator();
    let mut lamp = DmxFactory::default()
        .open_lamp("lamp", &options(&path, "channel = 5\nchannels = 32"))
        .unwrap();
    assert!(
        lamp.info().model.contains("firmware 1.68"),
        "{}",
        lamp.info().model
    );
    for level in 0..=255u8 {
        let status = lamp.set(true, f64::from(level) / 255.0).unwrap();
        assert_eq!(status.intensity, f64::from(level) / 255.0);
        let truth = packets(&emu, u32::from(level) + 1);
        assert_eq!(truth.universe.len(), 32);
        assert_eq!(truth.universe[4], level);
        assert!(
            truth
                .universe
                .iter()
                .enumerate()
                .all(|(i, v)| i == 4 || *v == 0)
        );
    }
    let status = lamp.set(true, 0.5).unwrap();
    assert_eq!(packets(&emu, 257).universe[4], 128);
    assert_eq!(lamp.status().unwrap(), status);
    let off = lamp.set(false, 0.5).unwrap();
    assert!(!off.on && off.intensity == status.intensity);
    let truth = packets(&emu, 258);
    assert_eq!(truth.universe[4], 0);
    assert_eq!((truth.bad_messages, truth.parameter_requests), (0, 1));
    assert!(lamp.ping().is_ok());
}

#[test]
fn out_of_range_intensities_send_nothing() {
    let (emu, path) = emulator();
    let mut lamp = DmxFactory::default()
        .open_lamp("lamp", &options(&path, "channel = 1\nchannels = 24"))
        .unwrap();
    for intensity in [1.01, -0.1, f64::NAN] {
        let err = lamp.set(true, intensity).unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::OutOfRange);
    }
    lamp.set(true, 1.0).unwrap();
    let truth = packets(&emu, 1);
    assert_eq!(
        (truth.packets, truth.universe[0], truth.bad_messages),
        (1, 255, 0)
    );
}

#[test]
fn lamps_on_one_widget_share_the_universe_through_the_registry() {
    let (emu, path) = emulator();
    let registry = Registry::with_builtin_drivers();
    let spec = |id: &str, extra: &str| DeviceSpec {
        id: id.into(),
        kind: DeviceKind::Lamp,
        driver: "dmx".into(),
        options: options(&path, extra),
    };
    let open = |id: &str, extra: &str| match registry.open(&spec(id, extra)) {
        Ok(AnyDevice::Lamp(lamp)) => lamp,
        Ok(_) => panic!("{id} is not a lamp"),
        Err(e) => panic!("open {id}: {e}"),
    };
    let mut key = open("key", "channel = 1\nchannels = 24");
    let mut fill = open("fill", "channel = 24\nchannels = 24");
    for (extra, word) in [
        ("channel = 1\nchannels = 24", "`key`"),
        ("channel = 2\nchannels = 48", "`channels`"),
        ("channel = 2\nchannels = 24\nuniverse = 1", "`universe`"),
    ] {
        match registry.open(&spec("other", extra)) {
            Err(e) => assert!(e.message.contains(word), "{}", e.message),
            Ok(_) => panic!("opened with {extra}"),
        }
    }
    key.set(true, 1.0).unwrap();
    fill.set(true, 0.2).unwrap();
    let truth = packets(&emu, 2);
    assert_eq!((truth.universe[0], truth.universe[23]), (255, 51));
    assert_eq!((truth.parameter_requests, truth.bad_messages), (1, 0));
}

#[test]
fn a_widget_that_does_not_answer_fails_to_open_with_a_timeout() {
    let (emu, path) = emulator();
    emu.set_silent(true);
    let err = DmxFactory::default()
        .open_lamp("lamp", &options(&path, "channel = 1"))
        .err()
        .expect("no parameters reply");
    assert_eq!(err.kind, DeviceErrorKind::Timeout, "{}", err.message);
    assert_eq!(emu.truth().parameter_requests, 1);
}
