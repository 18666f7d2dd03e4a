//! Manual sessions (seed section 7.8): a person puts camera and lamp where a view needs them,
//! asked in words and numbers (object-centred azimuth, elevation, distance) with two previews,
//! one rendered from the proposed camera and one from the proposed light; the session waits for
//! Confirm, then the silhouette's registration finds where the camera really went. On the
//! simulated rig a simulated person may answer, placing with errors.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use lumitexel_core::brdf::spatial::UniformBrdf;
use lumitexel_core::brdf::{Lafortune, LafortuneChannel, Lobe};
use lumitexel_core::camera::{Camera, Intrinsics};
use lumitexel_core::geometry::Mesh;
use lumitexel_core::kinematics::Kinematics;
use lumitexel_core::render::renderer::{RenderOptions, render};
use lumitexel_core::render::scene::{Background, PointLight, Scene, SceneObject};
use lumitexel_drivers::{OperatorAnswer, OperatorRequest};
use lumitexel_protocol::{DeviceStatus, PromptPlacement, Spherical};
use lumitexel_simulator::{HandErrors, HandPlacement, SimHands};
use nalgebra::{Isometry3, Point3, Vector3};

use super::estimate::{PICTURES_FOLDER, PRIOR};
use super::{Control, Observer, SessionError, Step};
use crate::rig::Rig;

/// How long a placement prompt waits for Confirm before the session pauses.
pub const PROMPT_TIMEOUT: Duration = Duration::from_secs(3600);
/// The previews of the open placement prompt, in the session folder's `plan/`.
pub const PREVIEWS: [&str; 2] = ["prompt_camera.png", "prompt_light.png"];
/// Width of the previews, pixels.
const PREVIEW_WIDTH: u32 = 320;
/// How often a waiting placement looks for a pause or abort.
const POLL: Duration = Duration::from_millis(100);

/// The two placements of a view: camera (with the lamp beside it) for the silhouette, then
/// the lamp alone for the view's bracket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandStep {
    Silhouette,
    View,
}

impl HandStep {
    fn as_str(self) -> &'static str {
        match self {
            HandStep::Silhouette => "silhouette",
            HandStep::View => "view",
        }
    }
}

/// What asking a person needs: the rig's prompt queue, the session and its previews' scene.
pub struct ByHand<'a> {
    pub rig: &'a Rig,
    /// The session's id (its folder's name), which prompts carry.
    pub session: String,
    pub folder: PathBuf,
    pub kinematics: &'a Kinematics,
    /// The axes a person moves: every one in a manual session, else the rig's `manual` ones
    /// (a mixed rig); the rig moves the others first.
    pub by_hand: Vec<String>,
    /// A manual session: the person places camera and lamp freely, distances too.
    pub free: bool,
    /// The camera's intrinsics, as light calibration takes them.
    pub camera_intrinsics: Intrinsics,
    /// The previews' (the camera's, shrunk).
    pub intrinsics: Intrinsics,
    /// The object as the previews show it: the session's mesh in the prior's grey gloss.
    pub scene: Scene,
    /// A simulated person answers (simulated rig only).
    pub simulated: Option<Arc<SimHands>>,
}

impl<'a> ByHand<'a> {
    /// Ready to ask for `mesh`'s views on `rig`: every placement in a `manual` session, the
    /// `manual` axes' on a mixed rig, `None` where nobody need be asked. A simulated person
    /// answers where `simulated_operator` (and the rig is simulated, else an options error).
    pub fn new(
        rig: &'a Rig,
        folder: &Path,
        kinematics: &'a Kinematics,
        camera: &str,
        mesh: &Mesh,
        (manual, simulated_operator, seed): (bool, bool, u64),
    ) -> Result<Option<Self>, SessionError> {
        let options_error = |field, message: String| SessionError::Options { field, message };
        let manual_axes = rig.manual_axes();
        let by_hand: Vec<String> = super::place::kinematics_axes(kinematics)
            .into_iter()
            .filter(|id| manual || manual_axes.contains(&id.as_str()))
            .collect();
        if !manual && by_hand.is_empty() {
            return Ok(None);
        }
        let simulated = match (simulated_operator, rig.simulated_world()) {
            (false, _) => None,
            (true, Some(world)) => Some(Arc::new(SimHands::new(
                world.clone(),
                HandErrors::DEFAULT,
                seed,
            ))),
            (true, None) => {
                return Err(options_error(
                    "simulated_operator",
                    "a simulated person can only place things on the simulated rig".into(),
                ));
            }
        };
        let intrinsics = rig.registration().intrinsics(camera).ok_or_else(|| {
            options_error(
                "camera",
                format!("camera `{camera}` has no intrinsics to render the previews with"),
            )
        })?;
        let folder_name = folder
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(Some(Self {
            rig,
            session: folder_name,
            folder: folder.to_owned(),
            kinematics,
            by_hand,
            free: manual,
            camera_intrinsics: intrinsics,
            intrinsics: scaled(&intrinsics, PREVIEW_WIDTH),
            scene: preview_scene(mesh),
            simulated,
        }))
    }

    /// The session's mesh in its own frame, for ray casts.
    pub fn object(&self) -> &lumitexel_core::geometry::RayCaster {
        &self
            .scene
            .object
            .as_ref()
            .expect("the previews' scene holds the object")
            .caster
    }

    /// Put the axes at `positions` for `view`'s `step`: the rig moves its own axes first, then
    /// a person is asked for the rest and the session waits for Confirm (`previous`: where the
    /// last placement put them; in a manual session axes left there are not asked to move).
    /// `Interrupted` where `control` asked to pause or abort meanwhile.
    pub async fn place(
        &self,
        view: u32,
        step: HandStep,
        positions: &BTreeMap<String, f64>,
        previous: Option<&BTreeMap<String, f64>>,
        (control, observer): (&Control, &dyn Observer),
    ) -> Result<(), SessionError> {
        let (asked, motorised): (BTreeMap<String, f64>, BTreeMap<String, f64>) = positions
            .iter()
            .map(|(id, p)| (id.clone(), *p))
            .partition(|(id, _)| self.by_hand.contains(id));
        if !motorised.is_empty() {
            super::place::place(self.rig, view, &motorised).await?;
        }
        let asked: BTreeMap<String, f64> = asked
            .into_iter()
            .filter(|(id, p)| !self.already_there(id, *p, previous))
            .collect();
        if asked.is_empty() {
            return Ok(());
        }
        self.ask(view, step, positions, &asked, (control, observer))
            .await?;
        self.record(view, &asked).await
    }

    /// Whether axis `id` stands at `target` already: as the last placement left it in a manual
    /// session, as its device reports on a mixed rig.
    fn already_there(
        &self,
        id: &str,
        target: f64,
        previous: Option<&BTreeMap<String, f64>>,
    ) -> bool {
        if self.free {
            return previous.and_then(|q| q.get(id)) == Some(&target);
        }
        let reported = self
            .rig
            .device(id)
            .ok()
            .and_then(|d| match d.last_status() {
                Some(DeviceStatus::Axis(s)) => Some(s.position),
                _ => None,
            });
        reported.is_some_and(|p| (p - target).abs() <= 1e-9)
    }

    /// The `manual` devices among `asked` take the confirmed positions as their own, so that
    /// the captures record them; their moves are answered by the confirmed prompt.
    async fn record(&self, view: u32, asked: &BTreeMap<String, f64>) -> Result<(), SessionError> {
        let manual_axes = self.rig.manual_axes();
        let manual: BTreeMap<String, f64> = asked
            .iter()
            .filter(|(id, _)| manual_axes.contains(&id.as_str()))
            .map(|(id, p)| (id.clone(), *p))
            .collect();
        for (id, target) in &manual {
            self.rig.prompts().already_placed(id, *target);
        }
        let moved = super::place::place(self.rig, view, &manual).await;
        let ids: Vec<&str> = manual.keys().map(String::as_str).collect();
        self.rig.prompts().forget_placed(&ids);
        moved
    }

    /// Ask a person to put the axes of `asked` where `positions` wants them, with the view's
    /// previews, and wait for Confirm.
    async fn ask(
        &self,
        view: u32,
        step: HandStep,
        positions: &BTreeMap<String, f64>,
        asked: &BTreeMap<String, f64>,
        (control, observer): (&Control, &dyn Observer),
    ) -> Result<(), SessionError> {
        let measuring = |message: String| SessionError::Measuring { view, message };
        let placement = self
            .kinematics
            .forward(positions)
            .map_err(|e| measuring(format!("the placement to ask for: {e}")))?;
        let dir = self.folder.join(PICTURES_FOLDER);
        let (scene, intrinsics) = (self.scene.clone(), self.intrinsics);
        let (kinematics, at) = (self.kinematics.clone(), positions.clone());
        tokio::task::block_in_place(|| write_previews(&dir, &scene, &kinematics, &at, intrinsics))
            .map_err(|e| measuring(format!("the placement's previews: {e}")))?;
        let directions = self.kinematics.directions_of(&placement);
        let spherical = |(azimuth_deg, elevation_deg): (f64, f64), distance_m| Spherical {
            azimuth_deg,
            elevation_deg,
            distance_m,
        };
        let (moves_camera, moves_lamp) = self.moves(step, asked);
        let camera =
            moves_camera.then(|| spherical(directions.camera, self.kinematics.camera.distance_m));
        let lamp = moves_lamp.then(|| spherical(directions.lamp, self.kinematics.lamp.distance_m));
        let id = format!("{}-view{view}-{}", self.session, step.as_str());
        let preview = |name: &str| {
            format!(
                "/api/v1/sessions/{}/pictures/{name}?prompt={id}",
                self.session
            )
        };
        let prompt = PromptPlacement {
            view,
            step: step.as_str().to_owned(),
            camera,
            lamp,
            axes: asked.clone(),
            camera_preview: preview(PREVIEWS[0]),
            light_preview: preview(PREVIEWS[1]),
        };
        let request = OperatorRequest {
            id: id.clone(),
            message: message(&prompt),
            device: None,
            target: None,
        };
        if let Some(hands) = &self.simulated {
            let joints = self.rig.registration().simulated_joints();
            let moved = asked
                .iter()
                .filter_map(|(axis, p)| {
                    let joint = joints.iter().find(|(_, a)| a == axis)?.0;
                    Some((joint, *p))
                })
                .collect();
            let placing = HandPlacement {
                key: u64::from(view) * 2 + u64::from(step == HandStep::View),
                joints: moved,
                camera_moved: self.free && step == HandStep::Silhouette,
                lamp_moved: self.free,
            };
            answer_when_open(self.rig.prompts().clone(), hands.clone(), &id, placing);
        }
        observer.step(&Step::Asking {
            view,
            message: request.message.clone(),
        });
        let queue = self.rig.prompts().clone();
        let (session, asked) = (self.session.clone(), request.clone());
        let mut asking = tokio::task::spawn_blocking(move || {
            queue.ask_placing(Some(&session), &asked, Some(prompt), PROMPT_TIMEOUT)
        });
        let answer = loop {
            tokio::select! {
                answer = &mut asking => break answer,
                () = tokio::time::sleep(POLL) => {
                    if control.pause.load(Ordering::SeqCst) || control.abort.load(Ordering::SeqCst) {
                        self.rig.prompts().withdraw(&id);
                    }
                }
            }
        };
        let answer = answer.map_err(|e| measuring(format!("the placement prompt: {e}")))?;
        if control.pause.load(Ordering::SeqCst) || control.abort.load(Ordering::SeqCst) {
            return Err(SessionError::Interrupted);
        }
        match answer {
            Ok(OperatorAnswer::Done { .. }) => Ok(()),
            Ok(OperatorAnswer::Cancelled) => Err(SessionError::Operator {
                view,
                message: format!("the operator declined: {}", request.message),
            }),
            Err(e) => Err(SessionError::Operator {
                view,
                message: e.message,
            }),
        }
    }

    /// A mixed rig whose turntable a person turns while the rig moves camera and lamp: the
    /// registered camera then shows the turn's error for the lamp too.
    pub fn turns_object_alone(&self) -> bool {
        let by_hand = |id: &String| self.by_hand.contains(id);
        !self.free
            && self
                .kinematics
                .turntable
                .as_ref()
                .is_some_and(|t| by_hand(&t.id))
            && !super::place::mount_axes(&self.kinematics.camera)
                .iter()
                .any(by_hand)
            && !super::place::mount_axes(&self.kinematics.lamp)
                .iter()
                .any(by_hand)
    }

    /// Whether the registered camera shows how far a turntable a person turns stood off its
    /// recorded turn: the turntable is turned by hand and the camera's azimuth is not (fixed, or
    /// set by a motor).
    pub fn turn_shows_in_registration(&self) -> bool {
        use lumitexel_core::kinematics::Angle;
        let turned_by_hand = self
            .kinematics
            .turntable
            .as_ref()
            .is_some_and(|t| self.by_hand.contains(&t.id));
        let camera_azimuth_by_hand = match &self.kinematics.camera.azimuth {
            Angle::Fixed(_) => false,
            Angle::Axis { id, .. } => self.by_hand.contains(id),
        };
        turned_by_hand && !camera_azimuth_by_hand
    }

    /// Whether the person moves the camera and the lamp for `step` with the axes of `asked`:
    /// both freely in a manual session (the camera for the silhouette only); on a mixed rig,
    /// only those whose arm's axes are asked (a turntable alone leaves both to the rig).
    fn moves(&self, step: HandStep, asked: &BTreeMap<String, f64>) -> (bool, bool) {
        if self.free {
            return (step == HandStep::Silhouette, true);
        }
        let on = |mount: &lumitexel_core::kinematics::Mount, id: &String| {
            super::place::mount_axes(mount).iter().any(|a| a == id)
        };
        let camera = asked.keys().any(|id| on(&self.kinematics.camera, id));
        let lamp = asked.keys().any(|id| on(&self.kinematics.lamp, id));
        (camera, lamp)
    }
}

/// The prompt's sentence: where to put what, units named.
fn message(placement: &PromptPlacement) -> String {
    let at = |s: &Spherical| {
        format!(
            "azimuth {:.0}°, elevation {:.0}°, {:.0} mm from the object's centre",
            s.azimuth_deg,
            s.elevation_deg,
            1000.0 * s.distance_m
        )
    };
    let axes: Vec<String> = placement
        .axes
        .iter()
        .map(|(id, p)| format!("{id} {:.1}°", p.to_degrees()))
        .collect();
    let lamp = placement.lamp.as_ref().map(at).unwrap_or_default();
    let beside = |c: &Spherical, l: &Spherical| {
        (c.azimuth_deg - l.azimuth_deg).abs() < 0.5
            && (c.elevation_deg - l.elevation_deg).abs() < 0.5
    };
    let what = match (&placement.camera, &placement.lamp) {
        (Some(camera), Some(l)) if beside(camera, l) => format!(
            "put the camera at {}, and the lamp beside it ({lamp})",
            at(camera)
        ),
        (Some(camera), Some(_)) => {
            format!("put the camera at {}, and the lamp at {lamp}", at(camera))
        }
        (Some(camera), None) => format!("put the camera at {}; leave the lamp", at(camera)),
        (None, Some(_)) => format!("leave the camera; put the lamp at {lamp}"),
        (None, None) => "camera and lamp are in place (the rig moved them)".to_owned(),
    };
    format!(
        "View {} ({}): {what}; axes {}; then confirm.",
        placement.view + 1,
        placement.step,
        axes.join(", ")
    )
}

/// On its own thread: once prompt `id` is open, the simulated person places as asked and
/// confirms, as a person at the dashboard would.
fn answer_when_open(
    queue: Arc<crate::prompts::PromptQueue>,
    hands: Arc<SimHands>,
    id: &str,
    placement: HandPlacement,
) {
    let id = id.to_owned();
    std::thread::spawn(move || {
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        while queue.get(&id).is_err() {
            if std::time::Instant::now() > deadline {
                tracing::warn!(prompt = %id, "the simulated person never saw the prompt");
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        hands.place(&placement);
        if let Err(e) = queue.answer(&id, OperatorAnswer::Done { reported: None }) {
            tracing::warn!(prompt = %id, "the simulated person's answer: {e}");
        }
    });
}

/// `intrinsics` shrunk to `width` pixels across, the same field of view.
fn scaled(intrinsics: &Intrinsics, width: u32) -> Intrinsics {
    let k = f64::from(width) / f64::from(intrinsics.width.max(1));
    let height = ((f64::from(intrinsics.height) * k).round() as u32).max(1);
    let fov_x = 2.0 * (f64::from(intrinsics.width) / (2.0 * intrinsics.fx)).atan();
    Intrinsics::from_fov(width, height, fov_x)
}

/// The mesh in the object's frame, grey and glossy as the prior estimate.
fn preview_scene(mesh: &Mesh) -> Scene {
    let channel = LafortuneChannel {
        rho_d: PRIOR.rho_d,
        lobes: vec![Lobe {
            cxy: PRIOR.cxy,
            cz: PRIOR.cz,
            n: PRIOR.n,
        }],
    };
    let brdf = UniformBrdf {
        name: "prior".into(),
        brdf: Lafortune {
            channels: [channel.clone(), channel.clone(), channel],
        },
    };
    Scene {
        object: Some(SceneObject::new(
            Arc::new(mesh.clone()),
            Arc::new(brdf),
            Isometry3::identity(),
        )),
        props: Vec::new(),
        background: Background::BlackFelt,
    }
}

/// Render the placement at `positions` from the camera and from the light, both lit by the
/// lamp, into `dir`'s previews.
fn write_previews(
    dir: &Path,
    scene: &Scene,
    kinematics: &Kinematics,
    positions: &BTreeMap<String, f64>,
    intrinsics: Intrinsics,
) -> Result<(), String> {
    let camera = kinematics
        .camera(positions, &intrinsics)
        .map_err(|e| e.to_string())?;
    let lamp = kinematics
        .forward(positions)
        .map_err(|e| e.to_string())?
        .lamp;
    let centre = kinematics.centre;
    let towards = (centre - lamp).normalize();
    let up = if towards.z.abs() > 0.99 {
        Vector3::x()
    } else {
        Vector3::z()
    };
    let from_light = Camera::look_at(intrinsics, &lamp, &centre, &up);
    let light = PointLight {
        position: Point3::from(lamp.coords),
        intensity: [1.0; 3],
        radius: 0.01,
    };
    let options = RenderOptions {
        shadows: true,
        samples_per_axis: 1,
    };
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for (name, view) in [(PREVIEWS[0], &camera), (PREVIEWS[1], &from_light)] {
        let image = render(scene, view, &[light], &options);
        let part = dir.join(format!(".part-{name}"));
        image
            .write_preview_png(&part, image.auto_exposure_scale(0.99))
            .map_err(|e| e.to_string())?;
        std::fs::rename(&part, dir.join(name)).map_err(|e| format!("{name}: {e}"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_message_names_units_and_what_stays() {
        let placement = PromptPlacement {
            view: 2,
            step: "view".into(),
            camera: None,
            lamp: Some(Spherical {
                azimuth_deg: 40.0,
                elevation_deg: 25.0,
                distance_m: 1.2,
            }),
            axes: BTreeMap::from([("lamp_azimuth".to_string(), 40f64.to_radians())]),
            camera_preview: String::new(),
            light_preview: String::new(),
        };
        let text = message(&placement);
        assert!(
            text.starts_with("View 3 (view): leave the camera"),
            "{text}"
        );
        assert!(
            text.contains("azimuth 40°, elevation 25°, 1200 mm"),
            "{text}"
        );
        assert!(text.contains("lamp_azimuth 40.0°"), "{text}");
        // A mixed rig's turntable alone: camera and lamp are the rig's.
        let turn = PromptPlacement {
            camera: None,
            lamp: None,
            axes: BTreeMap::from([("turntable".to_string(), 90f64.to_radians())]),
            ..placement
        };
        let text = message(&turn);
        assert!(
            text.starts_with("View 3 (view): camera and lamp are in place")
                && text.contains("turntable 90.0°"),
            "{text}"
        );
    }

    #[test]
    fn previews_show_the_object_from_camera_and_light() {
        let mesh = lumitexel_core::objects::builtin("sphere5").unwrap().mesh;
        let centre = lumitexel_simulator::arm_centre(Some(&mesh));
        let kinematics = lumitexel_simulator::ArmGeometry {
            centre,
            camera_distance_m: 1.0,
        }
        .kinematics(1.2, |j| Some(j.as_str().to_owned()));
        let positions: BTreeMap<String, f64> = [
            ("turntable", 0.3),
            ("camera_elevation", 0.4),
            ("lamp_azimuth", 1.2),
            ("lamp_elevation", 0.5),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let dir = tempfile::tempdir().unwrap();
        let intrinsics = Intrinsics::from_fov(80, 60, 30f64.to_radians());
        write_previews(
            dir.path(),
            &preview_scene(&mesh),
            &kinematics,
            &positions,
            intrinsics,
        )
        .unwrap();
        for name in PREVIEWS {
            let image = image::open(dir.path().join(name)).unwrap().to_rgb8();
            assert_eq!(image.dimensions(), (80, 60));
            let lit = image.pixels().filter(|p| p.0[1] > 20).count();
            // The object fills a part of the frame, not all of it.
            assert!(
                (100..4000).contains(&lit),
                "{name}: {lit} lit pixels of 4800"
            );
        }
    }
}
