//! The `manual` driver: axes and lamps a person places or switches by hand. Every command
//! becomes an `OperatorRequest` to the shared `Operator` (in the daemon, the prompt queue the
//! API answers); the position read back is what the person reported, else the target.
//!
//! Options of a `manual` axis: `motion` (`rotary`, default, or `linear`), the travel as
//! `min_deg`/`max_deg` (rotary, default -180..180) or `min_mm`/`max_mm` (linear, default
//! 0..1000), `start_deg`/`start_mm` (where it stands at open, default 0 or the nearest end),
//! `repeatability_deg`/`repeatability_mm` (how far off a person places it, default 2° or 5 mm),
//! `label` (what the prompt calls it, default the device id), `prompt_timeout_s` (600).
//! Options of a `manual` lamp: `dimmable` (true), `label`, `prompt_timeout_s` (600).

mod axis;
mod lamp;

use std::sync::Arc;
use std::time::Duration;

pub use axis::{ManualAxis, ManualAxisConfig};
pub use lamp::{ManualLamp, ManualLampConfig};
use lumitexel_protocol::DeviceKind;

use crate::options::{OptionError, Options};
use crate::{AnyDevice, DeviceError, DeviceSpec, DriverFactory, Operator};

/// Driver name of manually placed devices in a rig configuration.
pub const DRIVER_NAME: &str = "manual";

/// How long a prompt waits for its answer unless `prompt_timeout_s` says otherwise.
pub const DEFAULT_PROMPT_TIMEOUT: Duration = Duration::from_secs(600);

/// Opens manual axes and lamps that all ask the same operator.
pub struct ManualFactory {
    operator: Arc<dyn Operator>,
}

impl ManualFactory {
    pub fn new(operator: Arc<dyn Operator>) -> Self {
        Self { operator }
    }
}

impl DriverFactory for ManualFactory {
    fn name(&self) -> &str {
        DRIVER_NAME
    }

    fn kinds(&self) -> &[DeviceKind] {
        &[DeviceKind::Axis, DeviceKind::Lamp]
    }

    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        let operator = self.operator.clone();
        Ok(match spec.kind {
            DeviceKind::Axis => AnyDevice::Axis(Box::new(ManualAxis::open(
                &spec.id,
                &spec.options,
                operator,
            )?)),
            _ => AnyDevice::Lamp(Box::new(ManualLamp::open(
                &spec.id,
                &spec.options,
                operator,
            )?)),
        })
    }

    fn check(&self, spec: &DeviceSpec) -> Result<(), DeviceError> {
        let checked = match spec.kind {
            DeviceKind::Axis => ManualAxisConfig::from_options(&spec.id, &spec.options).map(drop),
            _ => ManualLampConfig::from_options(&spec.id, &spec.options).map(drop),
        };
        checked.map_err(|e| e.into_device_error(&spec.id))
    }
}

/// The options both kinds share: the name in prompts and the prompt timeout.
fn common(o: &mut Options<'_>, id: &str) -> Result<(String, Duration), OptionError> {
    let label = o
        .opt_str("label")?
        .map_or_else(|| format!("`{id}`"), str::to_owned);
    let timeout = o.positive_f64("prompt_timeout_s", DEFAULT_PROMPT_TIMEOUT.as_secs_f64())?;
    Ok((label, Duration::from_secs_f64(timeout)))
}

#[cfg(test)]
mod tests {
    use toml::Table;

    use super::*;

    pub(super) fn table(text: &str) -> Table {
        text.parse().expect("test options parse")
    }

    #[test]
    fn the_factory_checks_options_without_opening() {
        struct Nobody;
        impl Operator for Nobody {
            fn ask(
                &self,
                request: &crate::OperatorRequest,
                _: Duration,
            ) -> Result<crate::OperatorAnswer, DeviceError> {
                panic!("nobody asked for {request:?}")
            }
        }
        let factory = ManualFactory::new(Arc::new(Nobody));
        let spec = |kind, options: &str| DeviceSpec {
            id: "x".into(),
            kind,
            driver: DRIVER_NAME.into(),
            options: table(options),
        };
        assert!(
            factory
                .check(&spec(DeviceKind::Axis, "min_deg = 0"))
                .is_ok()
        );
        let err = factory
            .check(&spec(DeviceKind::Lamp, "dimable = true"))
            .unwrap_err();
        assert!(err.message.contains("`dimable`"), "{err}");
        assert!(factory.kinds().contains(&DeviceKind::Lamp));
    }
}
