//! Opening a device again behind its handle: after its port vanished, or when it could not be
//! opened at start (a stand-in holds its place until then). The new device replaces the old
//! one on the device thread, so commands queued meanwhile reach whichever is there.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::{AnyDevice, DeviceError, DeviceErrorKind, Unopened};
use lumitexel_protocol::{Capabilities, DeviceState, SensorNoiseModel};

use super::{DeviceHandle, lock};

/// Opens a configured device (its driver, options and recovery policy).
pub type Opener = Arc<dyn Fn() -> Result<AnyDevice, DeviceError> + Send + Sync>;

/// Longest a reopen may take beyond the device's command timeout (boards that reset on open
/// print their banner seconds later).
const REOPEN_MARGIN: Duration = Duration::from_secs(10);

/// What the device now behind a handle is.
pub(super) struct Opened {
    pub model: String,
    pub capabilities: Capabilities,
    /// Why no device is open behind the handle, while none is.
    pub not_open: Option<String>,
}

/// The configuration's noise model in place of the driver's, for a camera.
pub(super) fn with_noise(capabilities: &mut Capabilities, noise: Option<SensorNoiseModel>) {
    if let (Capabilities::Camera(camera), Some(noise)) = (capabilities, noise) {
        camera.noise = Some(noise);
    }
}

impl DeviceHandle {
    /// A handle for a configured device that could not be opened, for `reason`: every command
    /// fails `disconnected` until [`reconnect`](Self::reconnect) opens it with `opener`.
    pub fn unopened(
        id: &str,
        kind: lumitexel_protocol::DeviceKind,
        driver: &str,
        reason: &str,
        settings: (
            Duration,
            tokio::sync::broadcast::Sender<lumitexel_protocol::Event>,
        ),
        latch: Arc<crate::latch::EstopLatch>,
    ) -> std::io::Result<Self> {
        let (timeout, events) = settings;
        let handle = Self::spawn(
            Unopened::device(id, kind, driver, reason),
            timeout,
            events,
            latch,
        )?;
        lock(&handle.opened).not_open = Some(reason.to_owned());
        {
            let mut seen = handle.seen();
            seen.state = DeviceState::Disconnected;
            seen.fault = Some(format!("not open: {reason}"));
        }
        Ok(handle)
    }

    /// Let the daemon reopen this device with `opener`.
    pub fn set_opener(&mut self, opener: Opener) {
        self.opener = Some(opener);
    }

    /// Whether the daemon can reopen this device (not a manual one).
    pub fn can_reopen(&self) -> bool {
        self.opener.is_some()
    }

    /// Why no device is open behind this handle, while none is.
    pub fn not_open(&self) -> Option<String> {
        lock(&self.opened).not_open.clone()
    }

    /// Whether the daemon should try to reopen it: it can, and the device is gone or never opened.
    pub fn wants_reopening(&self) -> bool {
        self.opener.is_some()
            && (self.not_open().is_some() || self.state() == DeviceState::Disconnected)
    }

    /// Close the device and open it again from its configuration, unless a move or capture
    /// holds it (`busy`); its position is what the reopened driver reports (a controller that
    /// reset on opening reports itself unhomed).
    pub async fn reconnect(&self) -> Result<(), DeviceError> {
        let Some(opener) = self.opener.clone() else {
            return Err(DeviceError::unsupported(
                self.id(),
                "this device is not reopened (a person places manual devices)",
            ));
        };
        // A move or capture that holds the device keeps it: nothing is swapped under it.
        let Some(_claim) = self.try_claim() else {
            return Err(DeviceError::new(
                DeviceErrorKind::Busy,
                self.id(),
                "in use by a move or a capture; stop it or wait for it, then reconnect",
            ));
        };
        let (id, kind, driver) = (self.id().to_owned(), self.kind(), self.info.driver.clone());
        let reopened = self
            .call("reconnect", self.timeout + REOPEN_MARGIN, move |device| {
                // Close first: a port opens once, and axes on one controller share it.
                *device = Unopened::device(&id, kind, &driver, "being reopened");
                match opener() {
                    Ok(opened) => {
                        let described = match &opened {
                            AnyDevice::Camera(d) => (d.info().model.clone(), d.capabilities()),
                            AnyDevice::Axis(d) => (d.info().model.clone(), d.capabilities()),
                            AnyDevice::Lamp(d) => (d.info().model.clone(), d.capabilities()),
                        };
                        *device = opened;
                        Ok(described)
                    }
                    Err(e) => {
                        *device = Unopened::device(&id, kind, &driver, &e.message);
                        Err(e)
                    }
                }
            })
            .await;
        let mut opened = lock(&self.opened);
        match reopened {
            Ok((model, mut capabilities)) => {
                with_noise(&mut capabilities, self.noise);
                *opened = Opened {
                    model,
                    capabilities,
                    not_open: None,
                };
                tracing::info!(device = %self.id(), "reopened");
                Ok(())
            }
            Err(e) => {
                if e.kind != DeviceErrorKind::Timeout {
                    opened.not_open = Some(e.message.clone());
                }
                Err(e)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use lumitexel_drivers::DeviceErrorKind;
    use lumitexel_protocol::DeviceState;

    use crate::fake;

    #[tokio::test]
    async fn a_device_held_by_a_move_is_not_reopened_under_it() {
        let (state, _world, _dir) = fake::state(None);
        let turntable = state.rig.device("turntable").unwrap();
        let claim = turntable.try_claim().expect("free");
        let err = turntable.reconnect().await.unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Busy, "{err}");
        drop(claim);
        turntable.reconnect().await.expect("reopens once free");
        assert_eq!(turntable.state(), DeviceState::Idle);
        turntable
            .axis()
            .unwrap()
            .axis_status()
            .await
            .expect("answers after reopening");
    }
}
