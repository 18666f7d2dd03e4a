//! Rig configuration: one TOML file (or the built-in simulated rig), parsed by `raw`, checked by `rig`.

pub mod raw;
pub mod rig;

use std::path::Path;

pub use rig::{DeviceConfig, Kinematics, RigConfig};

/// The built-in simulated turntable rig used when no configuration file is given.
pub const DEFAULT_RIG_TOML: &str = include_str!("default_rig.toml");

/// Why a configuration could not be used; every message names the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read the configuration")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: {key}: {message}")]
    Invalid {
        origin: String,
        key: String,
        message: String,
    },
}

/// Parse and check configuration text; `origin` names it in errors (a path, or `built-in rig`).
/// Relative file paths in it are taken from the working directory.
pub fn parse(text: &str, origin: &str) -> Result<RigConfig, ConfigError> {
    parse_in(text, origin, None)
}

/// As [`parse`], relative file paths taken from `dir` (the configuration file's folder).
fn parse_in(text: &str, origin: &str, dir: Option<&Path>) -> Result<RigConfig, ConfigError> {
    let raw = raw::parse(text).map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })?;
    rig::validate(raw, origin, dir)
}

/// Load the file at `path`, or the built-in rig when there is none.
pub fn load(path: Option<&Path>) -> Result<RigConfig, ConfigError> {
    match path {
        None => parse(DEFAULT_RIG_TOML, "built-in rig"),
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                path: path.display().to_string(),
                source,
            })?;
            parse_in(&text, &path.display().to_string(), path.parent())
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use lumitexel_protocol::DeviceKind;

    use super::*;

    /// Parse `text` and expect an error whose message contains every one of `expected`.
    fn check_error(text: &str, expected: &[&str]) {
        let message = parse(text, "test.toml")
            .expect_err("configuration should be rejected")
            .to_string();
        for part in expected {
            assert!(
                message.contains(part),
                "`{message}` should contain `{part}`"
            );
        }
    }

    #[test]
    fn default_rig_has_the_documented_devices() {
        let rig = load(None).unwrap();
        let ids: Vec<(&str, DeviceKind)> = rig
            .devices
            .iter()
            .map(|d| (d.spec.id.as_str(), d.spec.kind))
            .collect();
        assert_eq!(
            ids,
            [
                ("camera", DeviceKind::Camera),
                ("camera_arc", DeviceKind::Axis),
                ("lamp", DeviceKind::Lamp),
                ("lamp_azimuth", DeviceKind::Axis),
                ("lamp_elevation", DeviceKind::Axis),
                ("turntable", DeviceKind::Axis),
            ]
        );
        assert!(rig.uses_simulator());
        assert_eq!(rig.simulation.object.as_deref(), Some("figurine"));
        assert_eq!(
            rig.kinematics.camera_elevation.as_deref(),
            Some("camera_arc")
        );
        let turntable = rig
            .devices
            .iter()
            .find(|d| d.spec.id == "turntable")
            .unwrap();
        assert_eq!(
            turntable
                .spec
                .options
                .get("min_deg")
                .and_then(|v| v.as_float()),
            Some(-360.0)
        );
        assert!(
            !turntable.spec.options.contains_key("kind"),
            "kind is the daemon's, not a driver option"
        );
        assert_eq!(turntable.timeout, rig::DEFAULT_AXIS_TIMEOUT);
    }

    #[test]
    fn timeout_is_taken_out_of_driver_options() {
        let rig = parse(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"x\"\ntimeout_s = 2.5\nwidth = 4\n",
            "t",
        )
        .unwrap();
        assert_eq!(rig.devices[0].timeout, Duration::from_millis(2500));
        assert_eq!(
            rig.devices[0].spec.options.keys().collect::<Vec<_>>(),
            ["width"]
        );
        assert!(!rig.uses_simulator());
    }

    #[test]
    fn a_cameras_noise_table_becomes_its_noise_model() {
        let camera = "[devices.cam]\nkind = \"camera\"\ndriver = \"x\"\n[devices.cam.noise]\n";
        let rig = parse(
            &format!("{camera}electrons_per_dn_iso100 = 2.5\nread_noise_e = 3\n"),
            "t",
        )
        .unwrap();
        let noise = rig.devices[0].noise.unwrap();
        assert_eq!(
            (
                noise.electrons_per_dn_iso100,
                noise.read_noise_e,
                noise.dark_current_e_s
            ),
            (2.5, 3.0, 0.0)
        );
        assert!(
            rig.devices[0].spec.options.is_empty(),
            "not a driver option"
        );
        check_error(
            &format!("{camera}electrons_per_dn_iso100 = 0\nread_noise_e = 3\n"),
            &[
                "devices.cam.noise",
                "electrons_per_dn_iso100 = 0: expected a positive number",
            ],
        );
        check_error(
            &format!("{camera}electrons_per_dn_iso100 = 1\nread_noise = 3\n"),
            &["devices.cam.noise", "read_noise"],
        );
        check_error(
            "[devices.a]\nkind = \"axis\"\ndriver = \"x\"\n[devices.a.noise]\nread_noise_e = 1\n",
            &["devices.a.noise", "this is a axis"],
        );
    }

    #[test]
    fn a_cameras_intrinsics_file_is_read_with_the_configuration() {
        let files = tempfile::tempdir().unwrap();
        let lens = files.path().join("lens.json");
        std::fs::write(
            &lens,
            r#"{"width": 640, "height": 480, "fx": 800, "fy": 801, "cx": 320, "cy": 240}"#,
        )
        .unwrap();
        let camera = |path: &std::path::Path| {
            format!(
                "[devices.cam]\nkind = \"camera\"\ndriver = \"x\"\nintrinsics = {:?}\n",
                path.display().to_string()
            )
        };
        let rig = parse(&camera(&lens), "t").unwrap();
        let configured = rig.devices[0].intrinsics.as_ref().unwrap();
        assert_eq!(
            (configured.intrinsics.width, configured.intrinsics.fy),
            (640, 801.0)
        );
        assert!(
            rig.devices[0].spec.options.is_empty(),
            "not a driver option"
        );
        check_error(
            &camera(&files.path().join("none.json")),
            &["devices.cam.intrinsics", "none.json"],
        );
        check_error(
            "[devices.a]\nkind = \"axis\"\ndriver = \"x\"\nintrinsics = \"lens.json\"\n",
            &["devices.a.intrinsics", "this is a axis"],
        );
    }

    #[test]
    fn a_relative_intrinsics_path_is_taken_from_the_configuration_files_folder() {
        let files = tempfile::tempdir().unwrap();
        std::fs::write(
            files.path().join("lens.json"),
            r#"{"width": 640, "height": 480, "fx": 800, "fy": 801, "cx": 320, "cy": 240}"#,
        )
        .unwrap();
        let rig_file = files.path().join("rig.toml");
        std::fs::write(
            &rig_file,
            "[devices.cam]\nkind = \"camera\"\ndriver = \"x\"\nintrinsics = \"lens.json\"\n",
        )
        .unwrap();
        let rig = load(Some(&rig_file)).unwrap();
        let configured = rig.devices[0].intrinsics.as_ref().unwrap();
        assert_eq!(configured.intrinsics.fy, 801.0);
        assert_eq!(
            configured.path,
            files.path().join("lens.json").display().to_string()
        );
        std::fs::write(
            files.path().join("bad-lens.json"),
            r#"{"width": 640, "height": 480, "fx": 800, "fy": -1, "cx": 320, "cy": 240}"#,
        )
        .unwrap();
        std::fs::write(
            &rig_file,
            "[devices.cam]\nkind = \"camera\"\ndriver = \"x\"\nintrinsics = \"bad-lens.json\"\n",
        )
        .unwrap();
        let error = load(Some(&rig_file)).unwrap_err().to_string();
        assert!(
            error.contains("devices.cam.intrinsics") && error.contains("fy"),
            "{error}"
        );
    }

    #[test]
    fn the_darks_table_sets_the_dark_library_policy() {
        let device = "[devices.cam]\nkind = \"camera\"\ndriver = \"x\"\n";
        let rig = parse(
            &format!("{device}[darks]\nmax_age_h = 2\ntemperature_tolerance_c = 1.5\n"),
            "t",
        )
        .unwrap();
        assert_eq!(rig.darks.max_age, Duration::from_secs(7200));
        assert_eq!(rig.darks.tolerance.temperature_c, 1.5);
        assert_eq!(
            parse(device, "t").unwrap().darks,
            crate::darks::DEFAULT_POLICY
        );
        check_error(
            &format!("{device}[darks]\nmax_age_h = -1\n"),
            &["darks.max_age_h", "-1"],
        );
        check_error(&format!("{device}[darks]\nmax_age = 1\n"), &["max_age"]);
    }

    #[test]
    fn errors_name_the_key() {
        // `[simulation]` is read once, with the configuration, and its errors are not dropped.
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"sim\"\n[simulation]\nobject = \"teapot\"\n",
            &["simulation", "teapot"],
        );
        check_error(
            "[devics.camera]\nkind = \"camera\"\n",
            &["test.toml", "devics"],
        );
        check_error(
            "[devices.cam]\ndriver = \"sim\"\n",
            &["devices.cam.kind", "missing"],
        );
        check_error(
            "[devices.cam]\nkind = \"projector\"\ndriver = \"sim\"\n",
            &["devices.cam.kind", "projector"],
        );
        check_error(
            "[devices.cam]\nkind = \"camera\"\n",
            &["devices.cam.driver"],
        );
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = 3\n",
            &["devices.cam.driver", "string"],
        );
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"sim\"\ntimeout_s = -1\n",
            &["devices.cam.timeout_s", "-1"],
        );
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"sim\"\n[kinematics]\nturntable = \"cam\"\n",
            &["kinematics.turntable", "no axis `cam`"],
        );
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"sim\"\n[kinematics]\nturntabel = \"x\"\n",
            &["turntabel"],
        );
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"sim\"\n[kinematics]\ncamera_distance_m = -1.0\n",
            &["kinematics.camera_distance_m", "positive"],
        );
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"sim\"\n[kinematics]\nlamp_distance_m = 1.0\n",
            &["kinematics.camera_distance_m", "missing"],
        );
        check_error("[rig]\nname = \"r\"\n", &["devices", "no devices"]);
        check_error(
            "[devices.cam]\nkind = \"camera\"\ndriver = \"sim\"\nwidth = \n",
            &["test.toml", "line 4"],
        );
    }

    /// The arms a rig file describes place the camera as the simulated rig's own arms do, for
    /// the same axis positions: a real rig with the default rig's geometry gets the same
    /// commanded registration start.
    #[test]
    fn described_arms_place_the_camera_as_the_simulated_arms_do() {
        use lumitexel_core::camera::Intrinsics;
        use lumitexel_simulator::ArmGeometry;
        let text = DEFAULT_RIG_TOML.replace(
            "[kinematics]\n",
            "[kinematics]\ncamera_distance_m = 1.0\nlamp_distance_m = 1.2\n",
        );
        let rig = parse(&text, "test.toml").unwrap();
        let arms = rig.kinematics.arms.expect("arms given");
        let centre = nalgebra::Point3::new(0.0, 0.0, 0.12);
        let described = rig.kinematics.describe(&arms, centre);
        let simulated = ArmGeometry {
            centre,
            camera_distance_m: 1.0,
        };
        let intrinsics = Intrinsics::from_fov(200, 150, 0.7);
        for (t, e) in [(0.0, 0.0), (2.0, 0.5), (-1.0, 1.1)] {
            let positions = [("turntable".to_owned(), t), ("camera_arc".to_owned(), e)].into();
            let camera = described.camera(&positions, &intrinsics).unwrap();
            let truth = simulated.object_camera(t, e, &intrinsics);
            let difference =
                camera.world_to_camera.to_homogeneous() - truth.world_to_camera.to_homogeneous();
            assert!(difference.norm() < 1e-9, "{t} {e}: {difference}");
        }
    }

    #[test]
    fn read_error_names_the_path() {
        let err = load(Some(Path::new("/nonexistent/rig.toml")))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("/nonexistent/rig.toml: cannot read"),
            "{err}"
        );
    }
}
