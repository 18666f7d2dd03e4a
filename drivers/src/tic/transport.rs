//! The seam at the USB boundary: vendor control transfers on endpoint 0. The real one talks to
//! a Tic through nusb; the simulator's emulator implements the same trait so tests run the
//! driver through the real encoding.

use std::time::Duration;

use nusb::MaybeFuture;
use nusb::transfer::{ControlIn, ControlOut, ControlType, Recipient, TransferError};

use super::protocol::{PRODUCTS, VENDOR_ID, product_name};

/// Why a control transfer (or opening the device) failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UsbError {
    #[error("no Tic on USB{0}")]
    NotFound(String),
    #[error("device disconnected")]
    Disconnected,
    #[error("no answer within {0:?}")]
    Timeout(Duration),
    #[error("device stalled request 0x{0:02X} (unknown command or bad argument)")]
    Stall(u8),
    #[error("permission denied: {0}")]
    PermissionDenied(String),
    #[error("device is in use: {0}")]
    Busy(String),
    #[error("{0}")]
    Other(String),
}

/// Identity of an opened controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UsbIdentity {
    pub product_id: u16,
    pub serial_number: Option<String>,
    /// Bus and address, or the emulator's name.
    pub location: String,
}

/// Vendor control transfers to one Tic.
pub trait TicUsb: Send {
    /// Host-to-device vendor request with no data stage.
    fn control_out(&mut self, request: u8, value: u16, index: u16) -> Result<(), UsbError>;
    /// Device-to-host vendor request returning up to `length` bytes.
    fn control_in(
        &mut self,
        request: u8,
        value: u16,
        index: u16,
        length: u16,
    ) -> Result<Vec<u8>, UsbError>;
    fn identity(&self) -> UsbIdentity;
}

impl TicUsb for Box<dyn TicUsb> {
    fn control_out(&mut self, request: u8, value: u16, index: u16) -> Result<(), UsbError> {
        (**self).control_out(request, value, index)
    }

    fn control_in(
        &mut self,
        request: u8,
        value: u16,
        index: u16,
        length: u16,
    ) -> Result<Vec<u8>, UsbError> {
        (**self).control_in(request, value, index, length)
    }

    fn identity(&self) -> UsbIdentity {
        (**self).identity()
    }
}

/// A Tic on a real USB bus, through interface 0 (the native vendor interface).
pub struct NusbTic {
    interface: nusb::Interface,
    identity: UsbIdentity,
    timeout: Duration,
}

fn nusb_error(e: nusb::Error) -> UsbError {
    match e.kind() {
        nusb::ErrorKind::Disconnected => UsbError::Disconnected,
        nusb::ErrorKind::PermissionDenied => UsbError::PermissionDenied(format!(
            "{e}; add a udev rule granting access to USB vendor 1ffb"
        )),
        nusb::ErrorKind::Busy => UsbError::Busy(e.to_string()),
        nusb::ErrorKind::NotFound => UsbError::NotFound(format!(": {e}")),
        _ => UsbError::Other(e.to_string()),
    }
}

fn transfer_error(e: TransferError, request: u8, timeout: Duration) -> UsbError {
    match e {
        TransferError::Disconnected => UsbError::Disconnected,
        TransferError::Stall => UsbError::Stall(request),
        TransferError::Cancelled => UsbError::Timeout(timeout),
        other => UsbError::Other(other.to_string()),
    }
}

impl NusbTic {
    /// Open the first Tic (any known product id) or the one with `serial`; each transfer waits
    /// at most `timeout`.
    pub fn open(serial: Option<&str>, timeout: Duration) -> Result<Self, UsbError> {
        let devices = nusb::list_devices().wait().map_err(nusb_error)?;
        let mut seen = Vec::new();
        let found = devices
            .filter(|d| {
                d.vendor_id() == VENDOR_ID && PRODUCTS.iter().any(|(id, _)| *id == d.product_id())
            })
            .find(|d| {
                seen.push(d.serial_number().unwrap_or("?").to_owned());
                serial.is_none_or(|s| d.serial_number() == Some(s))
            });
        let Some(info) = found else {
            let wanted = serial
                .map(|s| format!(" with serial {s}"))
                .unwrap_or_default();
            let others = if seen.is_empty() {
                String::new()
            } else {
                format!(" (Tics present: {})", seen.join(", "))
            };
            return Err(UsbError::NotFound(format!("{wanted}{others}")));
        };
        let identity = UsbIdentity {
            product_id: info.product_id(),
            serial_number: info.serial_number().map(str::to_owned),
            location: format!(
                "USB bus {} address {}",
                info.bus_id(),
                info.device_address()
            ),
        };
        tracing::debug!(
            product = product_name(identity.product_id).unwrap_or("Tic"),
            location = %identity.location,
            "opening Tic"
        );
        let device = info.open().wait().map_err(nusb_error)?;
        let interface = device.claim_interface(0).wait().map_err(nusb_error)?;
        Ok(Self {
            interface,
            identity,
            timeout,
        })
    }
}

impl TicUsb for NusbTic {
    fn control_out(&mut self, request: u8, value: u16, index: u16) -> Result<(), UsbError> {
        self.interface
            .control_out(
                ControlOut {
                    control_type: ControlType::Vendor,
                    recipient: Recipient::Device,
                    request,
                    value,
                    index,
                    data: &[],
                },
                self.timeout,
            )
            .wait()
            .map_err(|e| transfer_error(e, request, self.timeout))
    }

    fn control_in(
        &mut self,
        request: u8,
        value: u16,
        index: u16,
        length: u16,
    ) -> Result<Vec<u8>, UsbError> {
        self.interface
            .control_in(
                ControlIn {
                    control_type: ControlType::Vendor,
                    recipient: Recipient::Device,
                    request,
                    value,
                    index,
                    length,
                },
                self.timeout,
            )
            .wait()
            .map_err(|e| transfer_error(e, request, self.timeout))
    }

    fn identity(&self) -> UsbIdentity {
        self.identity.clone()
    }
}
