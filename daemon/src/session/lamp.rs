//! Where the lamp of a captured view was, and how well that is known: the axes' recorded
//! positions, replaced by the light calibration's fit where a person placed it and the bar saw
//! it, or turned with the registered turn where a person turned the object alone.

use lumitexel_core::kinematics::Kinematics;
use lumitexel_core::light::BarPlace;
use lumitexel_core::planner::LampBar;
use lumitexel_protocol::CaptureRecord;

use super::by_hand::ByHand;
use super::folder::CapturedView;
use super::light_fix::{self, LightFix};
use super::{SessionError, SessionFolder, place, trusted};
use crate::rig::Rig;

/// The lamp of one view, in the object's frame.
pub struct ViewLamp {
    pub position_m: [f64; 3],
    /// Radiant intensity per colour channel, W/sr.
    pub intensity_w_sr: [f64; 3],
    /// The light calibration's fit, where it was used.
    pub fix: Option<LightFix>,
    /// σ of `position_m` along x, y, z, m.
    pub sigma_m: [f64; 3],
    /// The bar's first and last sphere centres in the rig's frame, m, where the flash image
    /// placed it (a manual session's).
    pub bar_m: Option<[[f64; 3]; 2]>,
}

/// The lamp of view `index` (its registered `silhouette` and its `view`, in the session folder's
/// `folders`, relative): placed by the rig, or by `hands`.
pub fn of_view(
    (rig, kinematics, hands): (&Rig, &Kinematics, Option<&ByHand<'_>>),
    folder: &SessionFolder,
    (index, silhouette, view): (u32, &CaptureRecord, &CaptureRecord),
    (silhouette_folder, view_folder): (&str, &str),
) -> Result<ViewLamp, SessionError> {
    let (mut position_m, intensity_w_sr) =
        place::light_of(rig, kinematics, view).map_err(|message| SessionError::Measuring {
            view: index,
            message,
        })?;
    let registered = trusted(silhouette);
    let mut bar_m = None;
    let fix = match (hands, rig.light_calibration(), registered) {
        (Some(hands), Some(calibration), true) => {
            // Where it was placed (a turntable turned by hand included), as one σ per axis.
            let placed = (hands.free, false);
            let asked_sigma_m =
                place::light_sigma(rig, kinematics, position_m, placed).map(|s| s.max(1e-4));
            // The bar stands in the rig's frame: the object's at the turn the registration shows
            // where a person turned the table, else at the recorded turn.
            let positions = place::axis_positions(view);
            let turn_off = hands
                .turn_shows_in_registration()
                .then(|| place::registered_turn_error(kinematics, silhouette))
                .flatten()
                .unwrap_or(0.0);
            let to_rig = |p: &nalgebra::Point3<f64>| {
                let at_recorded_turn =
                    place::turned_about_axis(kinematics, p.coords.into(), -turn_off);
                kinematics
                    .to_rig_frame(&positions, &at_recorded_turn.into())
                    .ok()
            };
            let located = tokio::task::block_in_place(|| {
                light_fix::locate(
                    (&folder.path.join(silhouette_folder), silhouette),
                    &folder.path.join(view_folder),
                    (&hands.camera_intrinsics, hands.object()),
                    &calibration.bar,
                    (position_m, asked_sigma_m, kinematics.centre),
                    &to_rig,
                )
            });
            bar_m = located.bar_m;
            match located.lamp {
                Ok((position, fix)) => {
                    position_m = position;
                    Some(fix)
                }
                Err(e) => {
                    tracing::warn!(
                        view = index,
                        "the lamp is taken where the operator was asked to put it: light calibration: {e}"
                    );
                    None
                }
            }
        }
        _ => None,
    };
    // A turntable a person turned: the registered camera shows the turn's error, and the lamp
    // (not found from images) turns with it.
    let mut turn_registered = false;
    if fix.is_none()
        && registered
        && hands.is_some_and(|h| h.turns_object_alone())
        && let Some(turned) = place::turned_as_registered(kinematics, silhouette, position_m)
    {
        position_m = turned;
        turn_registered = true;
    }
    let sigma_m = match &fix {
        Some(fix) => fix.sigma_m,
        None => {
            let placed = (hands.is_some_and(|h| h.free), turn_registered);
            place::light_sigma(rig, kinematics, position_m, placed)
        }
    };
    Ok(ViewLamp {
        position_m,
        intensity_w_sr,
        fix,
        sigma_m,
        bar_m,
    })
}

/// Where a later view's lamp must stay for the bar to locate it: the bar as `captured` found it
/// (rig frame), with a margin of the person's placement error where the lamp is placed by hand
/// (`free`: σ 8 % of the lamp's distance) and of 1° where an arm places it. None where the
/// view's flash image did not place the bar.
pub fn bar_for_planning(
    (rig, kinematics): (&Rig, &Kinematics),
    captured: &CapturedView,
    free: bool,
) -> Option<LampBar> {
    let ends = captured.bar_m?;
    let radius = rig.light_calibration()?.bar.radius;
    let share = if free {
        light_fix::HAND_SIGMA
    } else {
        1f64.to_radians()
    };
    Some(LampBar {
        bar: BarPlace::between(ends.map(Into::into), radius),
        lamp_sigma_m: share * kinematics.lamp.distance_m,
    })
}
