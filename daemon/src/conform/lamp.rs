//! Lamp checks: on, intensity and off read back; out-of-range intensities refused by the
//! driver with the lamp unchanged. The lamp is left off.

use lumitexel_drivers::DeviceErrorKind;
use lumitexel_protocol::{Capabilities, LampStatus};

use super::Checks;
use crate::actor::{CommandError, DeviceHandle, LampCommands};
use crate::latch::LATCHED_MESSAGE;

/// How far a read-back intensity may be from the one set: one step of an 8-bit dimmer.
const INTENSITY_TOLERANCE: f64 = 1.0 / 255.0 + 1e-9;

pub(super) async fn check(device: &DeviceHandle, checks: &mut Checks<'_>) {
    let Capabilities::Lamp(capabilities) = device.capabilities() else {
        return checks.record("capabilities", Err("not described as a lamp".into()));
    };
    checks.record(
        "capabilities",
        match capabilities.intensity_w_sr {
            Some(i) if i.iter().any(|v| !(v.is_finite() && *v >= 0.0)) => Err(format!(
                "intensity {i:?} W/sr must be finite and not negative"
            )),
            _ => Ok(format!(
                "{}{}",
                if capabilities.dimmable {
                    "dimmable"
                } else {
                    "on/off"
                },
                capabilities
                    .intensity_w_sr
                    .map(|i| format!(", {i:?} W/sr"))
                    .unwrap_or_default()
            )),
        },
    );
    let lamp = match device.lamp() {
        Ok(lamp) => lamp,
        Err(e) => return checks.record("on", Err(e.to_string())),
    };
    checks.record("on", switch(lamp, true, 1.0).await);
    if capabilities.dimmable {
        checks.record("intensity", switch(lamp, true, 0.5).await);
    } else {
        checks.skip("intensity", "the lamp is not dimmable");
    }
    checks.record("off", switch(lamp, false, 0.5).await);
    checks.record("out of range", refuse(lamp).await);
}

/// Switch and read back with a separate status call.
async fn switch(lamp: LampCommands<'_>, on: bool, intensity: f64) -> Result<String, String> {
    let answered = lamp
        .lamp_set(on, intensity)
        .await
        .map_err(|e| e.to_string())?;
    let status = lamp.lamp_status().await.map_err(|e| e.to_string())?;
    let dimmable = matches!(lamp.capabilities(), Capabilities::Lamp(c) if c.dimmable);
    let wrong = status.on != on
        || status != answered
        || (on && dimmable && (status.intensity - intensity).abs() > INTENSITY_TOLERANCE);
    let detail = format!(
        "set {} at {intensity}, read back {}",
        if on { "on" } else { "off" },
        show(&status)
    );
    if wrong { Err(detail) } else { Ok(detail) }
}

/// The driver must refuse intensities outside 0..1 and leave the lamp as it was.
async fn refuse(lamp: LampCommands<'_>) -> Result<String, String> {
    let before = lamp.lamp_status().await.map_err(|e| e.to_string())?;
    for intensity in [1.5, -0.1] {
        match lamp.lamp_set(true, intensity).await {
            Err(CommandError::Device(e)) if e.kind == DeviceErrorKind::OutOfRange => {}
            Err(CommandError::Estopped { .. }) => {
                return Err(format!("intensity {intensity}: {LATCHED_MESSAGE}"));
            }
            Err(CommandError::Device(e)) => {
                return Err(format!(
                    "intensity {intensity}: expected out_of_range, got {}: {e}",
                    e.kind.code()
                ));
            }
            Ok(status) => {
                let _ = lamp.lamp_set(false, before.intensity).await;
                return Err(format!(
                    "the driver accepted intensity {intensity} and reports {}",
                    show(&status)
                ));
            }
        }
    }
    let after = lamp.lamp_status().await.map_err(|e| e.to_string())?;
    if after != before {
        return Err(format!(
            "refused, but the lamp changed from {} to {}",
            show(&before),
            show(&after)
        ));
    }
    Ok(format!(
        "1.5 and -0.1 refused (out_of_range), still {}",
        show(&after)
    ))
}

fn show(status: &LampStatus) -> String {
    format!(
        "{} at {:.4}",
        if status.on { "on" } else { "off" },
        status.intensity
    )
}
