//! Darks for a camera that cannot cover its own lens (a DSLR): the person at the rig is asked
//! to cap the lens before the darks and to uncap it after (`take_frames` checks each such dark
//! against the light frames, since only the person knows the cap is on).

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::{DeviceError, DeviceErrorKind, Operator, OperatorAnswer, OperatorRequest};

use super::{CaptureError, blocking};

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
        Err(e) if e.kind == DeviceErrorKind::Timeout => {
            Err(CaptureError::Device(DeviceError::new(
                DeviceErrorKind::Timeout,
                camera,
                format!(
                    "nobody answered prompt `{}` within {} s; the capture stopped",
                    request.id,
                    PROMPT_TIMEOUT.as_secs()
                ),
            )))
        }
        Err(e) => Err(CaptureError::Device(e)),
    })
    .await
}
