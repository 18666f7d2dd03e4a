//! Meshes from parametric grids: each part is a surface sampled on an (s, t) grid with its own
//! rectangular UV chart, and gets area-weighted vertex normals welded across its seams and poles.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::ops::Range;

use nalgebra::{Point2, Point3, Vector3};

use crate::geometry::Mesh;

/// Points of a surface at `(cols + 1) × (rows + 1)` grid nodes, row-major in t.
/// Winding convention: ∂p/∂s × ∂p/∂t points out of the surface.
#[derive(Debug, Clone)]
pub(crate) struct Grid {
    pub cols: usize,
    pub rows: usize,
    pub points: Vec<Point3<f64>>,
}

/// An axis-aligned rectangle in the UV atlas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rect {
    pub min: [f64; 2],
    pub size: [f64; 2],
}

/// Triangles below this area (m²) are dropped: they are the collapsed quads at poles.
const DEGENERATE_AREA: f64 = 1e-14;
/// Grid points closer than this (m) share one welded normal.
const WELD_STEP: f64 = 1e-7;

impl Rect {
    pub const UNIT: Rect = Rect {
        min: [0.0, 0.0],
        size: [1.0, 1.0],
    };

    pub fn contains(&self, uv: &Point2<f64>) -> bool {
        let eps = 1e-9;
        uv.x >= self.min[0] - eps
            && uv.x <= self.min[0] + self.size[0] + eps
            && uv.y >= self.min[1] - eps
            && uv.y <= self.min[1] + self.size[1] + eps
    }
}

impl Grid {
    /// Sample `f(s, t)` for s, t in [0, 1].
    pub fn new(cols: usize, rows: usize, f: impl Fn(f64, f64) -> Point3<f64>) -> Self {
        let mut points = Vec::with_capacity((cols + 1) * (rows + 1));
        for j in 0..=rows {
            let t = j as f64 / rows as f64;
            for i in 0..=cols {
                points.push(f(i as f64 / cols as f64, t));
            }
        }
        Self { cols, rows, points }
    }

    /// A closed surface over the sphere of directions: `f` maps the unit direction at longitude
    /// s·2π and latitude (t − ½)·π to a point.
    pub fn over_sphere(cols: usize, rows: usize, f: impl Fn(&Vector3<f64>) -> Point3<f64>) -> Self {
        Self::new(cols, rows, |s, t| {
            let (theta, phi) = (2.0 * PI * s, PI * (t - 0.5));
            f(&Vector3::new(
                phi.cos() * theta.cos(),
                phi.cos() * theta.sin(),
                phi.sin(),
            ))
        })
    }

    /// A closed tube around `centre(t)` of radius `radius(t)` (zero at both ends), with frames
    /// transported along the curve so the tube does not twist.
    pub fn tube(
        cols: usize,
        rows: usize,
        centre: impl Fn(f64) -> Point3<f64>,
        radius: impl Fn(f64) -> f64,
    ) -> Self {
        let h = 1e-4;
        let tangent = |t: f64| {
            (centre((t + h).min(1.0)) - centre((t - h).max(0.0)))
                .try_normalize(1e-300)
                .unwrap_or_else(Vector3::z)
        };
        let t0 = tangent(0.0);
        let seed = if t0.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let mut normal = (seed - seed.dot(&t0) * t0).normalize();
        let mut points = Vec::with_capacity((cols + 1) * (rows + 1));
        for j in 0..=rows {
            let t = j as f64 / rows as f64;
            let tan = tangent(t);
            normal = (normal - normal.dot(&tan) * tan)
                .try_normalize(1e-12)
                .unwrap_or(normal);
            let binormal = tan.cross(&normal);
            let (c, r) = (centre(t), radius(t));
            for i in 0..=cols {
                let theta = 2.0 * PI * i as f64 / cols as f64;
                points.push(c + r * (theta.cos() * normal + theta.sin() * binormal));
            }
        }
        Self { cols, rows, points }
    }

    fn at(&self, i: usize, j: usize) -> Point3<f64> {
        self.points[j * (self.cols + 1) + i]
    }

    /// Mean length of the grid lines along s and along t (m): the chart's natural size.
    pub fn extent(&self) -> (f64, f64) {
        let mut along_s = 0.0;
        for j in 0..=self.rows {
            along_s += (0..self.cols)
                .map(|i| (self.at(i + 1, j) - self.at(i, j)).norm())
                .sum::<f64>();
        }
        let mut along_t = 0.0;
        for i in 0..=self.cols {
            along_t += (0..self.rows)
                .map(|j| (self.at(i, j + 1) - self.at(i, j)).norm())
                .sum::<f64>();
        }
        (
            along_s / (self.rows + 1) as f64,
            along_t / (self.cols + 1) as f64,
        )
    }

    pub fn translate(&mut self, offset: &Vector3<f64>) {
        for p in &mut self.points {
            *p += offset;
        }
    }
}

/// Accumulates grids into one mesh.
#[derive(Debug, Default)]
pub(crate) struct MeshBuilder {
    positions: Vec<Point3<f32>>,
    normals: Vec<Vector3<f32>>,
    uvs: Vec<Point2<f32>>,
    triangles: Vec<[u32; 3]>,
}

impl MeshBuilder {
    /// Add a grid with its UV chart; returns the range of triangle indices it became.
    pub fn add(&mut self, grid: &Grid, chart: &Rect) -> Range<u32> {
        let base = self.positions.len() as u32;
        let first_triangle = self.triangles.len() as u32;
        let index = |i: usize, j: usize| base + (j * (grid.cols + 1) + i) as u32;
        let mut sums = vec![Vector3::<f64>::zeros(); grid.points.len()];
        for j in 0..grid.rows {
            for i in 0..grid.cols {
                for corners in [
                    [(i, j), (i + 1, j), (i + 1, j + 1)],
                    [(i, j), (i + 1, j + 1), (i, j + 1)],
                ] {
                    let [a, b, c] = corners.map(|(i, j)| grid.at(i, j));
                    let twice_area = (b - a).cross(&(c - a));
                    if 0.5 * twice_area.norm() < DEGENERATE_AREA {
                        continue;
                    }
                    for (i, j) in corners {
                        sums[j * (grid.cols + 1) + i] += twice_area;
                    }
                    self.triangles.push(corners.map(|(i, j)| index(i, j)));
                }
            }
        }
        let mut welded: HashMap<[i64; 3], Vector3<f64>> = HashMap::new();
        let key = |p: &Point3<f64>| [p.x, p.y, p.z].map(|c| (c / WELD_STEP).round() as i64);
        for (p, sum) in grid.points.iter().zip(&sums) {
            *welded.entry(key(p)).or_insert_with(Vector3::zeros) += sum;
        }
        for j in 0..=grid.rows {
            for i in 0..=grid.cols {
                let p = grid.at(i, j);
                let normal = welded[&key(&p)]
                    .try_normalize(1e-300)
                    .unwrap_or_else(Vector3::z);
                self.positions.push(p.cast());
                self.normals.push(normal.cast());
                let u = chart.min[0] + chart.size[0] * i as f64 / grid.cols as f64;
                let v = chart.min[1] + chart.size[1] * j as f64 / grid.rows as f64;
                self.uvs.push(Point2::new(u as f32, v as f32));
            }
        }
        first_triangle..self.triangles.len() as u32
    }

    pub fn finish(self) -> Mesh {
        Mesh {
            positions: self.positions,
            normals: self.normals,
            uvs: self.uvs,
            triangles: self.triangles,
        }
    }
}

/// Pack charts of the given natural sizes (m) into the unit square with `gutter` between and
/// around them, at one common scale as large as a shelf packing allows; rects in input order.
pub(crate) fn pack_charts(sizes: &[(f64, f64)], gutter: f64) -> Vec<Rect> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by(|&a, &b| sizes[b].1.total_cmp(&sizes[a].1).then(a.cmp(&b)));
    let place = |scale: f64| -> Option<Vec<Rect>> {
        let mut rects = vec![
            Rect {
                min: [0.0; 2],
                size: [0.0; 2]
            };
            sizes.len()
        ];
        let (mut x, mut y, mut shelf) = (gutter, gutter, 0.0f64);
        for &k in &order {
            let (w, h) = (sizes[k].0 * scale, sizes[k].1 * scale);
            if x + w + gutter > 1.0 {
                y += shelf + gutter;
                x = gutter;
                shelf = 0.0;
            }
            if x + w + gutter > 1.0 || y + h + gutter > 1.0 {
                return None;
            }
            rects[k] = Rect {
                min: [x, y],
                size: [w, h],
            };
            x += w + gutter;
            shelf = shelf.max(h);
        }
        Some(rects)
    };
    let largest = sizes
        .iter()
        .fold(f64::MIN_POSITIVE, |m, s| m.max(s.0).max(s.1));
    let (mut low, mut high) = (0.0, (1.0 - 2.0 * gutter) / largest);
    for _ in 0..60 {
        let mid = 0.5 * (low + high);
        if place(mid).is_some() {
            low = mid
        } else {
            high = mid
        }
    }
    place(low).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_charts_do_not_overlap_and_keep_proportions() {
        let sizes = [
            (0.3, 0.2),
            (0.1, 0.25),
            (0.05, 0.05),
            (0.2, 0.01),
            (0.15, 0.12),
        ];
        let rects = pack_charts(&sizes, 0.01);
        for (k, r) in rects.iter().enumerate() {
            assert!(r.min[0] >= 0.01 - 1e-12 && r.min[1] >= 0.01 - 1e-12);
            assert!(r.min[0] + r.size[0] <= 0.99 + 1e-12 && r.min[1] + r.size[1] <= 0.99 + 1e-12);
            let ratio = r.size[0] / r.size[1];
            assert!((ratio - sizes[k].0 / sizes[k].1).abs() < 1e-9);
            for other in &rects[k + 1..] {
                let apart = r.min[0] + r.size[0] <= other.min[0]
                    || other.min[0] + other.size[0] <= r.min[0]
                    || r.min[1] + r.size[1] <= other.min[1]
                    || other.min[1] + other.size[1] <= r.min[1];
                assert!(apart, "{r:?} overlaps {other:?}");
            }
        }
        let used: f64 = rects.iter().map(|r| r.size[0] * r.size[1]).sum();
        assert!(used > 0.3, "atlas use {used}");
    }

    #[test]
    fn sphere_grid_gives_a_closed_outward_mesh() {
        let grid = Grid::over_sphere(32, 16, |d| Point3::from(*d));
        let mut builder = MeshBuilder::default();
        let range = builder.add(&grid, &Rect::UNIT);
        let mesh = builder.finish();
        assert_eq!(range, 0..(2 * 32 * 16 - 2 * 32) as u32);
        let volume: f64 = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize].cast::<f64>().coords);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum();
        assert!(
            (volume - 4.0 / 3.0 * PI).abs() < 0.05 * 4.0,
            "volume {volume}"
        );
        for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
            // Coarse grid: area weighting near the poles leans up to about 2° off the radius.
            assert!(
                (p.coords.normalize() - n).norm() < 0.05,
                "normal {n} at {p}"
            );
        }
    }
}
