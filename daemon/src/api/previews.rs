//! Previews for people: a capture's first light frame (or its HDR image) as an automatically
//! exposed 8-bit sRGB PNG, so the dashboard can show what the camera saw.

use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use lumitexel_core::linear_image::LinearImage;
use lumitexel_protocol::{ErrorBody, ErrorCode, FrameRole};

use crate::api::{ApiError, AppState};

/// Quantile of the green channel shown at 90 % of white.
const EXPOSE_QUANTILE: f64 = 0.995;

/// A tone-mapped preview of a capture: its HDR image when it has one, else its first light frame.
#[utoipa::path(get, path = "/api/v1/captures/{id}/preview.png", tag = "captures",
    params(("id" = String, Path, description = "Capture id")),
    responses((status = 200, description = "8-bit sRGB PNG", content_type = "image/png"),
        (status = 404, body = ErrorBody), (status = 409, description = "Nothing linear to show", body = ErrorBody)))]
pub async fn preview(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let storage = state.storage.clone();
    let png = tokio::task::spawn_blocking(move || -> Result<Vec<u8>, ApiError> {
        let record = storage.record(&id)?;
        let linear = record.hdr.as_ref().or_else(|| {
            record
                .frames
                .iter()
                .find(|f| f.role == FrameRole::Light)
                .and_then(|f| f.exr.as_ref())
        });
        let Some(file) = linear else {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                ErrorCode::NoPreview,
                format!("capture `{id}` has no linear frame or HDR image to preview"),
            ));
        };
        let path = storage.file_path(&id, &file.name)?;
        let image = LinearImage::read_exr(&path).map_err(|e| ApiError::internal(e.to_string()))?;
        image
            .preview_png(image.auto_exposure_scale(EXPOSE_QUANTILE))
            .map_err(|e| ApiError::internal(e.to_string()))
    })
    .await
    .map_err(|e| ApiError::internal(format!("preview task: {e}")))??;
    Ok((
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "max-age=3600"),
        ],
        png,
    )
        .into_response())
}
