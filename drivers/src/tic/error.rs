//! What can go wrong with a Tic, and how each maps to a device error kind with advice.

use super::protocol::{ShortBlock, TicErrorBit};
use super::transport::UsbError;
use crate::{DeviceError, DeviceErrorKind};

/// A failure of the USB link or an error the controller reports.
#[derive(Debug, thiserror::Error)]
pub enum TicError {
    #[error("USB {action}: {source}")]
    Usb {
        action: &'static str,
        #[source]
        source: UsbError,
    },
    /// Bits of `error status` that stop the motor.
    #[error("controller reports {}", names(errors))]
    Controller { errors: Vec<TicErrorBit> },
    /// Control mode setting other than Serial / I²C / USB.
    #[error(
        "control mode setting is {0} (not Serial / I²C / USB), so USB commands cannot move the motor"
    )]
    ControlMode(u8),
    #[error(transparent)]
    ShortBlock(#[from] ShortBlock),
    #[error("axis did not arrive within {timeout_s} s (at {position} steps, target {target})")]
    NotArrived {
        timeout_s: f64,
        position: i32,
        target: i32,
    },
}

fn names(errors: &[TicErrorBit]) -> String {
    errors
        .iter()
        .map(|e| e.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The bit that decides the kind and advice: hardware faults first, then the rest.
fn worst(errors: &[TicErrorBit]) -> Option<TicErrorBit> {
    use TicErrorBit::*;
    [
        MotorDriverError,
        LowVin,
        ErrLineHigh,
        KillSwitchActive,
        RequiredInputInvalid,
        SerialError,
        CommandTimeout,
        SafeStartViolation,
        IntentionallyDeenergized,
    ]
    .into_iter()
    .find(|b| errors.contains(b))
}

fn bit_kind(bit: TicErrorBit) -> DeviceErrorKind {
    match bit {
        TicErrorBit::MotorDriverError | TicErrorBit::LowVin | TicErrorBit::ErrLineHigh => {
            DeviceErrorKind::Fault
        }
        TicErrorBit::KillSwitchActive | TicErrorBit::SafeStartViolation => DeviceErrorKind::Alarm,
        TicErrorBit::CommandTimeout => DeviceErrorKind::Timeout,
        TicErrorBit::SerialError | TicErrorBit::RequiredInputInvalid => DeviceErrorKind::Protocol,
        TicErrorBit::IntentionallyDeenergized => DeviceErrorKind::Other,
    }
}

fn bit_advice(bit: TicErrorBit) -> &'static str {
    match bit {
        TicErrorBit::MotorDriverError => {
            "check the motor wiring, current limit and driver temperature"
        }
        TicErrorBit::LowVin => "check the motor power supply on VIN",
        TicErrorBit::ErrLineHigh => "another device drives the ERR line high",
        TicErrorBit::KillSwitchActive => "release the kill switch, then move again",
        TicErrorBit::SafeStartViolation => {
            "the motor stopped; move again to exit safe start (auto_exit_safe_start = true) \
             or send exit safe start"
        }
        TicErrorBit::CommandTimeout => {
            "the controller heard nothing within its command timeout; check the USB cable and \
             keepalive_s"
        }
        TicErrorBit::SerialError => "check the TX/RX wiring or disconnect the serial lines",
        TicErrorBit::RequiredInputInvalid => "check the RC or analog input",
        TicErrorBit::IntentionallyDeenergized => "energize it (a move does) before moving",
    }
}

impl TicError {
    pub fn usb(action: &'static str) -> impl FnOnce(UsbError) -> Self {
        move |source| Self::Usb { action, source }
    }

    pub fn kind(&self) -> DeviceErrorKind {
        match self {
            Self::Usb { source, .. } => match source {
                UsbError::NotFound(_) | UsbError::Disconnected => DeviceErrorKind::Disconnected,
                UsbError::Timeout(_) => DeviceErrorKind::Timeout,
                UsbError::Stall(_) => DeviceErrorKind::Protocol,
                UsbError::PermissionDenied(_) => DeviceErrorKind::PermissionDenied,
                UsbError::Busy(_) => DeviceErrorKind::Busy,
                UsbError::Other(_) => DeviceErrorKind::Other,
            },
            Self::Controller { errors } => worst(errors).map_or(DeviceErrorKind::Other, bit_kind),
            Self::ControlMode(_) => DeviceErrorKind::Unsupported,
            Self::ShortBlock(_) => DeviceErrorKind::Corrupted,
            Self::NotArrived { .. } => DeviceErrorKind::Timeout,
        }
    }

    fn advice(&self) -> Option<&'static str> {
        match self {
            Self::Usb { source, .. } => match source {
                UsbError::NotFound(_) => Some("check the USB cable and the `serial` option"),
                UsbError::Disconnected | UsbError::Timeout(_) => {
                    Some("check the USB cable and power, then reopen the device")
                }
                _ => None,
            },
            Self::Controller { errors } => worst(errors).map(bit_advice),
            Self::ControlMode(_) => Some(
                "set the control mode to Serial / I²C / USB in the Tic Control Center (ticgui)",
            ),
            _ => None,
        }
    }

    /// As a device error of `device`, with this error as the source.
    pub fn into_device_error(self, device: &str) -> DeviceError {
        let message = match self.advice() {
            Some(advice) => format!("{self}; {advice}"),
            None => self.to_string(),
        };
        DeviceError::new(self.kind(), device, message).with_source(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_worst_error_decides_the_kind() {
        let e = TicError::Controller {
            errors: vec![TicErrorBit::CommandTimeout, TicErrorBit::SafeStartViolation],
        };
        assert_eq!(e.kind(), DeviceErrorKind::Timeout);
        let d = TicError::Controller {
            errors: vec![
                TicErrorBit::SafeStartViolation,
                TicErrorBit::MotorDriverError,
            ],
        }
        .into_device_error("turntable");
        assert_eq!(
            (d.kind, d.device.as_str()),
            (DeviceErrorKind::Fault, "turntable")
        );
        assert!(d.message.contains("motor driver error") && d.message.contains("wiring"));
        let gone = TicError::Usb {
            action: "open",
            source: UsbError::NotFound(String::new()),
        };
        assert_eq!(gone.kind(), DeviceErrorKind::Disconnected);
    }
}
