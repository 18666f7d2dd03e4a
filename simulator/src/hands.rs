//! A simulated person placing camera and lamp by hand for a manual session: asked for the
//! arms' angles, they set each joint off by up to `angle_error` and stand camera or lamp off
//! its arm's radius by up to `distance_error` of it (uniform errors, deterministic per seed
//! and placement), and report what they were asked for, as a person with a protractor and a
//! tape measure would.

use rand::RngExt;

use crate::rng::{DOMAIN_HANDS, stream};
use crate::world::{DistanceScale, Joint, SharedWorld, lock};

/// How far off the simulated person places things.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandErrors {
    /// Largest angle error per joint, radians.
    pub angle: f64,
    /// Largest distance error, a fraction of the arm's radius.
    pub distance: f64,
}

impl HandErrors {
    /// What DESIGN.md's simulated operator does by default: ±5°, ±10 % of the distance.
    pub const DEFAULT: HandErrors = HandErrors {
        angle: 5.0 * std::f64::consts::PI / 180.0,
        distance: 0.1,
    };
}

/// One placement: the joints to set (radians) and whether camera or lamp was moved.
#[derive(Debug, Clone, PartialEq)]
pub struct HandPlacement {
    /// Distinguishes placements for the error draws (a session's view and step).
    pub key: u64,
    pub joints: Vec<(Joint, f64)>,
    pub camera_moved: bool,
    pub lamp_moved: bool,
}

/// The person, acting on the shared world.
pub struct SimHands {
    world: SharedWorld,
    errors: HandErrors,
    seed: u64,
}

impl SimHands {
    pub fn new(world: SharedWorld, errors: HandErrors, seed: u64) -> Self {
        Self {
            world,
            errors,
            seed,
        }
    }

    /// Place as asked, with the person's errors; returns the errors made (radians per joint,
    /// and the distance factors), for tests.
    pub fn place(&self, placement: &HandPlacement) -> (Vec<(Joint, f64)>, DistanceScale) {
        let mut rng = stream(self.seed, DOMAIN_HANDS, placement.key, 0);
        let mut uniform = |bound: f64| {
            if bound > 0.0 {
                rng.random_range(-bound..=bound)
            } else {
                0.0
            }
        };
        let mut world = lock(&self.world);
        let mut made = Vec::new();
        for &(joint, target) in &placement.joints {
            let error = uniform(self.errors.angle);
            world.place_with_error(joint, target, error);
            made.push((joint, error));
        }
        let mut scale = world.distance_scale();
        if placement.camera_moved {
            scale.camera = 1.0 + uniform(self.errors.distance);
        }
        if placement.lamp_moved {
            scale.lamp = 1.0 + uniform(self.errors.distance);
        }
        world.set_distance_scale(scale);
        (made, scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::World;

    fn world() -> SharedWorld {
        World::from_config(&toml::from_str("object = \"none\"\nseed = 3").unwrap())
            .unwrap()
            .shared()
    }

    #[test]
    fn errors_stay_within_their_bounds_spread_over_them_and_repeat_per_key() {
        let world = world();
        let hands = SimHands::new(world.clone(), HandErrors::DEFAULT, 9);
        let mut angles = Vec::new();
        let mut distances = Vec::new();
        for key in 0..300 {
            let placement = HandPlacement {
                key,
                joints: vec![(Joint::Turntable, 0.5), (Joint::LampElevation, 0.2)],
                camera_moved: true,
                lamp_moved: key % 2 == 0,
            };
            let (made, scale) = hands.place(&placement);
            let w = lock(&world);
            assert_eq!(w.commanded_position(Joint::Turntable), 0.5);
            assert!((w.true_position(Joint::Turntable) - 0.5 - made[0].1).abs() < 1e-12);
            angles.extend(made.iter().map(|m| m.1));
            distances.push(scale.camera - 1.0);
            assert_eq!(w.distance_scale(), scale);
            drop(w);
            assert_eq!(hands.place(&placement), (made, scale), "key {key} repeats");
        }
        let bound = HandErrors::DEFAULT.angle;
        assert!(angles.iter().all(|a| a.abs() <= bound));
        assert!(distances.iter().all(|d| d.abs() <= 0.1));
        // Uniform on ±b: standard deviation b/√3.
        let sd = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        let expected = bound / 3f64.sqrt();
        assert!(
            (0.85 * expected..1.15 * expected).contains(&sd(&angles)),
            "{}",
            sd(&angles)
        );
        let expected = 0.1 / 3f64.sqrt();
        assert!(
            (0.85 * expected..1.15 * expected).contains(&sd(&distances)),
            "{}",
            sd(&distances)
        );
    }

    #[test]
    fn what_was_not_moved_keeps_its_distance() {
        let world = world();
        let hands = SimHands::new(world.clone(), HandErrors::DEFAULT, 2);
        let camera = hands
            .place(&HandPlacement {
                key: 1,
                joints: vec![],
                camera_moved: true,
                lamp_moved: true,
            })
            .1;
        let lamp_only = hands
            .place(&HandPlacement {
                key: 2,
                joints: vec![(Joint::LampAzimuth, 1.0)],
                camera_moved: false,
                lamp_moved: true,
            })
            .1;
        assert_eq!(lamp_only.camera, camera.camera);
        assert_ne!(lamp_only.lamp, camera.lamp);
        let before = lock(&world).camera_position();
        let exact = SimHands::new(
            world.clone(),
            HandErrors {
                angle: 0.0,
                distance: 0.0,
            },
            2,
        );
        exact.place(&HandPlacement {
            key: 3,
            joints: vec![(Joint::CameraElevation, 0.0)],
            camera_moved: true,
            lamp_moved: false,
        });
        let after = lock(&world).camera_position();
        let centre = lock(&world).centre();
        let ratio = (after - centre).norm() / (before - centre).norm();
        assert!((ratio - 1.0 / camera.camera).abs() < 1e-9, "{ratio}");
    }
}
