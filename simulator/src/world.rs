//! The simulated world: a built-in object on the turntable, the camera and lamp arms, props and
//! background, and the joints' motion against a clock, so a frame taken mid-move sees where
//! things are at that instant.
//!
//! Kinematics of the default rig, all angles in radians, every joint 0 at start:
//! - `turntable`: the object turns about world z, counter-clockwise seen from above.
//! - `camera_elevation`: the camera sits on a vertical arc of radius `camera_distance_m` about
//!   the centre (the object's bounding-box centre on the z axis), at azimuth 0 (the +x side),
//!   looking at the centre with world z up in the image; 0 = horizontal, positive = above.
//! - `lamp_azimuth`, `lamp_elevation`: the lamp sits at `lamp_distance_m` from the centre, in
//!   the direction (cos e·cos a, cos e·sin a, sin e) of the world frame (azimuth 0 = camera side).
//!
//! Props stand fixed in the world beside the object (see `props`).

use std::str::FromStr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use lumitexel_core::camera::{Camera, Intrinsics};
use lumitexel_core::geometry::{Mesh, RayCaster};
use lumitexel_core::kinematics::{ArcAxes, Kinematics};
use lumitexel_core::objects::{self, BuiltinObject};
use lumitexel_core::render::props::Prop;
use lumitexel_core::render::scene::{Background, PointLight, Scene, SceneObject};
use nalgebra::{Isometry3, Point3, Vector3};
use toml::Table;

use crate::config::{OptionError, Options};
use crate::motion::{Clock, MotionState, Profile};
use crate::props::{PropKind, place_prop};

/// The world as devices, the daemon and tests share it.
pub type SharedWorld = Arc<Mutex<World>>;

/// Lock the world, also after a panic elsewhere (its state stays consistent between calls).
pub fn lock(world: &SharedWorld) -> MutexGuard<'_, World> {
    world
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Radius of the lamp's emitter, metres (seen in the mirror spheres).
pub const LAMP_RADIUS_M: f64 = 0.01;
/// Height of the centre above the turntable top when nothing is on it, metres.
const EMPTY_CENTRE_HEIGHT_M: f64 = 0.1;
/// Horizontal radius assumed for props' placement when nothing is on the turntable, metres.
const EMPTY_RADIUS_M: f64 = 0.05;

/// A joint of the default rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Joint {
    Turntable,
    CameraElevation,
    LampAzimuth,
    LampElevation,
}

impl Joint {
    pub const ALL: [Joint; 4] = [
        Joint::Turntable,
        Joint::CameraElevation,
        Joint::LampAzimuth,
        Joint::LampElevation,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Turntable => "turntable",
            Self::CameraElevation => "camera_elevation",
            Self::LampAzimuth => "lamp_azimuth",
            Self::LampElevation => "lamp_elevation",
        }
    }

    pub(crate) fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for Joint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A joint name that is not one of the rig's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown joint `{0}`; joints: turntable, camera_elevation, lamp_azimuth, lamp_elevation")]
pub struct UnknownJoint(pub String);

impl FromStr for Joint {
    type Err = UnknownJoint;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Joint::ALL
            .into_iter()
            .find(|j| j.as_str() == s)
            .ok_or_else(|| UnknownJoint(s.to_owned()))
    }
}

/// Why a world could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Option(#[from] OptionError),
    #[error("unknown object `{name}`; built-in objects: {known}, or none")]
    UnknownObject { name: String, known: String },
}

/// The `[simulation]` table of a rig configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationConfig {
    /// Built-in object name; `None` (`object = "none"`) leaves the turntable empty.
    pub object: Option<String>,
    pub seed: u64,
    pub camera_distance_m: f64,
    pub lamp_distance_m: f64,
    pub background: Background,
    pub props: Vec<PropKind>,
}

impl SimulationConfig {
    /// Read the table: `object` ("figurine"), `seed` (1), `camera_distance_m` (1.0),
    /// `lamp_distance_m` (1.2), `background` ("black_felt" | "backdrop"), `backdrop_radiance`
    /// (W m⁻² sr⁻¹, number or RGB, default 5.0, backdrop only), `props` (default none).
    pub fn from_table(table: &Table) -> Result<Self, SimError> {
        let mut o = Options::new(table, "[simulation]");
        let object = match o.opt_str("object")?.unwrap_or("figurine") {
            "none" => None,
            name if objects::BUILTIN_NAMES.contains(&name) => Some(name.to_owned()),
            name => {
                return Err(SimError::UnknownObject {
                    name: name.to_owned(),
                    known: objects::BUILTIN_NAMES.join(", "),
                });
            }
        };
        let seed = o.opt_u64("seed")?.unwrap_or(1);
        let camera_distance_m = o.positive_f64("camera_distance_m", 1.0)?;
        let lamp_distance_m = o.positive_f64("lamp_distance_m", 1.2)?;
        let background_name = o.opt_str("background")?.unwrap_or("black_felt");
        let radiance = o.rgb("backdrop_radiance", [5.0; 3])?;
        let background = match background_name {
            "black_felt" if table.contains_key("backdrop_radiance") => {
                return Err(o
                    .invalid(
                        "backdrop_radiance",
                        "only applies with background = \"backdrop\"",
                    )
                    .into());
            }
            "black_felt" => Background::BlackFelt,
            "backdrop" if radiance.iter().all(|r| *r >= 0.0) => {
                Background::LitBackdrop { radiance }
            }
            "backdrop" => {
                return Err(o
                    .invalid("backdrop_radiance", "must not be negative")
                    .into());
            }
            other => {
                return Err(o
                    .invalid(
                        "background",
                        format!("`{other}` is not a background; use black_felt or backdrop"),
                    )
                    .into());
            }
        };
        let mut props = Vec::new();
        for name in o.str_list("props")? {
            let kind =
                PropKind::ALL
                    .into_iter()
                    .find(|k| k.as_str() == name)
                    .ok_or_else(|| {
                        o.invalid(
                    "props",
                    format!("`{name}` is not a prop; use mirror_spheres, checkerboard, gray_card"),
                )
                    })?;
            if !props.contains(&kind) {
                props.push(kind);
            }
        }
        o.finish()?;
        Ok(Self {
            object,
            seed,
            camera_distance_m,
            lamp_distance_m,
            background,
            props,
        })
    }
}

/// The point the camera and lamp arms turn about for `object`: its bounding-box centre
/// height on the z axis.
pub fn arm_centre(object: Option<&Mesh>) -> Point3<f64> {
    match object {
        None => Point3::new(0.0, 0.0, EMPTY_CENTRE_HEIGHT_M),
        Some(mesh) => Point3::new(0.0, 0.0, mesh.bounds().centre().z),
    }
}

/// The default rig's arms: the camera sits at `camera_distance_m` from `centre` at azimuth 0,
/// raised by its elevation; the turntable turns the object about world z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGeometry {
    pub centre: Point3<f64>,
    pub camera_distance_m: f64,
}

impl ArmGeometry {
    /// Where the camera's centre of projection is at `elevation`.
    pub fn camera_position(&self, elevation: f64) -> Point3<f64> {
        self.centre + self.camera_distance_m * Vector3::new(elevation.cos(), 0.0, elevation.sin())
    }

    /// The camera at `elevation` in world coordinates, looking at the centre. Its up vector is
    /// world z projected into the image plane (the same camera as `up = z`, and still defined
    /// at ±90°).
    pub fn camera(&self, elevation: f64, intrinsics: &Intrinsics) -> Camera {
        let up = Vector3::new(-elevation.sin(), 0.0, elevation.cos());
        Camera::look_at(
            *intrinsics,
            &self.camera_position(elevation),
            &self.centre,
            &up,
        )
    }

    /// These arms as a rig's kinematics: the turntable, the camera on a fixed arc at azimuth 0
    /// raised by its elevation axis, the lamp at `lamp_distance_m` on its azimuth and elevation
    /// axes; `axis_of` names the axis moving each joint (a joint without one stays at 0).
    pub fn kinematics(
        &self,
        lamp_distance_m: f64,
        axis_of: impl Fn(Joint) -> Option<String>,
    ) -> Kinematics {
        let axes = ArcAxes {
            turntable: axis_of(Joint::Turntable),
            camera_elevation: axis_of(Joint::CameraElevation),
            lamp_azimuth: axis_of(Joint::LampAzimuth),
            lamp_elevation: axis_of(Joint::LampElevation),
        };
        Kinematics::on_arcs(
            self.centre,
            &axes,
            0.0,
            (self.camera_distance_m, lamp_distance_m),
        )
    }

    /// The camera at `elevation` in the coordinates of the object on the turntable at
    /// `turntable` radians: mesh to world, then world to camera.
    pub fn object_camera(&self, turntable: f64, elevation: f64, intrinsics: &Intrinsics) -> Camera {
        let camera = self.camera(elevation, intrinsics);
        Camera {
            intrinsics: camera.intrinsics,
            world_to_camera: camera.world_to_camera * Isometry3::rotation(Vector3::z() * turntable),
        }
    }
}

/// Where a simulated lamp stands: on the lamp arm, or on the camera's lens (a ring flash).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LampMount {
    Arm,
    Camera,
}

/// The lamp as the world sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LampState {
    pub on: bool,
    /// 0..1 of full power.
    pub level: f64,
    /// Radiant intensity at full power, W/sr per channel.
    pub intensity_w_sr: [f64; 3],
    /// Radius of the emitter, m (what mirror spheres reflect).
    pub radius_m: f64,
}

/// One joint's motion and the placement error it carries: the error grows from `error_from`
/// to `error_to` as the move progresses from its start to its end.
#[derive(Debug, Clone)]
struct JointState {
    profile: Profile,
    error_from: f64,
    error_to: f64,
}

impl JointState {
    fn commanded(&self, time: f64) -> MotionState {
        self.profile.state_at(time)
    }

    fn error(&self, position: f64) -> f64 {
        let span = self.profile.end() - self.profile.start();
        let progress = if span == 0.0 {
            1.0
        } else {
            ((position - self.profile.start()) / span).clamp(0.0, 1.0)
        };
        self.error_from + (self.error_to - self.error_from) * progress
    }
}

/// The object with what the renderer needs of it.
struct WorldObject {
    builtin: BuiltinObject,
    mesh: Arc<Mesh>,
    caster: Arc<RayCaster>,
}

/// The simulated world.
pub struct World {
    config: SimulationConfig,
    object: Option<WorldObject>,
    centre: Point3<f64>,
    props: Vec<Prop>,
    joints: [JointState; 4],
    lamp: LampState,
    /// A ring flash on the camera's lens, at its centre of projection (lights the mirror
    /// spheres for light calibration, and the object without shadows for silhouettes).
    ring_flash: LampState,
    /// A cap (or a hand) over the camera's lens: what a person does for a camera that cannot
    /// take darks by itself.
    lens_covered: bool,
    /// How far from their arms' radii a person put camera and lamp by hand: factors on
    /// `camera_distance_m` and `lamp_distance_m` (1 on motorised arms).
    distance_scale: DistanceScale,
    clock: Clock,
}

/// Factors on the arms' radii where a person placed camera or lamp off them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceScale {
    pub camera: f64,
    pub lamp: f64,
}

impl Default for DistanceScale {
    fn default() -> Self {
        Self {
            camera: 1.0,
            lamp: 1.0,
        }
    }
}

impl World {
    /// The world of a `[simulation]` table.
    pub fn from_config(simulation: &Table) -> Result<World, SimError> {
        Self::new(SimulationConfig::from_table(simulation)?)
    }

    /// The world of a configuration: builds the object's ray caster and places the props.
    pub fn new(config: SimulationConfig) -> Result<World, SimError> {
        let object = match &config.object {
            None => None,
            Some(name) => {
                let builtin = objects::builtin(name).ok_or_else(|| SimError::UnknownObject {
                    name: name.clone(),
                    known: objects::BUILTIN_NAMES.join(", "),
                })?;
                let mesh = Arc::new(builtin.mesh.clone());
                let caster = Arc::new(RayCaster::new(&mesh));
                Some(WorldObject {
                    builtin,
                    mesh,
                    caster,
                })
            }
        };
        let centre = arm_centre(object.as_ref().map(|o| o.mesh.as_ref()));
        let radius = match &object {
            None => EMPTY_RADIUS_M,
            Some(o) => {
                let bounds = o.mesh.bounds();
                [bounds.min.x, bounds.max.x, bounds.min.y, bounds.max.y]
                    .into_iter()
                    .fold(0.0f64, |r, v| r.max(v.abs()))
            }
        };
        let props = config
            .props
            .iter()
            .flat_map(|kind| place_prop(*kind, &centre, radius))
            .collect();
        let at_rest = JointState {
            profile: Profile::at_rest(0.0, 0.0),
            error_from: 0.0,
            error_to: 0.0,
        };
        Ok(World {
            config,
            object,
            centre,
            props,
            joints: std::array::from_fn(|_| at_rest.clone()),
            lamp: LampState {
                on: false,
                level: 1.0,
                intensity_w_sr: [20.0; 3],
                radius_m: LAMP_RADIUS_M,
            },
            ring_flash: LampState {
                on: false,
                level: 1.0,
                intensity_w_sr: [20.0; 3],
                radius_m: LAMP_RADIUS_M,
            },
            lens_covered: false,
            distance_scale: DistanceScale::default(),
            clock: Clock::real(),
        })
    }

    pub fn shared(self) -> SharedWorld {
        Arc::new(Mutex::new(self))
    }

    pub fn config(&self) -> &SimulationConfig {
        &self.config
    }

    pub fn seed(&self) -> u64 {
        self.config.seed
    }

    /// The object on the turntable, with its ground truth; `None` when the turntable is empty.
    pub fn object(&self) -> Option<&BuiltinObject> {
        self.object.as_ref().map(|o| &o.builtin)
    }

    /// The point the camera and lamp arms turn about: the object's centre height on the z axis.
    pub fn centre(&self) -> Point3<f64> {
        self.centre
    }

    /// The props, in world coordinates.
    pub fn props(&self) -> &[Prop] {
        &self.props
    }

    /// Object to world: rotation about z by the turntable's true angle.
    pub fn object_to_world(&self) -> Isometry3<f64> {
        Isometry3::rotation(Vector3::z() * self.true_position(Joint::Turntable))
    }

    /// What the renderer sees now, at the true joint positions.
    pub fn scene(&self) -> Scene {
        let object_to_world = self.object_to_world();
        Scene {
            object: self.object.as_ref().map(|o| SceneObject {
                mesh: o.mesh.clone(),
                caster: o.caster.clone(),
                brdf: o.builtin.brdf.clone(),
                object_to_world,
            }),
            props: self.props.clone(),
            background: self.config.background,
        }
    }

    /// How the arms place the camera from the joints' angles.
    pub fn arms(&self) -> ArmGeometry {
        ArmGeometry {
            centre: self.centre,
            camera_distance_m: self.config.camera_distance_m * self.distance_scale.camera,
        }
    }

    /// Factors on the arms' radii (a person placed camera or lamp off them).
    pub fn distance_scale(&self) -> DistanceScale {
        self.distance_scale
    }

    /// Put camera and lamp at these factors of their arms' radii, as a person would by hand.
    pub fn set_distance_scale(&mut self, scale: DistanceScale) {
        self.distance_scale = scale;
    }

    /// Where the camera's centre of projection truly is.
    pub fn camera_position(&self) -> Point3<f64> {
        self.arms()
            .camera_position(self.true_position(Joint::CameraElevation))
    }

    /// The camera at its true pose, looking at the centre.
    pub fn camera(&self, intrinsics: &Intrinsics) -> Camera {
        self.arms()
            .camera(self.true_position(Joint::CameraElevation), intrinsics)
    }

    /// The camera at its true pose in the object's (mesh) coordinates: the pose a
    /// registration of its frames should find.
    pub fn object_camera(&self, intrinsics: &Intrinsics) -> Camera {
        self.arms().object_camera(
            self.true_position(Joint::Turntable),
            self.true_position(Joint::CameraElevation),
            intrinsics,
        )
    }

    /// Where the lamp truly is.
    pub fn lamp_position(&self) -> Point3<f64> {
        let a = self.true_position(Joint::LampAzimuth);
        let e = self.true_position(Joint::LampElevation);
        self.centre
            + self.config.lamp_distance_m
                * self.distance_scale.lamp
                * Vector3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
    }

    /// Whether a cap covers the camera's lens.
    pub fn lens_covered(&self) -> bool {
        self.lens_covered
    }

    /// Put the lens cap on (`true`) or take it off, as the person at the rig does.
    pub fn cover_lens(&mut self, covered: bool) {
        self.lens_covered = covered;
    }

    /// The lights of the scene: the lamp and the ring flash, each when it is on.
    pub fn lights(&self) -> Vec<PointLight> {
        [
            (self.lamp, self.lamp_position()),
            (self.ring_flash, self.camera_position()),
        ]
        .into_iter()
        .filter(|(lamp, _)| lamp.on && lamp.level > 0.0)
        .map(|(lamp, position)| PointLight {
            position,
            intensity: lamp.intensity_w_sr.map(|i| i * lamp.level),
            radius: lamp.radius_m,
        })
        .collect()
    }

    pub fn lamp(&self) -> LampState {
        self.lamp_on(LampMount::Arm)
    }

    pub fn set_lamp(&mut self, on: bool, level: f64) {
        self.set_lamp_on(LampMount::Arm, on, level);
    }

    /// Radiant intensity of the lamp at full power, W/sr per channel.
    pub fn set_lamp_intensity(&mut self, intensity_w_sr: [f64; 3]) {
        self.set_intensity_on(LampMount::Arm, intensity_w_sr);
    }

    /// The lamp on `mount`.
    pub fn lamp_on(&self, mount: LampMount) -> LampState {
        match mount {
            LampMount::Arm => self.lamp,
            LampMount::Camera => self.ring_flash,
        }
    }

    fn lamp_mut(&mut self, mount: LampMount) -> &mut LampState {
        match mount {
            LampMount::Arm => &mut self.lamp,
            LampMount::Camera => &mut self.ring_flash,
        }
    }

    /// Switch the lamp on `mount` and set its power (0..1).
    pub fn set_lamp_on(&mut self, mount: LampMount, on: bool, level: f64) {
        let lamp = self.lamp_mut(mount);
        lamp.on = on;
        lamp.level = level;
    }

    /// Radiant intensity of the lamp on `mount` at full power, W/sr per channel.
    pub fn set_intensity_on(&mut self, mount: LampMount, intensity_w_sr: [f64; 3]) {
        self.lamp_mut(mount).intensity_w_sr = intensity_w_sr;
    }

    /// Radius of the emitter of the lamp on `mount`, m.
    pub fn set_radius_on(&mut self, mount: LampMount, radius_m: f64) {
        self.lamp_mut(mount).radius_m = radius_m;
    }

    /// The joint's position as its encoder reads it: the commanded motion profile.
    pub fn commanded_position(&self, joint: Joint) -> f64 {
        self.joints[joint.index()]
            .commanded(self.clock.now())
            .position
    }

    /// The joint's physical position: the profile plus the placement error of its moves.
    pub fn true_position(&self, joint: Joint) -> f64 {
        let state = &self.joints[joint.index()];
        let commanded = state.commanded(self.clock.now()).position;
        commanded + state.error(commanded)
    }

    /// Velocity of the commanded profile, units/s.
    pub fn velocity(&self, joint: Joint) -> f64 {
        self.joints[joint.index()]
            .commanded(self.clock.now())
            .velocity
    }

    pub fn is_moving(&self, joint: Joint) -> bool {
        self.joints[joint.index()]
            .commanded(self.clock.now())
            .moving
    }

    /// Where the joint's current motion ends.
    pub fn target(&self, joint: Joint) -> f64 {
        self.joints[joint.index()].profile.end()
    }

    /// Clock time at which the joint's current motion ends, seconds.
    pub fn motion_end_time(&self, joint: Joint) -> f64 {
        self.joints[joint.index()].profile.end_time()
    }

    /// Start moving `joint` to `target` from wherever it is now; its true position will miss the
    /// target by `placement_error` (same units) once the move ends.
    pub fn start_move(
        &mut self,
        joint: Joint,
        target: f64,
        speed: f64,
        acceleration: f64,
        placement_error: f64,
    ) {
        let now = self.clock.now();
        let state = &mut self.joints[joint.index()];
        let current = state.commanded(now);
        let error_now = state.error(current.position);
        state.profile = Profile::to_target(current, now, target, speed, acceleration);
        state.error_from = error_now;
        state.error_to = placement_error;
    }

    /// Re-plan the current motion with a new cruise speed, keeping target and error.
    pub fn change_speed(&mut self, joint: Joint, speed: f64, acceleration: f64) {
        let now = self.clock.now();
        let state = &mut self.joints[joint.index()];
        let current = state.commanded(now);
        if current.moving {
            let error_now = state.error(current.position);
            state.profile =
                Profile::to_target(current, now, state.profile.end(), speed, acceleration);
            state.error_from = error_now;
        }
    }

    /// Decelerate `joint` to rest; the placement error stays what it is now.
    pub fn stop(&mut self, joint: Joint, acceleration: f64) {
        let now = self.clock.now();
        let state = &mut self.joints[joint.index()];
        let current = state.commanded(now);
        let error_now = state.error(current.position);
        state.profile = Profile::stop(current, now, acceleration);
        state.error_from = error_now;
        state.error_to = error_now;
    }

    /// Put `joint` at `position` at once (a person placing it by hand): commanded = true.
    pub fn place(&mut self, joint: Joint, position: f64) {
        self.place_with_error(joint, position, 0.0);
    }

    /// Put `joint` at `position + error` at once, while `position` is what was asked for.
    pub fn place_with_error(&mut self, joint: Joint, position: f64, error: f64) {
        let now = self.clock.now();
        self.joints[joint.index()] = JointState {
            profile: Profile::at_rest(position, now),
            error_from: error,
            error_to: error,
        };
    }

    /// Seconds on the world's clock.
    pub fn now(&self) -> f64 {
        self.clock.now()
    }

    /// Stop real time; from now on only `advance` moves the clock (deterministic tests).
    pub fn set_clock_manual(&mut self) {
        self.clock.set_manual();
    }

    /// Move the clock forward (on a real clock too, skipping ahead).
    pub fn advance(&mut self, by: Duration) {
        self.clock.advance(by);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Table {
        toml::from_str(text).expect("test table parses")
    }

    /// A world with an empty turntable and a manual clock (needs nothing from the core).
    fn empty_world() -> World {
        let mut world = World::from_config(&table("object = \"none\"")).unwrap();
        world.set_clock_manual();
        world
    }

    #[test]
    fn config_defaults_and_unknown_keys() {
        let c = SimulationConfig::from_table(&Table::new()).unwrap();
        assert_eq!(c.object.as_deref(), Some("figurine"));
        assert_eq!(
            (c.seed, c.camera_distance_m, c.lamp_distance_m),
            (1, 1.0, 1.2)
        );
        assert_eq!(c.background, Background::BlackFelt);
        assert!(c.props.is_empty());
        let err = SimulationConfig::from_table(&table("objcet = \"tile\"")).unwrap_err();
        assert!(err.to_string().contains("`objcet`"), "{err}");
        let err = SimulationConfig::from_table(&table("object = \"teapot\"")).unwrap_err();
        assert!(matches!(err, SimError::UnknownObject { ref name, .. } if name == "teapot"));
        let err = SimulationConfig::from_table(&table("props = [\"mirror_sphere\"]")).unwrap_err();
        assert!(err.to_string().contains("props"), "{err}");
        let err = SimulationConfig::from_table(&table("backdrop_radiance = 2.0")).unwrap_err();
        assert!(err.to_string().contains("backdrop_radiance"), "{err}");
        let c = SimulationConfig::from_table(&table(
            "background = \"backdrop\"\nbackdrop_radiance = 2\nseed = 9",
        ))
        .unwrap();
        assert_eq!(
            (c.background, c.seed),
            (Background::LitBackdrop { radiance: [2.0; 3] }, 9)
        );
    }

    #[test]
    fn joint_names_round_trip() {
        for joint in Joint::ALL {
            assert_eq!(joint.as_str().parse::<Joint>(), Ok(joint));
        }
        assert!(
            "elbow"
                .parse::<Joint>()
                .unwrap_err()
                .to_string()
                .contains("`elbow`")
        );
    }

    #[test]
    fn moves_follow_the_clock_and_carry_their_placement_error() {
        let mut w = empty_world();
        // 1 rad at 0.5 rad/s, 1 rad/s²: 0.5 s up, 1.5 s cruise, 0.5 s down: 2.5 s.
        w.start_move(Joint::Turntable, 1.0, 0.5, 1.0, 0.01);
        assert!((w.motion_end_time(Joint::Turntable) - w.now() - 2.5).abs() < 1e-9);
        w.advance(Duration::from_millis(500));
        assert!((w.commanded_position(Joint::Turntable) - 0.125).abs() < 1e-9);
        assert!(w.is_moving(Joint::Turntable));
        w.advance(Duration::from_millis(2001)); // just past the end: the clock is f64 seconds
        assert!(!w.is_moving(Joint::Turntable));
        assert_eq!(w.commanded_position(Joint::Turntable), 1.0);
        assert!((w.true_position(Joint::Turntable) - 1.01).abs() < 1e-12);
        // The other joints did not move.
        assert_eq!(w.true_position(Joint::LampAzimuth), 0.0);
    }

    #[test]
    fn turntable_rotates_the_object_frame() {
        let mut w = empty_world();
        w.place(Joint::Turntable, std::f64::consts::FRAC_PI_2);
        let p = w.object_to_world() * Point3::new(0.1, 0.0, 0.05);
        assert!((p - Point3::new(0.0, 0.1, 0.05)).norm() < 1e-12);
    }

    /// The arms described as kinematics place camera and lamp exactly where the world does.
    #[test]
    fn the_arms_kinematics_place_camera_and_lamp_as_the_world_does() {
        let mut w = empty_world();
        let kinematics = w
            .arms()
            .kinematics(w.config.lamp_distance_m, |j| Some(format!("{j:?}")));
        let intrinsics = Intrinsics::from_fov(320, 240, 0.6);
        for (t, e, a, l) in [
            (0.0, 0.0, 0.5, 0.2),
            (1.3, 0.4, -2.0, 1.0),
            (-2.9, 1.2, 3.0, 0.7),
        ] {
            w.place(Joint::Turntable, t);
            w.place(Joint::CameraElevation, e);
            w.place(Joint::LampAzimuth, a);
            w.place(Joint::LampElevation, l);
            let positions = [
                (Joint::Turntable, t),
                (Joint::CameraElevation, e),
                (Joint::LampAzimuth, a),
                (Joint::LampElevation, l),
            ]
            .map(|(j, p)| (format!("{j:?}"), p))
            .into();
            let camera = kinematics.camera(&positions, &intrinsics).unwrap();
            let truth = w.object_camera(&intrinsics);
            let difference =
                camera.world_to_camera.to_homogeneous() - truth.world_to_camera.to_homogeneous();
            assert!(difference.norm() < 1e-9, "{t} {e}: {difference}");
            let placed = kinematics.forward(&positions).unwrap();
            let lamp_in_object = w.object_to_world().inverse() * w.lamp_position();
            assert!((placed.lamp - lamp_in_object).norm() < 1e-9, "{placed:?}");
        }
    }

    #[test]
    fn camera_and_lamp_positions_follow_their_joints() {
        let mut w = empty_world();
        let c = w.centre();
        assert!((w.camera_position() - (c + Vector3::new(1.0, 0.0, 0.0))).norm() < 1e-12);
        w.place(Joint::CameraElevation, 30f64.to_radians());
        let expected = c + Vector3::new(30f64.to_radians().cos(), 0.0, 0.5);
        assert!((w.camera_position() - expected).norm() < 1e-12);
        w.place(Joint::LampAzimuth, std::f64::consts::FRAC_PI_2);
        w.place(Joint::LampElevation, 0.0);
        assert!((w.lamp_position() - (c + Vector3::new(0.0, 1.2, 0.0))).norm() < 1e-12);
    }

    #[test]
    fn the_object_camera_sees_object_points_where_the_world_camera_sees_them() {
        let mut w = empty_world();
        w.place(Joint::Turntable, 0.4);
        w.place_with_error(Joint::CameraElevation, 0.3, 0.001);
        let intrinsics = Intrinsics::from_fov(640, 480, 0.5);
        let p = Point3::new(0.03, -0.02, 0.12);
        let seen = w.camera(&intrinsics).world_to_camera * (w.object_to_world() * p);
        let object = w.object_camera(&intrinsics).world_to_camera * p;
        assert!((seen - object).norm() < 1e-12);
        // The nominal pose from the commanded angles misses by the placement error only.
        let nominal = w.arms().object_camera(0.4, 0.3, &intrinsics);
        let off = nominal
            .world_to_camera
            .rotation
            .angle_to(&w.object_camera(&intrinsics).world_to_camera.rotation);
        assert!((off - 0.001).abs() < 1e-9, "{off}");
    }

    #[test]
    fn lights_only_while_the_lamp_is_on() {
        let mut w = empty_world();
        assert!(w.lights().is_empty());
        w.set_lamp_intensity([10.0, 20.0, 30.0]);
        w.set_lamp(true, 0.5);
        let lights = w.lights();
        assert_eq!(lights.len(), 1);
        assert_eq!(lights[0].intensity, [5.0, 10.0, 15.0]);
        assert_eq!(lights[0].radius, LAMP_RADIUS_M);
        assert_eq!(lights[0].position, w.lamp_position());
    }

    /// Needs the core merge (builtin objects, meshes, ray casting).
    #[test]
    fn scene_object_follows_the_turntable() {
        let mut w =
            World::from_config(&table("object = \"sphere5\"\nprops = [\"gray_card\"]")).unwrap();
        w.set_clock_manual();
        w.place(Joint::Turntable, 0.3);
        let scene = w.scene();
        let object = scene.object.expect("the world has an object");
        assert!((object.object_to_world.rotation.angle() - 0.3).abs() < 1e-12);
        assert_eq!(scene.props.len(), 1);
        assert!(w.centre().z > 0.0);
    }
}
