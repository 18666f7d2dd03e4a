//! Builds devices from configuration by driver name; real drivers register here, the daemon
//! appends the simulator's factories.

use lumitexel_protocol::DeviceKind;

use crate::{Axis, Camera, DeviceError, DeviceErrorKind, FaultInjection, Lamp};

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

    /// The device's fault injection, whatever its kind.
    pub fn as_fault_injection(&mut self) -> Option<&mut dyn FaultInjection> {
        match self {
            Self::Camera(d) => d.as_fault_injection(),
            Self::Axis(d) => d.as_fault_injection(),
            Self::Lamp(d) => d.as_fault_injection(),
        }
    }

    /// The device's liveness check, whatever its kind.
    pub fn ping(&mut self) -> Result<(), DeviceError> {
        match self {
            Self::Camera(d) => d.ping(),
            Self::Axis(d) => d.ping(),
            Self::Lamp(d) => d.ping(),
        }
    }
}

/// Knows one driver: which kinds it serves and how to open a configured device.
pub trait DriverFactory: Send + Sync {
    fn name(&self) -> &str;
    fn kinds(&self) -> &[DeviceKind];
    /// Open the device; options it does not know are an error naming the option.
    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError>;
    /// Check the options without opening the device (no port is touched), for configuration
    /// checks; drivers that cannot tell without the device accept them.
    fn check(&self, spec: &DeviceSpec) -> Result<(), DeviceError> {
        let _ = spec;
        Ok(())
    }
}

/// Drivers that need a system library, with the cargo feature that builds them in.
pub const FEATURE_DRIVERS: [(&str, &str); 2] = [("gphoto2", "gphoto2"), ("v4l", "v4l")];

/// The drivers a daemon can open devices with.
#[derive(Default)]
pub struct Registry {
    factories: Vec<Box<dyn DriverFactory>>,
}

impl Registry {
    /// The real drivers built into this binary (none need system libraries by default; `v4l`
    /// and `gphoto2` without their features refuse devices with an error naming the feature).
    pub fn with_builtin_drivers() -> Self {
        let mut registry = Self::default();
        registry.add(Box::new(crate::gphoto2::Gphoto2Factory));
        registry.add(Box::new(crate::grbl::GrblFactory::default()));
        registry.add(Box::new(crate::dmx::DmxFactory::default()));
        registry.add(Box::new(crate::tic::TicFactory::default()));
        registry.add(Box::new(crate::v4l::V4lFactory));
        registry
    }

    pub fn add(&mut self, factory: Box<dyn DriverFactory>) {
        self.factories.push(factory);
    }

    /// Add `factory` in place of any factory of the same name (the simulator's variant of a
    /// real driver, such as `tic` with its USB emulator).
    pub fn replace(&mut self, factory: Box<dyn DriverFactory>) {
        self.factories.retain(|f| f.name() != factory.name());
        self.factories.push(factory);
    }

    pub fn driver_names(&self) -> Vec<&str> {
        self.factories.iter().map(|f| f.name()).collect()
    }

    /// Open a device with the factory named by `spec.driver`.
    pub fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        self.open_with(spec, &[])
    }

    /// Open a device with the factory named by `spec.driver`, among these and `extra`
    /// (factories bound to one rig, such as `manual`'s to its prompt queue).
    pub fn open_with(
        &self,
        spec: &DeviceSpec,
        extra: &[&dyn DriverFactory],
    ) -> Result<AnyDevice, DeviceError> {
        let device = self.factory(spec, extra)?.open(spec)?;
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

    /// Check a device's options with its factory, without opening it.
    pub fn check_with(
        &self,
        spec: &DeviceSpec,
        extra: &[&dyn DriverFactory],
    ) -> Result<(), DeviceError> {
        self.factory(spec, extra)?.check(spec)
    }

    fn factory<'a>(
        &'a self,
        spec: &DeviceSpec,
        extra: &[&'a dyn DriverFactory],
    ) -> Result<&'a dyn DriverFactory, DeviceError> {
        let serves =
            |f: &&dyn DriverFactory| f.name() == spec.driver && f.kinds().contains(&spec.kind);
        if let Some(found) = self
            .factories
            .iter()
            .map(|f| f.as_ref())
            .chain(extra.iter().copied())
            .find(serves)
        {
            return Ok(found);
        }
        let message = match FEATURE_DRIVERS
            .iter()
            .find(|(name, _)| *name == spec.driver)
        {
            Some((name, feature)) => format!(
                "driver `{name}` is not in this build: lumitexel was built without feature `{feature}`; rebuild with `cargo build --features {feature}`"
            ),
            None => {
                let mut names = self.driver_names();
                names.extend(extra.iter().map(|f| f.name()));
                format!(
                    "no driver `{}` for {} devices; known drivers: {}",
                    spec.driver,
                    spec.kind,
                    names.join(", ")
                )
            }
        };
        Err(DeviceError::new(
            DeviceErrorKind::Unsupported,
            &spec.id,
            message,
        ))
    }
}
