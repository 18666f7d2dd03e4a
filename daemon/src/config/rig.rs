//! The validated rig: device specs ready for the driver registry, timeouts and kinematics.

use std::path::{Path, PathBuf};
use std::time::Duration;

use lumitexel_core::camera::Intrinsics;
use lumitexel_drivers::options::Options;
use lumitexel_drivers::{DeviceSpec, RecoveryPolicy};
use lumitexel_protocol::{DeviceKind, SensorNoiseModel};
use nalgebra::Point3;

use super::ConfigError;
use super::raw::{RawConfig, RawDarks, RawKinematics, RawNoise};
use crate::darks::{DEFAULT_POLICY, DarkPolicy};
use lumitexel_core::camera_file::IntrinsicsFile;

/// Answer time allowed to axes and lamps per command unless `timeout_s` says otherwise.
pub const DEFAULT_AXIS_TIMEOUT: Duration = Duration::from_secs(10);
/// Margin beyond the exposure time allowed to a camera per command unless `timeout_s` says otherwise.
pub const DEFAULT_CAMERA_TIMEOUT: Duration = Duration::from_secs(30);

/// A checked configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig {
    pub name: String,
    /// The `[simulation]` table, read once (its defaults when absent).
    pub simulation: lumitexel_simulator::SimulationConfig,
    /// Devices in id order.
    pub devices: Vec<DeviceConfig>,
    pub kinematics: Kinematics,
    /// When stored master darks still stand for a frame (`[darks]`).
    pub darks: DarkPolicy,
    /// The ring flash and mirror-sphere bar of `[light_calibration]`, where the rig has them.
    pub light_calibration: Option<LightCalibrationConfig>,
}

/// How the rig finds its lamp from images (seed section 6.3).
#[derive(Debug, Clone, PartialEq)]
pub struct LightCalibrationConfig {
    /// The lamp device on the camera's lens.
    pub flash: String,
    pub bar: lumitexel_core::light::BarSpec,
}

/// The built-in rig's bar: sphere centres 22 mm apart, radius 10 mm.
pub const DEFAULT_BAR: lumitexel_core::light::BarSpec = lumitexel_core::light::BarSpec {
    spacing: 0.022,
    radius: 0.01,
};

/// One device: what the registry opens, and how long its actor waits for an answer.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceConfig {
    pub spec: DeviceSpec,
    /// For cameras, the margin added to the exposure time of a capture.
    pub timeout: Duration,
    /// A camera's noise model from `[devices.<id>.noise]`, replacing the driver's.
    pub noise: Option<SensorNoiseModel>,
    /// How a camera's wedges are retried and reset (`[devices.<id>.recovery]`); None for
    /// axes and lamps.
    pub recovery: Option<RecoveryPolicy>,
    /// A camera's calibrated intrinsics (`intrinsics = "FILE"`), read when the file is loaded;
    /// captures registered without intrinsics of their own use them.
    pub intrinsics: Option<ConfiguredIntrinsics>,
}

/// Intrinsics read from the file a camera's `intrinsics` option names.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfiguredIntrinsics {
    pub path: String,
    pub intrinsics: Intrinsics,
}

/// Axis device ids by the joint they move, and where the arms put camera and lamp; sessions
/// and commanded registration starts use them to place camera and lamp.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Kinematics {
    pub turntable: Option<String>,
    pub camera_elevation: Option<String>,
    pub lamp_azimuth: Option<String>,
    pub lamp_elevation: Option<String>,
    /// The arms' geometry, where `camera_distance_m` is given.
    pub arms: Option<Arms>,
}

/// Distances and fixed angles of a rig's arms (`[kinematics]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arms {
    pub camera_distance_m: f64,
    /// Defaults to the camera's distance.
    pub lamp_distance_m: f64,
    pub camera_azimuth_deg: f64,
    /// The object's centre (mesh coordinates, m); default on the turntable axis at the height
    /// of the mesh's bounding-box centre.
    pub centre_m: Option<[f64; 3]>,
}

impl Kinematics {
    /// These joints and arms as a rig description about `centre` (mesh coordinates): the
    /// turntable, the camera on an arc at the fixed azimuth raised by its elevation axis, the
    /// lamp on its azimuth and elevation axes; joints without an axis stay at 0.
    pub fn describe(
        &self,
        arms: &Arms,
        centre: Point3<f64>,
    ) -> lumitexel_core::kinematics::Kinematics {
        let axes = lumitexel_core::kinematics::ArcAxes {
            turntable: self.turntable.clone(),
            camera_elevation: self.camera_elevation.clone(),
            lamp_azimuth: self.lamp_azimuth.clone(),
            lamp_elevation: self.lamp_elevation.clone(),
        };
        lumitexel_core::kinematics::Kinematics::on_arcs(
            arms.centre_m.map_or(centre, Point3::from),
            &axes,
            arms.camera_azimuth_deg,
            (arms.camera_distance_m, arms.lamp_distance_m),
        )
    }
}

impl RigConfig {
    /// Whether any device is opened by the simulator's driver.
    pub fn uses_simulator(&self) -> bool {
        self.devices.iter().any(|d| d.spec.driver == "sim")
    }

    /// The axes a person moves (`driver = "manual"`).
    pub fn manual_axes(&self) -> Vec<&str> {
        self.devices
            .iter()
            .filter(|d| {
                d.spec.kind == DeviceKind::Axis
                    && d.spec.driver == lumitexel_drivers::manual::DRIVER_NAME
            })
            .map(|d| d.spec.id.as_str())
            .collect()
    }
}

/// Check the raw file: kinds known, drivers named, timeouts positive, kinematics naming axes.
/// Relative file paths (a camera's `intrinsics`) are taken from `dir` where given.
pub fn validate(
    raw: RawConfig,
    origin: &str,
    dir: Option<&Path>,
) -> Result<RigConfig, ConfigError> {
    let invalid = |key: String, message: String| ConfigError::Invalid {
        origin: origin.to_string(),
        key,
        message,
    };
    if raw.devices.is_empty() {
        return Err(invalid(
            "devices".into(),
            "no devices configured; add a [devices.<id>] table".into(),
        ));
    }
    let mut devices = Vec::with_capacity(raw.devices.len());
    for (id, mut table) in raw.devices {
        let key = format!("devices.{id}");
        if id.is_empty()
            || !id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(invalid(
                key,
                "device ids use letters, digits, `_` and `-` only".into(),
            ));
        }
        let kind =
            match take_string(&mut table, "kind").map_err(|m| invalid(format!("{key}.kind"), m))? {
                Some(k) => k
                    .parse::<DeviceKind>()
                    .map_err(|e| invalid(format!("{key}.kind"), e.to_string()))?,
                None => {
                    return Err(invalid(
                        format!("{key}.kind"),
                        "missing; use camera, axis or lamp".into(),
                    ));
                }
            };
        let driver = take_string(&mut table, "driver")
            .map_err(|m| invalid(format!("{key}.driver"), m))?
            .ok_or_else(|| {
                invalid(
                    format!("{key}.driver"),
                    "missing; name a driver such as \"sim\"".into(),
                )
            })?;
        let timeout = match table.remove("timeout_s") {
            None if kind == DeviceKind::Camera => DEFAULT_CAMERA_TIMEOUT,
            None => DEFAULT_AXIS_TIMEOUT,
            Some(value) => seconds(&value).ok_or_else(|| {
                invalid(
                    format!("{key}.timeout_s"),
                    format!(
                        "expected a positive number of seconds, got {}",
                        show(&value)
                    ),
                )
            })?,
        };
        let noise = match table.remove("noise") {
            None => None,
            Some(_) if kind != DeviceKind::Camera => {
                return Err(invalid(
                    format!("{key}.noise"),
                    format!("a noise model describes a camera's sensor, this is a {kind}"),
                ));
            }
            Some(value) => Some(noise(value).map_err(|m| invalid(format!("{key}.noise"), m))?),
        };
        let recovery = match table.remove("recovery") {
            None if kind == DeviceKind::Camera => Some(RecoveryPolicy::within(timeout / 2)),
            None => None,
            Some(_) if kind != DeviceKind::Camera => {
                return Err(invalid(
                    format!("{key}.recovery"),
                    format!("wedge recovery resets cameras, this is a {kind}"),
                ));
            }
            Some(value) => Some(
                recovery(&value, timeout, &format!("{key}.recovery"))
                    .map_err(|(k, m)| invalid(k, m))?,
            ),
        };
        let intrinsics = match take_string(&mut table, "intrinsics")
            .map_err(|m| invalid(format!("{key}.intrinsics"), m))?
        {
            None => None,
            Some(_) if kind != DeviceKind::Camera => {
                return Err(invalid(
                    format!("{key}.intrinsics"),
                    format!("intrinsics describe a camera's lens, this is a {kind}"),
                ));
            }
            Some(path) => {
                let path = match dir {
                    Some(dir) if Path::new(&path).is_relative() => dir.join(path),
                    _ => PathBuf::from(path),
                };
                let intrinsics = IntrinsicsFile::read(&path)
                    .map_err(|e| invalid(format!("{key}.intrinsics"), e.to_string()))?;
                Some(ConfiguredIntrinsics {
                    path: path.display().to_string(),
                    intrinsics,
                })
            }
        };
        devices.push(DeviceConfig {
            spec: DeviceSpec {
                id,
                kind,
                driver,
                options: table,
            },
            timeout,
            noise,
            recovery,
            intrinsics,
        });
    }
    let kinematics = kinematics(raw.kinematics, &devices).map_err(|(k, m)| invalid(k, m))?;
    let darks = darks(&raw.darks).map_err(|(k, m)| invalid(k, m))?;
    let light_calibration = raw
        .light_calibration
        .map(|raw| light_calibration(raw, &devices))
        .transpose()
        .map_err(|(k, m)| invalid(k, m))?;
    let simulation =
        lumitexel_simulator::SimulationConfig::from_table(&raw.simulation.unwrap_or_default())
            .map_err(|e| invalid("simulation".into(), e.to_string()))?;
    Ok(RigConfig {
        name: raw.rig.name,
        simulation,
        devices,
        kinematics,
        darks,
        light_calibration,
    })
}

/// `[light_calibration]` checked: its flash is a lamp of the rig, its bar a bar.
fn light_calibration(
    raw: super::raw::RawLightCalibration,
    devices: &[DeviceConfig],
) -> Result<LightCalibrationConfig, (String, String)> {
    let lamps: Vec<&str> = devices
        .iter()
        .filter(|d| d.spec.kind == DeviceKind::Lamp)
        .map(|d| d.spec.id.as_str())
        .collect();
    if !lamps.contains(&raw.flash.as_str()) {
        return Err((
            "light_calibration.flash".into(),
            format!(
                "`{}` is not a lamp of the rig; lamps: {}",
                raw.flash,
                lamps.join(", ")
            ),
        ));
    }
    let bar = lumitexel_core::light::BarSpec {
        spacing: raw.bar_spacing_m.unwrap_or(DEFAULT_BAR.spacing),
        radius: raw.bar_radius_m.unwrap_or(DEFAULT_BAR.radius),
    };
    bar.validate()
        .map_err(|e| ("light_calibration".to_owned(), e.to_string()))?;
    Ok(LightCalibrationConfig {
        flash: raw.flash,
        bar,
    })
}

/// A camera's `recovery` table (`resets`, `backoff_s`); its waits stay within half the
/// camera's timeout so the actor never gives up first.
fn recovery(
    value: &toml::Value,
    timeout: Duration,
    key: &str,
) -> Result<RecoveryPolicy, (String, String)> {
    let table = value.as_table().ok_or_else(|| {
        (
            key.to_owned(),
            format!("expected a table, got {}", show(value)),
        )
    })?;
    let named = |e: lumitexel_drivers::OptionError| (format!("{key}.{}", e.key()), e.to_string());
    let mut o = Options::new(table, key);
    let defaults = RecoveryPolicy::within(timeout / 2);
    let resets = o.u32("resets", defaults.resets).map_err(named)?;
    let backoff = o
        .positive_f64("backoff_s", defaults.backoff.as_secs_f64())
        .map_err(named)?;
    o.finish().map_err(named)?;
    Ok(RecoveryPolicy {
        resets,
        backoff: Duration::from_secs_f64(backoff),
        ..defaults
    })
}

/// A camera's `noise` table, checked.
fn noise(value: toml::Value) -> Result<SensorNoiseModel, String> {
    let raw: RawNoise = value
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())?;
    let check = |name: &str, v: f64, ok: bool, expected: &str| {
        if v.is_finite() && ok {
            Ok(())
        } else {
            Err(format!("{name} = {v}: expected {expected}"))
        }
    };
    let gain = raw.electrons_per_dn_iso100;
    check(
        "electrons_per_dn_iso100",
        gain,
        gain > 0.0,
        "a positive number",
    )?;
    let read = raw.read_noise_e;
    check("read_noise_e", read, read >= 0.0, "zero or more")?;
    let dark = raw.dark_current_e_s;
    check("dark_current_e_s", dark, dark >= 0.0, "zero or more")?;
    if let Some(s) = raw.sensitivity_e_per_radiance_s {
        check(
            "sensitivity_e_per_radiance_s",
            s,
            s > 0.0,
            "a positive number",
        )?;
    }
    Ok(SensorNoiseModel {
        electrons_per_dn_iso100: raw.electrons_per_dn_iso100,
        read_noise_e: raw.read_noise_e,
        dark_current_e_s: raw.dark_current_e_s,
        sensitivity_e_per_radiance_s: raw.sensitivity_e_per_radiance_s,
    })
}

/// The dark library's policy: the defaults, with what `[darks]` sets.
fn darks(raw: &RawDarks) -> Result<DarkPolicy, (String, String)> {
    let check = |key: &str, value: Option<f64>, ok: fn(f64) -> bool, expected: &str| match value {
        Some(v) if !(v.is_finite() && ok(v)) => {
            Err((format!("darks.{key}"), format!("{v}: expected {expected}")))
        }
        other => Ok(other),
    };
    let mut policy = DEFAULT_POLICY;
    if let Some(h) = check(
        "max_age_h",
        raw.max_age_h,
        |v| v > 0.0 && v < 1e6,
        "a positive number of hours",
    )? {
        policy.max_age = Duration::from_secs_f64(h * 3600.0);
    }
    if let Some(t) = check(
        "temperature_tolerance_c",
        raw.temperature_tolerance_c,
        |v| v >= 0.0,
        "zero or more °C",
    )? {
        policy.tolerance.temperature_c = t;
    }
    if let Some(e) = check(
        "exposure_tolerance",
        raw.exposure_tolerance,
        |v| (0.0..0.5).contains(&v),
        "a fraction in [0, 0.5)",
    )? {
        policy.tolerance.exposure_rel = e;
    }
    Ok(policy)
}

fn take_string(table: &mut toml::Table, key: &str) -> Result<Option<String>, String> {
    match table.remove(key) {
        None => Ok(None),
        Some(toml::Value::String(s)) => Ok(Some(s)),
        Some(other) => Err(format!("expected a string, got {}", show(&other))),
    }
}

/// A value as a person reads it in an error (toml's own printer is not built in).
fn show(value: &toml::Value) -> String {
    match value {
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(f) => f.to_string(),
        toml::Value::Boolean(b) => b.to_string(),
        toml::Value::String(s) => format!("\"{s}\""),
        other => format!("a {}", other.type_str()),
    }
}

fn seconds(value: &toml::Value) -> Option<Duration> {
    let s = match value {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        _ => return None,
    };
    (s.is_finite() && s > 0.0 && s < 1.0e6).then(|| Duration::from_secs_f64(s))
}

fn kinematics(
    raw: RawKinematics,
    devices: &[DeviceConfig],
) -> Result<Kinematics, (String, String)> {
    let check = |joint: &str, id: Option<String>| -> Result<Option<String>, (String, String)> {
        let Some(id) = id else { return Ok(None) };
        let axes: Vec<&str> = devices
            .iter()
            .filter(|d| d.spec.kind == DeviceKind::Axis)
            .map(|d| d.spec.id.as_str())
            .collect();
        if axes.contains(&id.as_str()) {
            Ok(Some(id))
        } else {
            Err((
                format!("kinematics.{joint}"),
                format!(
                    "no axis `{id}` among the devices (axes: {})",
                    axes.join(", ")
                ),
            ))
        }
    };
    let positive = |key: &str, value: f64| {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err((
                format!("kinematics.{key}"),
                format!("{value}: must be a positive distance in metres"),
            ))
        }
    };
    let geometry_given =
        raw.lamp_distance_m.is_some() || raw.camera_azimuth_deg.is_some() || raw.centre_m.is_some();
    let arms = match raw.camera_distance_m {
        None if geometry_given => {
            return Err((
                "kinematics.camera_distance_m".into(),
                "missing: the arms' geometry starts with the camera's distance (m)".into(),
            ));
        }
        None => None,
        Some(d) => {
            let camera_distance_m = positive("camera_distance_m", d)?;
            let lamp_distance_m = match raw.lamp_distance_m {
                Some(l) => positive("lamp_distance_m", l)?,
                None => camera_distance_m,
            };
            let camera_azimuth_deg = raw.camera_azimuth_deg.unwrap_or(0.0);
            if !camera_azimuth_deg.is_finite() {
                return Err((
                    "kinematics.camera_azimuth_deg".into(),
                    "must be a finite angle in degrees".into(),
                ));
            }
            if let Some(c) = raw.centre_m.filter(|c| c.iter().any(|v| !v.is_finite())) {
                return Err((
                    "kinematics.centre_m".into(),
                    format!("{c:?}: must be three finite coordinates in metres"),
                ));
            }
            Some(Arms {
                camera_distance_m,
                lamp_distance_m,
                camera_azimuth_deg,
                centre_m: raw.centre_m,
            })
        }
    };
    Ok(Kinematics {
        turntable: check("turntable", raw.turntable)?,
        camera_elevation: check("camera_elevation", raw.camera_elevation)?,
        lamp_azimuth: check("lamp_azimuth", raw.lamp_azimuth)?,
        lamp_elevation: check("lamp_elevation", raw.lamp_elevation)?,
        arms,
    })
}
