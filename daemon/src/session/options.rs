//! What a session is asked to do: the wire type (kept in the protocol crate) and its limits.

pub use lumitexel_protocol::SessionOptions;

/// Most views a session may ask for.
pub const MAX_VIEWS: usize = 1000;
/// Atlas sides a session may ask for, texels.
pub const ATLAS_RANGE: (u32, u32) = (8, 4096);
/// Most held-out views a simulated session renders.
pub const MAX_HELDOUT: usize = 64;
/// Most materials a session may split into.
pub const MAX_MATERIALS: usize = 64;

/// The first option outside what a session can run: the field and why.
pub fn check(options: &SessionOptions) -> Result<(), (&'static str, String)> {
    options
        .planner
        .parse::<lumitexel_core::planner::Planner>()
        .map_err(|e| ("planner", e))?;
    let within = |field, value: f64, (lo, hi): (f64, f64), unit: &str| {
        if value.is_finite() && (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err((field, format!("{value} is outside {lo}..={hi}{unit}")))
        }
    };
    within(
        "views",
        options.views as f64,
        (1.0, MAX_VIEWS as f64),
        " views",
    )?;
    let atlas = (f64::from(ATLAS_RANGE.0), f64::from(ATLAS_RANGE.1));
    within(
        "planning_atlas",
        f64::from(options.planning_atlas),
        atlas,
        " texels",
    )?;
    within(
        "model_atlas",
        f64::from(options.model_atlas),
        atlas,
        " texels",
    )?;
    within(
        "heldout",
        options.heldout as f64,
        (0.0, MAX_HELDOUT as f64),
        " views",
    )?;
    within("threshold", options.threshold, (0.0, 1.0), "")?;
    within(
        "min_separation_deg",
        options.min_separation_deg,
        (0.0, 90.0),
        "°",
    )?;
    within(
        "darks",
        f64::from(options.darks),
        (0.0, f64::from(crate::capture::MAX_DARKS)),
        " frames",
    )?;
    if let Some(materials) = options.materials {
        within(
            "materials",
            materials as f64,
            (1.0, MAX_MATERIALS as f64),
            "",
        )?;
    }
    Ok(())
}

/// A simulated person needs prompts to answer: a manual session's, or those of a rig whose
/// axes include `manual` ones (`rig_has_manual_axes`).
pub fn check_operator(
    options: &SessionOptions,
    rig_has_manual_axes: bool,
) -> Result<(), (&'static str, String)> {
    if options.simulated_operator && !options.manual && !rig_has_manual_axes {
        return Err((
            "simulated_operator",
            "a simulated person answers the prompts of a manual session or of the rig's `manual` axes: set `manual` too".into(),
        ));
    }
    Ok(())
}
