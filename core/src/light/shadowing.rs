//! Which spheres of a bar show a lamp to a camera: a sphere's highlight counts where no other
//! sphere stands between it and the lamp or between it and the camera. A lamp along the bar's
//! axis lights only the nearest sphere's highlight (the others lie in its shadow), and the
//! lamp cannot be located; a planner keeps such lamps out of its proposals.

use nalgebra::{Point3, Vector3};

use super::{BAR_SPHERES, MIN_LAMP_SPHERES, mirror::specular_point};
use crate::geometry::Ray;
use crate::projection::normals::tangents;
use crate::render::props::sphere_hit;

/// A bar where it stands: its spheres' centres and their radius, in one frame (m).
#[derive(Debug, Clone, PartialEq)]
pub struct BarPlace {
    pub centres: Vec<Point3<f64>>,
    pub radius: f64,
}

impl BarPlace {
    /// The bar between its first and last sphere's centres (`ends`), spheres of `radius`.
    pub fn between(ends: [Point3<f64>; 2], radius: f64) -> Self {
        let step = (ends[1] - ends[0]) / (BAR_SPHERES - 1) as f64;
        Self {
            centres: (0..BAR_SPHERES)
                .map(|i| ends[0] + step * i as f64)
                .collect(),
            radius,
        }
    }

    /// Spheres whose highlight of `lamp` the `camera` sees, unshadowed and unhidden by the
    /// others and by whatever `object` says blocks a segment (from, to).
    pub fn showing(
        &self,
        camera: &Point3<f64>,
        lamp: &Point3<f64>,
        object: &dyn Fn(&Point3<f64>, &Point3<f64>) -> bool,
    ) -> usize {
        let blocked = |from: &Point3<f64>, to: &Point3<f64>, own: usize| {
            let ray = Ray::new(*from, to - from);
            // The ray runs from t = 0 (the highlight) to t = 1 (camera or lamp).
            self.centres
                .iter()
                .enumerate()
                .any(|(j, c)| j != own && sphere_hit(c, self.radius, &ray, 1e-9, 1.0).is_some())
                || object(from, to)
        };
        self.centres
            .iter()
            .enumerate()
            .filter(|&(i, centre)| {
                specular_point(centre, self.radius, camera, lamp)
                    .is_some_and(|p| !blocked(&p, lamp, i) && !blocked(&p, camera, i))
            })
            .count()
    }

    /// Whether enough spheres show the lamp to locate it (`MIN_LAMP_SPHERES`) at `lamp` and
    /// `reach_m` to either side of it, across the line from the bar's middle (where a person's
    /// placement error turns the lamp about the bar); `object` as for `showing`.
    pub fn locates(
        &self,
        (camera, lamp): (&Point3<f64>, &Point3<f64>),
        reach_m: f64,
        object: &dyn Fn(&Point3<f64>, &Point3<f64>) -> bool,
    ) -> bool {
        let middle = Point3::from(
            self.centres.iter().map(|c| c.coords).sum::<Vector3<f64>>()
                / self.centres.len().max(1) as f64,
        );
        let away = (lamp - middle).try_normalize(1e-15).unwrap_or(Vector3::z());
        let (u, v) = tangents(&away);
        let shifts = [
            Vector3::zeros(),
            u * reach_m,
            -u * reach_m,
            v * reach_m,
            -v * reach_m,
        ];
        shifts
            .iter()
            .all(|s| self.showing(camera, &(lamp + s), object) >= MIN_LAMP_SPHERES)
    }

    /// The bar turned by `angle` (radians) about the vertical axis through `centre`.
    pub fn turned(&self, centre: &Point3<f64>, angle: f64) -> Self {
        let rotation = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), angle);
        Self {
            centres: self
                .centres
                .iter()
                .map(|c| centre + rotation * (c - centre))
                .collect(),
            radius: self.radius,
        }
    }
}

/// Nothing in the way.
pub fn nothing(_: &Point3<f64>, _: &Point3<f64>) -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The simulator's bar: six spheres of 1 cm radius, 2.2 cm apart, along −y.
    fn bar() -> BarPlace {
        BarPlace::between(
            [Point3::new(0.0, -0.15, 0.08), Point3::new(0.0, -0.26, 0.08)],
            0.01,
        )
    }

    fn at(azimuth_deg: f64, elevation_deg: f64, distance: f64) -> Point3<f64> {
        let (a, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        Point3::new(
            distance * e.cos() * a.cos(),
            distance * e.cos() * a.sin(),
            0.08 + distance * e.sin(),
        )
    }

    #[test]
    fn a_lamp_along_the_bar_lights_one_highlight_and_one_across_it_lights_all() {
        let bar = bar();
        let camera = at(0.0, 10.0, 1.0);
        // Along the bar (−y), low: each sphere shadows the next one's highlight.
        let along = at(-90.0, 5.0, 0.8);
        assert_eq!(bar.showing(&camera, &along, &nothing), 1);
        assert!(!bar.locates((&camera, &along), 0.0, &nothing));
        // Beside the camera, or high above: every sphere shows it.
        for lamp in [
            at(30.0, 20.0, 0.8),
            at(-90.0, 60.0, 0.8),
            at(-45.0, 10.0, 0.8),
        ] {
            assert_eq!(bar.showing(&camera, &lamp, &nothing), BAR_SPHERES, "{lamp}");
            assert!(bar.locates((&camera, &lamp), 0.07, &nothing), "{lamp}");
        }
        // Just outside the shadowing cone: located where placed exactly, not 14 cm (10°) aside.
        let edge = (0..90)
            .map(|k| at(-90.0 + f64::from(k), 5.0, 0.8))
            .find(|l| bar.locates((&camera, l), 0.0, &nothing))
            .expect("some azimuth clears the shadows");
        assert!(!bar.locates((&camera, &edge), 0.14, &nothing));
    }

    #[test]
    fn a_camera_looking_along_the_bar_sees_only_the_nearest_highlight() {
        let bar = bar();
        let (camera, lamp) = (at(-90.0, 3.0, 1.0), at(0.0, 20.0, 0.8));
        assert_eq!(bar.showing(&camera, &lamp, &nothing), 1);
    }
}

#[cfg(test)]
mod rendered {
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    use super::*;
    use crate::light::calibrate;
    use crate::light::simulated::BarScene;

    /// Against rendered images of another bar (4 cm spheres 6 cm apart, an area lamp, lens
    /// blur, noise): where the geometry says at least three spheres show the lamp, and does so a
    /// few degrees either side, the calibration finds the lamp from that many; where it says
    /// fewer, the calibration refuses.
    #[test]
    fn the_spheres_counted_are_those_the_calibration_finds_the_lamp_from() {
        let scene = BarScene::random(&mut Pcg64::seed_from_u64(21));
        let bar = BarPlace {
            centres: scene.centres(),
            radius: scene.bar.radius,
        };
        let camera = scene.camera.position();
        let towards_camera = (camera - scene.centre()).normalize();
        let sideways = (towards_camera - scene.axis * towards_camera.dot(&scene.axis)).normalize();
        let lamp_at = |from_axis_deg: f64, end: f64| {
            let psi = from_axis_deg.to_radians();
            scene.centre() + (scene.axis * (end * psi.cos()) + sideways * psi.sin()) * 1.2
        };
        let flash = scene.render(&scene.flash(), 1);
        let (mut located, mut refused) = (0, 0);
        for (k, (from_axis, end)) in [
            (0.0, 1.0),
            (2.0, 1.0),
            (1.0, -1.0),
            (6.0, -1.0),
            (40.0, 1.0),
            (70.0, -1.0),
            (90.0, 1.0),
        ]
        .into_iter()
        .enumerate()
        {
            let lamp = lamp_at(from_axis, end);
            let predicted = bar.showing(&camera, &lamp, &nothing);
            let steady = [-3.0, 3.0].iter().all(|d| {
                (bar.showing(&camera, &lamp_at(from_axis + d, end), &nothing) >= 3)
                    == (predicted >= 3)
            });
            if !steady {
                continue;
            }
            let lit = scene.render(&scene.lamp(lamp), 10 + k as u64);
            let fit = calibrate(
                &flash,
                &lit,
                &scene.camera.intrinsics,
                &scene.bar,
                &scene.options(),
            );
            match fit {
                Ok(fit) => {
                    let found = fit.lamp_highlights.iter().flatten().count();
                    assert!(
                        predicted >= MIN_LAMP_SPHERES,
                        "{from_axis}°: {predicted} predicted, found from {found}"
                    );
                    assert!(
                        found.abs_diff(predicted) <= 1,
                        "{from_axis}°: {predicted} predicted, {found} found"
                    );
                    located += 1;
                }
                Err(e) => {
                    assert!(
                        predicted < MIN_LAMP_SPHERES,
                        "{from_axis}°: {predicted} predicted: {e}"
                    );
                    refused += 1;
                }
            }
        }
        assert!(
            located >= 2 && refused >= 1,
            "located {located}, refused {refused}"
        );
    }
}
