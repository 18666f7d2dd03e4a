//! Checkerboard inner corners on a linear image: saddle points of the blurred luminance, kept
//! when a ring around them crosses four alternating sectors, linked neighbour to neighbour into
//! the board's grid, ordered, then refined to sub-pixel by gradient orthogonality.
//!
//! Ordering: corner j·(columns − 1) + i sits at board ((i + 1)·square, (j + 1)·square), so the
//! printed face is seen from the front (board x × y towards the camera) and the square diagonally
//! before corner 0 is dark. Where the board's symmetry leaves several labellings (an even number
//! of squares in total, or a square board), corner 0 is the one nearest the image's top left.

use std::collections::{HashMap, VecDeque};

use nalgebra::{Matrix2, Point2, Vector2};
use rayon::prelude::*;

use crate::lens::plane::Plane;
use crate::lens::{Board, LensError};
use crate::linear_image::LinearImage;

/// Blur (pixels) of the luminance every step reads: it keeps the saddle response and the
/// refinement from locking onto the pixel grid, and averages noise.
const SIGMA: f64 = 1.5;
/// Saddle responses below this fraction of the strongest are not candidates.
const RESPONSE_FRACTION: f32 = 0.01;
/// Half-size (pixels) of the non-maximum suppression window.
const SUPPRESSION_RADIUS: i64 = 3;
/// Radius (pixels) and sample count of the ring that tells X-junctions from edges and L-corners;
/// squares must look at least about three radii wide.
const RING_RADIUS: f64 = 4.5;
const RING_SAMPLES: usize = 32;
/// Least (max − min)/max on the ring.
const MIN_RING_CONTRAST: f64 = 0.25;
/// How far (radians) a neighbour may lie off the predicted direction.
const LINK_ANGLE: f64 = 0.35;
/// How much shorter or longer than predicted the step to a neighbour may be.
const LINK_LENGTH: (f64, f64) = (0.55, 1.6);
/// Seeds tried for growing the grid.
const SEEDS: usize = 8;
/// Refinement window half-size as a fraction of the distance to the nearest neighbour.
const WINDOW_FRACTION: f64 = 0.45;
const WINDOW_LIMITS: (f64, f64) = (2.0, 16.0);
/// ε of `log_plane` as a fraction of the bright level (keeps noise in black areas finite).
const LOG_FLOOR: f32 = 1e-3;
const REFINE_ITERATIONS: usize = 40;
const REFINE_CONVERGED_PX: f64 = 1e-4;

/// A saddle that passed the ring test, with the two edge directions through it.
#[derive(Debug, Clone, Copy)]
struct Junction {
    position: Point2<f64>,
    axes: [Vector2<f64>; 2],
}

/// The board's inner corners in `Board::object_points` order, sub-pixel, in pixels.
pub fn detect_corners(image: &LinearImage, board: &Board) -> Result<Vec<Point2<f64>>, LensError> {
    detect_corners_in(&Plane::luminance(image), board)
}

/// `detect_corners` on a luminance plane.
pub fn detect_corners_in(plane: &Plane, board: &Board) -> Result<Vec<Point2<f64>>, LensError> {
    let (nx, ny) = board.inner_corners();
    let expected = (nx * ny) as usize;
    let smooth = plane.blurred(SIGMA);
    let junctions: Vec<Junction> = saddles(&smooth)
        .into_par_iter()
        .filter_map(|p| ring_test(&smooth, p))
        .collect();
    let grid = best_grid(&junctions, expected);
    let positions = grid
        .iter()
        .map(|(&cell, &k)| (cell, junctions[k].position))
        .collect();
    let ordered = order(&positions, grid.len(), board, &smooth)?;
    Ok(refine_all(&smooth, &ordered, nx as usize))
}

/// Local maxima of the saddle response −det(Hessian) of `smooth` above the threshold.
fn saddles(smooth: &Plane) -> Vec<Point2<f64>> {
    let (w, h) = (smooth.width as usize, smooth.height as usize);
    if w < 3 || h < 3 {
        return Vec::new();
    }
    let mut response = vec![0.0f32; w * h];
    response
        .par_chunks_mut(w)
        .enumerate()
        .skip(1)
        .take(h - 2)
        .for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate().skip(1).take(w - 2) {
                let s = |dx: isize, dy: isize| {
                    smooth.at((x as isize + dx) as usize, (y as isize + dy) as usize)
                };
                let ixx = s(1, 0) - 2.0 * s(0, 0) + s(-1, 0);
                let iyy = s(0, 1) - 2.0 * s(0, 0) + s(0, -1);
                let ixy = 0.25 * (s(1, 1) - s(1, -1) - s(-1, 1) + s(-1, -1));
                *out = (ixy * ixy - ixx * iyy).max(0.0);
            }
        });
    let strongest = response.iter().copied().fold(0.0f32, f32::max);
    let threshold = strongest * RESPONSE_FRACTION;
    if strongest <= 0.0 {
        return Vec::new();
    }
    let r = SUPPRESSION_RADIUS;
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            let response = &response;
            (0..w).filter_map(move |x| {
                let value = response[y * w + x];
                if value <= threshold {
                    return None;
                }
                let index = (y * w + x) as i64;
                let beaten = (-r..=r).any(|dy| {
                    (-r..=r).any(|dx| {
                        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                        if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                            return false;
                        }
                        let other_index = yy * w as i64 + xx;
                        let other = response[other_index as usize];
                        other > value || (other == value && other_index < index)
                    })
                });
                (!beaten).then(|| Point2::new(x as f64, y as f64))
            })
        })
        .collect()
}

/// The junction at `p` when a ring around it crosses four sectors, alternately dark and light,
/// whose boundaries pair up into two lines through `p`.
fn ring_test(smooth: &Plane, p: Point2<f64>) -> Option<Junction> {
    let angle = |k: f64| k * std::f64::consts::TAU / RING_SAMPLES as f64;
    let ring: Vec<f64> = (0..RING_SAMPLES)
        .map(|k| {
            let a = angle(k as f64);
            smooth.bilinear(p.x + RING_RADIUS * a.cos(), p.y + RING_RADIUS * a.sin())
        })
        .collect::<Option<_>>()?;
    let (lo, hi) = ring
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if !(hi > 0.0 && hi - lo >= MIN_RING_CONTRAST * hi) {
        return None;
    }
    let mid = 0.5 * (lo + hi);
    let centre = smooth.bilinear(p.x, p.y)?;
    if (centre - mid).abs() > 0.25 * (hi - lo) {
        return None;
    }
    let crossings: Vec<(usize, f64)> = (0..RING_SAMPLES)
        .filter_map(|k| {
            let (a, b) = (ring[k], ring[(k + 1) % RING_SAMPLES]);
            ((a > mid) != (b > mid)).then(|| (k, angle(k as f64 + (mid - a) / (b - a))))
        })
        .collect();
    if crossings.len() != 4 {
        return None;
    }
    let shortest_arc = (0..4)
        .map(|k| (crossings[(k + 1) % 4].0 + RING_SAMPLES - crossings[k].0) % RING_SAMPLES)
        .min()?;
    if shortest_arc < 2 {
        return None;
    }
    let unit = |a: f64| Vector2::new(a.cos(), a.sin());
    let axis = |first: f64, second: f64| -> Option<Vector2<f64>> {
        let (u, v) = (unit(first), unit(second));
        (u.dot(&v) < -0.8).then(|| (u - v).normalize())
    };
    Some(Junction {
        position: p,
        axes: [
            axis(crossings[0].1, crossings[2].1)?,
            axis(crossings[1].1, crossings[3].1)?,
        ],
    })
}

/// The largest grid grown from one of a few seeds near the junctions' median.
fn best_grid(junctions: &[Junction], expected: usize) -> HashMap<(i32, i32), usize> {
    if junctions.is_empty() {
        return HashMap::new();
    }
    let median = |f: fn(&Junction) -> f64| {
        let mut values: Vec<f64> = junctions.iter().map(f).collect();
        values.sort_by(f64::total_cmp);
        values[values.len() / 2]
    };
    let centre = Point2::new(median(|j| j.position.x), median(|j| j.position.y));
    let mut seeds: Vec<usize> = (0..junctions.len()).collect();
    seeds.sort_by(|&a, &b| {
        let d = |k: usize| (junctions[k].position - centre).norm_squared();
        d(a).total_cmp(&d(b))
    });
    let mut best = HashMap::new();
    for &seed in seeds.iter().take(SEEDS) {
        let grid = grow(junctions, seed);
        if grid.len() > best.len() {
            best = grid;
        }
        if best.len() >= expected {
            break;
        }
    }
    best
}

/// The nearest junction from `from` along `step`, allowing for perspective and distortion.
fn neighbour(junctions: &[Junction], from: usize, step: &Vector2<f64>) -> Option<usize> {
    let p = junctions[from].position;
    let length = step.norm();
    junctions
        .iter()
        .enumerate()
        .filter(|&(k, j)| {
            let d = j.position - p;
            let n = d.norm();
            k != from
                && n > LINK_LENGTH.0 * length
                && n < LINK_LENGTH.1 * length
                && d.dot(step) > n * length * LINK_ANGLE.cos()
        })
        .min_by(|(_, a), (_, b)| {
            let miss = |j: &Junction| (j.position - (p + step)).norm_squared();
            miss(a).total_cmp(&miss(b))
        })
        .map(|(k, _)| k)
}

/// The junction's own axis closest to `step`, with the sign and length of `step`.
fn follow_axis(junction: &Junction, step: &Vector2<f64>) -> Vector2<f64> {
    let axis = junction
        .axes
        .iter()
        .max_by(|a, b| a.dot(step).abs().total_cmp(&b.dot(step).abs()))
        .copied()
        .unwrap_or(*step);
    axis * axis.dot(step).signum() * step.norm()
}

/// Grid cells reached from `seed` by stepping to neighbours along the local axes; empty when
/// the seed has no neighbour on one axis or two junctions claim one cell.
fn grow(junctions: &[Junction], seed: usize) -> HashMap<(i32, i32), usize> {
    let first_step = |axis: Vector2<f64>| {
        junctions
            .iter()
            .enumerate()
            .filter(|&(k, j)| {
                let d = j.position - junctions[seed].position;
                k != seed && d.dot(&axis).abs() > d.norm() * LINK_ANGLE.cos()
            })
            .map(|(_, j)| j.position - junctions[seed].position)
            .min_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))
    };
    let (Some(a), Some(b)) = (
        first_step(junctions[seed].axes[0]),
        first_step(junctions[seed].axes[1]),
    ) else {
        return HashMap::new();
    };
    let mut cells = HashMap::from([((0, 0), seed)]);
    let mut cell_of = HashMap::from([(seed, (0, 0))]);
    let mut queue = VecDeque::from([(seed, (0, 0), a, b)]);
    while let Some((k, (u, v), a, b)) = queue.pop_front() {
        for (du, dv, step) in [(1, 0, a), (-1, 0, -a), (0, 1, b), (0, -1, -b)] {
            let Some(q) = neighbour(junctions, k, &step) else {
                continue;
            };
            let cell = (u + du, v + dv);
            match (cell_of.get(&q), cells.get(&cell)) {
                (Some(&c), _) if c == cell => continue,
                (None, None) => {}
                _ => return HashMap::new(),
            }
            cells.insert(cell, q);
            cell_of.insert(q, cell);
            let taken = junctions[q].position - junctions[k].position;
            let scale = taken.norm() / step.norm();
            let across = if du != 0 { b } else { a } * scale;
            let across = follow_axis(&junctions[q], &across);
            let along = taken * f64::from(du + dv);
            let (a, b) = if du != 0 {
                (along, across)
            } else {
                (across, along)
            };
            queue.push_back((q, cell, a, b));
        }
    }
    cells
}

/// The grid's positions in board order, after checking it is the whole board.
fn order(
    positions: &HashMap<(i32, i32), Point2<f64>>,
    found: usize,
    board: &Board,
    smooth: &Plane,
) -> Result<Vec<Point2<f64>>, LensError> {
    let (nx, ny) = board.inner_corners();
    let expected = (nx * ny) as usize;
    let bounds = |f: fn(&(i32, i32)) -> i32| {
        let values = positions.keys().map(f);
        (
            values.clone().min().unwrap_or(0),
            values.max().unwrap_or(-1),
        )
    };
    let ((u0, u1), (v0, v1)) = (bounds(|c| c.0), bounds(|c| c.1));
    let (nu, nv) = ((u1 - u0 + 1).max(0) as u32, (v1 - v0 + 1).max(0) as u32);
    if found < expected || (nu * nv) as usize != found {
        return Err(LensError::BoardIncomplete { found, expected });
    }
    if (nu, nv) != (nx, ny) && (nu, nv) != (ny, nx) {
        // Name the grid found the way round the board is named.
        let (got_columns, got_rows) = if (nu >= nv) == (nx >= ny) {
            (nu, nv)
        } else {
            (nv, nu)
        };
        return Err(LensError::BoardLayout {
            columns: nx,
            rows: ny,
            got_columns,
            got_rows,
        });
    }
    let at = |u: i32, v: i32| positions[&(u + u0, v + v0)];
    let (nx, ny) = (nx as i32, ny as i32);
    // Each symmetry of the rectangle (swap axes, flip either) gives one candidate order.
    let candidates = (0..8u8)
        .filter(|s| (if s & 4 != 0 { (ny, nx) } else { (nx, ny) }) == (nu as i32, nv as i32))
        .map(|s| {
            (0..ny)
                .flat_map(|j| (0..nx).map(move |i| (i, j)))
                .map(|(i, j)| {
                    let i = if s & 1 != 0 { nx - 1 - i } else { i };
                    let j = if s & 2 != 0 { ny - 1 - j } else { j };
                    if s & 4 != 0 { at(j, i) } else { at(i, j) }
                })
                .collect::<Vec<_>>()
        });
    let fits = |corners: &[Point2<f64>]| {
        let corner = |i: i32, j: i32| corners[(j * nx + i) as usize];
        let (i, j) = ((nx - 1) / 2, (ny - 1) / 2);
        let (a, b) = (
            corner(i + 1, j) - corner(i, j),
            corner(i, j + 1) - corner(i, j),
        );
        let front = a.x * b.y - a.y * b.x < 0.0;
        let (mut dark, mut light) = ((0.0, 0), (0.0, 0));
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let centre = Point2::from(
                    (corner(i, j).coords
                        + corner(i + 1, j).coords
                        + corner(i, j + 1).coords
                        + corner(i + 1, j + 1).coords)
                        / 4.0,
                );
                let value = smooth.bilinear(centre.x, centre.y).unwrap_or(0.0);
                let sum = if (i + j) % 2 == 0 {
                    &mut dark
                } else {
                    &mut light
                };
                *sum = (sum.0 + value, sum.1 + 1);
            }
        }
        front && dark.0 / f64::from(dark.1) < light.0 / f64::from(light.1)
    };
    candidates
        .filter(|corners| fits(corners))
        .min_by(|a, b| (a[0].x + a[0].y).total_cmp(&(b[0].x + b[0].y)))
        .ok_or(LensError::Mirrored)
}

/// Every corner refined with a window that stays clear of its grid neighbours.
fn refine_all(smooth: &Plane, corners: &[Point2<f64>], nx: usize) -> Vec<Point2<f64>> {
    let gradient = Gradient::of(&log_plane(smooth));
    let ny = corners.len() / nx;
    corners
        .par_iter()
        .enumerate()
        .map(|(k, &p)| {
            let (i, j) = (k % nx, k / nx);
            let spacing = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .filter_map(|&(di, dj): &(i64, i64)| {
                    let (ii, jj) = (i as i64 + di, j as i64 + dj);
                    (ii >= 0 && jj >= 0 && (ii as usize) < nx && (jj as usize) < ny)
                        .then(|| (corners[jj as usize * nx + ii as usize] - p).norm())
                })
                .fold(f64::INFINITY, f64::min);
            let half = (WINDOW_FRACTION * spacing).clamp(WINDOW_LIMITS.0, WINDOW_LIMITS.1);
            gradient.refine(p, half.round() as i64)
        })
        .collect()
}

/// log(v + ε): the lamp's shading becomes an added term whose gradient is nearly constant over
/// a corner's window, which `Gradient::refine` removes.
fn log_plane(plane: &Plane) -> Plane {
    let mut sorted = plane.values.clone();
    let k = ((sorted.len().max(1) - 1) as f64 * 0.99) as usize;
    let level = sorted
        .select_nth_unstable_by(k, f32::total_cmp)
        .1
        .max(f32::MIN_POSITIVE);
    let floor = LOG_FLOOR * level;
    Plane {
        width: plane.width,
        height: plane.height,
        values: plane
            .values
            .par_iter()
            .map(|v| (v.max(0.0) + floor).ln())
            .collect(),
    }
}

/// Central-difference gradient of a plane.
struct Gradient {
    x: Plane,
    y: Plane,
}

impl Gradient {
    fn of(plane: &Plane) -> Self {
        let (w, h) = (plane.width as usize, plane.height as usize);
        let component = |dx: usize, dy: usize| Plane {
            width: plane.width,
            height: plane.height,
            values: (0..w * h)
                .into_par_iter()
                .map(|k| {
                    let (x, y) = (k % w, k / w);
                    let (x0, x1) = (x.saturating_sub(dx), (x + dx).min(w - 1));
                    let (y0, y1) = (y.saturating_sub(dy), (y + dy).min(h - 1));
                    let span = (x1 - x0 + y1 - y0).max(1) as f32;
                    (plane.at(x1, y1) - plane.at(x0, y0)) / span
                })
                .collect(),
        };
        Self {
            x: component(1, 0),
            y: component(0, 1),
        }
    }

    /// The point where every gradient in a Gaussian-weighted window of half-size `half`, less
    /// the window's mean gradient (the shading's), is orthogonal to the offset from it: an
    /// X-junction's centre. Iterated to convergence.
    fn refine(&self, start: Point2<f64>, half: i64) -> Point2<f64> {
        let sigma = 0.5 * half as f64;
        let offsets: Vec<(Vector2<f64>, f64)> = (-half..=half)
            .flat_map(|dy| (-half..=half).map(move |dx| (dx, dy)))
            .map(|(dx, dy)| {
                let weight = (-((dx * dx + dy * dy) as f64) / (2.0 * sigma * sigma)).exp();
                (Vector2::new(dx as f64, dy as f64), weight)
            })
            .collect();
        let mut p = start;
        for _ in 0..REFINE_ITERATIONS {
            let samples: Vec<(Point2<f64>, Vector2<f64>, f64)> = offsets
                .iter()
                .filter_map(|&(offset, weight)| {
                    let q = p + offset;
                    let g = Vector2::new(self.x.bilinear(q.x, q.y)?, self.y.bilinear(q.x, q.y)?);
                    Some((q, g, weight))
                })
                .collect();
            let total: f64 = samples.iter().map(|s| s.2).sum();
            let shading = samples.iter().map(|(_, g, w)| g * *w).sum::<Vector2<f64>>()
                / total.max(f64::MIN_POSITIVE);
            let mut normal = Matrix2::zeros();
            let mut rhs = Vector2::zeros();
            for (q, g, weight) in &samples {
                let g = g - shading;
                let ggt = g * g.transpose() * *weight;
                normal += ggt;
                rhs += ggt * q.coords;
            }
            let Some(next) = normal
                .try_inverse()
                .map(|inverse| Point2::from(inverse * rhs))
            else {
                return p;
            };
            if (next - start).norm() > half as f64 {
                return p;
            }
            let moved = (next - p).norm();
            p = next;
            if moved < REFINE_CONVERGED_PX {
                break;
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Vector3};

    use super::*;
    use crate::camera::Intrinsics;
    use crate::lens::refine::RefineConfig;
    use crate::lens::simulated::{BoardShoot, board_poses, render_view, standard_lens};

    /// One view of `board` through a small distorting lens, with 0.5 % noise.
    fn shoot(columns: u32, rows: u32) -> BoardShoot {
        BoardShoot {
            intrinsics: Intrinsics {
                width: 480,
                height: 320,
                fx: 520.0,
                fy: 519.0,
                cx: 241.3,
                cy: 158.6,
                ..standard_lens()
            },
            board: Board::new(columns, rows, 0.025).unwrap(),
            views: 1,
            samples_per_axis: 3,
            noise: 0.005,
            seed: 3,
            refine: RefineConfig { estimate_k3: false },
        }
    }

    /// The pose turned by `angle` about the board's normal through its centre.
    fn rolled(shoot: &BoardShoot, angle: f64) -> Isometry3<f64> {
        let b = shoot.board;
        let centre = Vector3::new(
            0.5 * f64::from(b.columns) * b.square,
            0.5 * f64::from(b.rows) * b.square,
            0.0,
        );
        board_poses(shoot)[0]
            * Isometry3::translation(centre.x, centre.y, 0.0)
            * Isometry3::rotation(Vector3::z() * angle)
            * Isometry3::translation(-centre.x, -centre.y, 0.0)
    }

    fn truth(shoot: &BoardShoot, pose: &Isometry3<f64>) -> Vec<Point2<f64>> {
        shoot
            .board
            .object_points()
            .iter()
            .map(|p| shoot.intrinsics.project(&(pose * p)).expect("in front"))
            .collect()
    }

    /// Detected corners against the projected truth, in order: (rms, max) pixels.
    fn errors(found: &[Point2<f64>], truth: &[Point2<f64>]) -> (f64, f64) {
        assert_eq!(found.len(), truth.len());
        let e: Vec<f64> = found
            .iter()
            .zip(truth)
            .map(|(a, b)| (a - b).norm())
            .collect();
        let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
        (rms, e.iter().copied().fold(0.0, f64::max))
    }

    #[test]
    fn corners_match_the_rendered_board_in_board_order() {
        for angle in [0.0, 1.3, std::f64::consts::PI] {
            let shoot = shoot(10, 7);
            let pose = rolled(&shoot, angle);
            let image = render_view(&shoot, &pose, 0);
            let found = detect_corners(&image, &shoot.board).expect("whole board");
            let (rms, max) = errors(&found, &truth(&shoot, &pose));
            assert!(
                rms < 0.05 && max < 0.12,
                "roll {angle}: rms {rms}, max {max}"
            );
        }
    }

    #[test]
    fn a_symmetric_board_starts_nearest_the_top_left() {
        // 9×7 squares look the same turned half a turn: only the rule picks corner 0.
        for angle in [0.0, std::f64::consts::PI] {
            let shoot = shoot(9, 7);
            let pose = rolled(&shoot, angle);
            let image = render_view(&shoot, &pose, 0);
            let found = detect_corners(&image, &shoot.board).expect("whole board");
            let mut expected = truth(&shoot, &pose);
            let (first, last) = (expected[0], expected[expected.len() - 1]);
            if last.x + last.y < first.x + first.y {
                expected.reverse();
            }
            let (rms, max) = errors(&found, &expected);
            assert!(
                rms < 0.05 && max < 0.12,
                "roll {angle}: rms {rms}, max {max}"
            );
        }
    }

    #[test]
    fn a_board_partly_out_of_view_is_refused() {
        let shoot = shoot(10, 7);
        let pose = Isometry3::translation(0.09, 0.0, 0.0) * board_poses(&shoot)[0];
        let image = render_view(&shoot, &pose, 0);
        match detect_corners(&image, &shoot.board) {
            Err(LensError::BoardIncomplete { found, expected }) => {
                assert_eq!(expected, 54);
                assert!(found < expected, "{found}");
            }
            other => panic!("expected BoardIncomplete, got {other:?}"),
        }
        let black = LinearImage::new(480, 320);
        assert_eq!(
            detect_corners(&black, &shoot.board),
            Err(LensError::BoardIncomplete {
                found: 0,
                expected: 54
            })
        );
    }

    #[test]
    fn the_wrong_board_size_is_refused() {
        let shoot = shoot(10, 7);
        let image = render_view(&shoot, &board_poses(&shoot)[0], 0);
        assert_eq!(
            detect_corners(&image, &Board::new(9, 7, 0.025).unwrap()),
            Err(LensError::BoardLayout {
                columns: 8,
                rows: 6,
                got_columns: 9,
                got_rows: 6
            })
        );
    }
}
