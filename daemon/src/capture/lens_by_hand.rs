//! Darks for a camera that cannot cover its own lens (a DSLR): the person at the rig is asked
//! to cap the lens before the darks and to uncap it after, and each such dark is checked to be
//! dark, since only the person knows the cap is on.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::{
    DeviceError, DeviceErrorKind, Frame, Operator, OperatorAnswer, OperatorRequest,
};

use super::{CaptureError, blocking, verify};

/// How long the capture waits for the person to cap or uncap the lens.
pub const PROMPT_TIMEOUT: Duration = Duration::from_secs(600);

/// What the person is asked to do with the lens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lens {
    Cover,
    Uncover,
}

/// Ask the operator to cover or uncover the lens of `camera` for capture `capture`, and wait
/// for their answer; a cancel or a timeout fails the capture naming the camera.
pub async fn ask(
    operator: Arc<dyn Operator>,
    camera: &str,
    capture: &str,
    lens: Lens,
    darks: usize,
) -> Result<(), CaptureError> {
    let frames = if darks == 1 {
        "1 dark frame".to_owned()
    } else {
        format!("{darks} dark frames")
    };
    let (step, message) = match lens {
        Lens::Cover => (
            "cover-lens",
            format!(
                "cover the lens of camera `{camera}` (lens cap on, eyepiece shut) for {frames}, then confirm"
            ),
        ),
        Lens::Uncover => (
            "uncover-lens",
            format!("take the cap off the lens of camera `{camera}`, then confirm"),
        ),
    };
    let request = OperatorRequest {
        id: format!("{capture}-{step}"),
        message,
        device: Some(camera.to_owned()),
        target: None,
    };
    let camera = camera.to_owned();
    blocking(move || match operator.ask(&request, PROMPT_TIMEOUT) {
        Ok(OperatorAnswer::Done { .. }) => Ok(()),
        Ok(OperatorAnswer::Cancelled) => Err(CaptureError::Device(DeviceError::new(
            DeviceErrorKind::Cancelled,
            camera,
            format!(
                "the operator cancelled prompt `{}`; the capture stopped",
                request.id
            ),
        ))),
        Err(e) => Err(CaptureError::Device(e)),
    })
    .await
}

/// A frame the camera took while the person said its lens was covered: a dark frame if it is
/// dark, else the reason it is not one.
pub fn confirm_dark(mut frame: Frame) -> Result<Frame, String> {
    verify::check_dark_signal(&frame).map_err(|e| format!("{e}; is the lens really covered?"))?;
    frame.settings.lens_capped = true;
    Ok(frame)
}
