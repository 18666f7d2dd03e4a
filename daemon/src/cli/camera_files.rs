//! The camera files of the CLI: intrinsics (`--intrinsics`) and poses in OpenCV's convention
//! (x_cam = R·x_world + t, camera looking down +z, y down, metres).

use std::path::Path;

use anyhow::Context;
use lumitexel_core::camera::{Camera, Distortion, Intrinsics};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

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

/// A camera pose; `fx`.. are present in results and optional in `--start` files.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PoseFile {
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
}

impl IntrinsicsFile {
    pub fn read(path: &Path) -> anyhow::Result<Intrinsics> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read intrinsics {}", path.display()))?;
        let file: IntrinsicsFile = serde_json::from_str(&text)
            .with_context(|| format!("{}: not an intrinsics file", path.display()))?;
        Ok(file.into())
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
    pub fn read(path: &Path) -> anyhow::Result<Isometry3<f64>> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read pose {}", path.display()))?;
        let file: PoseFile = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a pose file (needs R and t)", path.display()))?;
        file.isometry()
            .with_context(|| format!("{}: field R", path.display()))
    }

    /// The rotation must be orthonormal to within 1e-6.
    pub fn isometry(&self) -> anyhow::Result<Isometry3<f64>> {
        let m = Matrix3::from_fn(|i, j| self.r[i][j]);
        let error = (m.transpose() * m - Matrix3::identity()).abs().max();
        anyhow::ensure!(
            error < 1e-6 && m.determinant() > 0.0,
            "R is not a rotation (RᵀR − I up to {error:.2e})"
        );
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
