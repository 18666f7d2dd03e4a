//! Reconnect check: close the device and open it again from its configuration, as the daemon
//! does after a port vanished, then see that it answers (and, for an axis that homes and came
//! back unhomed, that homing brings it back).

use std::sync::Arc;
use std::time::Instant;

use lumitexel_protocol::DeviceKind;

use super::{Checks, status_in_words};
use crate::actor::DeviceHandle;
use crate::motion::{self, axis_limits};

pub(super) async fn check(device: &Arc<DeviceHandle>, checks: &mut Checks<'_>) {
    if !device.can_reopen() {
        return checks.skip("reconnect", "the daemon does not reopen this device");
    }
    checks.record("reconnect", reconnect(device).await);
}

async fn reconnect(device: &Arc<DeviceHandle>) -> Result<String, String> {
    let started = Instant::now();
    device.reconnect().await.map_err(|e| e.to_string())?;
    let reopened = format!("reopened in {} ms", started.elapsed().as_millis());
    match device.kind() {
        DeviceKind::Axis => {
            let status = status_in_words(device).await?;
            let homes = axis_limits(device).is_ok_and(|l| l.homing);
            if status.homed || !homes {
                return Ok(format!("{reopened}, position kept"));
            }
            let homed = motion::home(device, true)
                .await
                .map_err(|e| format!("{reopened}, unhomed, and homing failed: {e}"))?;
            if homed.homed {
                Ok(format!("{reopened}, unhomed, homed again"))
            } else {
                Err(format!("{reopened}, homing ended unhomed: {homed:?}"))
            }
        }
        DeviceKind::Lamp => device
            .lamp()
            .map_err(|e| e.to_string())?
            .lamp_status()
            .await
            .map(|s| format!("{reopened}, lamp reports on = {}", s.on))
            .map_err(|e| e.to_string()),
        DeviceKind::Camera => Ok(format!("{reopened}, {}", device.model())),
    }
}
