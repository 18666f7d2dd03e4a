//! Where the calibration props stand: fixed in the world beside the object, inside the view of
//! the default camera (30° at 1 m, +y on the right of the image) for objects up to ~0.1 m radius:
//! six mirror spheres (radius 1 cm, 2.2 cm apart) in a row on the left at the centre's height,
//! a 5 cm gray card (albedo 0.18) below them, and a 6×4 checkerboard of 1.5 cm squares on the
//! right; card and board are tilted back 30° to face a camera at moderate elevations.

use lumitexel_core::render::props::Prop;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Calibration props the world can place beside the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PropKind {
    MirrorSpheres,
    Checkerboard,
    GrayCard,
}

impl PropKind {
    pub const ALL: [PropKind; 3] = [
        PropKind::MirrorSpheres,
        PropKind::Checkerboard,
        PropKind::GrayCard,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::MirrorSpheres => "mirror_spheres",
            Self::Checkerboard => "checkerboard",
            Self::GrayCard => "gray_card",
        }
    }
}

/// Gap between the object's horizontal extent and the props, metres.
const GAP_M: f64 = 0.03;
/// Backward tilt of card and board.
const TILT_DEG: f64 = 30.0;

/// A pose whose x axis is world +y and whose z axis (the face normal) points to +x tilted up
/// by `tilt`: a board at `origin` facing the camera's side.
fn facing_camera(origin: Point3<f64>, tilt: f64) -> Isometry3<f64> {
    let x = Vector3::y();
    let normal = Vector3::new(tilt.cos(), 0.0, tilt.sin());
    let y = normal.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, normal]));
    Isometry3::from_parts(
        Translation3::from(origin.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The props of one kind beside an object of horizontal `radius` about `centre`.
pub(crate) fn place_prop(kind: PropKind, centre: &Point3<f64>, radius: f64) -> Vec<Prop> {
    let tilt = TILT_DEG.to_radians();
    match kind {
        PropKind::MirrorSpheres => Prop::mirror_sphere_bar(
            &Point3::new(0.0, -(radius + GAP_M + 0.01), centre.z),
            &-Vector3::y(),
            0.022,
            0.01,
        ),
        PropKind::GrayCard => vec![Prop::GrayCard {
            card_to_world: facing_camera(
                Point3::new(0.0, -(radius + GAP_M + 0.035), centre.z - 0.05),
                tilt,
            ),
            width: 0.05,
            height: 0.05,
            albedo: 0.18,
        }],
        PropKind::Checkerboard => vec![Prop::Checkerboard {
            board_to_world: facing_camera(Point3::new(0.0, radius + GAP_M, centre.z - 0.04), tilt),
            columns: 6,
            rows: 4,
            square: 0.015,
            dark: 0.05,
            light: 0.8,
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boards_face_the_camera_side() {
        let board = facing_camera(Point3::origin(), 30f64.to_radians());
        let normal = board * Vector3::z();
        assert!((normal - Vector3::new(30f64.to_radians().cos(), 0.0, 0.5)).norm() < 1e-12);
        assert!((board * Vector3::x() - Vector3::y()).norm() < 1e-12);
    }

    /// Card and board stand clear of the object and inside the default camera's view
    /// (±15° horizontally, ±11.3° vertically at 1024×768) at elevations 0–45°.
    #[test]
    fn card_and_board_are_beside_the_object_and_in_view() {
        let (centre, radius) = (Point3::new(0.0, 0.0, 0.08), 0.1);
        let mut points = Vec::new();
        for prop in place_prop(PropKind::GrayCard, &centre, radius)
            .into_iter()
            .chain(place_prop(PropKind::Checkerboard, &centre, radius))
        {
            match prop {
                Prop::GrayCard {
                    card_to_world,
                    width,
                    height,
                    ..
                } => {
                    for (u, v) in [(-0.5, -0.5), (0.5, 0.5), (-0.5, 0.5), (0.5, -0.5)] {
                        points.push(card_to_world * Point3::new(u * width, v * height, 0.0));
                    }
                }
                Prop::Checkerboard {
                    board_to_world,
                    columns,
                    rows,
                    square,
                    ..
                } => {
                    let (w, h) = (f64::from(columns) * square, f64::from(rows) * square);
                    for (u, v) in [(0.0, 0.0), (w, h), (0.0, h), (w, 0.0)] {
                        points.push(board_to_world * Point3::new(u, v, 0.0));
                    }
                }
                Prop::MirrorSphere { .. } => unreachable!("no spheres asked for"),
            }
        }
        let half_x = 15f64.to_radians().tan();
        let half_y = half_x * 768.0 / 1024.0;
        for p in &points {
            assert!(p.y.abs() > radius, "prop point {p} overlaps the object");
            for elevation in [0f64, 20.0, 45.0] {
                let e = elevation.to_radians();
                let eye = centre + Vector3::new(e.cos(), 0.0, e.sin());
                let forward = (centre - eye).normalize();
                let right = Vector3::y();
                let down = forward.cross(&right);
                let d = p - eye;
                let (x, y) = (
                    d.dot(&right) / d.dot(&forward),
                    d.dot(&down) / d.dot(&forward),
                );
                assert!(
                    x.abs() < half_x && y.abs() < half_y,
                    "{p} out of view at {elevation}°"
                );
            }
        }
    }
}
