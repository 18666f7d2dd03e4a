//! Registration of a capture: where its mesh, intrinsics and start come from (the request, the
//! camera's configuration, or what a simulated rig's configuration implies), checked before any
//! frame is taken; then, after the HDR merge, its silhouette registered to the mesh and
//! `registration.json` written. A registration that finds no pose is recorded, not raised.

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::sync::{Arc, OnceLock};

use lumitexel_core::camera::Intrinsics;
use lumitexel_core::geometry::Mesh;
use lumitexel_core::kinematics::Kinematics;
use lumitexel_core::linear_image::LinearImage;
use lumitexel_core::registration::{
    RegistrationError, RegistrationOptions, Silhouette, SilhouetteMesh, Start, register,
};
use lumitexel_protocol::{
    CameraPose, CaptureRegistration, DeviceKind, DeviceStatus, ErrorCode, RegisterRequest,
    RegistrationFailure, RegistrationStart, RigDeviceState,
};
use lumitexel_simulator::{ArmGeometry, Joint, SimCameraConfig, arm_centre};

use super::CaptureError;
use crate::camera_files::registration_result;
use crate::config::RigConfig;
use crate::storage::{CaptureDir, StorageError};
use lumitexel_core::camera_file::{IntrinsicsFile, PoseFile};

/// Name of the stored result in a capture folder.
pub const FILE_NAME: &str = "registration.json";
/// Fraction of the image border above which a segmentation found no object against a dark
/// background (noise, a lit backdrop) and registration is not tried: an object cut off by
/// the frame covers far less of it.
pub const MAX_BORDER_FRACTION: f64 = 0.5;

/// What a rig's configuration says about registering its cameras' captures.
#[derive(Debug)]
pub struct RigRegistration {
    cameras: Vec<CameraSources>,
    simulated: Option<SimulatedRig>,
    /// The rig file's `[kinematics]`: joints' axes and, where given, the arms' geometry.
    kinematics: crate::config::rig::Kinematics,
}

/// Where one camera's intrinsics come from without a request naming them.
#[derive(Debug)]
struct CameraSources {
    id: String,
    /// The camera's `intrinsics` file.
    configured: Option<(String, Intrinsics)>,
    /// The simulated camera's own (`driver = "sim"`).
    simulated: Option<Intrinsics>,
}

/// A simulated rig's object and arms, from its `[simulation]` table and its `sim` axes.
#[derive(Debug)]
struct SimulatedRig {
    object: Option<String>,
    camera_distance_m: f64,
    lamp_distance_m: f64,
    /// The axis moving each joint (`sim`, or `manual` through `[kinematics]`).
    axes: Vec<(Joint, String)>,
    /// The object's mesh, built on first use.
    mesh: OnceLock<Option<Arc<Mesh>>>,
}

impl SimulatedRig {
    fn mesh(&self) -> Option<Arc<Mesh>> {
        self.mesh
            .get_or_init(|| {
                let name = self.object.as_deref()?;
                lumitexel_core::objects::builtin(name).map(|o| Arc::new(o.mesh))
            })
            .clone()
    }

    fn axis(&self, joint: Joint) -> Option<&str> {
        self.axes
            .iter()
            .find(|(j, _)| *j == joint)
            .map(|(_, id)| id.as_str())
    }
}

impl RigRegistration {
    /// The built-in object on the simulated turntable, where the rig is simulated.
    pub fn simulated_object(&self) -> Option<&str> {
        self.simulated.as_ref()?.object.as_deref()
    }

    /// The simulated rig's joints and the axis moving each (`sim`, or `manual` by `[kinematics]`).
    pub fn simulated_joints(&self) -> &[(Joint, String)] {
        self.simulated.as_ref().map_or(&[], |s| s.axes.as_slice())
    }

    /// Camera `camera`'s intrinsics: its `intrinsics` file, else the simulated camera's own.
    pub fn intrinsics(&self, camera: &str) -> Option<Intrinsics> {
        let sources = self.cameras.iter().find(|c| c.id == camera)?;
        sources
            .configured
            .as_ref()
            .map(|(_, i)| *i)
            .or(sources.simulated)
    }

    /// Where the axes put camera `camera` and the lamp about `mesh`: the rig file's arms, else
    /// the simulated rig's (for a simulated camera); `None` where neither is known.
    pub fn camera_kinematics(&self, camera: &str, mesh: &Mesh) -> Option<Kinematics> {
        let simulated_camera = self
            .cameras
            .iter()
            .find(|c| c.id == camera)
            .and_then(|c| c.simulated);
        self.kinematics(
            mesh,
            self.simulated
                .as_ref()
                .filter(|_| simulated_camera.is_some()),
        )
    }

    fn kinematics(&self, mesh: &Mesh, simulated: Option<&SimulatedRig>) -> Option<Kinematics> {
        let configured = self
            .kinematics
            .arms
            .as_ref()
            .map(|arms| self.kinematics.describe(arms, arm_centre(Some(mesh))));
        configured.or_else(|| {
            simulated.map(|sim| {
                let arms = ArmGeometry {
                    centre: arm_centre(sim.mesh().as_deref()),
                    camera_distance_m: sim.camera_distance_m,
                };
                arms.kinematics(sim.lamp_distance_m, |j| sim.axis(j).map(str::to_owned))
            })
        })
    }

    /// Read what the configuration gives: cameras' intrinsics files, the simulated cameras'
    /// intrinsics, and a simulated rig's object and arms.
    pub fn of_config(config: &RigConfig) -> Self {
        let cameras = config
            .devices
            .iter()
            .filter(|d| d.spec.kind == DeviceKind::Camera)
            .map(|d| CameraSources {
                id: d.spec.id.clone(),
                configured: d
                    .intrinsics
                    .as_ref()
                    .map(|c| (c.path.clone(), c.intrinsics)),
                simulated: (d.spec.driver == lumitexel_simulator::DRIVER_NAME)
                    .then(|| SimCameraConfig::from_options(&d.spec.options).ok())
                    .flatten()
                    .map(|c| c.intrinsics()),
            })
            .collect();
        let simulated = config
            .uses_simulator()
            .then(|| config.simulation.clone())
            .map(|sim| SimulatedRig {
                object: sim.object,
                camera_distance_m: sim.camera_distance_m,
                lamp_distance_m: sim.lamp_distance_m,
                axes: simulated_axes(config),
                mesh: OnceLock::new(),
            });
        Self {
            cameras,
            simulated,
            kinematics: config.kinematics.clone(),
        }
    }
}

/// The axis moving each joint of a simulated rig: `sim` axes by their `joint` option, axes a
/// person moves (`manual`) by the joint `[kinematics]` gives them.
fn simulated_axes(config: &RigConfig) -> Vec<(Joint, String)> {
    let axes = config
        .devices
        .iter()
        .filter(|d| d.spec.kind == DeviceKind::Axis);
    let mut joints: Vec<(Joint, String)> = axes
        .clone()
        .filter(|d| d.spec.driver == lumitexel_simulator::DRIVER_NAME)
        .filter_map(|d| {
            let joint = d.spec.options.get("joint")?.as_str()?.parse().ok()?;
            Some((joint, d.spec.id.clone()))
        })
        .collect();
    let k = &config.kinematics;
    let by_joint = [
        (Joint::Turntable, &k.turntable),
        (Joint::CameraElevation, &k.camera_elevation),
        (Joint::LampAzimuth, &k.lamp_azimuth),
        (Joint::LampElevation, &k.lamp_elevation),
    ];
    for (joint, id) in by_joint {
        let manual = |id: &String| {
            axes.clone().any(|d| {
                &d.spec.id == id && d.spec.driver == lumitexel_drivers::manual::DRIVER_NAME
            })
        };
        if let Some(id) = id.as_ref().filter(|id| manual(id))
            && !joints.iter().any(|(j, _)| *j == joint)
        {
            joints.push((joint, id.clone()));
        }
    }
    joints
}

/// A registration checked before the capture: its inputs, and how its start is found.
pub struct Prepared {
    mesh: Arc<Mesh>,
    mesh_source: String,
    intrinsics: Intrinsics,
    intrinsics_source: String,
    start: StartPlan,
    /// The request asked for the commanded start: no quiet fall-back to the automatic one.
    commanded_asked: bool,
    notes: Vec<String>,
}

/// How the start pose is found once the rig's axis positions are known.
enum StartPlan {
    Automatic,
    /// The pose the axes' reported positions give through the rig's kinematics: the rig
    /// file's arms, else the simulated rig's.
    Commanded(Box<Kinematics>),
}

fn invalid(field: &str, message: impl Into<String>) -> CaptureError {
    CaptureError::Invalid {
        field: field.to_owned(),
        code: ErrorCode::Invalid,
        message: message.into(),
    }
}

/// Check `request` for camera `camera` of `width`×`height` pixels and load its mesh and
/// intrinsics; blocking (reads files, may build the simulated object).
pub fn prepare(
    rig: &RigRegistration,
    camera: &str,
    (width, height): (u32, u32),
    request: &RegisterRequest,
) -> Result<Prepared, CaptureError> {
    let sources = rig.cameras.iter().find(|c| c.id == camera);
    let simulated_camera = sources.and_then(|c| c.simulated);
    let simulated_rig = rig
        .simulated
        .as_ref()
        .filter(|_| simulated_camera.is_some());
    let (mesh, mesh_source) = match (&request.mesh, simulated_rig) {
        (Some(path), _) => {
            let mesh = Mesh::load(Path::new(path))
                .map_err(|e| invalid("register.mesh", format!("{path}: {e}")))?;
            if mesh.bounds().size().norm() <= 0.0 {
                return Err(invalid(
                    "register.mesh",
                    format!("{path}: every vertex lies at one point; the mesh has no extent"),
                ));
            }
            (Arc::new(mesh), path.clone())
        }
        (None, Some(sim)) => {
            let mesh = sim.mesh().ok_or_else(|| {
                invalid(
                    "register.mesh",
                    "the simulated turntable is empty (object = \"none\"); name a mesh file",
                )
            })?;
            let name = sim.object.clone().unwrap_or_default();
            (mesh, format!("simulated object {name}"))
        }
        (None, None) => {
            return Err(invalid(
                "register.mesh",
                format!("camera `{camera}` has no object mesh of its own; name a mesh file"),
            ));
        }
    };
    let (intrinsics, intrinsics_source) = match (
        &request.intrinsics,
        sources.and_then(|c| c.configured.as_ref()),
        simulated_camera,
    ) {
        (Some(path), _, _) => (
            IntrinsicsFile::read(Path::new(path))
                .map_err(|e| invalid("register.intrinsics", e.to_string()))?,
            path.clone(),
        ),
        (None, Some((path, intrinsics)), _) => (*intrinsics, path.clone()),
        (None, None, Some(intrinsics)) => (intrinsics, format!("simulated camera {camera}")),
        (None, None, None) => {
            return Err(invalid(
                "register.intrinsics",
                format!(
                    "camera `{camera}` has no intrinsics; name a file (`lumitexel calibrate-lens`) or set devices.{camera}.intrinsics"
                ),
            ));
        }
    };
    if (intrinsics.width, intrinsics.height) != (width, height) {
        return Err(invalid(
            "register.intrinsics",
            format!(
                "{intrinsics_source} is for {}×{} images, camera `{camera}` takes {width}×{height}",
                intrinsics.width, intrinsics.height
            ),
        ));
    }
    let commanded = rig
        .kinematics(&mesh, simulated_rig)
        .map(|k| StartPlan::Commanded(Box::new(k)));
    let mut notes = Vec::new();
    let start = match (request.start, commanded) {
        (Some(RegistrationStart::Auto), _) => StartPlan::Automatic,
        (_, Some(plan)) => plan,
        (Some(RegistrationStart::Commanded), None) => {
            return Err(invalid(
                "register.start",
                format!(
                    "the configuration gives no arm geometry to place camera `{camera}` from its axes: set [kinematics] camera_distance_m, or use auto"
                ),
            ));
        }
        (None, None) => {
            notes.push(format!(
                "automatic start: the configuration gives no arm geometry to place camera `{camera}` from its axes"
            ));
            StartPlan::Automatic
        }
    };
    Ok(Prepared {
        mesh,
        mesh_source,
        intrinsics,
        intrinsics_source,
        start,
        commanded_asked: request.start == Some(RegistrationStart::Commanded),
        notes,
    })
}

impl Prepared {
    /// The start for a capture taken with the rig in `rig_state`. When an axis the commanded
    /// pose needs did not report its position: automatic with a note, or a refusal where the
    /// request asked for the commanded start.
    fn start(
        &self,
        rig_state: &[RigDeviceState],
        notes: &mut Vec<String>,
    ) -> Result<Start, RegistrationFailure> {
        let StartPlan::Commanded(kinematics) = &self.start else {
            return Ok(Start::Automatic);
        };
        let positions: BTreeMap<String, f64> = rig_state
            .iter()
            .filter_map(|s| match &s.status {
                DeviceStatus::Axis(a) => Some((s.device.clone(), a.position)),
                _ => None,
            })
            .collect();
        let missing = "an arm's axis did not report its position at capture time";
        match kinematics.camera(&positions, &self.intrinsics) {
            Ok(camera) => Ok(Start::Commanded(camera)),
            _ if self.commanded_asked => Err(RegistrationFailure {
                code: "invalid".into(),
                field: "register.start".into(),
                message: format!("no commanded pose: {missing}"),
            }),
            _ => {
                notes.push(format!("automatic start: {missing}"));
                Ok(Start::Automatic)
            }
        }
    }

    /// Register the merged radiance and store `registration.json`; a registration that finds
    /// no pose comes back as the record's `error`. Blocking (seconds of computation).
    pub fn run(
        self,
        dir: &CaptureDir,
        radiance: &LinearImage,
        rig_state: &[RigDeviceState],
    ) -> Result<CaptureRegistration, CaptureError> {
        let mut notes = self.notes.clone();
        let mut record = CaptureRegistration {
            mesh: self.mesh_source.clone(),
            intrinsics: self.intrinsics_source.clone(),
            commanded: None,
            file: None,
            result: None,
            error: None,
        };
        let start = match self.start(rig_state, &mut notes) {
            Ok(start) => start,
            Err(failure) => {
                tracing::warn!(capture = %dir.id, "registration not tried: {}", failure.message);
                record.error = Some(failure);
                return Ok(record);
            }
        };
        record.commanded = match &start {
            Start::Commanded(camera) => {
                let pose = PoseFile::from_camera(camera);
                Some(CameraPose {
                    r: pose.r,
                    t: pose.t,
                })
            }
            Start::Automatic => None,
        };
        let found = std::panic::catch_unwind(AssertUnwindSafe(|| {
            let silhouette = Silhouette::segment(radiance)?;
            let border = silhouette.border_fraction();
            if border > MAX_BORDER_FRACTION {
                return Err(RegistrationError::EmptySilhouette(format!(
                    "{:.0} % of the image border segments as object: no object against a dark background (is the lamp on?)",
                    100.0 * border
                )));
            }
            register(
                &SilhouetteMesh::new(&self.mesh),
                &silhouette,
                &self.intrinsics,
                &start,
                &RegistrationOptions::default(),
            )
        }));
        let registration = match found {
            Ok(Ok(registration)) => registration,
            Ok(Err(e)) => {
                tracing::warn!(capture = %dir.id, "registration found no pose: {e}");
                record.error = Some(failure(&e));
                return Ok(record);
            }
            Err(_) => {
                tracing::error!(capture = %dir.id, "registration panicked");
                record.error = Some(RegistrationFailure {
                    code: "internal".into(),
                    field: "register".into(),
                    message: "the registration stopped on an internal error; see the log".into(),
                });
                return Ok(record);
            }
        };
        let mut result = registration_result(&registration);
        notes.append(&mut result.warnings);
        result.warnings = notes;
        if result.confidence < 0.5 {
            tracing::warn!(capture = %dir.id, residual_px = result.residual, confidence = result.confidence, "registration not to be trusted");
        } else {
            tracing::info!(capture = %dir.id, residual_px = result.residual, confidence = result.confidence, seconds = result.seconds, "registered");
        }
        let json = serde_json::to_vec_pretty(&result).map_err(|e| StorageError::Encode {
            path: dir.path.join(FILE_NAME).display().to_string(),
            message: e.to_string(),
        })?;
        record.file = Some(dir.write(FILE_NAME, &json)?);
        record.result = Some(result);
        Ok(record)
    }
}

/// The record's account of a registration error, naming the input at fault.
fn failure(error: &RegistrationError) -> RegistrationFailure {
    let (code, field) = match error {
        RegistrationError::EmptySilhouette(_) => ("no_silhouette", "hdr"),
        RegistrationError::SizeMismatch { .. } => ("invalid", "register.intrinsics"),
        RegistrationError::InvalidParameter { .. } => ("invalid", "register"),
        RegistrationError::Mesh(_) => ("invalid", "register.mesh"),
    };
    RegistrationFailure {
        code: code.into(),
        field: field.into(),
        message: error.to_string(),
    }
}
