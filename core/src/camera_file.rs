//! Camera files: intrinsics (`lumitexel calibrate-lens` writes them; `register`, captures and
//! views manifests read them) and poses in OpenCV's convention (x_cam = R·x_object + t, camera
//! looking down +z, y down, metres), R given as rows or as a rotation vector `rvec`.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, Distortion, Intrinsics};

/// Why a camera file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CameraFileError {
    #[error("cannot read {what} {path}: {source}")]
    Read {
        what: &'static str,
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not {what}: {message}")]
    Parse {
        what: &'static str,
        path: String,
        message: String,
    },
    #[error("R is not a rotation (RᵀR − I up to {error:.2e})")]
    NotARotation { error: f64 },
}

/// Intrinsics as stored: image size, focal lengths and principal point in pixels, distortion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntrinsicsFile {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default)]
    pub distortion: DistortionFile,
}

/// OpenCV's (k1, k2, p1, p2, k3).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct DistortionFile {
    #[serde(default)]
    pub k1: f64,
    #[serde(default)]
    pub k2: f64,
    #[serde(default)]
    pub p1: f64,
    #[serde(default)]
    pub p2: f64,
    #[serde(default)]
    pub k3: f64,
}

/// A camera pose, written with `R` (rows) and `t` (metres); read with `R` or with `rvec`
/// (OpenCV's rotation vector: axis times angle in radians). Other keys (a registration
/// result's `fx`..) are ignored, so results serve as `--start` files.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "PoseFields")]
pub struct PoseFile {
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
}

/// A pose as it may appear in a file: exactly one of `R` and `rvec`.
#[derive(Deserialize)]
struct PoseFields {
    #[serde(rename = "R", default)]
    r: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    rvec: Option<[f64; 3]>,
    t: [f64; 3],
}

impl TryFrom<PoseFields> for PoseFile {
    type Error = String;

    fn try_from(f: PoseFields) -> Result<Self, String> {
        let r = match (f.r, f.rvec) {
            (Some(r), None) => r,
            (None, Some(v)) => {
                if !v.iter().all(|c| c.is_finite()) {
                    return Err(format!("rvec must be finite, got {v:?}"));
                }
                let m = Rotation3::new(Vector3::from(v)).into_inner();
                [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]])
            }
            (Some(_), Some(_)) => return Err("give R or rvec, not both".into()),
            (None, None) => return Err("missing the rotation: give R (rows) or rvec".into()),
        };
        Ok(PoseFile { r, t: f.t })
    }
}

/// Read and parse the JSON file at `path`; `what` names it in errors.
fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &'static str,
) -> Result<T, CameraFileError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| CameraFileError::Read {
        what,
        path: shown.clone(),
        source,
    })?;
    serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(&text)).map_err(|e| {
        CameraFileError::Parse {
            what,
            path: shown,
            message: match e.path().to_string().as_str() {
                "." => e.inner().to_string(),
                key => format!("`{key}`: {}", e.inner()),
            },
        }
    })
}

impl IntrinsicsFile {
    pub fn read(path: &Path) -> Result<Intrinsics, CameraFileError> {
        let file: IntrinsicsFile = read_json(path, "an intrinsics file")?;
        file.intrinsics().map_err(|message| CameraFileError::Parse {
            what: "an intrinsics file",
            path: path.display().to_string(),
            message,
        })
    }

    /// The intrinsics, if the numbers describe a camera: a positive image size and focal
    /// lengths, the principal point on the image, finite distortion; the message names the key
    /// at fault.
    pub fn intrinsics(&self) -> Result<Intrinsics, String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "width and height must be positive, got {}×{}",
                self.width, self.height
            ));
        }
        for (key, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(format!(
                    "{key} must be a positive focal length in pixels, got {value}"
                ));
            }
        }
        for (key, value, size) in [("cx", self.cx, self.width), ("cy", self.cy, self.height)] {
            if !(value.is_finite() && (-0.5..f64::from(size)).contains(&value)) {
                return Err(format!(
                    "{key} must lie on the image (0..{size} px), got {value}"
                ));
            }
        }
        let d = &self.distortion;
        for (key, value) in [
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
        ] {
            if !value.is_finite() {
                return Err(format!("distortion.{key} must be finite, got {value}"));
            }
        }
        Ok(self.clone().into())
    }
}

impl From<IntrinsicsFile> for Intrinsics {
    fn from(f: IntrinsicsFile) -> Self {
        let d = f.distortion;
        Intrinsics {
            width: f.width,
            height: f.height,
            fx: f.fx,
            fy: f.fy,
            cx: f.cx,
            cy: f.cy,
            distortion: Distortion {
                k1: d.k1,
                k2: d.k2,
                p1: d.p1,
                p2: d.p2,
                k3: d.k3,
            },
        }
    }
}

impl From<&Intrinsics> for IntrinsicsFile {
    fn from(i: &Intrinsics) -> Self {
        let d = i.distortion;
        IntrinsicsFile {
            width: i.width,
            height: i.height,
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
            distortion: DistortionFile {
                k1: d.k1,
                k2: d.k2,
                p1: d.p1,
                p2: d.p2,
                k3: d.k3,
            },
        }
    }
}

impl PoseFile {
    pub fn read(path: &Path) -> Result<Isometry3<f64>, CameraFileError> {
        let file: PoseFile = read_json(path, "a pose file (needs R or rvec, and t)")?;
        file.isometry().map_err(|e| CameraFileError::Parse {
            what: "a pose file",
            path: path.display().to_string(),
            message: format!("field R: {e}"),
        })
    }

    /// The rotation must be orthonormal to within 1e-6.
    pub fn isometry(&self) -> Result<Isometry3<f64>, CameraFileError> {
        let m = Matrix3::from_fn(|i, j| self.r[i][j]);
        let error = (m.transpose() * m - Matrix3::identity()).abs().max();
        if !(error < 1e-6 && m.determinant() > 0.0) {
            return Err(CameraFileError::NotARotation { error });
        }
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        Ok(Isometry3::from_parts(
            Translation3::from(Vector3::from(self.t)),
            rotation,
        ))
    }

    pub fn from_camera(camera: &Camera) -> Self {
        let m = camera
            .world_to_camera
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let t = camera.world_to_camera.translation.vector;
        PoseFile {
            r: [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]),
            t: [t.x, t.y, t.z],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(json: &str) -> Result<PoseFile, String> {
        serde_json::from_str(json).map_err(|e| e.to_string())
    }

    #[test]
    fn rvec_and_rows_give_the_same_pose() {
        // A quarter turn about z: x → y.
        let angle = std::f64::consts::FRAC_PI_2;
        let rows = parse(r#"{"R": [[0,-1,0],[1,0,0],[0,0,1]], "t": [0.1, 0.2, 1.5]}"#).unwrap();
        let rvec = parse(&format!(
            r#"{{"rvec": [0, 0, {angle}], "t": [0.1, 0.2, 1.5]}}"#
        ))
        .unwrap();
        let (a, b) = (rows.isometry().unwrap(), rvec.isometry().unwrap());
        assert!((a.to_homogeneous() - b.to_homogeneous()).abs().max() < 1e-12);
        let x = a * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((x - nalgebra::Point3::new(0.1, 1.2, 1.5)).norm() < 1e-12);
    }

    #[test]
    fn a_pose_needs_exactly_one_rotation() {
        let both = parse(r#"{"R": [[1,0,0],[0,1,0],[0,0,1]], "rvec": [0,0,0], "t": [0,0,1]}"#);
        assert!(both.unwrap_err().contains("not both"));
        let none = parse(r#"{"t": [0,0,1]}"#);
        assert!(none.unwrap_err().contains("give R (rows) or rvec"));
    }
}
