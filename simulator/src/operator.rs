//! A simulated person answering operator prompts: asked to put a joint somewhere, they place
//! it there with a hand-placement error (σ in radians, deterministic per seed and prompt) and
//! report the position they were asked for, as a person with a protractor would.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use lumitexel_drivers::{DeviceError, DeviceErrorKind, Operator, OperatorAnswer, OperatorRequest};
use rand_distr::{Distribution, Normal};

use crate::rng::{DOMAIN_OPERATOR, stream};
use crate::world::{Joint, SharedWorld, lock};

/// How the simulated person behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOperatorConfig {
    /// Which joint each device id stands for (prompts name devices).
    pub joints: HashMap<String, Joint>,
    /// Standard deviation of the placement error, radians.
    pub placement_error: f64,
    pub seed: u64,
}

/// The simulated operator acting on the shared world.
pub struct SimOperator {
    config: SimOperatorConfig,
    world: SharedWorld,
    prompts: AtomicU64,
}

impl SimOperator {
    pub fn new(config: SimOperatorConfig, world: SharedWorld) -> Self {
        Self {
            config,
            world,
            prompts: AtomicU64::new(0),
        }
    }
}

impl Operator for SimOperator {
    fn ask(
        &self,
        request: &OperatorRequest,
        _timeout: Duration,
    ) -> Result<OperatorAnswer, DeviceError> {
        let prompt = self.prompts.fetch_add(1, Ordering::Relaxed) + 1;
        let (Some(device), Some(target)) = (&request.device, request.target) else {
            return Ok(OperatorAnswer::Done { reported: None });
        };
        let joint = self.config.joints.get(device).copied().ok_or_else(|| {
            DeviceError::new(
                DeviceErrorKind::Unsupported,
                "operator",
                format!("prompt `{}` names device `{device}`, which the simulated operator cannot reach", request.id),
            )
        })?;
        let error = if self.config.placement_error > 0.0 {
            let normal = Normal::new(0.0, self.config.placement_error)
                .map_err(|e| DeviceError::new(DeviceErrorKind::Other, "operator", e.to_string()))?;
            normal.sample(&mut stream(
                self.config.seed,
                DOMAIN_OPERATOR,
                prompt,
                joint.index() as u64,
            ))
        } else {
            0.0
        };
        lock(&self.world).place_with_error(joint, target, error);
        Ok(OperatorAnswer::Done {
            reported: Some(target),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::World;

    fn operator(placement_error: f64) -> (SimOperator, SharedWorld) {
        let world = World::from_config(&toml::from_str("object = \"none\"\nseed = 3").unwrap())
            .unwrap()
            .shared();
        let joints = HashMap::from([("turntable".to_string(), Joint::Turntable)]);
        let config = SimOperatorConfig {
            joints,
            placement_error,
            seed: 3,
        };
        (SimOperator::new(config, world.clone()), world)
    }

    fn prompt(id: &str, device: &str, target: f64) -> OperatorRequest {
        OperatorRequest {
            id: id.into(),
            message: format!("turn the turntable to {:.1}°", target.to_degrees()),
            device: Some(device.into()),
            target: Some(target),
        }
    }

    #[test]
    fn places_the_joint_with_a_bounded_error_and_reports_the_target() {
        let sigma = 5f64.to_radians();
        let (operator, world) = operator(sigma);
        let mut errors = Vec::new();
        for k in 0..200 {
            let target = 0.01 * f64::from(k);
            let answer = operator
                .ask(
                    &prompt(&k.to_string(), "turntable", target),
                    Duration::from_secs(1),
                )
                .unwrap();
            assert_eq!(
                answer,
                OperatorAnswer::Done {
                    reported: Some(target)
                }
            );
            let w = lock(&world);
            assert_eq!(w.commanded_position(Joint::Turntable), target);
            errors.push(w.true_position(Joint::Turntable) - target);
        }
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let spread =
            (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / errors.len() as f64).sqrt();
        assert!(mean.abs() < 0.25 * sigma, "mean error {mean}");
        assert!(
            (0.8 * sigma..1.2 * sigma).contains(&spread),
            "spread {spread} for σ {sigma}"
        );
    }

    #[test]
    fn an_exact_operator_places_exactly_and_unknown_devices_are_refused() {
        let (operator, world) = operator(0.0);
        operator
            .ask(&prompt("a", "turntable", 1.0), Duration::from_secs(1))
            .unwrap();
        assert_eq!(lock(&world).true_position(Joint::Turntable), 1.0);
        let err = operator
            .ask(&prompt("b", "lamp_arm", 1.0), Duration::from_secs(1))
            .unwrap_err();
        assert_eq!(err.kind(), DeviceErrorKind::Unsupported);
        assert!(err.message.contains("lamp_arm"), "{err}");
    }
}
