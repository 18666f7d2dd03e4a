//! Registration results as `lumitexel register` prints and `registration.json` stores them;
//! the intrinsics and pose files themselves are `lumitexel_core::camera_file`.

use lumitexel_core::camera_file::PoseFile;
use lumitexel_core::registration::{Registration, StartKind};
use lumitexel_protocol::{RegistrationResult, RegistrationStart};

/// The wire name of a registration's start.
pub fn start_of(start: StartKind) -> RegistrationStart {
    match start {
        StartKind::Automatic => RegistrationStart::Auto,
        StartKind::Commanded => RegistrationStart::Commanded,
    }
}

/// A registration as printed and stored: OpenCV's pose, the intrinsics used, how far to trust it.
pub fn registration_result(r: &Registration) -> RegistrationResult {
    let i = &r.camera.intrinsics;
    let pose = PoseFile::from_camera(&r.camera);
    RegistrationResult {
        r: pose.r,
        t: pose.t,
        fx: i.fx,
        fy: i.fy,
        cx: i.cx,
        cy: i.cy,
        fov_x_deg: i.fov_x().to_degrees(),
        residual: r.residual_px,
        confidence: r.confidence,
        start: start_of(r.start),
        seconds: r.seconds,
        evaluations: r.evaluations,
        warnings: r.warnings.clone(),
    }
}
