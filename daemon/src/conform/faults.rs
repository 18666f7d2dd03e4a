//! Error paths, where the driver lets us inject faults: an injected timeout is a `timeout`
//! error naming the device, a disconnect is `disconnected` until cleared, and the device
//! answers again afterwards.

use lumitexel_drivers::{DeviceError, DeviceErrorKind};
use lumitexel_protocol::{FaultKind, FaultRequest};

use super::Checks;
use crate::actor::DeviceHandle;

pub(super) async fn check(device: &DeviceHandle, checks: &mut Checks<'_>) {
    for (check, fault, expected) in [
        (
            "fault: timeout",
            FaultKind::Timeout,
            DeviceErrorKind::Timeout,
        ),
        (
            "fault: disconnect",
            FaultKind::Disconnect,
            DeviceErrorKind::Disconnected,
        ),
    ] {
        match inject(device, fault).await {
            Err(e) if e.kind == DeviceErrorKind::Unsupported => {
                return checks.skip("faults", "the driver has no fault injection");
            }
            Err(e) => checks.record(check, Err(format!("injecting: {e}"))),
            Ok(()) => checks.record(check, provoke(device, expected).await),
        }
    }
}

async fn inject(device: &DeviceHandle, fault: FaultKind) -> Result<(), DeviceError> {
    let request = FaultRequest {
        fault,
        count: Some(1),
        duration_s: None,
    };
    device.inject_fault(request).await
}

/// The next command must fail with `expected`, naming the device; after clearing, it answers.
async fn provoke(device: &DeviceHandle, expected: DeviceErrorKind) -> Result<String, String> {
    let failed = ping(device).await;
    clear(device).await;
    let recovered = ping(device).await;
    match failed {
        Ok(()) => Err(format!(
            "the command after the fault answered; expected {}",
            expected.code()
        )),
        Err(e) if e.kind != expected => Err(format!(
            "expected {}, got {}: {e}",
            expected.code(),
            e.kind.code()
        )),
        Err(e) if e.device != device.id() => Err(format!("the error names `{}`: {e}", e.device)),
        Err(e) => match recovered {
            Ok(()) => Ok(format!(
                "{} ({}), then answered again",
                e.kind.code(),
                e.message
            )),
            Err(again) => Err(format!(
                "{}, but still failing after clearing: {again}",
                e.kind.code()
            )),
        },
    }
}

async fn ping(device: &DeviceHandle) -> Result<(), DeviceError> {
    device.ping().await
}

async fn clear(device: &DeviceHandle) {
    let _ = device.clear_faults().await;
}
