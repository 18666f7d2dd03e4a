//! Pinhole camera with OpenCV's distortion model, rigid pose (x_cam = R·x_world + t, camera
//! looking down +z, y down), and the seed's object-centred parameterisation (section 5.3).

use nalgebra::{
    Isometry3, Matrix2, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector2,
    Vector3,
};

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

/// Focal length in pixels that spans `size_px` pixels with field of view `fov` (radians).
pub fn focal_from_fov(size_px: f64, fov: f64) -> f64 {
    0.5 * size_px / (0.5 * fov).tan()
}

/// Field of view (radians) that `size_px` pixels span at focal length `focal_px`.
pub fn fov_from_focal(size_px: f64, focal_px: f64) -> f64 {
    2.0 * (0.5 * size_px / focal_px).atan()
}

/// Newton steps `undistort` takes at most; it stops earlier once converged.
const UNDISTORT_ITERATIONS: usize = 50;

impl Distortion {
    /// Whether every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        *self == Distortion::default()
    }

    /// Distorted coordinates and their Jacobian by (x, y).
    pub(crate) fn apply_with_jacobian(&self, x: f64, y: f64) -> (Vector2<f64>, Matrix2<f64>) {
        let Distortion { k1, k2, p1, p2, k3 } = *self;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let d_radial_d_r2 = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let dxd_dx = radial + 2.0 * x * x * d_radial_d_r2 + 2.0 * p1 * y + 6.0 * p2 * x;
        let dxd_dy = 2.0 * x * y * d_radial_d_r2 + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dx = 2.0 * x * y * d_radial_d_r2 + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dy = radial + 2.0 * y * y * d_radial_d_r2 + 6.0 * p1 * y + 2.0 * p2 * x;
        (
            Vector2::new(xd, yd),
            Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy),
        )
    }
}

impl Intrinsics {
    /// Centred principal point, square pixels, horizontal field of view `fov_x` (radians).
    pub fn from_fov(width: u32, height: u32, fov_x: f64) -> Self {
        let f = focal_from_fov(f64::from(width), fov_x);
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: 0.5 * (f64::from(width) - 1.0),
            cy: 0.5 * (f64::from(height) - 1.0),
            distortion: Distortion::default(),
        }
    }

    /// Horizontal field of view (radians) of the undistorted pinhole.
    pub fn fov_x(&self) -> f64 {
        fov_from_focal(f64::from(self.width), self.fx)
    }

    /// Vertical field of view (radians) of the undistorted pinhole.
    pub fn fov_y(&self) -> f64 {
        fov_from_focal(f64::from(self.height), self.fy)
    }

    /// The same camera with horizontal field of view `fov_x`, keeping the aspect of fx and fy.
    pub fn with_fov_x(&self, fov_x: f64) -> Self {
        let fx = focal_from_fov(f64::from(self.width), fov_x);
        Self {
            fx,
            fy: self.fy * fx / self.fx,
            ..*self
        }
    }

    /// Distort normalised image coordinates (x/z, y/z).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let (d, _) = self.distortion.apply_with_jacobian(x, y);
        (d.x, d.y)
    }

    /// Invert `distort` (iteratively).
    pub fn undistort(&self, x: f64, y: f64) -> (f64, f64) {
        if self.distortion.is_zero() {
            return (x, y);
        }
        let target = Vector2::new(x, y);
        let mut p = target;
        for _ in 0..UNDISTORT_ITERATIONS {
            let (d, jacobian) = self.distortion.apply_with_jacobian(p.x, p.y);
            let residual = d - target;
            if residual.norm() < 1e-15 {
                break;
            }
            let step = match jacobian.try_inverse() {
                Some(inverse) => inverse * residual,
                None => residual,
            };
            p -= step;
        }
        (p.x, p.y)
    }

    /// Pixel of a point in camera coordinates; None behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some(Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Unit direction in camera coordinates through pixel position (u, v).
    pub fn unproject(&self, pixel: &Point2<f64>) -> Vector3<f64> {
        let (x, y) = self.undistort((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        Vector3::new(x, y, 1.0).normalize()
    }
}

impl Camera {
    /// Camera at `eye` looking at `target`, with `up` pointing up in the image (y is down).
    /// When `up` is parallel to the viewing direction, a perpendicular one is chosen.
    pub fn look_at(
        intrinsics: Intrinsics,
        eye: &Point3<f64>,
        target: &Point3<f64>,
        up: &Vector3<f64>,
    ) -> Self {
        let forward = (target - eye)
            .try_normalize(1e-300)
            .unwrap_or_else(Vector3::z);
        let right = forward
            .cross(up)
            .try_normalize(1e-12)
            .or_else(|| forward.cross(&Vector3::z()).try_normalize(1e-12))
            .unwrap_or_else(|| forward.cross(&Vector3::x()).normalize());
        let down = forward.cross(&right);
        let matrix =
            Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        let rotation =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(matrix));
        let translation = -(rotation * eye.coords);
        Self {
            intrinsics,
            world_to_camera: Isometry3::from_parts(Translation3::from(translation), rotation),
        }
    }

    /// Centre of projection in world coordinates.
    pub fn position(&self) -> Point3<f64> {
        self.world_to_camera
            .inverse_transform_point(&Point3::origin())
    }

    /// Pixel of a world point; None behind the camera.
    pub fn project(&self, world: &Point3<f64>) -> Option<Point2<f64>> {
        self.intrinsics.project(&(self.world_to_camera * world))
    }

    /// World ray through pixel position (u, v), unit direction.
    pub fn ray(&self, pixel: &Point2<f64>) -> Ray {
        let direction = self
            .world_to_camera
            .inverse_transform_vector(&self.intrinsics.unproject(pixel));
        Ray {
            origin: self.position(),
            direction,
        }
    }
}

impl ObjectCentredPose {
    /// Rotation of the parameterisation: R = Rz(φz)·Ry(φy)·Rx(φx).
    pub fn rotation(&self) -> nalgebra::Rotation3<f64> {
        Rotation3::from_euler_angles(self.angles.x, self.angles.y, self.angles.z)
    }

    /// The camera this pose gives for centre of gravity `g`, keeping the other intrinsics.
    pub fn to_camera(&self, g: &Point3<f64>, intrinsics: &Intrinsics) -> Camera {
        let rotation = self.rotation();
        let translation = self.t - rotation * g.coords;
        Camera {
            intrinsics: intrinsics.with_fov_x(self.fov_x),
            world_to_camera: Isometry3::from_parts(
                Translation3::from(translation),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
        }
    }

    /// The parameters of `camera` for centre of gravity `g`.
    pub fn from_camera(camera: &Camera, g: &Point3<f64>) -> Self {
        let (x, y, z) = camera.world_to_camera.rotation.euler_angles();
        Self {
            angles: Vector3::new(x, y, z),
            t: (camera.world_to_camera * g).coords,
            fov_x: camera.intrinsics.fov_x(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distorted_intrinsics() -> Intrinsics {
        Intrinsics {
            distortion: Distortion {
                k1: -0.12,
                k2: 0.05,
                p1: 0.001,
                p2: -0.0015,
                k3: -0.01,
            },
            ..Intrinsics::from_fov(1200, 800, 50f64.to_radians())
        }
    }

    #[test]
    fn from_fov_centres_the_principal_point() {
        let k = Intrinsics::from_fov(640, 480, 60f64.to_radians());
        assert_eq!((k.cx, k.cy), (319.5, 239.5));
        assert!((k.fx - 320.0 / 30f64.to_radians().tan()).abs() < 1e-9);
        assert_eq!(k.fx, k.fy);
    }

    #[test]
    fn fov_and_focal_round_trip() {
        for (size, fov_deg) in [(640.0, 10.0), (1200.0, 50.0), (3000.0, 120.0)] {
            let fov = f64::to_radians(fov_deg);
            let f = focal_from_fov(size, fov);
            assert!((fov_from_focal(size, f) - fov).abs() < 1e-12);
        }
        let k = Intrinsics::from_fov(1200, 800, 50f64.to_radians());
        assert!((k.fov_x() - 50f64.to_radians()).abs() < 1e-12);
        // tan(fov_y/2) / tan(fov_x/2) = height / width for square pixels.
        assert!(((k.fov_y() / 2.0).tan() / (k.fov_x() / 2.0).tan() - 800.0 / 1200.0).abs() < 1e-12);
        let narrower = k.with_fov_x(30f64.to_radians());
        assert!((narrower.fov_x() - 30f64.to_radians()).abs() < 1e-12);
        assert_eq!(narrower.fx, narrower.fy);
    }

    #[test]
    fn distortion_matches_opencv_formula() {
        let k = distorted_intrinsics();
        let (x, y) = (0.3, -0.2);
        let r2: f64 = 0.13;
        let d = k.distortion;
        let radial = 1.0 + d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y;
        let (gx, gy) = k.distort(x, y);
        assert!((gx - xd).abs() < 1e-15 && (gy - yd).abs() < 1e-15);
    }

    #[test]
    fn undistort_inverts_distort() {
        let k = distorted_intrinsics();
        for i in 0..21 {
            for j in 0..21 {
                let x = -0.5 + 0.05 * f64::from(i);
                let y = -0.35 + 0.035 * f64::from(j);
                let (xd, yd) = k.distort(x, y);
                let (ux, uy) = k.undistort(xd, yd);
                assert!(
                    (ux - x).abs() < 1e-12 && (uy - y).abs() < 1e-12,
                    "({x}, {y}) -> ({ux}, {uy})"
                );
            }
        }
    }

    #[test]
    fn project_inverts_unproject_with_distortion() {
        let k = distorted_intrinsics();
        for i in 0..13 {
            for j in 0..9 {
                let pixel = Point2::new(f64::from(i) * 99.9, f64::from(j) * 99.8);
                let direction = k.unproject(&pixel);
                assert!((direction.norm() - 1.0).abs() < 1e-12);
                let back = k.project(&Point3::from(direction * 2.5)).expect("in front");
                assert!((back - pixel).norm() < 1e-8, "{pixel} -> {back}");
            }
        }
        assert_eq!(k.project(&Point3::new(0.1, 0.0, -1.0)), None);
    }

    #[test]
    fn look_at_puts_target_at_principal_point_and_up_upwards() {
        let k = Intrinsics::from_fov(800, 600, 40f64.to_radians());
        let eye = Point3::new(0.9, -0.4, 0.5);
        let target = Point3::new(0.0, 0.0, 0.1);
        let camera = Camera::look_at(k, &eye, &target, &Vector3::z());
        let centre = camera.project(&target).expect("target in front");
        assert!((centre - Point2::new(k.cx, k.cy)).norm() < 1e-9);
        let above = camera
            .project(&(target + Vector3::new(0.0, 0.0, 0.05)))
            .expect("in front");
        assert!(
            above.y < centre.y - 10.0,
            "point above the target must be higher in the image"
        );
        assert!((camera.position() - eye).norm() < 1e-12);
        let ray = camera.ray(&centre);
        assert!((ray.origin - eye).norm() < 1e-12);
        assert!((ray.direction - (target - eye).normalize()).norm() < 1e-9);
        // Right of the viewer (looking from eye to target) is +u.
        let right = (target - eye).cross(&Vector3::z()).normalize();
        let to_right = camera.project(&(target + 0.05 * right)).expect("in front");
        assert!(to_right.x > centre.x + 10.0);
    }

    #[test]
    fn look_at_straight_down_is_valid() {
        let k = Intrinsics::from_fov(400, 400, 40f64.to_radians());
        let camera = Camera::look_at(
            k,
            &Point3::new(0.0, 0.0, 1.0),
            &Point3::origin(),
            &Vector3::z(),
        );
        let centre = camera.project(&Point3::origin()).expect("in front");
        assert!((centre - Point2::new(k.cx, k.cy)).norm() < 1e-9);
    }

    #[test]
    fn camera_ray_hits_the_projected_point() {
        let k = distorted_intrinsics();
        let camera = Camera::look_at(
            k,
            &Point3::new(0.2, 1.0, 0.4),
            &Point3::new(0.0, 0.0, 0.1),
            &Vector3::z(),
        );
        let world = Point3::new(0.03, -0.02, 0.15);
        let pixel = camera.project(&world).expect("in front");
        let ray = camera.ray(&pixel);
        let t = (world - ray.origin).dot(&ray.direction);
        assert!((ray.origin + t * ray.direction - world).norm() < 1e-9);
    }

    #[test]
    fn object_centred_pose_round_trip() {
        let k = Intrinsics::from_fov(1000, 750, 35f64.to_radians());
        let g = Point3::new(0.01, -0.02, 0.1);
        let pose = ObjectCentredPose {
            angles: Vector3::new(0.3, -0.7, 2.1),
            t: Vector3::new(0.02, -0.01, 1.2),
            fov_x: 28f64.to_radians(),
        };
        let camera = pose.to_camera(&g, &k);
        // Eq. 5.2: x_c = R (x_w − g) + t.
        let x_w = Point3::new(0.05, 0.04, 0.2);
        let expected = pose.rotation() * (x_w - g) + pose.t;
        assert!(((camera.world_to_camera * x_w).coords - expected).norm() < 1e-12);
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), 2.1);
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), -0.7);
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3);
        assert!(((rz * ry * rx).matrix() - pose.rotation().matrix()).norm() < 1e-12);
        let back = ObjectCentredPose::from_camera(&camera, &g);
        assert!((back.angles - pose.angles).norm() < 1e-12);
        assert!((back.t - pose.t).norm() < 1e-12);
        assert!((back.fov_x - pose.fov_x).abs() < 1e-12);
        assert_eq!((camera.intrinsics.cx, camera.intrinsics.cy), (k.cx, k.cy));
    }
}
