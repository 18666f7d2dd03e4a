//! Camera checks: capabilities, exposure set and read back, a frame of the expected size whose
//! metadata matches what was read back, a dark frame, and out-of-range exposures refused.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::{DeviceErrorKind, ExposureSettings, Frame, FrameData};
use lumitexel_protocol::{CameraCapabilities, Capabilities, FrameSettings};

use super::Checks;
use crate::actor::{DeviceHandle, Exposure};
use crate::capture::verify::{DARK_FRACTION, mean_value};

/// The exposure the checks ask for, where the camera offers it.
const EXPOSURE_S: f64 = 0.01;
/// How far a read-back exposure may be from the one asked (beyond snapping to a step).
const EXPOSURE_TOLERANCE: f64 = 0.01;

pub(super) async fn check(
    device: &DeviceHandle,
    lamps: &[Arc<DeviceHandle>],
    checks: &mut Checks<'_>,
) {
    let Capabilities::Camera(caps) = device.capabilities() else {
        return checks.record("capabilities", Err("not described as a camera".into()));
    };
    let caps = caps.clone();
    checks.record("capabilities", capabilities(&caps));
    let Some(settings) = settings(&caps) else {
        return;
    };
    let read_back = configure(device, settings).await;
    checks.record(
        "exposure",
        match &read_back {
            Ok(back) => exposure_matches(&caps, settings, back),
            Err(e) => Err(e.clone()),
        },
    );
    let Ok(read_back) = read_back else { return };
    checks.record("capture", frame(device, &caps, &read_back, false).await);
    match super::light::check(device, lamps, &caps, &read_back).await {
        Some(result) => checks.record("light", result),
        None => checks.skip(
            "light",
            "no lens cap and no lamp to compare with; check by hand that frames see light",
        ),
    }
    if caps.lens_cap {
        checks.record("dark frame", frame(device, &caps, &read_back, true).await);
    } else {
        checks.skip("dark frame", "the camera cannot cap its lens");
    }
    checks.record("out of range", refuse(device, &caps, settings).await);
}

fn capabilities(c: &CameraCapabilities) -> Result<String, String> {
    if c.width == 0 || c.height == 0 {
        return Err(format!("size {}×{}", c.width, c.height));
    }
    if !(c.exposure_min_s > 0.0 && c.exposure_min_s <= c.exposure_max_s) {
        return Err(format!(
            "exposure range {} s to {} s",
            c.exposure_min_s, c.exposure_max_s
        ));
    }
    if c.iso_values.is_empty() || c.formats.is_empty() {
        return Err("no ISO values or no pixel formats".into());
    }
    if !(1..=16).contains(&c.bit_depth) {
        return Err(format!("bit depth {}", c.bit_depth));
    }
    Ok(format!(
        "{}×{}, {} s to {} s, ISO {:?}, {:?}, {}-bit",
        c.width, c.height, c.exposure_min_s, c.exposure_max_s, c.iso_values, c.formats, c.bit_depth
    ))
}

/// `EXPOSURE_S` (or the step nearest it) at the lowest ISO in the first format.
fn settings(c: &CameraCapabilities) -> Option<ExposureSettings> {
    let exposure_s = c
        .exposure_steps_s
        .iter()
        .copied()
        .min_by(|a, b| {
            (a / EXPOSURE_S)
                .ln()
                .abs()
                .total_cmp(&(b / EXPOSURE_S).ln().abs())
        })
        .unwrap_or(EXPOSURE_S.clamp(c.exposure_min_s, c.exposure_max_s));
    Some(ExposureSettings {
        exposure_s,
        iso: *c.iso_values.iter().min()?,
        format: *c.formats.first()?,
    })
}

async fn configure(
    device: &DeviceHandle,
    settings: ExposureSettings,
) -> Result<FrameSettings, String> {
    device
        .camera()
        .map_err(|e| e.to_string())?
        .configure(settings)
        .await
        .map_err(|e| e.to_string())
}

fn exposure_matches(
    caps: &CameraCapabilities,
    asked: ExposureSettings,
    back: &FrameSettings,
) -> Result<String, String> {
    let detail = format!(
        "asked {} s ISO {} {:?}, read back {} s ISO {} {:?}",
        asked.exposure_s, asked.iso, asked.format, back.exposure_s, back.iso, back.format
    );
    let off = (back.exposure_s / asked.exposure_s - 1.0).abs();
    let stepped = caps.exposure_steps_s.contains(&back.exposure_s);
    if back.iso != asked.iso
        || back.format != asked.format
        || (off > EXPOSURE_TOLERANCE && !stepped)
    {
        Err(detail)
    } else {
        Ok(detail)
    }
}

/// A light (or dark) frame: the expected size and data length, and the settings the camera
/// read back are the ones the frame says it was taken with.
async fn frame(
    device: &DeviceHandle,
    caps: &CameraCapabilities,
    read_back: &FrameSettings,
    dark: bool,
) -> Result<String, String> {
    let timeout = device.timeout() + Duration::from_secs_f64(read_back.exposure_s);
    let exposure = if dark {
        Exposure::Dark
    } else {
        Exposure::Light
    };
    let frame: Frame = device
        .camera()
        .map_err(|e| e.to_string())?
        .expose(exposure, timeout)
        .await
        .map_err(|e| e.to_string())?;
    let values = match &frame.data {
        FrameData::U16(v) => v.len(),
        FrameData::U8(v) => v.len(),
    };
    if (frame.width, frame.height) != (caps.width, caps.height) || values != frame.pixel_count() * 3
    {
        return Err(format!(
            "{}×{} with {values} values, expected {}×{}×3",
            frame.width, frame.height, caps.width, caps.height
        ));
    }
    let s = &frame.settings;
    if (s.exposure_s / read_back.exposure_s - 1.0).abs() > 1e-6
        || s.iso != read_back.iso
        || s.format != read_back.format
    {
        return Err(format!(
            "the frame says {} s ISO {} {:?}; the camera read back {} s ISO {} {:?}",
            s.exposure_s, s.iso, s.format, read_back.exposure_s, read_back.iso, read_back.format
        ));
    }
    let mean = mean_value(&frame);
    if dark {
        let range = (s.white_level - s.black_level).max(1.0);
        if !s.lens_capped || mean - s.black_level > DARK_FRACTION * range {
            return Err(format!(
                "dark frame {} capped, mean {mean:.1} against black {} and white {}",
                if s.lens_capped { "is" } else { "is not" },
                s.black_level,
                s.white_level
            ));
        }
    }
    Ok(format!(
        "{}×{} at {} s ISO {}, mean {mean:.1}, frame {}",
        frame.width, frame.height, s.exposure_s, s.iso, frame.sequence
    ))
}

/// Exposures beyond the camera's range must be refused.
async fn refuse(
    device: &DeviceHandle,
    caps: &CameraCapabilities,
    settings: ExposureSettings,
) -> Result<String, String> {
    let beyond = caps.exposure_max_s * 4.0;
    let answer = device
        .camera()
        .map_err(|e| e.to_string())?
        .configure(ExposureSettings {
            exposure_s: beyond,
            ..settings
        })
        .await;
    match answer {
        Err(e) if e.kind == DeviceErrorKind::OutOfRange => {
            Ok(format!("{beyond} s refused (out_of_range)"))
        }
        Err(e) => Err(format!(
            "{beyond} s: expected out_of_range, got {}: {e}",
            e.kind.code()
        )),
        Ok(back) => Err(format!(
            "the camera accepted {beyond} s beyond its maximum {} s, read back {} s",
            caps.exposure_max_s, back.exposure_s
        )),
    }
}
