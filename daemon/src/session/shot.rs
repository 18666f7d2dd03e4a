//! Taking one view: the silhouette (camera in place, lamp beside it or the ring flash lit;
//! registered), then the lamp to its planned place and the view's HDR bracket.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use lumitexel_core::kinematics::{Directions, Kinematics};
use lumitexel_protocol::{CaptureRecord, CaptureRequest, DarkLibraryMode, RegisterRequest};

use super::folder::PlannedView;
use super::{
    Control, Observer, SessionError, SessionFolder, SessionOptions, Step, Timings, by_hand, place,
};
use crate::rig::Rig;

/// What taking a view needs.
pub(super) struct Shot<'a> {
    pub rig: &'a Arc<Rig>,
    pub folder: &'a SessionFolder,
    pub kinematics: &'a Kinematics,
    pub camera: &'a str,
    pub options: &'a SessionOptions,
    /// Manual sessions and mixed rigs: the person who places camera, lamp or axes.
    pub hands: Option<&'a by_hand::ByHand<'a>>,
    pub control: &'a Control,
}

impl Shot<'_> {
    /// Take view `planned`: first the silhouette (the camera in place, the lamp beside it so
    /// the whole visible object is lit; registered), then the lamp to its planned place and
    /// the view's HDR bracket. Captures a crash left behind are removed first.
    pub async fn take(
        &self,
        planned: &PlannedView,
        timings: &mut Timings,
        observer: &dyn Observer,
    ) -> Result<(CaptureRecord, CaptureRecord), SessionError> {
        let index = planned.view;
        // A person moves the lamp once per view where a ring flash lights the silhouette.
        let flash = self.hands.is_some() && self.rig.light_calibration().is_some();
        let beside = if flash {
            Directions {
                camera: planned.camera_deg,
                lamp: planned.lamp_deg,
            }
        } else {
            self.kinematics.nearest_reachable(&Directions {
                camera: planned.camera_deg,
                lamp: planned.camera_deg,
            })
        };
        let silhouette_positions =
            self.kinematics
                .inverse(&beside)
                .map_err(|e| SessionError::Measuring {
                    view: index,
                    message: format!("the lamp cannot stand beside the camera: {e}"),
                })?;
        self.folder.remove_unjournalled_views()?;
        observer.step(&Step::Placing {
            view: index,
            camera_deg: planned.camera_deg,
            lamp_deg: beside.lamp,
        });
        let first = (by_hand::HandStep::Silhouette, None);
        self.place(index, &silhouette_positions, first, timings, observer)
            .await?;
        place::light(self.rig, index, flash).await?;
        observer.step(&Step::Capturing { view: index });
        let silhouette = self
            .capture(
                index,
                &self.folder.silhouettes,
                silhouette_request(self.camera, self.options, flash),
                timings,
            )
            .await?;
        observer.step(&Step::Placing {
            view: index,
            camera_deg: planned.camera_deg,
            lamp_deg: planned.lamp_deg,
        });
        let second = (by_hand::HandStep::View, Some(&silhouette_positions));
        self.place(index, &planned.positions, second, timings, observer)
            .await?;
        place::light(self.rig, index, false).await?;
        observer.step(&Step::Capturing { view: index });
        let view = self
            .capture(
                index,
                &self.folder.storage,
                view_request(self.camera, self.options),
                timings,
            )
            .await?;
        Ok((silhouette, view))
    }

    /// Put the axes at `positions`: moved by the rig, or by a person asked to (`step`, and where
    /// the last placement put them).
    async fn place(
        &self,
        index: u32,
        positions: &BTreeMap<String, f64>,
        (step, previous): (by_hand::HandStep, Option<&BTreeMap<String, f64>>),
        timings: &mut Timings,
        observer: &dyn Observer,
    ) -> Result<(), SessionError> {
        let placing = Instant::now();
        match self.hands {
            None => place::place(self.rig, index, positions).await?,
            Some(hands) => {
                let asked = (self.control, observer);
                hands.place(index, step, positions, previous, asked).await?;
            }
        }
        timings.placing += placing.elapsed().as_secs_f64();
        Ok(())
    }

    async fn capture(
        &self,
        index: u32,
        storage: &Arc<crate::storage::Storage>,
        request: CaptureRequest,
        timings: &mut Timings,
    ) -> Result<CaptureRecord, SessionError> {
        let capturing = Instant::now();
        let record = crate::capture::run(self.rig.clone(), storage.clone(), request)
            .await
            .map_err(|error| SessionError::Capture { view: index, error })?;
        timings.capture += capturing.elapsed().as_secs_f64();
        Ok(record)
    }
}

/// Stops between the exposures of a silhouette's bracket: enough range to segment the
/// object against the background, fewer frames than a view's (2 stops).
const SILHOUETTE_EV_STEP: f64 = 3.0;

/// A view's capture: an automatic HDR bracket with darks from the session's library.
fn view_request(camera: &str, options: &SessionOptions) -> CaptureRequest {
    CaptureRequest {
        camera: camera.to_owned(),
        exposures_s: Vec::new(),
        auto_bracket: true,
        iso: None,
        darks: options.darks,
        dark_library: DarkLibraryMode::Reuse,
        hdr: true,
        format: None,
        ev_step: None,
        register: None,
    }
}

/// A silhouette's capture: a coarser automatic bracket, registered to the session's mesh;
/// without darks unless it is lit by the ring flash for light calibration (a hot pixel would
/// pass for a highlight on the bar).
fn silhouette_request(camera: &str, options: &SessionOptions, flash: bool) -> CaptureRequest {
    CaptureRequest {
        darks: if flash { options.darks.max(1) } else { 0 },
        ev_step: Some(SILHOUETTE_EV_STEP),
        register: Some(RegisterRequest {
            mesh: options.mesh.clone(),
            intrinsics: None,
            start: None,
        }),
        ..view_request(camera, options)
    }
}
