//! `/api/v1/captures`: start a capture as a job, follow and cancel it, list and read records,
//! list and remove incomplete folders, download stored files (HTTP Range, a SHA-256 header).

use axum::Json;
use axum::body::Body;
use std::sync::Arc;

use axum::extract::{Path, Query, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use lumitexel_protocol::{CaptureJob, CaptureRecord, CaptureRequest, ErrorBody, IncompleteCapture};
use serde::Deserialize;
use tower::ServiceExt;
use tower_http::services::ServeFile;

use super::lease::Leaseholder;
use super::{ApiError, AppJson, AppState, range};
use crate::capture;
use crate::jobs::{EndGuard, Job};
use lumitexel_protocol::ErrorCode;

/// `?wait=true` on `POST /api/v1/captures`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateOptions {
    #[serde(default)]
    pub wait: bool,
}

/// Start a capture: the request is checked, the rig claimed and the folder made before the
/// answer; then the frames are taken in a job of their own (it runs to its end even when the
/// client goes away). 202 with the job and a `Location` to poll; with `?wait=true`, 201 with
/// the record once it is complete (or the error it ended with).
#[utoipa::path(post, path = "/api/v1/captures", tag = "captures",
    request_body = CaptureRequest,
    params(("wait" = Option<bool>, Query, description = "Answer only when the capture has ended (default false)")),
    responses((status = 202, description = "Started; poll `Location`", body = CaptureJob,
            headers(("location" = String, description = "`/api/v1/captures/{id}`"))),
        (status = 201, description = "With `wait`: stored; the record lists every file", body = CaptureRecord),
        (status = 400, description = "Malformed body or query", body = ErrorBody),
        (status = 404, description = "No such camera", body = ErrorBody),
        (status = 409, description = "Not a camera (`wrong_kind`), the rig busy (`busy`), the e-stop latched (`estopped`); with `wait`, ended by an e-stop or cancel (`aborted`) or the rig moved (`rig_changed`)", body = ErrorBody),
        (status = 422, description = "Settings outside the camera's range", body = ErrorBody),
        (status = 502, description = "With `wait`: the camera failed or frames came out wrong", body = ErrorBody),
        (status = 503, description = "The camera is disconnected", body = ErrorBody),
        (status = 504, description = "The camera did not answer", body = ErrorBody)))]
pub async fn create(
    State(state): State<AppState>,
    Query(options): Query<CreateOptions>,
    Leaseholder(lease): Leaseholder,
    AppJson(request): AppJson<CaptureRequest>,
) -> Result<Response, ApiError> {
    state.rig.check_control(lease.as_deref())?;
    let library = state.storage.darks_folder(&request.camera);
    let started =
        capture::begin(state.rig.clone(), state.storage.clone(), request, library).await?;
    let job = Arc::new(Job::new(&started));
    state.jobs.insert(job.clone());
    let task = tokio::spawn({
        let job = job.clone();
        async move {
            let _ended = EndGuard(job.clone());
            match started.finish(job.control().clone()).await {
                Ok(record) => {
                    job.complete(record.clone());
                    Ok(record)
                }
                Err(e) => {
                    let aborted = matches!(e, capture::CaptureError::Aborted { .. });
                    let error = ApiError::from(e);
                    job.fail(aborted, error.detail.clone());
                    Err(error)
                }
            }
        }
    });
    if options.wait {
        let record = task
            .await
            .map_err(|e| ApiError::internal(format!("capture task: {e}")))??;
        return Ok((StatusCode::CREATED, Json(record)).into_response());
    }
    let view = job.view();
    let location = format!("/api/v1/captures/{}", view.id);
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(view),
    )
        .into_response())
}

/// Stop a running capture before its next frame; it ends `aborted`, its frames kept.
#[utoipa::path(post, path = "/api/v1/captures/{id}/cancel", tag = "captures",
    params(("id" = String, Path, description = "Capture id")),
    responses((status = 202, description = "Asked to stop; poll the capture", body = CaptureJob),
        (status = 404, body = ErrorBody),
        (status = 409, description = "Not running (`not_running`)", body = ErrorBody)))]
pub async fn cancel(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<(StatusCode, Json<CaptureJob>), ApiError> {
    let job = state.jobs.get(&id).ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            ErrorCode::NotFound,
            format!("no capture `{id}` is running in this daemon"),
        )
    })?;
    if !job.is_running() {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            ErrorCode::NotRunning,
            format!("capture `{id}` has ended"),
        ));
    }
    job.control().cancel();
    Ok((StatusCode::ACCEPTED, Json(job.view())))
}

/// Every complete capture, oldest first.
#[utoipa::path(get, path = "/api/v1/captures", tag = "captures",
    responses((status = 200, body = Vec<CaptureRecord>)))]
pub async fn list(State(state): State<AppState>) -> Result<Json<Vec<CaptureRecord>>, ApiError> {
    let storage = state.storage.clone();
    let records = tokio::task::spawn_blocking(move || storage.list())
        .await
        .map_err(|e| ApiError::internal(format!("listing task: {e}")))??;
    Ok(Json(records))
}

/// Every capture folder without a complete record, oldest first: being taken now, aborted by
/// an e-stop, failed, interrupted by a daemon that stopped, or damaged (a copied folder, a
/// missing or unreadable record), with the files in it.
#[utoipa::path(get, path = "/api/v1/captures/incomplete", tag = "captures",
    responses((status = 200, body = Vec<IncompleteCapture>)))]
pub async fn incomplete(
    State(state): State<AppState>,
) -> Result<Json<Vec<IncompleteCapture>>, ApiError> {
    let storage = state.storage.clone();
    let found = tokio::task::spawn_blocking(move || storage.incomplete())
        .await
        .map_err(|e| ApiError::internal(format!("listing task: {e}")))??;
    Ok(Json(found))
}

/// Delete an incomplete capture folder and everything in it; complete captures and one being
/// taken are refused.
#[utoipa::path(delete, path = "/api/v1/captures/{id}", tag = "captures",
    params(("id" = String, Path, description = "Capture id")),
    responses((status = 204, description = "Removed"),
        (status = 400, description = "Not a capture id", body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 409, description = "Complete (`complete`) or being taken (`busy`)", body = ErrorBody)))]
pub async fn remove(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    let storage = state.storage.clone();
    tokio::task::spawn_blocking(move || storage.remove_incomplete(&id))
        .await
        .map_err(|e| ApiError::internal(format!("removal task: {e}")))??;
    Ok(StatusCode::NO_CONTENT)
}

/// Where a capture stands: a job's progress while it runs, then its record (`complete`) or
/// why it ended without one; folders of earlier runs show `complete` or their incomplete state.
#[utoipa::path(get, path = "/api/v1/captures/{id}", tag = "captures",
    params(("id" = String, Path, description = "Capture id")),
    responses((status = 200, body = CaptureJob),
        (status = 400, description = "Not a capture id", body = ErrorBody),
        (status = 404, body = ErrorBody)))]
pub async fn get_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<CaptureJob>, ApiError> {
    if let Some(job) = state.jobs.get(&id) {
        return Ok(Json(job.view()));
    }
    let storage = state.storage.clone();
    let view = tokio::task::spawn_blocking(move || storage.capture_state(&id))
        .await
        .map_err(|e| ApiError::internal(format!("record task: {e}")))??;
    Ok(Json(view))
}

/// A file of a capture (only those its record lists, and `capture.json`); supports `Range`.
#[utoipa::path(get, path = "/api/v1/captures/{id}/files/{name}", tag = "captures",
    params(("id" = String, Path, description = "Capture id"), ("name" = String, Path, description = "File name")),
    responses((status = 200, description = "The file (PNG frames as `image/png`, everything else as bytes); `x-checksum-sha256` carries its SHA-256",
            content((Vec<u8> = "application/octet-stream"), (Vec<u8> = "image/png"))),
        (status = 206, description = "The requested byte range",
            content((Vec<u8> = "application/octet-stream"), (Vec<u8> = "image/png"))),
        (status = 400, description = "Not a file name", body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 416, description = "Range outside the file")))]
pub async fn file(
    State(state): State<AppState>,
    Path((id, name)): Path<(String, String)>,
    mut request: Request,
) -> Result<Response, ApiError> {
    let storage = state.storage.clone();
    let (path, sha256, len) = tokio::task::spawn_blocking(move || {
        let (path, sha256) = storage.file(&id, &name)?;
        let len = std::fs::metadata(&path)
            .map_err(crate::storage::io(&path))?
            .len();
        Ok::<_, crate::storage::StorageError>((path, sha256, len))
    })
    .await
    .map_err(|e| ApiError::internal(format!("file task: {e}")))??;
    range::normalise(request.headers_mut(), len);
    let served = ServeFile::new(&path)
        .oneshot(request)
        .await
        .map_err(|e| ApiError::internal(e.to_string()))?;
    let mut response = served.map(Body::new).into_response();
    if response.headers().contains_key(header::CONTENT_TYPE) {
        let png = path.extension().is_some_and(|e| e == "png");
        let content_type = if png {
            "image/png"
        } else {
            "application/octet-stream"
        };
        response
            .headers_mut()
            .insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    }
    if let Some(value) = sha256.and_then(|s| HeaderValue::from_str(&s).ok()) {
        response.headers_mut().insert("x-checksum-sha256", value);
    }
    Ok(response)
}

#[cfg(test)]
mod tests {
    use axum::body::Body;
    use axum::http::{Request, StatusCode};
    use lumitexel_core::linear_image::LinearImage;
    use lumitexel_protocol::{CaptureRecord, Event};

    use crate::api::test_support::*;
    use crate::fake;
    use crate::storage::sha256_hex;

    async fn capture(state: &crate::api::AppState, body: &str) -> CaptureRecord {
        let (status, record) = post(state, "/api/v1/captures?wait=true", body).await;
        assert_eq!(status, StatusCode::CREATED, "{record}");
        serde_json::from_value(record).unwrap()
    }

    #[tokio::test]
    async fn a_capture_stores_every_file_with_matching_checksums() {
        let (state, _world, dir) = fake::state(None);
        let mut events = state.events.subscribe();
        let record = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.01, 0.1], "darks": 1, "iso": 200}"#,
        )
        .await;
        assert_eq!(record.frames.len(), 4);
        let folder = dir.path().join("captures").join(&record.id);
        let on_disk: serde_json::Value =
            serde_json::from_slice(&std::fs::read(folder.join("capture.json")).unwrap()).unwrap();
        assert_eq!(
            on_disk,
            serde_json::to_value(&record).unwrap(),
            "capture.json is the record returned"
        );
        let names: Vec<&str> = crate::storage::stored_files(&record)
            .map(|f| f.name.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "frame_000.png",
                "frame_000.exr",
                "truth_000.exr",
                "frame_001.png",
                "frame_001.exr",
                "truth_001.exr",
                "dark_002.png",
                "dark_002.exr",
                "dark_003.png",
                "dark_003.exr"
            ]
        );
        for file in crate::storage::stored_files(&record) {
            let bytes = std::fs::read(folder.join(&file.name)).unwrap();
            assert_eq!(sha256_hex(&bytes), file.sha256, "{}", file.name);
            assert_eq!(bytes.len() as u64, file.bytes);
        }
        let frame = &record.frames[1];
        assert_eq!((frame.settings.exposure_s, frame.settings.iso), (0.1, 200));
        assert!(record.frames[3].settings.lens_capped);
        assert_eq!(
            record.request.format,
            Some(lumitexel_protocol::PixelFormat::RawLinear)
        );
        let rig: Vec<&str> = record.rig.iter().map(|s| s.device.as_str()).collect();
        assert_eq!(rig, ["arm", "lamp", "turntable"]);
        // The PNG holds the values the sensor delivered: black + gain · L · t · ISO/100.
        let png = image::open(folder.join("frame_001.png"))
            .unwrap()
            .into_rgb16();
        let expected = fake::BLACK + fake::GAIN * fake::radiance(3, 2, 1) * 0.1 * 2.0;
        assert_eq!(f64::from(png.get_pixel(3, 2)[1]), expected.round());
        let exr = LinearImage::read_exr(&folder.join("frame_001.exr")).unwrap();
        let normalised = (expected.round() - fake::BLACK) / (fake::WHITE - fake::BLACK);
        assert!((f64::from(exr.get(3, 2)[1]) - normalised).abs() < 1e-6);
        let events: Vec<Event> = std::iter::from_fn(|| events.try_recv().ok()).collect();
        assert!(events.contains(&Event::CaptureStarted {
            capture: record.id.clone(),
            camera: "camera".into(),
            frames: 4
        }));
        assert!(events.contains(&Event::FrameStored {
            capture: record.id.clone(),
            index: 3,
            of: 4
        }));
        assert_eq!(
            events.last(),
            Some(&Event::CaptureDone {
                capture: record.id.clone()
            })
        );
        let (_, listed) = get(&state, "/api/v1/captures").await;
        assert_eq!(listed[0]["id"], record.id.as_str());
        let (status, one) = get(&state, &format!("/api/v1/captures/{}", record.id)).await;
        assert_eq!(
            (status, &one["state"]),
            (StatusCode::OK, &"complete".into())
        );
        assert_eq!(one["record"], on_disk);
    }

    #[tokio::test]
    async fn hdr_captures_store_the_merged_radiance_beside_the_truth() {
        let (state, _world, dir) = fake::state(None);
        let record = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.01, 0.1, 1.0], "hdr": true}"#,
        )
        .await;
        let folder = dir.path().join("captures").join(&record.id);
        assert_eq!(record.hdr.as_ref().unwrap().name, "hdr.exr");
        assert_eq!(record.truth.as_ref().unwrap().name, "truth.exr");
        let hdr = LinearImage::read_exr(&folder.join("hdr.exr")).unwrap();
        let truth = LinearImage::read_exr(&folder.join("truth.exr")).unwrap();
        for (h, t) in hdr.pixels.iter().zip(&truth.pixels) {
            for c in 0..3 {
                let (h, t) = (f64::from(h[c]) / fake::GAIN, f64::from(t[c]));
                assert!((h - t).abs() <= 0.01 * t, "hdr {h} vs truth {t}");
            }
        }
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.1], "hdr": true, "format": "rgb8"}"#,
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(error_of(&body).1.as_deref(), Some("hdr"));
        assert!(
            body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("needs at least 3 different exposures")
        );
    }

    #[tokio::test]
    async fn bad_requests_name_the_field_and_capture_nothing() {
        let (state, world, dir) = fake::state(None);
        let cases = [
            (
                r#"{"camera": "camera", "exposures_s": [0.1, -0.5]}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                "exposures_s[1]",
            ),
            (
                r#"{"camera": "camera", "exposures_s": [40]}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                "exposures_s[0]",
            ),
            (
                r#"{"camera": "camera", "exposures_s": []}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                "exposures_s",
            ),
            (
                r#"{"camera": "camera", "exposures_s": [0.1], "iso": 300}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                "iso",
            ),
            (
                r#"{"camera": "camera", "exposures_s": [0.1], "iso": 0}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                "iso",
            ),
            (
                r#"{"camera": "camera", "exposures_s": [0.1], "darks": 99}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                "darks",
            ),
            (
                r#"{"camera": "lens", "exposures_s": [0.1]}"#,
                StatusCode::NOT_FOUND,
                "camera",
            ),
            (
                r#"{"camera": "arm", "exposures_s": [0.1]}"#,
                StatusCode::CONFLICT,
                "camera",
            ),
            (
                r#"{"camera": "camera", "exposures_s": "0.1"}"#,
                StatusCode::BAD_REQUEST,
                "exposures_s",
            ),
            (
                r#"{"camera": "camera", "exposure": [0.1]}"#,
                StatusCode::BAD_REQUEST,
                "exposure",
            ),
        ];
        for (body, status, field) in cases {
            let (got, answer) = post(&state, "/api/v1/captures?wait=true", body).await;
            assert_eq!(got, status, "{body}: {answer}");
            assert_eq!(error_of(&answer).1.as_deref(), Some(field), "{body}");
        }
        let (_, answer) = post(&state, "/api/v1/captures?wait=true", cases[1].0).await;
        assert_eq!(
            answer["error"]["message"],
            "exposures_s[0]: exposure 40 s exceeds camera `camera` maximum 30 s"
        );
        assert_eq!(world.knobs().frames_taken, 0);
        assert_eq!(
            std::fs::read_dir(dir.path().join("captures"))
                .unwrap()
                .count(),
            0
        );
    }

    #[tokio::test]
    async fn a_setting_that_did_not_take_is_retaken_once_then_reported() {
        let (state, world, _dir) = fake::state(None);
        capture(&state, r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
        world.knobs().stale_frames = 1;
        let record = capture(&state, r#"{"camera": "camera", "exposures_s": [0.1]}"#).await;
        assert_eq!(record.frames[0].settings.exposure_s, 0.1);
        assert_eq!(
            world.knobs().frames_taken,
            3,
            "one frame, one stale frame retaken, one good"
        );
        world.knobs().wrong_read_back = 2;
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.1]}"#,
        )
        .await;
        assert_eq!(status, StatusCode::BAD_GATEWAY);
        assert_eq!(error_of(&body).0, "verify_failed");
        assert!(
            body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("read back as 0.2 s, asked for 0.1 s")
        );
        assert_eq!(
            world.knobs().frames_taken,
            3,
            "a setting not read back as asked takes no frame"
        );
    }

    #[tokio::test]
    async fn a_stalled_camera_times_out_and_is_marked_faulted() {
        let (state, world, _dir) = fake::state(None);
        world.stall("camera");
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.01]}"#,
        )
        .await;
        world.release("camera");
        assert_eq!(status, StatusCode::GATEWAY_TIMEOUT, "{body}");
        assert_eq!(
            error_of(&body).0,
            "timeout",
            "the device's kind survives the retake"
        );
        assert!(
            body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("no answer to `configure`"),
            "{body}"
        );
        let (_, devices) = get(&state, "/api/v1/devices").await;
        assert_eq!(devices[1]["state"], "faulted");
        capture(&state, r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
        let (_, devices) = get(&state, "/api/v1/devices").await;
        assert_eq!(devices[1]["state"], "idle");
    }

    #[tokio::test]
    async fn files_are_served_with_ranges_and_checksums_and_nothing_else() {
        let (state, _world, dir) = fake::state(None);
        let record = capture(&state, r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
        let png = &record.frames[0].image;
        let bytes =
            std::fs::read(dir.path().join("captures").join(&record.id).join(&png.name)).unwrap();
        let request = Request::get(&png.url)
            .header("range", "bytes=8-23")
            .body(Body::empty())
            .unwrap();
        let (status, headers, body) = send(&state, request).await;
        assert_eq!(status, StatusCode::PARTIAL_CONTENT);
        assert_eq!(body, bytes[8..24]);
        assert_eq!(
            headers["content-range"],
            format!("bytes 8-23/{}", bytes.len()).as_str()
        );
        assert_eq!(headers["x-checksum-sha256"], png.sha256.as_str());
        let (status, _, whole) =
            send(&state, Request::get(&png.url).body(Body::empty()).unwrap()).await;
        assert_eq!((status, whole), (StatusCode::OK, bytes));
        let base = format!("/api/v1/captures/{}/files/", record.id);
        for (name, expected) in [
            ("..%2F..%2Fsecret", StatusCode::BAD_REQUEST),
            ("%2Eetc", StatusCode::BAD_REQUEST),
            ("other.png", StatusCode::NOT_FOUND),
        ] {
            let (status, body) = get(&state, &format!("{base}{name}")).await;
            assert_eq!(status, expected, "{name}");
            error_of(&body);
        }
        let (status, _) = get(&state, &format!("{base}capture.json")).await;
        assert_eq!(status, StatusCode::OK);
    }

    /// GET `uri` with `range`, answering status, `content-range` and body.
    async fn ranged(
        state: &crate::api::AppState,
        uri: &str,
        range: &str,
    ) -> (StatusCode, Option<String>, Vec<u8>) {
        let request = Request::get(uri).header("range", range).body(Body::empty());
        let (status, headers, body) = send(state, request.unwrap()).await;
        let content_range = headers
            .get("content-range")
            .map(|v| v.to_str().unwrap().to_string());
        (status, content_range, body)
    }

    #[tokio::test]
    async fn ranges_follow_rfc_9110_and_odd_headers_get_the_whole_file() {
        let (state, _world, dir) = fake::state(None);
        let record = capture(&state, r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
        let png = &record.frames[0].image;
        let bytes =
            std::fs::read(dir.path().join("captures").join(&record.id).join(&png.name)).unwrap();
        let n = bytes.len();
        let (status, range, body) = ranged(&state, &png.url, "bytes=-99999999999").await;
        assert_eq!(status, StatusCode::PARTIAL_CONTENT);
        assert_eq!(range.unwrap(), format!("bytes 0-{}/{n}", n - 1));
        assert_eq!(body, bytes);
        let (status, _, body) = ranged(&state, &png.url, "Bytes=-10").await;
        assert_eq!(
            (status, body.as_slice()),
            (StatusCode::PARTIAL_CONTENT, &bytes[n - 10..])
        );
        for ignored in ["items=0-5", "garbage", "bytes=0-1,5-6", "bytes=9-2"] {
            let (status, range, body) = ranged(&state, &png.url, ignored).await;
            assert_eq!((status, range), (StatusCode::OK, None), "{ignored}");
            assert_eq!(body, bytes, "{ignored}");
        }
        let (status, _, _) = ranged(&state, &png.url, &format!("bytes={}-", n + 5)).await;
        assert_eq!(status, StatusCode::RANGE_NOT_SATISFIABLE);
    }

    #[tokio::test]
    async fn a_planted_symlink_is_not_followed() {
        let (state, _world, dir) = fake::state(None);
        let record = capture(&state, r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
        let secret = dir.path().join("secret.txt");
        std::fs::write(&secret, "outside the capture").unwrap();
        let png = &record.frames[0].image;
        let target = dir.path().join("captures").join(&record.id).join(&png.name);
        std::fs::remove_file(&target).unwrap();
        std::os::unix::fs::symlink(&secret, &target).unwrap();
        let (status, body) = get(&state, &png.url).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
        // A symlinked capture folder is no capture either.
        let folder = dir.path().join("captures").join(&record.id);
        let elsewhere = dir.path().join("elsewhere");
        std::fs::rename(&folder, &elsewhere).unwrap();
        std::os::unix::fs::symlink(&elsewhere, &folder).unwrap();
        let record_url = format!("/api/v1/captures/{}/files/capture.json", record.id);
        let (status, _) = get(&state, &record_url).await;
        assert_eq!(status, StatusCode::NOT_FOUND);
    }

    #[tokio::test]
    async fn a_cameras_original_file_is_downloadable_with_its_checksum() {
        let (state, world, _dir) = fake::state(None);
        world.knobs().original_files = true;
        let record = capture(&state, r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
        let original = record.frames[0]
            .original
            .as_ref()
            .expect("an original file");
        assert_eq!(original.name, "frame_000.nef");
        let request = Request::get(&original.url).body(Body::empty()).unwrap();
        let (status, headers, body) = send(&state, request).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(sha256_hex(&body), original.sha256);
        assert_eq!(headers["x-checksum-sha256"], original.sha256.as_str());
    }
}
