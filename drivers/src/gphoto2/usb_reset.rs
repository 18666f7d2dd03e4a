//! A USB port reset of a wedged camera through nusb, before libgphoto2 opens it again: what
//! `usbreset` does by hand when a camera stops answering PTP.

use std::fmt;

use nusb::MaybeFuture;

/// Bus number and device address of a libgphoto2 USB port name, `usb:BBB,DDD`.
pub fn usb_address(port: &str) -> Option<(u8, u8)> {
    let (bus, address) = port.strip_prefix("usb:")?.split_once(',')?;
    Some((bus.trim().parse().ok()?, address.trim().parse().ok()?))
}

/// What a reset attempt did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UsbReset {
    /// The device was reset; it re-enumerates, usually under a new address.
    Done { bus: u8, address: u8 },
    /// The port names no USB device this process can see (a virtual port, or already gone).
    NotFound,
    /// The port is not a `usb:BBB,DDD` name (libgphoto2's generic `usb:`, a serial or PTP/IP port).
    NotAUsbAddress,
}

/// Why a reset failed, in nusb's words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UsbResetError(pub String);

impl fmt::Display for UsbResetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "USB reset failed: {}", self.0)
    }
}

impl std::error::Error for UsbResetError {}

/// Reset the USB device behind libgphoto2 port `port`.
pub fn reset_usb_port(port: &str) -> Result<UsbReset, UsbResetError> {
    let Some((bus, address)) = usb_address(port) else {
        return Ok(UsbReset::NotAUsbAddress);
    };
    let devices = nusb::list_devices()
        .wait()
        .map_err(|e| UsbResetError(e.to_string()))?;
    let Some(info) = devices
        .into_iter()
        .find(|d| d.bus_id().parse::<u8>().ok() == Some(bus) && d.device_address() == address)
    else {
        return Ok(UsbReset::NotFound);
    };
    let device = info
        .open()
        .wait()
        .map_err(|e| UsbResetError(e.to_string()))?;
    device
        .reset()
        .wait()
        .map_err(|e| UsbResetError(e.to_string()))?;
    Ok(UsbReset::Done { bus, address })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usb_port_names_give_bus_and_address() {
        assert_eq!(usb_address("usb:001,004"), Some((1, 4)));
        assert_eq!(usb_address("usb:002,117"), Some((2, 117)));
        assert_eq!(usb_address("usb:"), None);
        assert_eq!(usb_address("ptpip:192.168.1.5"), None);
        assert_eq!(usb_address("usb:1,999"), None);
    }

    #[test]
    fn a_port_without_a_device_is_not_found_and_a_generic_port_is_left_alone() {
        assert_eq!(reset_usb_port("usb:"), Ok(UsbReset::NotAUsbAddress));
        assert_eq!(
            reset_usb_port("serial:/dev/ttyS0"),
            Ok(UsbReset::NotAUsbAddress)
        );
        // No USB bus 250 exists; where nusb cannot list devices at all it says so.
        match reset_usb_port("usb:250,001") {
            Ok(outcome) => assert_eq!(outcome, UsbReset::NotFound),
            Err(e) => assert!(!e.0.is_empty()),
        }
    }
}
