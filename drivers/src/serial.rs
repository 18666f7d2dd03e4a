//! The seam between serial drivers (GRBL, DMX) and the wire: a byte stream whose reads wait a
//! bounded time. The real one is a serial port; tests open the simulator's emulators on a pty.

use std::io::{self, Read, Write};
use std::time::Duration;

use crate::{DeviceError, DeviceErrorKind};

/// A byte stream to a device; every read returns within `wait`.
pub trait Transport: Send {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Read what has arrived, waiting at most `wait`; `Ok(0)` means nothing came.
    fn receive(&mut self, buf: &mut [u8], wait: Duration) -> io::Result<usize>;
}

/// A serial port (USB CDC or FTDI adapter, or a pseudo-terminal).
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
}

impl SerialTransport {
    /// Open `path` at `baud`, 8N1, no flow control.
    pub fn open(path: &str, baud: u32) -> Result<Self, serialport::Error> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(50))
            .open()?;
        Ok(Self { port })
    }

    /// `open` for device `id`, failing with a device error that names the port.
    pub fn open_device(id: &str, path: &str, baud: u32) -> Result<Self, DeviceError> {
        Self::open(path, baud).map_err(|e| {
            let kind = match e.kind() {
                serialport::ErrorKind::NoDevice => DeviceErrorKind::Disconnected,
                serialport::ErrorKind::Io(io::ErrorKind::PermissionDenied) => {
                    DeviceErrorKind::PermissionDenied
                }
                serialport::ErrorKind::Io(io::ErrorKind::NotFound) => DeviceErrorKind::Disconnected,
                _ => DeviceErrorKind::Other,
            };
            DeviceError::new(kind, id, format!("cannot open serial port {path}: {e}"))
                .with_source(e)
        })
    }
}

impl Transport for SerialTransport {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.port.write_all(bytes)?;
        self.port.flush()
    }

    fn receive(&mut self, buf: &mut [u8], wait: Duration) -> io::Result<usize> {
        self.port.set_timeout(wait.max(Duration::from_millis(1)))?;
        match self.port.read(buf) {
            Err(e) if e.kind() == io::ErrorKind::TimedOut => Ok(0),
            other => other,
        }
    }
}
