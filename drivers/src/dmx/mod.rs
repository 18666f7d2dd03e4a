//! Lamps dimmed over DMX512 through an Enttec DMX USB Pro widget: each lamp is one channel of
//! a universe, and lamps on the same widget share it, so every packet carries all their levels.
//! The widget repeats the last packet it got, so a level holds until the next `set`.

mod factory;
pub mod protocol;

use std::io;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use lumitexel_protocol::{Capabilities, LampCapabilities, LampStatus};

use crate::serial::{SerialTransport, Transport};
use crate::{Device, DeviceError, DeviceErrorKind, DeviceInfo, Lamp};

pub use factory::{DRIVER_NAME, DmxFactory, DmxLampConfig};
pub use protocol::Parameters;

/// One widget's universe as last sent, shared by the lamps on it.
pub struct Universe<T> {
    transport: T,
    levels: Vec<u8>,
    claimed: Vec<Option<String>>,
    reply_timeout: Duration,
}

/// A widget's universe shared by its lamps.
pub type SharedUniverse<T> = Arc<Mutex<Universe<T>>>;

impl<T: Transport> Universe<T> {
    /// A universe of `channels` (24–512) on `transport`, all at 0 until the first `set`.
    pub fn new(transport: T, channels: usize, reply_timeout: Duration) -> Self {
        Self {
            transport,
            levels: vec![0; channels],
            claimed: vec![None; channels],
            reply_timeout,
        }
    }

    pub fn channels(&self) -> usize {
        self.levels.len()
    }

    /// Ask the widget for its parameters; an answer proves it is a DMX USB Pro that listens.
    pub fn parameters(&mut self, device: &str) -> Result<Parameters, DeviceError> {
        let io = |e: io::Error| {
            DeviceError::new(
                DeviceErrorKind::Disconnected,
                device,
                format!("serial port: {e}"),
            )
            .with_source(e)
        };
        self.transport
            .send(&protocol::parameters_request())
            .map_err(io)?;
        let deadline = Instant::now() + self.reply_timeout;
        let mut buf = Vec::new();
        let mut chunk = [0u8; 64];
        loop {
            if let Some((message, used)) = protocol::next_message(&buf) {
                buf.drain(..used);
                if message.label != protocol::LABEL_GET_PARAMETERS {
                    continue;
                }
                return Parameters::parse(&message.payload).ok_or_else(|| {
                    DeviceError::new(
                        DeviceErrorKind::Corrupted,
                        device,
                        format!("short widget parameters reply {:?}", message.payload),
                    )
                });
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(DeviceError::new(
                    DeviceErrorKind::Timeout,
                    device,
                    format!(
                        "no parameters reply from the DMX widget within {} s; check that it is \
                         an Enttec DMX USB Pro and is plugged in",
                        self.reply_timeout.as_secs_f64()
                    ),
                ));
            }
            let n = self
                .transport
                .receive(&mut chunk, deadline - now)
                .map_err(io)?;
            buf.extend_from_slice(&chunk[..n]);
        }
    }

    fn send(&mut self, device: &str) -> Result<(), DeviceError> {
        self.transport
            .send(&protocol::dmx_packet(&self.levels))
            .map_err(|e| {
                DeviceError::new(
                    DeviceErrorKind::Disconnected,
                    device,
                    format!("sending the DMX packet: {e}"),
                )
                .with_source(e)
            })
    }
}

fn lock<T>(universe: &SharedUniverse<T>) -> MutexGuard<'_, Universe<T>> {
    universe.lock().unwrap_or_else(|p| p.into_inner())
}

/// A lamp on one DMX channel.
pub struct DmxLamp<T: Transport = SerialTransport> {
    info: DeviceInfo,
    universe: SharedUniverse<T>,
    /// 0-based index into the universe.
    index: usize,
    status: LampStatus,
}

impl<T: Transport> DmxLamp<T> {
    /// Lamp `id` on 1-based `channel` of `universe`.
    pub fn open(
        id: &str,
        channel: usize,
        universe: SharedUniverse<T>,
        model: String,
    ) -> Result<Self, DeviceError> {
        let mut u = lock(&universe);
        let channels = u.channels();
        if channel == 0 || channel > channels {
            return Err(DeviceError::out_of_range(
                id,
                format!("option `channel` {channel} outside 1..={channels}"),
            ));
        }
        let index = channel - 1;
        if let Some(holder) = &u.claimed[index] {
            return Err(DeviceError::new(
                DeviceErrorKind::Busy,
                id,
                format!("DMX channel {channel} is already lamp `{holder}`"),
            ));
        }
        u.claimed[index] = Some(id.to_owned());
        drop(u);
        Ok(Self {
            info: DeviceInfo {
                id: id.to_owned(),
                kind: lumitexel_protocol::DeviceKind::Lamp,
                driver: DRIVER_NAME.to_owned(),
                model,
            },
            universe,
            index,
            status: LampStatus {
                on: false,
                intensity: 0.0,
            },
        })
    }
}

impl<T: Transport> Drop for DmxLamp<T> {
    fn drop(&mut self) {
        lock(&self.universe).claimed[self.index] = None;
    }
}

impl<T: Transport> Device for DmxLamp<T> {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::Lamp(LampCapabilities {
            dimmable: true,
            intensity_w_sr: None,
        })
    }

    fn ping(&mut self) -> Result<(), DeviceError> {
        lock(&self.universe).parameters(&self.info.id).map(|_| ())
    }
}

impl<T: Transport> Lamp for DmxLamp<T> {
    fn set(&mut self, on: bool, intensity: f64) -> Result<LampStatus, DeviceError> {
        if !(0.0..=1.0).contains(&intensity) {
            return Err(DeviceError::out_of_range(
                &self.info.id,
                format!("intensity {intensity} outside [0, 1]"),
            ));
        }
        let level = (intensity * 255.0).round() as u8;
        let mut u = lock(&self.universe);
        u.levels[self.index] = if on { level } else { 0 };
        u.send(&self.info.id)?;
        self.status = LampStatus {
            on,
            intensity: f64::from(level) / 255.0,
        };
        Ok(self.status.clone())
    }

    /// What was last sent: a DMX widget reports nothing back about its lamps.
    fn status(&mut self) -> Result<LampStatus, DeviceError> {
        Ok(self.status.clone())
    }
}
