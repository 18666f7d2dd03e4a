//! The `dmx` driver factory: one universe per widget port, shared by the lamps on it.
//!
//! Options of a `dmx` lamp: `port` (required, e.g. `/dev/ttyUSB0`), `channel` (required, 1-based
//! DMX address), `channels` (universe size sent in every packet, 24–512, default 512), `baud`
//! (57600; the widget's FTDI chip ignores it), `reply_timeout_s` (1; the wait for the widget's
//! parameters reply when opening). The first lamp opened on a port sets the universe size.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, Weak};
use std::time::Duration;

use lumitexel_protocol::DeviceKind;
use toml::Table;

use super::protocol::{MAX_CHANNELS, MIN_CHANNELS};
use super::{DmxLamp, Universe};
use crate::options::{OptionError, Options};
use crate::serial::SerialTransport;
use crate::{AnyDevice, DeviceError, DeviceSpec, DriverFactory};

/// Driver name of DMX lamps in a rig configuration.
pub const DRIVER_NAME: &str = "dmx";

/// One configured lamp.
#[derive(Debug, Clone, PartialEq)]
pub struct DmxLampConfig {
    pub port: String,
    /// 1-based DMX address.
    pub channel: usize,
    pub channels: usize,
    pub baud: u32,
    pub reply_timeout: Duration,
}

impl DmxLampConfig {
    pub fn from_options(options: &Table) -> Result<Self, OptionError> {
        let mut o = Options::new(options, "dmx lamp options");
        let port = o.str("port")?.to_owned();
        let channel = o.u32("channel", 0)? as usize;
        let channels = o.u32("channels", MAX_CHANNELS as u32)? as usize;
        if !(MIN_CHANNELS..=MAX_CHANNELS).contains(&channels) {
            return Err(o.invalid(
                "channels",
                format!("{channels} outside {MIN_CHANNELS}..={MAX_CHANNELS}"),
            ));
        }
        if channel == 0 || channel > channels {
            return Err(o.invalid(
                "channel",
                format!("{channel} outside 1..={channels} (1-based, required)"),
            ));
        }
        let baud = o.u32("baud", 57_600)?;
        let reply = o.positive_f64("reply_timeout_s", 1.0)?;
        o.finish()?;
        Ok(Self {
            port,
            channel,
            channels,
            baud,
            reply_timeout: Duration::from_secs_f64(reply),
        })
    }
}

type Link = Mutex<Universe<SerialTransport>>;

/// Opens DMX lamps, keeping one universe per widget while any lamp uses it.
#[derive(Default)]
pub struct DmxFactory {
    universes: Mutex<HashMap<String, (Weak<Link>, String)>>,
}

impl DmxFactory {
    /// Open a lamp from its options; the first lamp on a port checks the widget answers.
    pub fn open_lamp(&self, id: &str, options: &Table) -> Result<DmxLamp, DeviceError> {
        let config = DmxLampConfig::from_options(options).map_err(|e| e.into_device_error(id))?;
        let mut universes = self.universes.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((link, model)) = universes.get(&config.port)
            && let Some(link) = link.upgrade()
        {
            let channels = link.lock().unwrap_or_else(|p| p.into_inner()).channels();
            if channels != config.channels {
                return Err(DeviceError::out_of_range(
                    id,
                    format!(
                        "option `channels` {} differs from {channels} already open on {}",
                        config.channels, config.port
                    ),
                ));
            }
            return DmxLamp::open(id, config.channel, link, model.clone());
        }
        let transport = SerialTransport::open_device(id, &config.port, config.baud)?;
        let mut universe = Universe::new(transport, config.channels, config.reply_timeout);
        let parameters = universe.parameters(id)?;
        let model = format!(
            "Enttec DMX USB Pro firmware {}.{} on {}",
            parameters.firmware >> 8,
            parameters.firmware & 0xFF,
            config.port
        );
        let link = Arc::new(Mutex::new(universe));
        universes.insert(config.port.clone(), (Arc::downgrade(&link), model.clone()));
        DmxLamp::open(id, config.channel, link, model)
    }
}

impl DriverFactory for DmxFactory {
    fn name(&self) -> &str {
        DRIVER_NAME
    }

    fn kinds(&self) -> &[DeviceKind] {
        &[DeviceKind::Lamp]
    }

    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        Ok(AnyDevice::Lamp(Box::new(
            self.open_lamp(&spec.id, &spec.options)?,
        )))
    }

    fn check(&self, spec: &DeviceSpec) -> Result<(), DeviceError> {
        DmxLampConfig::from_options(&spec.options)
            .map(drop)
            .map_err(|e| e.into_device_error(&spec.id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_checked_and_named() {
        let table = |text: &str| text.parse::<Table>().unwrap();
        let c = DmxLampConfig::from_options(&table("port = \"p\"\nchannel = 3")).unwrap();
        assert_eq!((c.channel, c.channels, c.baud), (3, 512, 57_600));
        for (text, key) in [
            ("port = \"p\"", "channel"),
            ("port = \"p\"\nchannel = 30\nchannels = 24", "channel"),
            ("port = \"p\"\nchannel = 1\nchannels = 600", "channels"),
            ("port = \"p\"\nchannel = 1\nuniverse = 2", "universe"),
        ] {
            let err = DmxLampConfig::from_options(&table(text)).unwrap_err();
            assert_eq!(err.key(), key, "{text}");
        }
    }
}
