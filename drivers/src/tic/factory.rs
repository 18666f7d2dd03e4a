//! The `tic` driver factory.
//!
//! Options of a `tic` axis (SI units: radians when rotary, else metres): `steps_per_unit`
//! (microsteps per unit) or, for a rotary axis, `steps_per_turn`; `min` and `max` (required
//! travel); `rotary` (false); `serial` (the Tic's serial number; the first Tic found when
//! absent); `speed` and `acceleration` (set at open; default the Tic's own settings); `homing`
//! (`"reverse"` or `"forward"`, for a Tic with a homing limit switch; no homing when absent);
//! `auto_exit_safe_start` (true: a move or homing clears safe start); `keepalive_s` (period of
//! `reset command timeout`; default a quarter of the Tic's command timeout, 0 disables);
//! `usb_timeout_s` (0.3, the bound on each control transfer); `usb` (`"nusb"`, the real bus,
//! or a backend the simulator registers: `"emulator"`).

use lumitexel_protocol::DeviceKind;

use super::config::TicAxisConfig;
use super::transport::{NusbTic, TicUsb};
use super::{TicAxis, TicError};
use crate::{AnyDevice, DeviceError, DeviceErrorKind, DeviceSpec, DriverFactory};

/// Driver name of Tic axes in a rig configuration.
pub const DRIVER_NAME: &str = "tic";

/// Opens the USB link of device `id` for `config` (the `usb` option picks the opener).
pub type UsbOpener =
    dyn Fn(&str, &TicAxisConfig) -> Result<Box<dyn TicUsb>, TicError> + Send + Sync;

/// Opens Tic axes through the USB backend each device's `usb` option names.
pub struct TicFactory {
    backends: Vec<(String, Box<UsbOpener>)>,
}

impl Default for TicFactory {
    /// Only the real bus, through nusb.
    fn default() -> Self {
        let nusb: Box<UsbOpener> = Box::new(|_id, config| {
            NusbTic::open(config.serial.as_deref(), config.usb_timeout)
                .map(|usb| Box::new(usb) as Box<dyn TicUsb>)
                .map_err(TicError::usb("open"))
        });
        Self {
            backends: vec![("nusb".to_owned(), nusb)],
        }
    }
}

impl TicFactory {
    /// Add (or replace) the backend selected by `usb = "<name>"`.
    pub fn with_backend(mut self, name: &str, opener: Box<UsbOpener>) -> Self {
        self.backends.retain(|(n, _)| n != name);
        self.backends.push((name.to_owned(), opener));
        self
    }

    /// Open an axis from its options.
    pub fn open_axis(&self, id: &str, options: &toml::Table) -> Result<TicAxis, DeviceError> {
        let config = TicAxisConfig::from_options(options).map_err(|e| e.into_device_error(id))?;
        let Some((_, opener)) = self.backends.iter().find(|(n, _)| *n == config.usb) else {
            let known: Vec<&str> = self.backends.iter().map(|(n, _)| n.as_str()).collect();
            let hint = if config.usb == "emulator" {
                " (the emulator is registered by the simulator: run through the daemon or \
                 `lumitexel conform`)"
            } else {
                ""
            };
            return Err(DeviceError::new(
                DeviceErrorKind::Unsupported,
                id,
                format!(
                    "option `usb` names backend `{}`; known backends: {}{hint}",
                    config.usb,
                    known.join(", ")
                ),
            ));
        };
        let usb = opener(id, &config).map_err(|e| e.into_device_error(id))?;
        TicAxis::open(id, config, usb)
    }
}

impl DriverFactory for TicFactory {
    fn name(&self) -> &str {
        DRIVER_NAME
    }

    fn kinds(&self) -> &[DeviceKind] {
        &[DeviceKind::Axis]
    }

    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        Ok(AnyDevice::Axis(Box::new(
            self.open_axis(&spec.id, &spec.options)?,
        )))
    }
}
