//! The simulated rig: a world (object on a turntable, camera and lamp arms, props), a
//! physically based sensor model, simulated cameras, axes and lamps behind the driver traits,
//! and fault injection. Blocking and tokio-free, like every driver.

pub mod axis;
pub mod camera;
pub mod config;
pub mod emulators;
pub mod factory;
pub mod faults;
pub mod hands;
pub mod lamp;
pub mod motion;
pub mod operator;
pub mod props;
pub mod response;
mod rng;
pub mod sensor;
pub mod world;

pub use axis::{SimAxis, SimAxisConfig};
pub use camera::{SimCamera, SimCameraConfig};
pub use config::OptionError;
pub use factory::{DRIVER_NAME, SimFactory};
pub use faults::{FaultConfig, FaultHandle};
pub use hands::{HandErrors, HandPlacement, SimHands};
pub use lamp::{SimLamp, SimLampConfig};
pub use operator::{SimOperator, SimOperatorConfig};
pub use props::PropKind;
pub use response::ResponseCurve;
pub use sensor::{Sensor, SensorConfig};
pub use world::{
    ArmGeometry, DistanceScale, Joint, LampMount, SharedWorld, SimError, SimulationConfig, World,
    arm_centre,
};

/// The simulator's driver factories on `world`, for the daemon's registry.
pub fn factories(world: SharedWorld) -> Vec<Box<dyn lumitexel_drivers::DriverFactory>> {
    vec![Box::new(SimFactory::new(world))]
}

/// Real drivers with the simulator's emulated backends added (`tic` with `usb = "emulator"`),
/// to put in a registry with `Registry::replace` in place of the plain ones.
pub fn emulator_factories() -> Vec<Box<dyn lumitexel_drivers::DriverFactory>> {
    vec![Box::new(emulators::EmulatedTics::default().factory())]
}
