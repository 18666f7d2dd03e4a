//! A camera's light frame must show light: brighter than a dark frame (the lens capped, or
//! the rig's lamps off) by more than its noise can explain. The rig's lamps are switched on
//! for the light frame and put back as they were.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::{Frame, FrameData};
use lumitexel_protocol::{CameraCapabilities, FrameSettings};

use crate::actor::{DeviceHandle, Exposure};

/// Standard errors by which the light frame's mean must exceed the dark's.
const SIGMAS: f64 = 5.0;
/// And at least this fraction of the camera's range (white − black).
const MIN_FRACTION: f64 = 0.002;

/// Pass when the light frame is measurably brighter; None when there is nothing to compare
/// with (no lens cap and no lamp to switch off).
pub(super) async fn check(
    camera: &DeviceHandle,
    lamps: &[Arc<DeviceHandle>],
    caps: &CameraCapabilities,
    read_back: &FrameSettings,
) -> Option<Result<String, String>> {
    if !caps.lens_cap && lamps.is_empty() {
        return None;
    }
    let timeout = camera.timeout() + Duration::from_secs_f64(read_back.exposure_s);
    let mut before = Vec::new();
    for lamp in lamps {
        let status = match lamp.lamp() {
            Ok(lamp) => lamp.lamp_status().await,
            Err(e) => Err(e),
        };
        match status {
            Ok(status) => before.push((lamp.clone(), status)),
            Err(e) => return Some(Err(format!("lamp `{}`: {e}", lamp.id()))),
        }
    }
    let taken = async {
        for lamp in lamps {
            lamp.lamp()
                .map_err(|e| e.to_string())?
                .lamp_set(true, 1.0)
                .await
                .map_err(|e| format!("switching lamp `{}` on: {e}", lamp.id()))?;
        }
        let light = camera
            .camera()
            .map_err(|e| e.to_string())?
            .expose(Exposure::Light, timeout)
            .await
            .map_err(|e| e.to_string())?;
        let dark = if caps.lens_cap {
            camera
                .camera()
                .map_err(|e| e.to_string())?
                .expose(Exposure::Dark, timeout)
                .await
        } else {
            for lamp in lamps {
                lamp.lamp()
                    .map_err(|e| e.to_string())?
                    .lamp_set(false, 1.0)
                    .await
                    .map_err(|e| format!("switching lamp `{}` off: {e}", lamp.id()))?;
            }
            camera
                .camera()
                .map_err(|e| e.to_string())?
                .expose(Exposure::Light, timeout)
                .await
        }
        .map_err(|e| e.to_string())?;
        Ok::<_, String>((light, dark))
    }
    .await;
    for (lamp, status) in before {
        let put_back = match lamp.lamp() {
            Ok(lamp) => lamp.lamp_set(status.on, status.intensity).await,
            Err(e) => Err(e.into()),
        };
        if let Err(e) = put_back {
            tracing::warn!(lamp = lamp.id(), "not put back as it was: {e}");
        }
    }
    let (light, dark) = match taken {
        Ok(frames) => frames,
        Err(e) => return Some(Err(e)),
    };
    Some(compare(&light, &dark, caps.lens_cap))
}

/// Mean and variance of every value of a frame, DN.
fn moments(frame: &Frame) -> (f64, f64, usize) {
    let values: Vec<f64> = match &frame.data {
        FrameData::U16(v) => v.iter().map(|x| f64::from(*x)).collect(),
        FrameData::U8(v) => v.iter().map(|x| f64::from(*x)).collect(),
    };
    let n = values.len().max(1);
    let mean = values.iter().sum::<f64>() / n as f64;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
    (mean, variance, n)
}

fn compare(light: &Frame, dark: &Frame, capped: bool) -> Result<String, String> {
    let (light_mean, light_var, n) = moments(light);
    let (dark_mean, dark_var, m) = moments(dark);
    let difference = light_mean - dark_mean;
    let standard_error = (light_var / n as f64 + dark_var / m as f64).sqrt();
    let range = (light.settings.white_level - light.settings.black_level).max(1.0);
    let needed = (SIGMAS * standard_error).max(MIN_FRACTION * range);
    let against = if capped {
        "the capped dark"
    } else {
        "a frame with the lamps off"
    };
    let detail = format!(
        "mean {light_mean:.1} DN against {dark_mean:.1} DN for {against} (needs {needed:.1} DN more)"
    );
    if difference > needed {
        Ok(detail)
    } else {
        Err(format!(
            "the light frame is no brighter than a dark: {detail}; is the lamp on, the lens uncovered, the exposure long enough?"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::verify::raw;

    fn frame(values: Vec<u16>) -> Frame {
        raw(12, 256.0, values)
    }

    #[test]
    fn a_light_frame_at_the_black_level_fails_and_a_lit_one_passes() {
        let dark: Vec<u16> = (0..3000).map(|i| 256 + (i % 5) as u16).collect();
        let unlit: Vec<u16> = (0..3000).map(|i| 256 + ((i + 2) % 5) as u16).collect();
        let lit: Vec<u16> = (0..3000)
            .map(|i| if i % 4 == 0 { 2000 } else { 258 })
            .collect();
        let failed = compare(&frame(unlit), &frame(dark.clone()), true).unwrap_err();
        assert!(failed.contains("no brighter than a dark"), "{failed}");
        assert!(compare(&frame(lit), &frame(dark), true).is_ok());
    }
}
