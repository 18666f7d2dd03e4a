//! The simulated lamp: switches the world's point light on and off and dims it.
//!
//! Options: `intensity_w_sr` (radiant intensity at full power, W/sr, a number for grey or three
//! for RGB; default 20), `mount` (`arm`, default: the lamp arm; `camera`: a ring flash on the
//! lens, at the centre of projection), `radius_m` (of the emitter, what mirror spheres reflect;
//! default 0.01), `faults` (see `faults`). The world has one lamp on each
//! mount, off at start.

use lumitexel_drivers::{Device, DeviceError, DeviceInfo, FaultInjection, Lamp};
use lumitexel_protocol::{Capabilities, DeviceKind, LampCapabilities, LampStatus};
use toml::Table;

use crate::config::{OptionError, Options};
use crate::faults::{FaultConfig, FaultHandle};
use crate::world::{LampMount, SharedWorld, lock};

/// A simulated lamp's options.
#[derive(Debug, Clone, PartialEq)]
pub struct SimLampConfig {
    pub intensity_w_sr: [f64; 3],
    pub mount: LampMount,
    pub radius_m: f64,
    pub faults: FaultConfig,
}

impl SimLampConfig {
    pub fn from_options(options: &Table) -> Result<Self, OptionError> {
        let mut o = Options::new(options, "sim lamp options");
        let intensity_w_sr = o.rgb("intensity_w_sr", [20.0; 3])?;
        if intensity_w_sr.iter().any(|i| *i < 0.0) {
            return Err(o.invalid("intensity_w_sr", "must not be negative"));
        }
        let mount = match o.opt_str("mount")? {
            None | Some("arm") => LampMount::Arm,
            Some("camera") => LampMount::Camera,
            Some(other) => {
                return Err(o.invalid("mount", format!("`{other}`: expected `arm` or `camera`")));
            }
        };
        let radius_m = o.positive_f64("radius_m", crate::world::LAMP_RADIUS_M)?;
        let faults = FaultConfig::from_table(o.table("faults")?, "faults of a sim lamp")?;
        o.finish()?;
        Ok(Self {
            intensity_w_sr,
            mount,
            radius_m,
            faults,
        })
    }
}

/// The lamp of the shared world.
pub struct SimLamp {
    info: DeviceInfo,
    config: SimLampConfig,
    world: SharedWorld,
    faults: FaultHandle,
}

impl SimLamp {
    /// Open lamp `id`; sets the world lamp's full-power intensity.
    pub fn open(id: &str, options: &Table, world: SharedWorld) -> Result<Self, DeviceError> {
        let config = SimLampConfig::from_options(options).map_err(|e| e.into_device_error(id))?;
        {
            let mut w = lock(&world);
            w.set_intensity_on(config.mount, config.intensity_w_sr);
            w.set_radius_on(config.mount, config.radius_m);
        }
        let info = DeviceInfo {
            id: id.to_owned(),
            kind: DeviceKind::Lamp,
            driver: "sim".to_owned(),
            model: "lumitexel simulated point lamp".to_owned(),
        };
        let faults = FaultHandle::new(DeviceKind::Lamp, config.faults.clone());
        Ok(Self {
            info,
            config,
            world,
            faults,
        })
    }

    /// The handle tests inject faults through.
    pub fn fault_handle(&self) -> FaultHandle {
        self.faults.clone()
    }
}

impl Device for SimLamp {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::Lamp(LampCapabilities {
            dimmable: true,
            intensity_w_sr: Some(self.config.intensity_w_sr),
        })
    }

    fn ping(&mut self) -> Result<(), DeviceError> {
        self.faults.before_command(&self.info.id)
    }

    fn as_fault_injection(&mut self) -> Option<&mut dyn FaultInjection> {
        Some(self)
    }
}

crate::faults::fault_injection_by_handle!(SimLamp);

impl Lamp for SimLamp {
    fn set(&mut self, on: bool, intensity: f64) -> Result<LampStatus, DeviceError> {
        self.faults.before_command(&self.info.id)?;
        if !(0.0..=1.0).contains(&intensity) {
            return Err(DeviceError::out_of_range(
                &self.info.id,
                format!("intensity {intensity} outside [0, 1]"),
            ));
        }
        let mut world = lock(&self.world);
        world.set_lamp_on(self.config.mount, on, intensity);
        let lamp = world.lamp_on(self.config.mount);
        Ok(LampStatus {
            on: lamp.on,
            intensity: lamp.level,
        })
    }

    fn status(&mut self) -> Result<LampStatus, DeviceError> {
        self.faults.before_command(&self.info.id)?;
        let lamp = lock(&self.world).lamp_on(self.config.mount);
        Ok(LampStatus {
            on: lamp.on,
            intensity: lamp.level,
        })
    }
}

#[cfg(test)]
mod tests {
    use lumitexel_drivers::DeviceErrorKind;
    use lumitexel_protocol::FaultKind;
    use lumitexel_protocol::FaultRequest;

    use super::*;
    use crate::world::World;

    fn setup(options: &str) -> (SharedWorld, SimLamp) {
        let world = World::from_config(&toml::from_str("object = \"none\"").unwrap())
            .unwrap()
            .shared();
        let lamp = SimLamp::open("lamp", &toml::from_str(options).unwrap(), world.clone()).unwrap();
        (world, lamp)
    }

    #[test]
    fn set_switches_the_world_light() {
        let (world, mut lamp) = setup("intensity_w_sr = [10, 20, 40]");
        assert_eq!(
            lamp.status().unwrap(),
            LampStatus {
                on: false,
                intensity: 1.0
            }
        );
        assert_eq!(
            lamp.set(true, 0.25).unwrap(),
            LampStatus {
                on: true,
                intensity: 0.25
            }
        );
        assert_eq!(lock(&world).lights()[0].intensity, [2.5, 5.0, 10.0]);
        lamp.set(false, 0.25).unwrap();
        assert!(lock(&world).lights().is_empty());
    }

    #[test]
    fn a_ring_flash_lights_from_the_camera_and_leaves_the_arm_lamp_alone() {
        let (world, mut flash) = setup("mount = \"camera\"\nintensity_w_sr = 3");
        flash.set(true, 1.0).unwrap();
        let w = lock(&world);
        assert!(!w.lamp().on);
        let lights = w.lights();
        assert_eq!(lights.len(), 1);
        assert_eq!(lights[0].position, w.camera_position());
        assert_eq!(lights[0].intensity, [3.0; 3]);
        drop(w);
        assert!(setup_err("mount = \"tripod\"").contains("`tripod`"));
    }

    fn setup_err(options: &str) -> String {
        SimLampConfig::from_options(&toml::from_str(options).unwrap())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_intensity_is_refused_and_changes_nothing() {
        let (world, mut lamp) = setup("");
        for bad in [1.5, -0.1, f64::NAN] {
            let err = lamp.set(true, bad).unwrap_err();
            assert_eq!(err.kind, DeviceErrorKind::OutOfRange);
        }
        assert!(!lock(&world).lamp().on);
    }

    #[test]
    fn faults_and_options() {
        let (_, mut lamp) = setup("faults = { busy = 1 }");
        assert_eq!(lamp.set(true, 1.0).unwrap_err().kind, DeviceErrorKind::Busy);
        lamp.inject(&FaultRequest {
            fault: FaultKind::Timeout,
            count: None,
            duration_s: None,
        })
        .unwrap();
        assert_eq!(lamp.status().unwrap_err().kind, DeviceErrorKind::Timeout);
        assert!(lamp.status().is_ok());
        let err =
            SimLampConfig::from_options(&toml::from_str("intensity = 3").unwrap()).unwrap_err();
        assert_eq!(err.key(), "intensity");
    }
}
