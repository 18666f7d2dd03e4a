//! The configuration file as written: a serde mirror of the TOML, checked by `rig.rs`.

use std::collections::BTreeMap;

use serde::Deserialize;

/// The whole file; unknown top-level keys are an error naming the key.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    #[serde(default)]
    pub rig: RawRig,
    /// Handed as is to the simulator when a device uses `driver = "sim"`.
    #[serde(default)]
    pub simulation: Option<toml::Table>,
    /// Device id → table with `kind`, `driver`, optional `timeout_s`, and driver options.
    #[serde(default)]
    pub devices: BTreeMap<String, toml::Table>,
    #[serde(default)]
    pub kinematics: RawKinematics,
    #[serde(default)]
    pub darks: RawDarks,
    #[serde(default)]
    pub light_calibration: Option<RawLightCalibration>,
}

/// `[light_calibration]`: the ring flash on the camera's lens and the bar of six mirror
/// spheres in view, with which a manual session finds where a person put the lamp.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLightCalibration {
    /// The lamp device on the camera's lens.
    pub flash: String,
    /// Distance between neighbouring sphere centres, m (default 0.022).
    pub bar_spacing_m: Option<f64>,
    /// Radius of the spheres, m (default 0.01).
    pub bar_radius_m: Option<f64>,
}

/// `[darks]`: when a master dark of a camera's dark library still stands for a frame.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDarks {
    /// Oldest a master may be, hours.
    pub max_age_h: Option<f64>,
    /// Largest sensor temperature difference between a master and a frame, °C.
    pub temperature_tolerance_c: Option<f64>,
    /// Largest relative exposure difference of an exact match (0.01 = 1 %).
    pub exposure_tolerance: Option<f64>,
}

/// `[rig]`: a name people recognise in listings and records.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRig {
    pub name: String,
}

impl Default for RawRig {
    fn default() -> Self {
        Self {
            name: "unnamed rig".into(),
        }
    }
}

/// `[kinematics]`: which axis device moves which joint of the rig, and where the arms put
/// camera and lamp.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawKinematics {
    pub turntable: Option<String>,
    pub camera_elevation: Option<String>,
    pub lamp_azimuth: Option<String>,
    pub lamp_elevation: Option<String>,
    /// Camera's centre of projection to the object's centre, m.
    pub camera_distance_m: Option<f64>,
    /// Lamp to the object's centre, m.
    pub lamp_distance_m: Option<f64>,
    /// Azimuth of the camera's arc, degrees from the turntable's +x.
    pub camera_azimuth_deg: Option<f64>,
    /// The object's centre on the turntable axis, mesh coordinates, m.
    pub centre_m: Option<[f64; 3]>,
}

/// Parse the TOML text; the error is toml's own, which names the line and the key.
pub fn parse(text: &str) -> Result<RawConfig, toml::de::Error> {
    toml::from_str(text)
}

/// `[devices.<camera>.noise]`: the sensor's noise model where the driver states none (or a
/// better one, from a calibration); the HDR merge weights frames by it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    /// Gain, electrons per DN at ISO 100.
    pub electrons_per_dn_iso100: f64,
    /// Read noise, electrons RMS.
    pub read_noise_e: f64,
    /// Mean dark current of ordinary pixels, e⁻/s.
    #[serde(default)]
    pub dark_current_e_s: f64,
    /// Electrons per (W m⁻² sr⁻¹ · s) per pixel and channel, from a radiometric calibration.
    pub sensitivity_e_per_radiance_s: Option<f64>,
}
