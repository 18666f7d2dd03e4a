//! A manual lamp: switching it is a prompt; `set` waits for the person's answer (the daemon
//! allows the prompt timeout on top of the lamp's own), and reports what they confirmed.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_protocol::{Capabilities, DeviceKind, LampCapabilities, LampStatus};
use toml::Table;

use super::{DRIVER_NAME, common};
use crate::options::{OptionError, Options};
use crate::{
    Device, DeviceError, DeviceErrorKind, DeviceInfo, Lamp, Operator, OperatorAnswer,
    OperatorRequest,
};

/// One configured manual lamp.
#[derive(Debug, Clone, PartialEq)]
pub struct ManualLampConfig {
    pub dimmable: bool,
    pub label: String,
    pub prompt_timeout: Duration,
}

impl ManualLampConfig {
    pub fn from_options(id: &str, options: &Table) -> Result<Self, OptionError> {
        let mut o = Options::new(options, "manual lamp options");
        let dimmable = o.bool("dimmable", true)?;
        let (label, prompt_timeout) = common(&mut o, id)?;
        o.finish()?;
        Ok(Self {
            dimmable,
            label,
            prompt_timeout,
        })
    }
}

/// A lamp a person switches when asked.
pub struct ManualLamp {
    info: DeviceInfo,
    config: ManualLampConfig,
    operator: Arc<dyn Operator>,
    state: LampStatus,
    prompts: u64,
}

impl ManualLamp {
    pub fn open(
        id: &str,
        options: &Table,
        operator: Arc<dyn Operator>,
    ) -> Result<Self, DeviceError> {
        let config =
            ManualLampConfig::from_options(id, options).map_err(|e| e.into_device_error(id))?;
        Ok(Self {
            info: DeviceInfo {
                id: id.to_owned(),
                kind: DeviceKind::Lamp,
                driver: DRIVER_NAME.to_owned(),
                model: format!("switched by hand ({})", config.label),
            },
            config,
            operator,
            state: LampStatus {
                on: false,
                intensity: 1.0,
            },
            prompts: 0,
        })
    }
}

impl Device for ManualLamp {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::Lamp(LampCapabilities {
            dimmable: self.config.dimmable,
            intensity_w_sr: None,
        })
    }

    fn operator_wait(&self) -> Option<Duration> {
        Some(self.config.prompt_timeout)
    }
}

impl Lamp for ManualLamp {
    fn set(&mut self, on: bool, intensity: f64) -> Result<LampStatus, DeviceError> {
        if !(0.0..=1.0).contains(&intensity) {
            return Err(DeviceError::out_of_range(
                &self.info.id,
                format!("intensity {intensity} outside 0..1"),
            ));
        }
        let wanted = LampStatus {
            on,
            intensity: if self.config.dimmable { intensity } else { 1.0 },
        };
        if wanted == self.state || (!on && !self.state.on) {
            self.state.intensity = wanted.intensity;
            return Ok(self.state.clone());
        }
        self.prompts += 1;
        let label = &self.config.label;
        let message = match (on, self.config.dimmable) {
            (false, _) => format!("switch {label} off, then confirm"),
            (true, true) => format!(
                "switch {label} on at {:.0} % of full power, then confirm",
                intensity * 100.0
            ),
            (true, false) => format!("switch {label} on, then confirm"),
        };
        let request = OperatorRequest {
            id: format!("{}-{}", self.info.id, self.prompts),
            message,
            device: Some(self.info.id.clone()),
            target: None,
        };
        tracing::info!(device = %self.info.id, prompt = %request.id, "{}", request.message);
        match self.operator.ask(&request, self.config.prompt_timeout)? {
            OperatorAnswer::Done { .. } => {
                self.state = wanted;
                Ok(self.state.clone())
            }
            OperatorAnswer::Cancelled => Err(DeviceError::new(
                DeviceErrorKind::Cancelled,
                &self.info.id,
                format!(
                    "the operator cancelled prompt `{}` ({}); the lamp stays {}",
                    request.id,
                    request.message,
                    if self.state.on { "on" } else { "off" }
                ),
            )),
        }
    }

    fn status(&mut self) -> Result<LampStatus, DeviceError> {
        Ok(self.state.clone())
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::*;
    use crate::manual::tests::table;

    /// Answers each prompt with the next of `answers`, recording the messages.
    struct Scripted {
        answers: Mutex<Vec<OperatorAnswer>>,
        asked: Mutex<Vec<String>>,
    }

    impl Operator for Scripted {
        fn ask(
            &self,
            request: &OperatorRequest,
            _: Duration,
        ) -> Result<OperatorAnswer, DeviceError> {
            self.asked.lock().unwrap().push(request.message.clone());
            Ok(self.answers.lock().unwrap().remove(0))
        }
    }

    #[test]
    fn switching_prompts_and_reads_back_what_was_confirmed() {
        let person = Arc::new(Scripted {
            answers: Mutex::new(vec![
                OperatorAnswer::Done { reported: None },
                OperatorAnswer::Cancelled,
                OperatorAnswer::Done { reported: None },
            ]),
            asked: Mutex::new(Vec::new()),
        });
        let mut lamp = ManualLamp::open("lamp", &table(""), person.clone()).unwrap();
        let on = lamp.set(true, 0.5).unwrap();
        assert_eq!((on.on, on.intensity), (true, 0.5));
        assert_eq!(lamp.set(true, 0.5).unwrap(), on, "no prompt for no change");
        let err = lamp.set(true, 0.8).unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Cancelled);
        assert_eq!(lamp.status().unwrap(), on, "unchanged after a cancel");
        assert!(!lamp.set(false, 0.5).unwrap().on);
        assert_eq!(
            lamp.set(true, 1.5).unwrap_err().kind,
            DeviceErrorKind::OutOfRange
        );
        assert_eq!(
            *person.asked.lock().unwrap(),
            [
                "switch `lamp` on at 50 % of full power, then confirm",
                "switch `lamp` on at 80 % of full power, then confirm",
                "switch `lamp` off, then confirm"
            ]
        );
    }
}
