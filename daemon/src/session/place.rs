//! The session's hold on the rig: homing before the first view, the reach of the axes as the
//! devices report it, placing the axes for a view, the lamps, and where the light stood.

use std::collections::BTreeMap;

use lumitexel_core::geometry::Mesh;
use lumitexel_core::kinematics::Kinematics;
use lumitexel_protocol::{Capabilities, CaptureRecord, DeviceKind, DeviceStatus};

use super::SessionError;
use crate::motion;
use crate::rig::Rig;

/// Home every axis that homes and does not say it is homed; gives their ids.
pub async fn calibrate(rig: &Rig) -> Result<Vec<String>, SessionError> {
    let mut homed = Vec::new();
    for device in rig
        .devices()
        .iter()
        .filter(|d| d.kind() == DeviceKind::Axis)
    {
        let limits = motion::axis_limits(device).map_err(SessionError::Calibrating)?;
        let is_homed = matches!(device.last_status(), Some(DeviceStatus::Axis(s)) if s.homed);
        if limits.homing && !is_homed {
            tracing::info!(axis = device.id(), "homing before the session's first view");
            motion::home(device, true)
                .await
                .map_err(SessionError::Calibrating)?;
            homed.push(device.id().to_string());
        }
    }
    Ok(homed)
}

/// Where the rig's axes put `camera` and the lamp about `mesh`, every axis's range narrowed
/// to the travel its device reports; `None` where the configuration does not say.
pub fn within_travel(rig: &Rig, camera: &str, mesh: &Mesh) -> Option<Kinematics> {
    let kinematics = rig.registration().camera_kinematics(camera, mesh)?;
    Some(kinematics.within_travel(|id| {
        let device = rig.device(id).ok()?;
        let limits = motion::axis_limits(device).ok()?;
        Some((limits.min, limits.max))
    }))
}

/// Move every axis of `positions` (API units) there, all at once, and wait for all of them;
/// the first failure is returned once every axis has stopped.
pub async fn place(
    rig: &Rig,
    view: u32,
    positions: &BTreeMap<String, f64>,
) -> Result<(), SessionError> {
    let mut moves = Vec::new();
    for (id, position) in positions {
        let device = rig.device(id).map_err(|e| SessionError::Measuring {
            view,
            message: e.to_string(),
        })?;
        let (device, position) = (device.clone(), *position);
        moves.push(tokio::spawn(async move {
            motion::move_to(&device, position, true).await
        }));
    }
    let mut first = None;
    for task in moves {
        let result = match task.await {
            Ok(result) => result
                .map(|_| ())
                .map_err(|error| SessionError::Placing { view, error }),
            Err(e) => Err(SessionError::Measuring {
                view,
                message: format!("a move ended abnormally: {e}"),
            }),
        };
        if let Err(e) = result {
            first.get_or_insert(e);
        }
    }
    first.map_or(Ok(()), Err)
}

/// Light the object for a capture: every lamp on at full power and the ring flash off
/// (`flash: false`), or the ring flash alone (`flash: true`).
pub async fn light(rig: &Rig, view: u32, flash: bool) -> Result<(), SessionError> {
    let flash_id = rig.light_calibration().map(|c| c.flash.as_str());
    for lamp in rig
        .devices()
        .iter()
        .filter(|d| d.kind() == DeviceKind::Lamp)
    {
        let wanted = (Some(lamp.id()) == flash_id) == flash;
        let already = match lamp.last_status() {
            Some(DeviceStatus::Lamp(s)) => {
                if wanted {
                    s.on && s.intensity == 1.0
                } else {
                    !s.on
                }
            }
            _ => false,
        };
        if !already {
            let switched = match lamp.lamp() {
                Ok(lamp) => lamp.lamp_set(wanted, 1.0).await,
                Err(e) => Err(e.into()),
            };
            switched.map_err(|e| SessionError::Lamp {
                view,
                message: format!("lamp `{}`: {e}", lamp.id()),
            })?;
        }
    }
    Ok(())
}

/// Where the light stood when `record` was taken (object frame, m: the kinematics at the
/// axes' recorded positions) and its radiant intensity (W/sr: the lamp's rated intensity
/// times its power setting).
pub fn light_of(
    rig: &Rig,
    kinematics: &Kinematics,
    record: &CaptureRecord,
) -> Result<([f64; 3], [f64; 3]), String> {
    let placement = kinematics
        .forward(&axis_positions(record))
        .map_err(|e| format!("where the lamp stood: {e}"))?;
    let lit = record.rig.iter().find_map(|s| match &s.status {
        DeviceStatus::Lamp(l) if l.on && l.intensity > 0.0 => {
            Some((s.device.as_str(), l.intensity))
        }
        _ => None,
    });
    let Some((lamp, power)) = lit else {
        return Err("no lamp was on during the capture".into());
    };
    let rated = match rig.device(lamp).map(|d| d.capabilities()) {
        Ok(Capabilities::Lamp(c)) => c.intensity_w_sr,
        _ => None,
    };
    let Some(rated) = rated else {
        return Err(format!(
            "lamp `{lamp}` states no radiant intensity (W/sr); set its intensity_w_sr in the rig file"
        ));
    };
    Ok((placement.lamp.coords.into(), rated.map(|i| i * power)))
}

/// The axes' positions `record` was taken at (API units).
pub fn axis_positions(record: &CaptureRecord) -> BTreeMap<String, f64> {
    record
        .rig
        .iter()
        .filter_map(|s| match &s.status {
            DeviceStatus::Axis(a) => Some((s.device.clone(), a.position)),
            _ => None,
        })
        .collect()
}

/// How far (radians, about the turntable's axis) the registered `silhouette` shows the object
/// stood off its recorded turn, as the camera's object-frame azimuth registered against where
/// the recorded axes put it; `None` where the silhouette is not registered or the camera stands
/// too near the axis for its azimuth to say anything.
pub fn registered_turn_error(kinematics: &Kinematics, silhouette: &CaptureRecord) -> Option<f64> {
    let pose = silhouette.registration.as_ref()?.result.as_ref()?;
    let r = nalgebra::Matrix3::from_fn(|i, j| pose.r[i][j]);
    let registered = -(r.transpose() * nalgebra::Vector3::from(pose.t));
    let expected = kinematics.forward(&axis_positions(silhouette)).ok()?.camera;
    let centre = kinematics.centre;
    let horizontal = |x: f64, y: f64| (x - centre.x).hypot(y - centre.y);
    let nearest = horizontal(expected.x, expected.y).min(horizontal(registered.x, registered.y));
    if nearest < 0.05 * (expected - centre).norm() {
        return None;
    }
    let azimuth = |x: f64, y: f64| (y - centre.y).atan2(x - centre.x);
    Some(azimuth(registered.x, registered.y) - azimuth(expected.x, expected.y))
}

/// `point` (object frame, m) turned about the turntable's axis by `angle` (radians).
pub fn turned_about_axis(kinematics: &Kinematics, point: [f64; 3], angle: f64) -> [f64; 3] {
    let centre = kinematics.centre;
    let rotation = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), angle);
    (centre + rotation * (nalgebra::Point3::from(point) - centre))
        .coords
        .into()
}

/// `lamp` (object frame, m) turned about the turntable's axis by as much as the registered
/// `silhouette` shows the object stood off its recorded turn: for a turntable a person turns,
/// whose error moves the lamp with the camera. `None` where the silhouette is not registered.
pub fn turned_as_registered(
    kinematics: &Kinematics,
    silhouette: &CaptureRecord,
    lamp: [f64; 3],
) -> Option<[f64; 3]> {
    let turn = registered_turn_error(kinematics, silhouette)?;
    Some(turned_about_axis(kinematics, lamp, turn))
}

/// The axes the kinematics moves.
pub fn kinematics_axes(kinematics: &Kinematics) -> Vec<String> {
    let mut axes: Vec<String> = kinematics.turntable.iter().map(|t| t.id.clone()).collect();
    axes.extend(mount_axes(&kinematics.camera));
    axes.extend(mount_axes(&kinematics.lamp));
    axes
}

/// The axes that turn `mount`.
pub fn mount_axes(mount: &lumitexel_core::kinematics::Mount) -> Vec<String> {
    use lumitexel_core::kinematics::Angle;
    [&mount.azimuth, &mount.elevation]
        .into_iter()
        .filter_map(|angle| match angle {
            Angle::Axis { id, .. } => Some(id.clone()),
            _ => None,
        })
        .collect()
}

/// σ of `lamp` (object frame, m) along the object's x, y, z where it was placed: 8 % of its
/// distance where a person put it freely (`free`), else the repeatability of the turntable and
/// the lamp's axes as an angle about the centre (`turn_registered`: the turntable's error was
/// read off the registered camera instead, leaving the registration's own).
pub fn light_sigma(
    rig: &Rig,
    kinematics: &Kinematics,
    lamp: [f64; 3],
    (free, turn_registered): (bool, bool),
) -> [f64; 3] {
    let offset = nalgebra::Point3::from(lamp) - kinematics.centre;
    if free {
        return [super::light_fix::HAND_SIGMA * offset.norm(); 3];
    }
    let repeatability = |id: &String| match rig.device(id).map(|d| d.capabilities()) {
        Ok(Capabilities::Axis(a)) => a.repeatability,
        _ => 0.0,
    };
    let mut variance: f64 = mount_axes(&kinematics.lamp)
        .iter()
        .map(|id| repeatability(id).powi(2))
        .sum();
    variance += match (&kinematics.turntable, turn_registered) {
        (_, true) => super::light_fix::REGISTRATION_SIGMA_DEG
            .to_radians()
            .powi(2),
        (Some(turntable), false) => repeatability(&turntable.id).powi(2),
        (None, false) => 0.0,
    };
    let covariance = super::light_fix::angular_covariance(&offset, variance.sqrt());
    std::array::from_fn(|k| covariance[(k, k)].max(0.0).sqrt())
}
