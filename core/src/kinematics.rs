//! Rig kinematics: where the rig's axes put the camera and the lamp relative to the object.
//!
//! World frame: z up, the turntable's axis the vertical line through `centre` (the object's
//! centre, m). The object turns with the turntable by +t about that axis; camera and lamp each
//! sit on a spherical mount about the centre (an arc or an arm) whose azimuth and elevation are
//! either fixed or set by an axis. Forward kinematics turns axis positions into the camera and
//! lamp positions in the object's own frame; inverse kinematics turns wanted object-frame
//! directions into axis positions, or says why they cannot be reached. A manual axis is an
//! axis a person moves: its range is the workspace the prompt may ask for.
//!
//! Axis positions are in the API's units (radians for rotary axes); zeros, ranges and angles
//! in degrees, as rig files give them. The turntable's axis is the vertical line through
//! `centre`.

use std::collections::BTreeMap;

use nalgebra::{Point3, Vector3};

use crate::camera::{Camera, Intrinsics};

/// An angle of a mount: fixed, or set by an axis.
#[derive(Debug, Clone, PartialEq)]
pub enum Angle {
    /// Fixed, degrees.
    Fixed(f64),
    /// Axis `id` at position p (radians, as the axis reports it) gives the angle
    /// `zero_deg + sign·p` in degrees; p stays within `range_deg` (degrees).
    Axis {
        id: String,
        zero_deg: f64,
        sign: f64,
        range_deg: (f64, f64),
    },
}

/// A spherical mount about the object's centre.
#[derive(Debug, Clone, PartialEq)]
pub struct Mount {
    /// Azimuth in the world frame, degrees from +x towards +y.
    pub azimuth: Angle,
    /// Elevation above the turntable plane through the centre, degrees.
    pub elevation: Angle,
    /// Distance from the centre, m.
    pub distance_m: f64,
}

/// A turntable axis: position p (radians) turns the object by `sign·p`.
#[derive(Debug, Clone, PartialEq)]
pub struct Turntable {
    pub id: String,
    pub sign: f64,
    /// `None`: turns without end.
    pub range_deg: Option<(f64, f64)>,
}

/// How a rig places camera and lamp.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    pub centre: Point3<f64>,
    pub turntable: Option<Turntable>,
    pub camera: Mount,
    pub lamp: Mount,
}

/// Camera and lamp positions in the object's frame (m, about the object's frame origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    pub camera: Point3<f64>,
    pub lamp: Point3<f64>,
}

/// Object-frame directions from the centre to camera and lamp: (azimuth, elevation), degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Directions {
    pub camera: (f64, f64),
    pub lamp: (f64, f64),
}

/// Why a placement cannot be reached.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    #[error("axis `{axis}` would have to go to {wanted:.2}°, outside its range {lo}°…{hi}°")]
    OutOfRange {
        axis: String,
        wanted: f64,
        lo: f64,
        hi: f64,
    },
    #[error("the {mount}'s {angle} is fixed at {fixed}°; {wanted:.2}° was asked for")]
    Fixed {
        mount: &'static str,
        angle: &'static str,
        fixed: f64,
        wanted: f64,
    },
    #[error("no position given for axis `{0}`")]
    MissingAxis(String),
}

/// Degrees to (-180, 180].
fn wrap(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    if w > 180.0 { w - 360.0 } else { w }
}

/// Tolerance on fixed angles, degrees.
const FIXED_TOLERANCE_DEG: f64 = 0.5;

fn direction(azimuth_deg: f64, elevation_deg: f64) -> Vector3<f64> {
    let (a, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    Vector3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
}

impl Angle {
    fn value(&self, positions: &BTreeMap<String, f64>) -> Result<f64, KinematicsError> {
        match self {
            Angle::Fixed(v) => Ok(*v),
            Angle::Axis {
                id, zero_deg, sign, ..
            } => positions
                .get(id)
                .map(|p| zero_deg + sign * p.to_degrees())
                .ok_or_else(|| KinematicsError::MissingAxis(id.clone())),
        }
    }

    /// The axis position giving `wanted`, trying every turn for azimuths (`periodic`); with
    /// `clamp`, the nearest position in range instead of an error.
    fn solve(
        &self,
        wanted: f64,
        (periodic, clamp): (bool, bool),
        (mount, angle): (&'static str, &'static str),
        out: &mut BTreeMap<String, f64>,
    ) -> Result<(), KinematicsError> {
        match self {
            Angle::Fixed(_) if clamp => Ok(()),
            Angle::Fixed(fixed) => {
                let miss = if periodic {
                    wrap(wanted - fixed)
                } else {
                    wanted - fixed
                };
                if miss.abs() <= FIXED_TOLERANCE_DEG {
                    Ok(())
                } else {
                    Err(KinematicsError::Fixed {
                        mount,
                        angle,
                        fixed: *fixed,
                        wanted,
                    })
                }
            }
            Angle::Axis {
                id,
                zero_deg,
                sign,
                range_deg: (lo, hi),
            } => {
                let base = (wanted - zero_deg) / sign;
                let turns: &[f64] = if periodic {
                    &[0.0, 360.0, -360.0, 720.0, -720.0]
                } else {
                    &[0.0]
                };
                let centre = 0.5 * (lo + hi);
                let base = if periodic {
                    centre + wrap(base - centre)
                } else {
                    base
                };
                let reachable = turns
                    .iter()
                    .map(|t| base + t)
                    .filter(|p| *p >= lo - 1e-9 && *p <= hi + 1e-9)
                    .min_by(|a, b| (a - centre).abs().total_cmp(&(b - centre).abs()));
                let nearest = || {
                    turns
                        .iter()
                        .map(|t| base + t)
                        .min_by(|a, b| {
                            let miss = |p: f64| (p - p.clamp(*lo, *hi)).abs();
                            miss(*a).total_cmp(&miss(*b))
                        })
                        .map(|p| p.clamp(*lo, *hi))
                };
                match reachable.or_else(|| if clamp { nearest() } else { None }) {
                    Some(p) => {
                        out.insert(id.clone(), p.clamp(*lo, *hi).to_radians());
                        Ok(())
                    }
                    None => Err(KinematicsError::OutOfRange {
                        axis: id.clone(),
                        wanted: base,
                        lo: *lo,
                        hi: *hi,
                    }),
                }
            }
        }
    }
}

impl Mount {
    fn world_position(
        &self,
        centre: &Point3<f64>,
        positions: &BTreeMap<String, f64>,
    ) -> Result<Point3<f64>, KinematicsError> {
        let (a, e) = (
            self.azimuth.value(positions)?,
            self.elevation.value(positions)?,
        );
        Ok(centre + direction(a, e) * self.distance_m)
    }
}

/// The axes moving a turntable rig's joints; a joint without one stays at 0.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ArcAxes {
    pub turntable: Option<String>,
    pub camera_elevation: Option<String>,
    pub lamp_azimuth: Option<String>,
    pub lamp_elevation: Option<String>,
}

impl Kinematics {
    /// The same rig with each axis's range narrowed to its device's travel: `travel(id)` gives
    /// an axis's (min, max) in radians, `None` where unknown. A turntable that turns without
    /// end gets the travel as its range.
    pub fn within_travel(&self, travel: impl Fn(&str) -> Option<(f64, f64)>) -> Self {
        let narrow = |range: (f64, f64), id: &str| match travel(id) {
            Some((lo, hi)) => (
                range.0.max(lo.to_degrees()),
                range
                    .1
                    .min(hi.to_degrees())
                    .max(range.0.max(lo.to_degrees())),
            ),
            None => range,
        };
        let angle = |angle: &Angle| match angle {
            Angle::Axis {
                id,
                zero_deg,
                sign,
                range_deg,
            } => Angle::Axis {
                id: id.clone(),
                zero_deg: *zero_deg,
                sign: *sign,
                range_deg: narrow(*range_deg, id),
            },
            fixed => fixed.clone(),
        };
        let mount = |m: &Mount| Mount {
            azimuth: angle(&m.azimuth),
            elevation: angle(&m.elevation),
            distance_m: m.distance_m,
        };
        Self {
            centre: self.centre,
            turntable: self.turntable.as_ref().map(|t| Turntable {
                id: t.id.clone(),
                sign: t.sign,
                range_deg: match (t.range_deg, travel(&t.id)) {
                    (Some(range), _) => Some(narrow(range, &t.id)),
                    // Ranges the turntable solution can always meet (it wraps to ±180°).
                    (None, Some((lo, hi))) if hi - lo < 2.0 * std::f64::consts::PI => {
                        Some((lo.to_degrees(), hi.to_degrees()))
                    }
                    (None, _) => None,
                },
            }),
            camera: mount(&self.camera),
            lamp: mount(&self.lamp),
        }
    }

    /// A turntable rig: the camera on an arc standing at `camera_azimuth_deg`, raised by its
    /// elevation axis, the lamp on an arm with azimuth and elevation axes, distances in m.
    pub fn on_arcs(
        centre: Point3<f64>,
        axes: &ArcAxes,
        camera_azimuth_deg: f64,
        (camera_distance_m, lamp_distance_m): (f64, f64),
    ) -> Self {
        let angle = |axis: &Option<String>| match axis {
            Some(id) => Angle::Axis {
                id: id.clone(),
                zero_deg: 0.0,
                sign: 1.0,
                range_deg: (-360.0, 360.0),
            },
            None => Angle::Fixed(0.0),
        };
        Self {
            centre,
            turntable: axes.turntable.as_ref().map(|id| Turntable {
                id: id.clone(),
                sign: 1.0,
                range_deg: None,
            }),
            camera: Mount {
                azimuth: Angle::Fixed(camera_azimuth_deg),
                elevation: angle(&axes.camera_elevation),
                distance_m: camera_distance_m,
            },
            lamp: Mount {
                azimuth: angle(&axes.lamp_azimuth),
                elevation: angle(&axes.lamp_elevation),
                distance_m: lamp_distance_m,
            },
        }
    }

    /// A rig a person arranges by hand: camera and lamp anywhere on spheres of the given radii,
    /// elevations within the given ranges (degrees), no turntable. Its axes are
    /// `camera_azimuth`, `camera_elevation`, `lamp_azimuth` and `lamp_elevation`.
    pub fn manual(
        centre: Point3<f64>,
        (camera_distance_m, camera_elevation_deg): (f64, (f64, f64)),
        (lamp_distance_m, lamp_elevation_deg): (f64, (f64, f64)),
    ) -> Self {
        let axis = |id: &str, range_deg| Angle::Axis {
            id: id.to_owned(),
            zero_deg: 0.0,
            sign: 1.0,
            range_deg,
        };
        Self {
            centre,
            turntable: None,
            camera: Mount {
                azimuth: axis("camera_azimuth", (-180.0, 180.0)),
                elevation: axis("camera_elevation", camera_elevation_deg),
                distance_m: camera_distance_m,
            },
            lamp: Mount {
                azimuth: axis("lamp_azimuth", (-180.0, 180.0)),
                elevation: axis("lamp_elevation", lamp_elevation_deg),
                distance_m: lamp_distance_m,
            },
        }
    }

    /// Turntable angle (degrees) at `positions`.
    fn turntable_angle(&self, positions: &BTreeMap<String, f64>) -> Result<f64, KinematicsError> {
        match &self.turntable {
            None => Ok(0.0),
            Some(t) => positions
                .get(&t.id)
                .map(|p| t.sign * p.to_degrees())
                .ok_or_else(|| KinematicsError::MissingAxis(t.id.clone())),
        }
    }

    /// Camera and lamp in the object's frame at `positions` (axis id → radians).
    pub fn forward(&self, positions: &BTreeMap<String, f64>) -> Result<Placement, KinematicsError> {
        let turn = self.turntable_angle(positions)?.to_radians();
        let to_object = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -turn);
        let object_frame = |world: Point3<f64>| self.centre + to_object * (world - self.centre);
        Ok(Placement {
            camera: object_frame(self.camera.world_position(&self.centre, positions)?),
            lamp: object_frame(self.lamp.world_position(&self.centre, positions)?),
        })
    }

    /// The turntable's turn (degrees: the object turned by it) at the positions that reach
    /// `wanted`, or the nearest the rig reaches; 0 without a turntable.
    pub fn turn_for(&self, wanted: &Directions) -> f64 {
        let positions = self
            .solve(wanted, true)
            .expect("clamped solutions always exist");
        self.turntable_angle(&positions)
            .expect("a clamped solution names every axis")
    }

    /// `point` of the object's frame in the rig's frame at `positions` (the turntable's turn).
    pub fn to_rig_frame(
        &self,
        positions: &BTreeMap<String, f64>,
        point: &Point3<f64>,
    ) -> Result<Point3<f64>, KinematicsError> {
        let turn = self.turntable_angle(positions)?.to_radians();
        let to_rig = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), turn);
        Ok(self.centre + to_rig * (point - self.centre))
    }

    /// The camera at `positions` in the object's frame, looking at the centre, its image's up
    /// along the mount's meridian (defined at ±90° elevation too).
    pub fn camera(
        &self,
        positions: &BTreeMap<String, f64>,
        intrinsics: &Intrinsics,
    ) -> Result<Camera, KinematicsError> {
        let turn = self.turntable_angle(positions)?.to_radians();
        let a = self.camera.azimuth.value(positions)?.to_radians();
        let e = self.camera.elevation.value(positions)?.to_radians();
        let to_object = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -turn);
        let eye = self.centre
            + to_object * (direction(a.to_degrees(), e.to_degrees()) * self.camera.distance_m);
        let up = to_object * Vector3::new(-e.sin() * a.cos(), -e.sin() * a.sin(), e.cos());
        Ok(Camera::look_at(*intrinsics, &eye, &self.centre, &up))
    }

    /// Object-frame directions of a placement about the centre.
    pub fn directions_of(&self, placement: &Placement) -> Directions {
        let angles = |p: &Point3<f64>| {
            let d = (p - self.centre).normalize();
            (
                d.y.atan2(d.x).to_degrees(),
                d.z.clamp(-1.0, 1.0).asin().to_degrees(),
            )
        };
        Directions {
            camera: angles(&placement.camera),
            lamp: angles(&placement.lamp),
        }
    }

    /// Axis positions that put camera and lamp in the wanted object-frame directions, or the
    /// first reason they cannot. With a turntable, the camera's azimuth is reached by turning
    /// the object when the camera's own azimuth cannot (a fixed arc); otherwise the turntable
    /// stays at its position nearest 0.
    pub fn inverse(&self, wanted: &Directions) -> Result<BTreeMap<String, f64>, KinematicsError> {
        self.solve(wanted, false)
    }

    /// The directions nearest to `wanted` that the rig reaches: each axis at its solution
    /// clamped to its range, fixed angles where they are fixed.
    pub fn nearest_reachable(&self, wanted: &Directions) -> Directions {
        let positions = self
            .solve(wanted, true)
            .expect("clamped solutions always exist");
        let placement = self
            .forward(&positions)
            .expect("a clamped solution names every axis");
        self.directions_of(&placement)
    }

    fn solve(
        &self,
        wanted: &Directions,
        clamp: bool,
    ) -> Result<BTreeMap<String, f64>, KinematicsError> {
        let mut out = BTreeMap::new();
        let turn = match (&self.turntable, &self.camera.azimuth) {
            (Some(table), Angle::Fixed(fixed)) => {
                // World camera azimuth = object azimuth + turn.
                let turn = wrap(fixed - wanted.camera.0);
                let position = turn / table.sign;
                let position = match table.range_deg {
                    None => position,
                    Some((lo, hi)) => {
                        let candidates = [position, position + 360.0, position - 360.0];
                        let inside = candidates
                            .into_iter()
                            .find(|p| *p >= lo - 1e-9 && *p <= hi + 1e-9);
                        inside
                            .or_else(|| clamp.then(|| position.clamp(lo, hi)))
                            .ok_or(KinematicsError::OutOfRange {
                                axis: table.id.clone(),
                                wanted: position,
                                lo,
                                hi,
                            })?
                    }
                };
                out.insert(table.id.clone(), position.to_radians());
                position * table.sign
            }
            (Some(table), _) => {
                out.insert(table.id.clone(), 0.0);
                0.0
            }
            (None, _) => 0.0,
        };
        let (azimuth, elevation) = ((true, clamp), (false, clamp));
        let camera = &self.camera;
        camera.azimuth.solve(
            wanted.camera.0 + turn,
            azimuth,
            ("camera", "azimuth"),
            &mut out,
        )?;
        camera.elevation.solve(
            wanted.camera.1,
            elevation,
            ("camera", "elevation"),
            &mut out,
        )?;
        let lamp = &self.lamp;
        lamp.azimuth
            .solve(wanted.lamp.0 + turn, azimuth, ("lamp", "azimuth"), &mut out)?;
        lamp.elevation
            .solve(wanted.lamp.1, elevation, ("lamp", "elevation"), &mut out)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;
    use std::f64::consts::PI;

    /// The simulated rig's layout: turntable, camera on a fixed arc at azimuth 0 with an
    /// elevation axis, lamp on an arm with azimuth and elevation axes.
    fn turntable_rig() -> Kinematics {
        let axis = |id: &str, range_deg| Angle::Axis {
            id: id.to_owned(),
            zero_deg: 0.0,
            sign: 1.0,
            range_deg,
        };
        Kinematics {
            centre: Point3::new(0.0, 0.0, 0.1),
            turntable: Some(Turntable {
                id: "turntable".into(),
                sign: 1.0,
                range_deg: None,
            }),
            camera: Mount {
                azimuth: Angle::Fixed(0.0),
                elevation: axis("camera_elevation", (-10.0, 70.0)),
                distance_m: 1.0,
            },
            lamp: Mount {
                azimuth: axis("lamp_azimuth", (-170.0, 170.0)),
                elevation: axis("lamp_elevation", (0.0, 80.0)),
                distance_m: 1.2,
            },
        }
    }

    fn close(a: f64, b: f64) -> bool {
        wrap(a - b).abs() < 1e-6
    }

    /// Narrowed to the devices' travel, the rig refuses what the devices would refuse and
    /// offers the nearest position they reach instead.
    #[test]
    fn travel_narrows_the_ranges_the_rig_reaches() {
        let rig = turntable_rig().within_travel(|id| match id {
            "camera_elevation" => Some((0.0, 50f64.to_radians())),
            "turntable" => Some((-PI / 2.0, PI / 2.0)),
            _ => None,
        });
        let wanted = Directions {
            camera: (150.0, -5.0),
            lamp: (100.0, 30.0),
        };
        assert!(matches!(
            rig.inverse(&wanted),
            Err(KinematicsError::OutOfRange { .. })
        ));
        let reached = rig.nearest_reachable(&wanted);
        assert!((reached.camera.1 - 0.0).abs() < 1e-9, "{reached:?}");
        let positions = rig.inverse(&reached).unwrap();
        assert!(positions["turntable"].abs() <= PI / 2.0 + 1e-9);
        assert!(positions["camera_elevation"] >= -1e-9);
        // Unknown travel leaves a range as it was.
        assert_eq!(rig.lamp, turntable_rig().lamp);
    }

    /// Inverse then forward gives back the wanted directions, for random reachable wishes on
    /// a turntable rig and on a manual one.
    #[test]
    fn inverse_then_forward_returns_the_wanted_directions() {
        let manual = Kinematics::manual(
            Point3::new(0.0, 0.0, 0.1),
            (0.8, (-10.0, 70.0)),
            (0.9, (0.0, 80.0)),
        );
        let mut rng = Pcg64::seed_from_u64(4);
        for rig in [turntable_rig(), manual] {
            let mut reached = 0;
            for _ in 0..200 {
                let wanted = Directions {
                    camera: (
                        rng.random_range(-180.0..180.0),
                        rng.random_range(-10.0..70.0),
                    ),
                    lamp: (rng.random_range(-180.0..180.0), rng.random_range(0.0..80.0)),
                };
                let Ok(positions) = rig.inverse(&wanted) else {
                    continue;
                };
                reached += 1;
                let got = rig.directions_of(&rig.forward(&positions).unwrap());
                assert!(
                    close(got.camera.0, wanted.camera.0)
                        && close(got.camera.1, wanted.camera.1)
                        && close(got.lamp.0, wanted.lamp.0)
                        && close(got.lamp.1, wanted.lamp.1),
                    "{wanted:?} → {positions:?} → {got:?}"
                );
            }
            assert!(reached > 150, "{reached} of 200 reached");
        }
    }

    /// Wishes outside the rig say which axis or fixed angle is at fault.
    #[test]
    fn unreachable_wishes_name_the_axis() {
        let rig = turntable_rig();
        let high = Directions {
            camera: (30.0, 85.0),
            lamp: (0.0, 40.0),
        };
        match rig.inverse(&high) {
            Err(KinematicsError::OutOfRange { axis, .. }) => assert_eq!(axis, "camera_elevation"),
            other => panic!("{other:?}"),
        }
        // The lamp arm stops 10° short of straight behind the object from the camera's side.
        let behind = Directions {
            camera: (0.0, 20.0),
            lamp: (178.0, 40.0),
        };
        let err = rig.inverse(&behind).unwrap_err();
        assert!(
            matches!(&err, KinematicsError::OutOfRange { axis, .. } if axis == "lamp_azimuth"),
            "{err}"
        );
        assert!(err.to_string().contains("lamp_azimuth"), "{err}");
    }

    /// The nearest reachable directions are reachable, and equal to the wish where it is.
    #[test]
    fn the_nearest_reachable_wish_is_reachable() {
        let rig = turntable_rig();
        let far = Directions {
            camera: (30.0, 85.0),
            lamp: (178.0, 95.0),
        };
        let near = rig.nearest_reachable(&far);
        assert!(rig.inverse(&near).is_ok(), "{near:?}");
        assert!(
            close(near.camera.0, 30.0) && close(near.camera.1, 70.0),
            "{near:?}"
        );
        let fine = Directions {
            camera: (30.0, 20.0),
            lamp: (100.0, 40.0),
        };
        let same = rig.nearest_reachable(&fine);
        assert!(
            close(same.lamp.0, 100.0) && close(same.lamp.1, 40.0),
            "{same:?}"
        );
    }

    /// The turntable turns the object: the camera's object-frame azimuth is minus the table's.
    #[test]
    fn forward_turns_the_object_under_a_fixed_camera() {
        let rig = turntable_rig();
        let positions: BTreeMap<String, f64> = [
            ("turntable".to_owned(), 90f64.to_radians()),
            ("camera_elevation".to_owned(), 0.0),
            ("lamp_azimuth".to_owned(), 90f64.to_radians()),
            ("lamp_elevation".to_owned(), 0.0),
        ]
        .into();
        let d = rig.directions_of(&rig.forward(&positions).unwrap());
        assert!(close(d.camera.0, -90.0) && close(d.camera.1, 0.0), "{d:?}");
        assert!(close(d.lamp.0, 0.0), "{d:?}");
        let missing: BTreeMap<String, f64> = [("turntable".to_owned(), 0.0)].into();
        assert!(matches!(
            rig.forward(&missing),
            Err(KinematicsError::MissingAxis(a)) if a == "camera_elevation"
        ));
    }

    /// The rig's frame is the object's turned back by the turntable: the camera on its fixed arc
    /// stands at azimuth 0 in the rig's frame whatever the object's azimuth asked for.
    #[test]
    fn the_rig_frame_is_the_object_frame_turned_back() {
        let rig = turntable_rig();
        let wanted = Directions {
            camera: (-70.0, 20.0),
            lamp: (35.0, 40.0),
        };
        let positions = rig.inverse(&wanted).unwrap();
        assert!((rig.turn_for(&wanted) - 70.0).abs() < 1e-9);
        let object = rig.forward(&positions).unwrap();
        let camera = rig.to_rig_frame(&positions, &object.camera).unwrap();
        assert!(camera.y.abs() < 1e-9 && camera.x > 0.0, "{camera}");
        let lamp = rig.to_rig_frame(&positions, &object.lamp).unwrap() - rig.centre;
        let azimuth = lamp.y.atan2(lamp.x).to_degrees();
        assert!(close(azimuth, 35.0 + 70.0), "{azimuth}");
    }
}
