//! Pictures of the planner a person reads at a glance: the per-texel log ‖CoV‖ atlas colour
//! coded (seed Fig. 7.6), the same painted on the object from a few directions, and the
//! objective against the number of views (Fig. 7.7).

use nalgebra::{Point2, Point3, Vector3};
use rayon::prelude::*;

use crate::camera::{Camera, Intrinsics};
use crate::geometry::RayCaster;
use crate::planner::state::PlanningState;
use image::{Rgb, RgbImage};

/// Set pixel (x, y) of `picture` where it lies inside.
fn put(picture: &mut RgbImage, x: i64, y: i64, colour: [u8; 3]) {
    if x >= 0 && y >= 0 && x < i64::from(picture.width()) && y < i64::from(picture.height()) {
        picture.put_pixel(x as u32, y as u32, Rgb(colour));
    }
}

/// Colour of texels no view measured in full: grey, darker the lower the rank.
pub fn rank_colour(rank: u8) -> [u8; 3] {
    let v = 40 + 30 * rank;
    [v, v, v]
}

/// A perceptually ordered ramp (viridis-like) for t in [0, 1]: dark blue = certain, yellow =
/// uncertain.
pub fn ramp(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    [0, 1, 2].map(|c| (STOPS[i][c] * (1.0 - f) + STOPS[i + 1][c] * f).round() as u8)
}

/// The range of log ‖CoV‖ over fully measured texels, for one colour scale over pictures.
pub fn log_norm_range(state: &PlanningState) -> (f64, f64) {
    state
        .log_covariance_norms()
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        })
}

fn texel_colours(state: &PlanningState, range: (f64, f64)) -> Vec<[u8; 3]> {
    let span = (range.1 - range.0).max(1e-9);
    state
        .log_covariance_norms()
        .iter()
        .zip(state.uncertainties())
        .map(|(&v, u)| {
            if v.is_finite() {
                ramp((v - range.0) / span)
            } else {
                rank_colour(u.rank)
            }
        })
        .collect()
}

/// The planning atlas, one pixel per texel scaled up by `scale`; black where no texel is.
pub fn uncertainty_atlas(state: &PlanningState, range: (f64, f64), scale: u32) -> RgbImage {
    let size = state.atlas.size;
    let colours = texel_colours(state, range);
    let mut picture = RgbImage::from_pixel(size * scale, size * scale, Rgb([0, 0, 0]));
    for (texel, colour) in state.atlas.texels.iter().zip(&colours) {
        for dy in 0..scale {
            for dx in 0..scale {
                put(
                    &mut picture,
                    i64::from(texel.x * scale + dx),
                    i64::from(texel.y * scale + dy),
                    *colour,
                );
            }
        }
    }
    picture
}

/// The object painted with its texels' colours, seen from each of `directions` (unit vectors
/// from the object's centre to the eye), side by side, each `side` pixels square.
pub fn painted_views(
    state: &PlanningState,
    range: (f64, f64),
    directions: &[Vector3<f64>],
    side: u32,
) -> RgbImage {
    let colours = texel_colours(state, range);
    let atlas = &state.atlas;
    let caster = RayCaster::new(&atlas.mesh);
    let bounds = atlas.mesh.bounds();
    let (centre, radius) = (bounds.centre(), 0.5 * bounds.size().norm());
    let intrinsics = Intrinsics::from_fov(side, side, 30f64.to_radians());
    let distance = radius * intrinsics.fx / (0.45 * f64::from(side));
    let mut picture =
        RgbImage::from_pixel(side * directions.len() as u32, side, Rgb([255, 255, 255]));
    for (k, direction) in directions.iter().enumerate() {
        let eye: Point3<f64> = centre + direction.normalize() * distance;
        let up = if direction.normalize().z.abs() > 0.95 {
            Vector3::y()
        } else {
            Vector3::z()
        };
        let camera = Camera::look_at(intrinsics, &eye, &centre, &up);
        let rows: Vec<Vec<Option<[u8; 3]>>> = (0..side)
            .into_par_iter()
            .map(|y| {
                (0..side)
                    .map(|x| {
                        let ray = camera.ray(&Point2::new(f64::from(x), f64::from(y)));
                        let hit = caster.closest_hit(&ray, f64::INFINITY)?;
                        let uv = atlas.mesh.surface_point(hit.triangle, hit.barycentric).uv?;
                        let size = f64::from(atlas.size);
                        let (tx, ty) = (uv.x * size, (1.0 - uv.y) * size);
                        let texel = (tx >= 0.0 && ty >= 0.0)
                            .then(|| atlas.texel_at(tx as u32, ty as u32))
                            .flatten();
                        Some(texel.map_or([0, 0, 0], |t| colours[t]))
                    })
                    .collect()
            })
            .collect();
        for (y, row) in rows.iter().enumerate() {
            for (x, colour) in row.iter().enumerate() {
                if let Some(colour) = colour {
                    put(
                        &mut picture,
                        (k as u32 * side) as i64 + x as i64,
                        y as i64,
                        *colour,
                    );
                }
            }
        }
    }
    picture
}

/// Colours of the series in [`objective_chart`], in order.
pub const SERIES_COLOURS: [[u8; 3]; 4] =
    [[214, 39, 40], [31, 119, 180], [44, 160, 44], [255, 127, 14]];

/// log10 of each series' objective against the view number, one line per series in
/// `SERIES_COLOURS`, on a white ground with grey grid lines at every view and at every decade
/// (every tenth of a decade when the range spans less than two).
pub fn objective_chart(series: &[Vec<f64>], width: u32, height: u32) -> RgbImage {
    let mut picture = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let logs: Vec<Vec<f64>> = series
        .iter()
        .map(|s| s.iter().map(|v| v.max(1e-300).log10()).collect())
        .collect();
    let views = logs.iter().map(Vec::len).max().unwrap_or(0).max(2);
    let (lo, hi) = logs
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return picture;
    }
    // A tight range: the rank terms keep the objective within a decade for many views.
    let pad = 0.05 * (hi - lo).max(1e-3);
    let (lo, hi) = (lo - pad, hi + pad);
    let grid_step = if hi - lo > 2.0 { 1.0 } else { 0.1 };
    let margin = 20.0;
    let (w, h) = (
        f64::from(width) - 2.0 * margin,
        f64::from(height) - 2.0 * margin,
    );
    let at = |view: f64, value: f64| {
        (
            margin + w * view / (views - 1) as f64,
            margin + h * (hi - value) / (hi - lo),
        )
    };
    let grey = [210, 210, 210];
    let first = (lo / grid_step).ceil() as i64;
    let last = (hi / grid_step).floor() as i64;
    for line in first..=last {
        let (_, y) = at(0.0, line as f64 * grid_step);
        for x in margin as i64..(margin + w) as i64 {
            put(&mut picture, x, y.round() as i64, grey);
        }
    }
    for view in 0..views {
        let (x, _) = at(view as f64, lo);
        for y in margin as i64..(margin + h) as i64 {
            put(&mut picture, x.round() as i64, y, grey);
        }
    }
    for (values, colour) in logs.iter().zip(SERIES_COLOURS.iter().cycle()) {
        for (k, pair) in values.windows(2).enumerate() {
            let (x0, y0) = at(k as f64, pair[0]);
            let (x1, y1) = at(k as f64 + 1.0, pair[1]);
            let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
            for s in 0..=steps {
                let f = s as f64 / steps as f64;
                let (x, y) = (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    put(
                        &mut picture,
                        x.round() as i64 + dx,
                        y.round() as i64 + dy,
                        *colour,
                    );
                }
            }
        }
    }
    picture
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ramp_runs_from_dark_blue_to_yellow() {
        assert_eq!(ramp(0.0), [68, 1, 84]);
        assert_eq!(ramp(1.0), [253, 231, 37]);
        let brightness = |c: [u8; 3]| c.iter().map(|&v| u32::from(v)).sum::<u32>();
        assert!(
            (0..10).all(
                |k| brightness(ramp(k as f64 / 10.0)) < brightness(ramp((k + 1) as f64 / 10.0))
            )
        );
    }

    /// A falling series is drawn falling: its first point is higher in the picture than its last.
    #[test]
    fn the_chart_draws_a_falling_objective_falling() {
        let picture = objective_chart(&[vec![1e6, 1e4, 1e2]], 200, 120);
        let red_rows: Vec<u32> = (0..picture.height())
            .filter(|&y| picture.get_pixel(22, y).0 == SERIES_COLOURS[0])
            .collect();
        let last_rows: Vec<u32> = (0..picture.height())
            .filter(|&y| picture.get_pixel(178, y).0 == SERIES_COLOURS[0])
            .collect();
        assert!(!red_rows.is_empty() && !last_rows.is_empty());
        assert!(red_rows[0] < last_rows[0], "{red_rows:?} vs {last_rows:?}");
    }
}
