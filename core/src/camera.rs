//! Pinhole camera with OpenCV's distortion model, rigid pose (x_cam = R·x_world + t, camera
//! looking down +z, y down), and the seed's object-centred parameterisation (section 5.3).

use nalgebra::{Isometry3, Point2, Point3, Vector3};

use crate::geometry::Ray;

/// OpenCV's distortion coefficients (k1, k2, p1, p2, k3).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

/// Image size, focal lengths and principal point in pixels, and lens distortion.
/// Pixel (i, j) has its centre at (i, j), as in OpenCV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub distortion: Distortion,
}

/// A camera: intrinsics plus the world-to-camera transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    /// x_cam = R·x_world + t.
    pub world_to_camera: Isometry3<f64>,
}

/// The seed's 7 parameters (section 5.3): rotation angles (φx, φy, φz) about the object's
/// centre of gravity, its position `t` in camera coordinates, and the horizontal field of view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectCentredPose {
    pub angles: Vector3<f64>,
    pub t: Vector3<f64>,
    pub fov_x: f64,
}

impl Intrinsics {
    /// Centred principal point, square pixels, horizontal field of view `fov_x` (radians).
    pub fn from_fov(width: u32, height: u32, fov_x: f64) -> Self {
        let _ = (width, height, fov_x);
        todo!()
    }

    pub fn fov_x(&self) -> f64 {
        todo!()
    }

    pub fn fov_y(&self) -> f64 {
        todo!()
    }

    /// Distort normalised image coordinates (x/z, y/z).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let _ = (x, y);
        todo!()
    }

    /// Invert `distort` (iteratively).
    pub fn undistort(&self, x: f64, y: f64) -> (f64, f64) {
        let _ = (x, y);
        todo!()
    }

    /// Pixel of a point in camera coordinates; None behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        let _ = p;
        todo!()
    }

    /// Unit direction in camera coordinates through pixel position (u, v).
    pub fn unproject(&self, pixel: &Point2<f64>) -> Vector3<f64> {
        let _ = pixel;
        todo!()
    }
}

impl Camera {
    /// Camera at `eye` looking at `target`, with `up` pointing up in the image (y is down).
    pub fn look_at(intrinsics: Intrinsics, eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Self {
        let _ = (intrinsics, eye, target, up);
        todo!()
    }

    /// Centre of projection in world coordinates.
    pub fn position(&self) -> Point3<f64> {
        todo!()
    }

    /// Pixel of a world point; None behind the camera.
    pub fn project(&self, world: &Point3<f64>) -> Option<Point2<f64>> {
        let _ = world;
        todo!()
    }

    /// World ray through pixel position (u, v), unit direction.
    pub fn ray(&self, pixel: &Point2<f64>) -> Ray {
        let _ = pixel;
        todo!()
    }
}

impl ObjectCentredPose {
    /// Rotation of the parameterisation: R = Rz(φz)·Ry(φy)·Rx(φx).
    pub fn rotation(&self) -> nalgebra::Rotation3<f64> {
        todo!()
    }

    /// The camera this pose gives for centre of gravity `g`, keeping the other intrinsics.
    pub fn to_camera(&self, g: &Point3<f64>, intrinsics: &Intrinsics) -> Camera {
        let _ = (g, intrinsics);
        todo!()
    }

    /// The parameters of `camera` for centre of gravity `g`.
    pub fn from_camera(camera: &Camera, g: &Point3<f64>) -> Self {
        let _ = (camera, g);
        todo!()
    }
}
