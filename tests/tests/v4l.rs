//! The `v4l` driver's logic (controls, conversions, discarding frames after an exposure
//! change) on a UVC camera replayed from `tests/data/uvc_exposure_sequence.toml`: the driver
//! must return exactly the first frame the recording says was taken at the new exposure.

use lumitexel_drivers::v4l::transport::{Control, FourCc};
use lumitexel_drivers::v4l::{V4lCamera, V4lCameraConfig};
use lumitexel_drivers::{
    Camera, DeviceErrorKind, DeviceSpec, ExposureSettings, FrameData, Registry,
};
use lumitexel_protocol::{DeviceKind, PixelFormat};
use lumitexel_simulator::emulators::UvcReplay;

const SEQUENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/uvc_exposure_sequence.toml"
);

fn camera(format: FourCc) -> (V4lCamera<UvcReplay>, UvcReplay) {
    let replay = UvcReplay::load(SEQUENCE, Some(format)).expect("sequence file loads");
    let options: toml::Table = format!(
        "format = \"{}\"\nwidth = 16\nheight = 12\niso_values = [100, 400]\ngain_values = [0, 64]",
        format.name()
    )
    .parse()
    .unwrap();
    let config = V4lCameraConfig::from_options(&options).unwrap();
    let camera = V4lCamera::open("uvc", config, replay.clone()).expect("camera opens");
    (camera, replay)
}

fn settings(exposure_s: f64, iso: u32, format: FourCc) -> ExposureSettings {
    ExposureSettings {
        exposure_s,
        iso,
        format: if format == FourCc::Y16 {
            PixelFormat::RawLinear
        } else {
            PixelFormat::Rgb8
        },
    }
}

#[test]
fn every_format_returns_the_first_frame_at_the_new_exposure() {
    for format in [FourCc::Yuyv, FourCc::Mjpeg, FourCc::Grey, FourCc::Y16] {
        let (mut cam, replay) = camera(format);
        let log = replay.log();
        assert_eq!(
            log.get(1).map(String::as_str),
            Some("set exposure_auto=1"),
            "{log:?}"
        );
        assert_eq!(replay.value(Control::ExposureAuto), Some(1));
        let caps = cam.camera_capabilities();
        assert!((caps.exposure_max_s - 0.2047).abs() < 1e-12 && caps.iso_values == [100, 400]);

        // Unchanged exposure: the first frame streamed.
        let read = cam.configure(&settings(0.0166, 100, format)).unwrap();
        assert!((read.exposure_s - 0.0166).abs() < 1e-12);
        let first = cam.capture().unwrap();
        assert_eq!(first.sequence, 0, "{format:?}");
        let (expected_bits, expected_white) = if format == FourCc::Y16 {
            (16, 65535.0)
        } else {
            (8, 255.0)
        };
        assert_eq!(
            (first.settings.bit_depth, first.settings.white_level),
            (expected_bits, expected_white)
        );
        assert_eq!((first.width, first.height), (16, 12));
        match (&first.data, format) {
            (FrameData::U16(v), FourCc::Y16) => assert_eq!(v.len(), 16 * 12 * 3),
            (FrameData::U8(v), _) if format != FourCc::Y16 => assert_eq!(v.len(), 16 * 12 * 3),
            (other, _) => panic!("{format:?} gave {:?}", std::mem::discriminant(other)),
        }
        let level = mean(&first.data);
        assert!((level - 0.40).abs() < 0.02, "{format:?}: level {level}");

        // 16.6 ms -> 5 ms: three stale frames and a dropped one are passed over.
        let read = cam.configure(&settings(0.005, 100, format)).unwrap();
        assert!((read.exposure_s - 0.005).abs() < 1e-12);
        let frame = cam.capture().unwrap();
        let truth = replay.first_at(1, 50).unwrap();
        assert_eq!(frame.sequence, u64::from(truth.sequence), "{format:?}");
        assert!((mean(&frame.data) - truth.level).abs() < 0.02, "{format:?}");
        assert_eq!(frame.settings.exposure_s, read.exposure_s);
    }
}

fn mean(data: &FrameData) -> f64 {
    lumitexel_drivers::v4l::convert::mean_level(data)
}

#[test]
fn clamped_rounded_small_and_gain_changes_and_a_stalled_camera() {
    let f = FourCc::Yuyv;
    let (mut cam, replay) = camera(f);
    cam.configure(&settings(0.0166, 100, f)).unwrap();
    cam.capture().unwrap();
    cam.configure(&settings(0.005, 100, f)).unwrap();
    cam.capture().unwrap();

    // Beyond the advertised range: refused before anything is sent.
    let sets = replay.log().len();
    let err = cam.configure(&settings(0.5, 100, f)).unwrap_err();
    assert_eq!(
        (err.kind, err.device.as_str()),
        (DeviceErrorKind::OutOfRange, "uvc")
    );
    assert_eq!(replay.log().len(), sets);

    // 100 ms asked, the camera clamps to 33.3 ms: the read-back says so.
    let read = cam.configure(&settings(0.1, 100, f)).unwrap();
    assert!((read.exposure_s - 0.0333).abs() < 1e-12, "{read:?}");
    let frame = cam.capture().unwrap();
    assert_eq!(
        frame.sequence,
        u64::from(replay.first_at(2, 333).unwrap().sequence)
    );
    assert!((frame.settings.exposure_s - 0.0333).abs() < 1e-12);

    // 5.12 ms rounds to 51 units: 5.1 ms reported.
    let read = cam.configure(&settings(0.00512, 100, f)).unwrap();
    assert!((read.exposure_s - 0.0051).abs() < 1e-12, "{read:?}");
    let frame = cam.capture().unwrap();
    assert_eq!(
        frame.sequence,
        u64::from(replay.first_at(3, 51).unwrap().sequence)
    );

    // 5.1 -> 6 ms is too small to see: the configured three frames are discarded.
    cam.configure(&settings(0.006, 100, f)).unwrap();
    let frame = cam.capture().unwrap();
    assert_eq!(
        frame.sequence,
        u64::from(replay.first_at(4, 60).unwrap().sequence)
    );

    // ISO 400 is gain 64; a gain change also falls back to the frame count.
    let read = cam.configure(&settings(0.006, 400, f)).unwrap();
    assert_eq!(read.iso, 400);
    assert_eq!(replay.value(Control::Gain), Some(64));
    let frame = cam.capture().unwrap();
    assert_eq!(frame.sequence, 26, "{:?}", replay.delivered());
    assert!(replay.recorded(26).unwrap().level > 0.2);
    let err = cam.configure(&settings(0.006, 800, f)).unwrap_err();
    assert_eq!(err.kind, DeviceErrorKind::OutOfRange);

    // 3 ms, then the camera stops delivering: a timeout, not a stale frame.
    cam.configure(&settings(0.003, 400, f)).unwrap();
    let err = cam.capture().unwrap_err();
    assert_eq!(
        (err.kind, err.device.as_str()),
        (DeviceErrorKind::Timeout, "uvc")
    );
    assert!(err.message.contains("no frame within"), "{err}");
    assert_eq!(replay.delivered().last(), Some(&29));
}

#[test]
fn a_format_mismatch_and_dark_frames_are_refused() {
    let (mut cam, _) = camera(FourCc::Yuyv);
    let err = cam
        .configure(&settings(0.0166, 100, FourCc::Y16))
        .unwrap_err();
    assert_eq!(err.kind, DeviceErrorKind::Unsupported);
    assert_eq!(
        cam.capture_dark().unwrap_err().kind,
        DeviceErrorKind::Unsupported
    );
}

#[test]
fn the_registry_knows_v4l_and_names_the_feature_when_it_is_off() {
    let spec = DeviceSpec {
        id: "uvc".into(),
        kind: DeviceKind::Camera,
        driver: "v4l".into(),
        options: "device = \"/dev/video-that-does-not-exist\""
            .parse()
            .unwrap(),
    };
    let err = match Registry::with_builtin_drivers().open(&spec) {
        Ok(_) => panic!("a camera opened without a device"),
        Err(e) => e,
    };
    assert_eq!(err.device, "uvc");
    if cfg!(feature = "v4l") {
        assert_eq!(err.kind, DeviceErrorKind::Disconnected, "{err}");
    } else {
        assert_eq!(err.kind, DeviceErrorKind::Unsupported);
        assert!(err.message.contains("`v4l` feature"), "{err}");
    }
}
