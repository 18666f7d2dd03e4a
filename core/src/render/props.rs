//! Calibration objects placed beside the object: mirror spheres, a checkerboard, a gray card.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::geometry::Ray;

/// An analytic calibration object in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prop {
    /// A perfect mirror sphere reflecting `reflectance` of the incoming radiance.
    MirrorSphere {
        centre: Point3<f64>,
        radius: f64,
        reflectance: f64,
    },
    /// A planar checkerboard of `columns`×`rows` squares in the board's x-y plane from its origin;
    /// squares alternate between Lambertian `dark` and `light` albedo.
    Checkerboard {
        board_to_world: Isometry3<f64>,
        columns: u32,
        rows: u32,
        square: f64,
        dark: f64,
        light: f64,
    },
    /// A Lambertian card of `albedo` (0.18 for a standard gray card), centred at the board origin.
    GrayCard {
        card_to_world: Isometry3<f64>,
        width: f64,
        height: f64,
        albedo: f64,
    },
}

/// Specular reflectance of polished steel at normal incidence, for the spheres of the bar.
pub const STEEL_REFLECTANCE: f64 = 0.6;

/// Where a ray meets a prop, and what the surface there does with light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropHit {
    pub t: f64,
    pub position: Point3<f64>,
    /// Unit normal: outwards on spheres, the board's +z on cards and boards (their printed face).
    pub normal: Vector3<f64>,
    pub surface: PropSurface,
}

/// The reflectance at a prop hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PropSurface {
    Mirror {
        reflectance: f64,
    },
    /// Lambertian albedo of the face the normal points out of; the back of a board is black.
    Lambertian {
        albedo: f64,
    },
}

impl Prop {
    /// Whether the prop is a mirror (its highlights need a lens-blurred rendering).
    pub fn is_mirror(&self) -> bool {
        matches!(self, Prop::MirrorSphere { .. })
    }

    /// The seed's bar of six mirror spheres (section 6.3): centres from `start` along `direction`.
    /// The spheres are polished steel (`STEEL_REFLECTANCE`); a zero `direction` means +x.
    pub fn mirror_sphere_bar(
        start: &Point3<f64>,
        direction: &Vector3<f64>,
        spacing: f64,
        radius: f64,
    ) -> Vec<Prop> {
        let step = direction.try_normalize(0.0).unwrap_or_else(Vector3::x) * spacing;
        (0..6)
            .map(|k| Prop::MirrorSphere {
                centre: start + step * f64::from(k),
                radius,
                reflectance: STEEL_REFLECTANCE,
            })
            .collect()
    }

    /// The first hit with `t` in (t_min, t_max]; `ray.direction` need not be unit length.
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<PropHit> {
        match *self {
            Prop::MirrorSphere {
                centre,
                radius,
                reflectance,
            } => {
                let t = sphere_hit(&centre, radius, ray, t_min, t_max)?;
                let position = ray.at(t);
                let normal = (position - centre).try_normalize(0.0)?;
                Some(PropHit {
                    t,
                    position,
                    normal,
                    surface: PropSurface::Mirror { reflectance },
                })
            }
            Prop::Checkerboard {
                board_to_world,
                columns,
                rows,
                square,
                dark,
                light,
            } => {
                let (t, x, y) = plane_hit(&board_to_world, ray, t_min, t_max)?;
                let (column, row) = ((x / square).floor(), (y / square).floor());
                let inside = column >= 0.0
                    && row >= 0.0
                    && column < f64::from(columns)
                    && row < f64::from(rows);
                // Square (0, 0) is dark.
                let albedo = if (column + row) % 2.0 == 0.0 {
                    dark
                } else {
                    light
                };
                inside.then(|| board_hit(&board_to_world, ray, t, albedo))
            }
            Prop::GrayCard {
                card_to_world,
                width,
                height,
                albedo,
            } => {
                let (t, x, y) = plane_hit(&card_to_world, ray, t_min, t_max)?;
                let inside = x.abs() <= width / 2.0 && y.abs() <= height / 2.0;
                inside.then(|| board_hit(&card_to_world, ray, t, albedo))
            }
        }
    }
}

/// Smallest root of |o + t d - c| = r in (t_min, t_max].
pub(crate) fn sphere_hit(
    centre: &Point3<f64>,
    radius: f64,
    ray: &Ray,
    t_min: f64,
    t_max: f64,
) -> Option<f64> {
    let oc = ray.origin - centre;
    let a = ray.direction.norm_squared();
    let b = oc.dot(&ray.direction);
    let c = oc.norm_squared() - radius * radius;
    let discriminant = b * b - a * c;
    if a == 0.0 || discriminant < 0.0 {
        return None;
    }
    let root = discriminant.sqrt();
    [(-b - root) / a, (-b + root) / a]
        .into_iter()
        .find(|&t| t > t_min && t <= t_max)
}

/// Distance and board coordinates where the ray crosses the board's z = 0 plane.
fn plane_hit(
    board_to_world: &Isometry3<f64>,
    ray: &Ray,
    t_min: f64,
    t_max: f64,
) -> Option<(f64, f64, f64)> {
    let o = board_to_world.inverse_transform_point(&ray.origin);
    let d = board_to_world.inverse_transform_vector(&ray.direction);
    if d.z == 0.0 {
        return None;
    }
    let t = -o.z / d.z;
    (t > t_min && t <= t_max).then(|| (t, o.x + t * d.x, o.y + t * d.y))
}

fn board_hit(board_to_world: &Isometry3<f64>, ray: &Ray, t: f64, albedo: f64) -> PropHit {
    PropHit {
        t,
        position: ray.at(t),
        normal: board_to_world.rotation * Vector3::z(),
        surface: PropSurface::Lambertian { albedo },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray::new(Point3::from(o), Vector3::from(d))
    }

    #[test]
    fn bar_has_six_spheres_spaced_along_the_direction() {
        let bar = Prop::mirror_sphere_bar(
            &Point3::new(0.1, 0.2, 0.0),
            &Vector3::new(0.0, 3.0, 4.0),
            0.05,
            0.01,
        );
        assert_eq!(bar.len(), 6);
        for (k, prop) in bar.iter().enumerate() {
            let Prop::MirrorSphere {
                centre,
                radius,
                reflectance,
            } = *prop
            else {
                panic!("not a sphere: {prop:?}")
            };
            let expected = Point3::new(0.1, 0.2 + 0.03 * k as f64, 0.04 * k as f64);
            assert!(
                (centre - expected).norm() < 1e-15,
                "{centre:?} vs {expected:?}"
            );
            assert_eq!((radius, reflectance), (0.01, STEEL_REFLECTANCE));
        }
    }

    #[test]
    fn sphere_hit_has_outward_normal() {
        let s = Prop::MirrorSphere {
            centre: Point3::new(0.0, 0.0, 1.0),
            radius: 0.5,
            reflectance: 0.9,
        };
        let hit = s
            .intersect(&ray([0.0, 0.0, 3.0], [0.0, 0.0, -2.0]), 0.0, f64::INFINITY)
            .unwrap();
        assert!((hit.t - 0.75).abs() < 1e-15);
        assert!((hit.normal - Vector3::z()).norm() < 1e-15);
        assert_eq!(hit.surface, PropSurface::Mirror { reflectance: 0.9 });
        // From inside the far wall is hit; t_max and misses are respected.
        let inside = s
            .intersect(&ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), 0.0, f64::INFINITY)
            .unwrap();
        assert!((inside.t - 0.5).abs() < 1e-15);
        assert!(
            s.intersect(&ray([0.0, 0.0, 3.0], [0.0, 0.0, -1.0]), 0.0, 1.4)
                .is_none()
        );
        assert!(
            s.intersect(&ray([0.6, 0.0, 3.0], [0.0, 0.0, -1.0]), 0.0, f64::INFINITY)
                .is_none()
        );
    }

    #[test]
    fn checkerboard_squares_alternate_from_a_dark_corner() {
        // Board tilted 90° about x: its y axis points along world z.
        let board_to_world = Isometry3::new(
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::x() * std::f64::consts::FRAC_PI_2,
        );
        let board = Prop::Checkerboard {
            board_to_world,
            columns: 4,
            rows: 3,
            square: 0.1,
            dark: 0.05,
            light: 0.8,
        };
        let albedo_at = |x: f64, z: f64| {
            board
                .intersect(
                    &ray([1.0 + x, -2.0, z], [0.0, 1.0, 0.0]),
                    0.0,
                    f64::INFINITY,
                )
                .map(|h| {
                    assert!(
                        (h.t - 2.0).abs() < 1e-12 && (h.normal + Vector3::y()).norm() < 1e-12,
                        "{h:?}"
                    );
                    h.surface
                })
        };
        let lambert = |albedo| Some(PropSurface::Lambertian { albedo });
        assert_eq!(albedo_at(0.05, 0.05), lambert(0.05));
        assert_eq!(albedo_at(0.15, 0.05), lambert(0.8));
        assert_eq!(albedo_at(0.15, 0.15), lambert(0.05));
        assert_eq!(albedo_at(0.35, 0.25), lambert(0.8));
        assert_eq!(albedo_at(0.45, 0.05), None);
        assert_eq!(albedo_at(-0.05, 0.05), None);
        assert_eq!(albedo_at(0.05, 0.31), None);
    }

    #[test]
    fn gray_card_is_centred() {
        let card = Prop::GrayCard {
            card_to_world: Isometry3::translation(0.0, 0.0, 0.5),
            width: 0.2,
            height: 0.1,
            albedo: 0.18,
        };
        let hit = |x: f64, y: f64| {
            card.intersect(&ray([x, y, 2.0], [0.0, 0.0, -1.0]), 0.0, f64::INFINITY)
        };
        assert_eq!(
            hit(0.09, -0.04).map(|h| h.surface),
            Some(PropSurface::Lambertian { albedo: 0.18 })
        );
        assert!((hit(0.0, 0.0).unwrap().t - 1.5).abs() < 1e-15);
        assert!(hit(0.11, 0.0).is_none() && hit(0.0, 0.06).is_none());
    }
}
