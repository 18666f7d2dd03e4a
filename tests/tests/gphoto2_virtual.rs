//! The real gphoto2 driver against libgphoto2's own virtual PTP camera (feature `gphoto2`):
//! detect it, set the shutter speed and read it back, capture, download, and compare the
//! downloaded file with the JPEG the virtual camera serves from `$VCAMERADIR`.
//! Needs the environment `.ci/gphoto2-virtual-camera.sh` prints; without it these tests fail
//! and say how to set it up.
#![cfg(feature = "gphoto2")]

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use lumitexel_drivers::gphoto2::{
    DRIVER_NAME, VIRTUAL_CAMERA_SETUP, detect, virtual_camera_missing,
};
use lumitexel_drivers::{Camera, ExposureSettings, FrameData};
use lumitexel_protocol::PixelFormat;
use lumitexel_tests::{TestDaemon, open_camera};

/// The one virtual camera: tests take turns.
static VIRTUAL_CAMERA: Mutex<()> = Mutex::new(());

/// `$VCAMERADIR`, after checking that the environment selects the wheel's vusb port.
fn virtual_camera_dir() -> PathBuf {
    if let Some(why) = virtual_camera_missing() {
        panic!("{why}");
    }
    PathBuf::from(std::env::var_os("VCAMERADIR").expect("checked"))
}

/// Size of the virtual camera's frames (its `imagesize` setting).
const SIZE: (u32, u32) = (640, 480);

/// A smooth gradient of the virtual camera's frame size as a JPEG, written into its folder;
/// with its pixels.
fn serve_test_jpeg(dir: &Path) -> (PathBuf, image::RgbImage) {
    let (w, h) = SIZE;
    let pattern = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([
            (20 + x * 200 / w) as u8,
            (30 + y * 180 / h) as u8,
            (220 - (x + y) * 150 / (w + h)) as u8,
        ])
    });
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
        .encode_image(&pattern)
        .expect("JPEG encodes");
    let path = dir.join("lumitexel-test.jpg");
    std::fs::write(&path, &jpeg).expect("write the served JPEG");
    (path, pattern)
}

/// Every JPEG under `dir`, recursively: what the virtual camera may serve.
fn served_jpegs(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).expect("read VCAMERADIR").flatten() {
        let path = entry.path();
        let jpeg = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("jpg") || e.eq_ignore_ascii_case("jpeg"));
        if path.is_dir() {
            found.extend(served_jpegs(&path));
        } else if jpeg {
            found.push(path);
        }
    }
    found
}

fn open_virtual_camera() -> Box<dyn Camera> {
    let detected = detect().expect("libgphoto2 lists cameras");
    let virtual_camera = detected
        .iter()
        .find(|d| d.port.starts_with("usb:"))
        .unwrap_or_else(|| {
            panic!("no virtual USB camera among {detected:?}; {VIRTUAL_CAMERA_SETUP}")
        });
    let mut options = toml::Table::new();
    options.insert("model".into(), virtual_camera.model.clone().into());
    options.insert("port".into(), virtual_camera.port.clone().into());
    open_camera("dslr", DRIVER_NAME, options)
}

#[test]
fn the_driver_sets_the_shutter_speed_captures_and_downloads_the_served_jpeg() {
    let _turn = VIRTUAL_CAMERA.lock().unwrap_or_else(|p| p.into_inner());
    let dir = virtual_camera_dir();
    let (served, pattern) = serve_test_jpeg(&dir);
    let mut camera = open_virtual_camera();
    assert_eq!(camera.info().driver, "gphoto2");
    assert!(
        camera.info().model.contains(" on usb:"),
        "{}",
        camera.info().model
    );

    let caps = camera.camera_capabilities();
    let steps = caps.exposure_steps_s.clone();
    assert!(steps.len() >= 3, "shutter speeds: {steps:?}");
    assert_eq!(caps.formats, [PixelFormat::Rgb8]);
    let iso = caps.iso_values[0];
    // Two different speeds, each read back from the camera after it was set.
    for exposure_s in [steps[steps.len() / 3], steps[2 * steps.len() / 3]] {
        let back = camera
            .configure(&ExposureSettings {
                exposure_s,
                iso,
                format: PixelFormat::Rgb8,
            })
            .expect("configure");
        assert_eq!(back.exposure_s, exposure_s, "read back from the camera");
        assert_eq!(back.iso, iso);
    }
    let last = steps[2 * steps.len() / 3];
    // A time between two speeds snaps to the nearer in stops.
    let between = (steps[1] * steps[2]).sqrt() * 1.01;
    let snapped = camera
        .configure(&ExposureSettings {
            exposure_s: between,
            iso,
            format: PixelFormat::Rgb8,
        })
        .expect("configure between two speeds");
    assert_eq!(snapped.exposure_s, steps[2]);
    camera
        .configure(&ExposureSettings {
            exposure_s: last,
            iso,
            format: PixelFormat::Rgb8,
        })
        .expect("configure");

    let frame = camera.capture().expect("capture and download");
    let file = frame.original.as_ref().expect("the downloaded file");
    // The virtual camera names a capture itself (GPH_0099.JPG) but serves a folder's file.
    let source = served_jpegs(&dir)
        .into_iter()
        .find(|p| std::fs::read(p).expect("read served file") == file.data)
        .unwrap_or_else(|| {
            panic!(
                "downloaded {} ({} bytes) equals no JPEG served from {}",
                file.name,
                file.data.len(),
                dir.display()
            )
        });
    assert_eq!(frame.settings.exposure_s, last);
    assert_eq!(frame.settings.format, PixelFormat::Rgb8);
    let FrameData::U8(pixels) = &frame.data else {
        panic!("a JPEG frame is 8-bit")
    };
    assert_eq!(pixels.len(), frame.pixel_count() * 3);
    if served_jpegs(&dir) == [served.clone()] {
        assert_eq!(source, served, "the folder's only JPEG");
    }
    if source == served {
        assert_eq!((frame.width, frame.height), pattern.dimensions());
        let worst = pixels
            .iter()
            .zip(pattern.as_raw())
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap_or(0);
        assert!(
            worst <= 12,
            "decoded pixels differ from the pattern by {worst}"
        );
    }
    let second = camera.capture().expect("a second capture");
    assert_eq!(second.sequence, frame.sequence + 1);
}

#[test]
fn refusals_of_the_virtual_camera_are_typed_errors() {
    let _turn = VIRTUAL_CAMERA.lock().unwrap_or_else(|p| p.into_inner());
    virtual_camera_dir();
    let mut camera = open_virtual_camera();
    let err = camera.capture_dark().unwrap_err();
    assert_eq!(err.kind, lumitexel_drivers::DeviceErrorKind::Unsupported);
    let caps = camera.camera_capabilities();
    let err = camera
        .configure(&ExposureSettings {
            exposure_s: caps.exposure_max_s * 10.0,
            iso: caps.iso_values[0],
            format: PixelFormat::Rgb8,
        })
        .unwrap_err();
    assert_eq!(err.kind, lumitexel_drivers::DeviceErrorKind::OutOfRange);
    assert!(
        err.message.contains("exceeds camera maximum"),
        "{}",
        err.message
    );
    let err = camera
        .configure(&ExposureSettings {
            exposure_s: caps.exposure_steps_s[0],
            iso: caps.iso_values[0],
            format: PixelFormat::RawLinear,
        })
        .unwrap_err();
    assert_eq!(err.kind, lumitexel_drivers::DeviceErrorKind::Unsupported);
}

#[test]
fn a_daemon_capture_stores_the_virtual_cameras_file_beside_the_frame() {
    let _turn = VIRTUAL_CAMERA.lock().unwrap_or_else(|p| p.into_inner());
    let dir = virtual_camera_dir();
    let (served, _) = serve_test_jpeg(&dir);
    let rig: toml::Table = toml::from_str(
        "[rig]\nname = \"virtual DSLR\"\n[devices.camera]\nkind = \"camera\"\ndriver = \"gphoto2\"\n",
    )
    .expect("rig");
    let daemon = TestDaemon::start(rig);
    let camera = daemon.get("/api/v1/devices/camera").body;
    assert_eq!(camera["driver"], "gphoto2", "{camera}");
    let caps = &camera["capabilities"];
    assert_eq!(
        (caps["width"].as_u64(), caps["height"].as_u64()),
        (Some(u64::from(SIZE.0)), Some(u64::from(SIZE.1))),
        "{caps}"
    );
    let steps = caps["exposure_steps_s"].as_array().expect("steps");
    let exposure_s = steps[steps.len() / 2].as_f64().expect("a step");
    let body = serde_json::json!({
        "camera": "camera",
        "exposures_s": [exposure_s],
        "format": "rgb8",
    });
    let reply = daemon.post("/api/v1/captures?wait=true", &body.to_string());
    assert_eq!(reply.status, 201, "{:?}", reply.body);
    let frame = &reply.body["frames"][0];
    assert_eq!(frame["settings"]["exposure_s"].as_f64(), Some(exposure_s));
    let original = frame["original"]["name"].as_str().expect("original stored");
    assert_eq!(original, "frame_000.jpg");
    let stored = std::fs::read(daemon.capture_dir(&reply.body).join(original)).expect("stored");
    if served_jpegs(&dir) == [served.clone()] {
        assert_eq!(
            stored,
            std::fs::read(&served).expect("served"),
            "stored as downloaded"
        );
    }
}
