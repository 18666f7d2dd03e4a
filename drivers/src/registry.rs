//! Builds devices from configuration by driver name; real drivers register here, the daemon
//! appends the simulator's factories.

use lumitexel_protocol::DeviceKind;

use crate::{Axis, Camera, DeviceError, DeviceErrorKind, Lamp};

/// One device entry of the rig configuration: id, kind, driver and driver options.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceSpec {
    pub id: String,
    pub kind: DeviceKind,
    pub driver: String,
    /// Driver-specific options, as written in the TOML table.
    pub options: toml::Table,
}

/// An opened device of any kind.
pub enum AnyDevice {
    Camera(Box<dyn Camera>),
    Axis(Box<dyn Axis>),
    Lamp(Box<dyn Lamp>),
}

impl AnyDevice {
    pub fn kind(&self) -> DeviceKind {
        match self {
            Self::Camera(_) => DeviceKind::Camera,
            Self::Axis(_) => DeviceKind::Axis,
            Self::Lamp(_) => DeviceKind::Lamp,
        }
    }
}

/// Knows one driver: which kinds it serves and how to open a configured device.
pub trait DriverFactory: Send + Sync {
    fn name(&self) -> &str;
    fn kinds(&self) -> &[DeviceKind];
    /// Open the device; options it does not know are an error naming the option.
    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError>;
}

/// The drivers a daemon can open devices with.
#[derive(Default)]
pub struct Registry {
    factories: Vec<Box<dyn DriverFactory>>,
}

impl Registry {
    /// The real drivers built into this binary (none need system libraries by default;
    /// `gphoto2` without its feature explains how to get it).
    pub fn with_builtin_drivers() -> Self {
        let mut registry = Self::default();
        registry.add(Box::new(crate::gphoto2::Gphoto2Factory));
        registry.add(Box::new(crate::grbl::GrblFactory::default()));
        registry.add(Box::new(crate::dmx::DmxFactory::default()));
        registry
    }

    pub fn add(&mut self, factory: Box<dyn DriverFactory>) {
        self.factories.push(factory);
    }

    pub fn driver_names(&self) -> Vec<&str> {
        self.factories.iter().map(|f| f.name()).collect()
    }

    /// Open a device with the factory named by `spec.driver`.
    pub fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        let factory = self
            .factories
            .iter()
            .find(|f| f.name() == spec.driver && f.kinds().contains(&spec.kind))
            .ok_or_else(|| {
                DeviceError::new(
                    DeviceErrorKind::Unsupported,
                    &spec.id,
                    format!(
                        "no driver `{}` for {:?} devices; known drivers: {}",
                        spec.driver,
                        spec.kind,
                        self.driver_names().join(", ")
                    ),
                )
            })?;
        let device = factory.open(spec)?;
        if device.kind() != spec.kind {
            return Err(DeviceError::new(
                DeviceErrorKind::Protocol,
                &spec.id,
                format!(
                    "driver `{}` opened a {:?}, configured as {:?}",
                    spec.driver,
                    device.kind(),
                    spec.kind
                ),
            ));
        }
        Ok(device)
    }
}
