//! The real gphoto2 driver capturing a DNG through libgphoto2's virtual PTP camera (feature
//! `gphoto2`), decoding it and comparing every value with what the test wrote.
//! The virtual camera reads `$VCAMERADIR` once per process and captures by copying the first
//! file whose name contains ".jpg", whatever it holds; so each test runs again in a child
//! process whose `VCAMERADIR` holds only its DNG, named `*.jpg.dng`. The virtual camera has
//! no image-format setting (option `format` says what it delivers) and no bulb speed.
#![cfg(feature = "gphoto2")]

use std::process::Command;

use lumitexel_drivers::gphoto2::{
    DRIVER_NAME, VIRTUAL_CAMERA_SETUP, detect, virtual_camera_missing,
};
use lumitexel_drivers::raw::{DngMosaic, write_dng};
use lumitexel_drivers::{Camera, DeviceErrorKind, ExposureSettings, FrameData};
use lumitexel_protocol::PixelFormat;
use lumitexel_tests::{TestDaemon, open_camera};

/// Set in the child process that runs a test against its own camera folder.
const CHILD: &str = "LUMITEXEL_VCAMERA_RAW_CHILD";

/// The virtual camera's frame size (its `imagesize` setting).
const FRAME: (usize, usize) = (640, 480);
/// The written sensor, its active area (a border wider than the frame by 4 × 2 photosites,
/// so the driver centres the frame in it at offset (2, 0)), and its levels.
const SENSOR: (usize, usize) = (648, 486);
const ACTIVE: (usize, usize, usize, usize) = (2, 2, 644, 482);
const CROP: (usize, usize) = (2, 0);
const BLACK: u16 = 600;
const WHITE: u16 = 15000;
/// Per colour (red, green, blue): DN above black = offset + dx·x + dy·y at sensor (x, y).
const PLANES: [[usize; 3]; 3] = [[100, 9, 5], [1000, 4, 11], [300, 7, 2]];

/// Colour index (0 red, 1 green, 2 blue) of sensor photosite (x, y) of the RGGB mosaic.
fn color(x: usize, y: usize) -> usize {
    [[0, 1], [1, 2]][y % 2][x % 2]
}

/// The DN the test writes for colour `c` at sensor (x, y): planes linear in x and y, which
/// bilinear demosaicking reproduces exactly away from the mosaic's edges.
fn dn(c: usize, x: usize, y: usize) -> u16 {
    let [offset, dx, dy] = PLANES[c];
    BLACK + (offset + dx * x + dy * y) as u16
}

fn test_dng() -> Vec<u8> {
    let (w, h) = SENSOR;
    let data: Vec<u16> = (0..h)
        .flat_map(|y| (0..w).map(move |x| dn(color(x, y), x, y)))
        .collect();
    write_dng(&DngMosaic {
        width: w,
        height: h,
        pattern: "RGGB",
        black: [BLACK; 4],
        white: WHITE,
        active: Some(ACTIVE),
        data: &data,
        lossless: false,
    })
    .expect("rawler writes the DNG")
}

/// In the test process: serve the DNG from a folder of its own, run `test` again in a child
/// process on it, check that it passed, and answer false. In that child: true (run the body).
fn in_child_with_the_dng(test: &str) -> bool {
    if std::env::var_os(CHILD).is_some() {
        return true;
    }
    if let Some(why) = virtual_camera_missing() {
        panic!("{why}");
    }
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("lumitexel-raw.jpg.dng"), test_dng()).expect("write DNG");
    let output = Command::new(std::env::current_exe().expect("test binary"))
        .args([test, "--exact", "--nocapture", "--test-threads=1"])
        .env("VCAMERADIR", dir.path())
        .env(CHILD, "1")
        .output()
        .expect("the test binary runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success() && stdout.contains("1 passed"),
        "{test} in its own camera folder: {}\n{stdout}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    false
}

fn open_virtual_camera(format: &str) -> Box<dyn Camera> {
    let detected = detect().expect("libgphoto2 lists cameras");
    let camera = detected
        .iter()
        .find(|d| d.port.starts_with("usb:"))
        .unwrap_or_else(|| panic!("no virtual camera among {detected:?}; {VIRTUAL_CAMERA_SETUP}"));
    let mut options = toml::Table::new();
    options.insert("port".into(), camera.port.clone().into());
    options.insert("format".into(), format.into());
    open_camera("dslr", DRIVER_NAME, options)
}

fn settings(camera: &dyn Camera, format: PixelFormat) -> ExposureSettings {
    let caps = camera.camera_capabilities();
    ExposureSettings {
        exposure_s: caps.exposure_steps_s[caps.exposure_steps_s.len() / 2],
        iso: caps.iso_values[0],
        format,
    }
}

#[test]
fn the_driver_captures_the_served_dng_as_a_linear_16_bit_frame_with_its_levels() {
    if !in_child_with_the_dng(
        "the_driver_captures_the_served_dng_as_a_linear_16_bit_frame_with_its_levels",
    ) {
        return;
    }
    let mut camera = open_virtual_camera("raw");
    let caps = camera.camera_capabilities();
    assert_eq!(caps.formats, [PixelFormat::RawLinear]);
    assert_eq!((caps.width, caps.height), (FRAME.0 as u32, FRAME.1 as u32));
    assert_eq!(caps.bit_depth, 14, "option `bit_depth` by default");
    let err = camera
        .configure(&settings(camera.as_ref(), PixelFormat::Rgb8))
        .unwrap_err();
    assert_eq!(err.kind, DeviceErrorKind::Unsupported, "{}", err.message);

    let asked = settings(camera.as_ref(), PixelFormat::RawLinear);
    let back = camera.configure(&asked).expect("configure RAW");
    assert_eq!(
        (back.format, back.exposure_s),
        (PixelFormat::RawLinear, asked.exposure_s)
    );
    let frame = camera
        .capture()
        .expect("capture, download and decode the DNG");
    let original = frame.original.as_ref().expect("the downloaded file");
    assert_eq!(original.data, test_dng(), "downloaded as served");
    let s = &frame.settings;
    assert_eq!(
        (s.format, s.black_level, s.white_level, s.bit_depth),
        (
            PixelFormat::RawLinear,
            f64::from(BLACK),
            f64::from(WHITE),
            14
        )
    );
    assert_eq!(
        (frame.width, frame.height),
        (FRAME.0 as u32, FRAME.1 as u32)
    );
    let FrameData::U16(values) = &frame.data else {
        panic!("a RAW frame holds 16-bit values")
    };
    assert_eq!(values.len(), FRAME.0 * FRAME.1 * 3);
    // Each pixel's own colour everywhere, all three inside (the frame's top row is the
    // mosaic's, where the missing colours come from one side only).
    let mut checked = 0;
    for y in 0..FRAME.1 {
        for x in 0..FRAME.0 {
            let (sx, sy) = (ACTIVE.0 + CROP.0 + x, ACTIVE.1 + CROP.1 + y);
            for c in 0..3 {
                if c != color(sx, sy) && y == 0 {
                    continue;
                }
                let (got, want) = (values[(y * FRAME.0 + x) * 3 + c], dn(c, sx, sy));
                assert!(
                    got.abs_diff(want) <= 1,
                    "pixel ({x}, {y}) channel {c}: {got} ≠ {want} DN"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > FRAME.0 * FRAME.1 * 3 - FRAME.0 * 2 - 1);
    let second = camera.capture().expect("a second capture");
    assert_eq!(second.sequence, frame.sequence + 1);
    assert_eq!(second.data, frame.data);
}

#[test]
fn a_dng_where_jpeg_frames_were_asked_is_a_typed_error_naming_the_file() {
    if !in_child_with_the_dng("a_dng_where_jpeg_frames_were_asked_is_a_typed_error_naming_the_file")
    {
        return;
    }
    let mut camera = open_virtual_camera("jpeg");
    assert_eq!(camera.camera_capabilities().formats, [PixelFormat::Rgb8]);
    let asked = settings(camera.as_ref(), PixelFormat::Rgb8);
    camera.configure(&asked).expect("configure JPEG");
    let err = match camera.capture() {
        Ok(frame) => panic!("a {:?} frame from a DNG", frame.settings.format),
        Err(e) => e,
    };
    assert_eq!(
        (err.kind, err.device.as_str()),
        (DeviceErrorKind::Unsupported, "dslr")
    );
    // The virtual camera names its captures GPH_nnnn.JPG.
    assert!(
        err.message.contains("GPH_") && err.message.contains("is a RAW file"),
        "{}",
        err.message
    );
}

#[test]
fn a_daemon_capture_without_a_format_takes_raw_and_merges_it_into_hdr() {
    if !in_child_with_the_dng("a_daemon_capture_without_a_format_takes_raw_and_merges_it_into_hdr")
    {
        return;
    }
    let rig: toml::Table = toml::from_str(
        "[rig]\nname = \"virtual DSLR\"\n[devices.camera]\nkind = \"camera\"\ndriver = \"gphoto2\"\nformat = \"raw\"\n",
    )
    .expect("rig");
    let daemon = TestDaemon::start(rig);
    let caps = daemon.get("/api/v1/devices/camera").body["capabilities"].clone();
    assert_eq!(caps["formats"], serde_json::json!(["raw_linear"]), "{caps}");
    let steps = caps["exposure_steps_s"].as_array().expect("steps");
    let exposure_s = steps[steps.len() / 2].as_f64().expect("a step");
    let body = serde_json::json!({ "camera": "camera", "exposures_s": [exposure_s], "hdr": true });
    let reply = daemon.post("/api/v1/captures?wait=true", &body.to_string());
    assert_eq!(reply.status, 201, "{:?}", reply.body);
    let settings = &reply.body["frames"][0]["settings"];
    assert_eq!(
        settings["format"], "raw_linear",
        "RAW by default: {settings}"
    );
    assert_eq!(
        (
            settings["black_level"].as_f64(),
            settings["white_level"].as_f64()
        ),
        (Some(f64::from(BLACK)), Some(f64::from(WHITE)))
    );
    let linear = daemon.read_exr(&reply.body, "frame_000.exr");
    let hdr = daemon.read_exr(&reply.body, "hdr.exr");
    let span = f64::from(WHITE - BLACK);
    for (x, y) in [(1, 1), (320, 240), (639, 479), (17, 400)] {
        let (sx, sy) = (ACTIVE.0 + CROP.0 + x, ACTIVE.1 + CROP.1 + y);
        for c in 0..3 {
            let above_black = f64::from(dn(c, sx, sy) - BLACK);
            let got = f64::from(linear.get(x as u32, y as u32)[c]);
            assert!(
                (got * span - above_black).abs() <= 1.0,
                "frame_000.exr ({x}, {y}) channel {c}: {} DN ≠ {above_black}",
                got * span
            );
            // One unsaturated exposure at ISO 100: DN above black per second.
            let merged = f64::from(hdr.get(x as u32, y as u32)[c]);
            let want = above_black / exposure_s;
            assert!(
                (merged - want).abs() <= 1.0 / exposure_s,
                "hdr.exr ({x}, {y}) channel {c}: {merged} ≠ {want} DN/s"
            );
        }
    }
}
