//! Charts for meshes without usable texture coordinates: triangles grouped by the dominant axis
//! of their normal into edge-connected pieces, each projected orthographically onto its plane.

use std::collections::HashMap;

use nalgebra::{Point2, Point3, Vector3};

use crate::geometry::Mesh;

/// A set of triangles laid out by orthographic projection along one signed axis.
#[derive(Debug, Clone)]
pub(crate) struct Chart {
    /// 0, 1, 2 for x, y, z; `positive` says which way the triangles face.
    pub axis: usize,
    pub positive: bool,
    pub triangles: Vec<u32>,
    /// Box of the projected corners on the chart's plane (m).
    pub min: Point2<f64>,
    pub max: Point2<f64>,
}

impl Chart {
    fn new(mesh: &Mesh, axis: usize, positive: bool, triangles: Vec<u32>) -> Self {
        let mut min = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut max = -min;
        for &t in &triangles {
            for &i in &mesh.triangles[t as usize] {
                let p = project(&mesh.positions[i as usize], axis, positive);
                min = min.inf(&p);
                max = max.sup(&p);
            }
        }
        Chart {
            axis,
            positive,
            triangles,
            min,
            max,
        }
    }

    /// Width and height of the projected box (m).
    pub fn extent(&self) -> (f64, f64) {
        (self.max.x - self.min.x, self.max.y - self.min.y)
    }

    /// Coordinates on the chart's plane (m), oriented so that the triangles keep their winding.
    pub fn project(&self, p: &Point3<f32>) -> Point2<f64> {
        project(p, self.axis, self.positive)
    }
}

/// The two other coordinates of `p`: (y, z), (z, x) or (x, y), swapped for negative axes.
fn project(p: &Point3<f32>, axis: usize, positive: bool) -> Point2<f64> {
    let (u, v) = (p[(axis + 1) % 3] as f64, p[(axis + 2) % 3] as f64);
    if positive {
        Point2::new(u, v)
    } else {
        Point2::new(v, u)
    }
}

/// `(p1 - p0) × (p2 - p0)` of triangle `t` in f64.
pub(crate) fn cross(mesh: &Mesh, t: usize) -> Vector3<f64> {
    let p = mesh.triangles[t].map(|i| mesh.positions[i as usize].cast::<f64>());
    (p[1] - p[0]).cross(&(p[2] - p[0]))
}

/// Smallest `|cross|` of a triangle that has an area, relative to the squared box diagonal.
pub(crate) fn area_floor(mesh: &Mesh) -> f64 {
    1e-14 * mesh.bounds().size().norm_squared()
}

/// The charts of a mesh, and its triangles without area (which get no chart).
pub(crate) fn segment(mesh: &Mesh) -> (Vec<Chart>, Vec<u32>) {
    let floor = area_floor(mesh);
    let mut degenerate = Vec::new();
    // Group key per triangle: 2 · axis + (negative as usize), or None without area.
    let keys: Vec<Option<usize>> = (0..mesh.triangles.len())
        .map(|t| {
            let n = cross(mesh, t);
            if n.norm() <= floor {
                degenerate.push(t as u32);
                return None;
            }
            let axis = n.iamax();
            Some(2 * axis + usize::from(n[axis] < 0.0))
        })
        .collect();
    let welded = weld(mesh);
    let all: Vec<u32> = (0..mesh.triangles.len() as u32)
        .filter(|&t| keys[t as usize].is_some())
        .collect();
    let charts = components(&welded, &all, |t| keys[t as usize])
        .into_iter()
        .map(|piece| {
            let key = keys[piece[0] as usize].expect("only triangles with area are grouped");
            Chart::new(mesh, key / 2, key.is_multiple_of(2), piece)
        })
        .collect();
    (charts, degenerate)
}

/// A chart cut in two at the median depth along its axis, each half in edge-connected pieces:
/// for charts whose projection folds over itself.
pub(crate) fn split(mesh: &Mesh, chart: &Chart) -> Vec<Chart> {
    let depth = |t: u32| -> f64 {
        mesh.triangles[t as usize]
            .iter()
            .map(|&i| f64::from(mesh.positions[i as usize][chart.axis]))
            .sum()
    };
    let mut order = chart.triangles.clone();
    order.sort_by(|&a, &b| depth(a).total_cmp(&depth(b)));
    let near: HashMap<u32, usize> = order
        .iter()
        .enumerate()
        .map(|(k, &t)| (t, usize::from(k >= order.len() / 2)))
        .collect();
    components(&weld(mesh), &chart.triangles, |t| Some(near[&t]))
        .into_iter()
        .map(|piece| Chart::new(mesh, chart.axis, chart.positive, piece))
        .collect()
}

/// Triangles with vertices merged where positions are equal bit for bit, so that seams of the
/// mesh's own texture coordinates do not cut charts.
fn weld(mesh: &Mesh) -> Vec<[u32; 3]> {
    let mut first: HashMap<[u32; 3], u32> = HashMap::with_capacity(mesh.positions.len());
    let canonical: Vec<u32> = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            // Adding 0 turns −0 into +0.
            let bits = [p.x, p.y, p.z].map(|c| (c + 0.0).to_bits());
            *first.entry(bits).or_insert(i as u32)
        })
        .collect();
    mesh.triangles
        .iter()
        .map(|t| t.map(|i| canonical[i as usize]))
        .collect()
}

/// Pieces of `triangles` connected through shared edges between triangles of equal key.
fn components<K: PartialEq>(
    welded: &[[u32; 3]],
    triangles: &[u32],
    key: impl Fn(u32) -> Option<K>,
) -> Vec<Vec<u32>> {
    let mut parent: Vec<usize> = (0..triangles.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut edges: HashMap<(u32, u32), usize> = HashMap::with_capacity(triangles.len() * 2);
    for (k, &t) in triangles.iter().enumerate() {
        let [a, b, c] = welded[t as usize];
        for (p, q) in [(a, b), (b, c), (c, a)] {
            let edge = (p.min(q), p.max(q));
            match edges.get(&edge) {
                Some(&other) if key(triangles[other]) == key(t) => {
                    let (r, s) = (root(&mut parent, k), root(&mut parent, other));
                    parent[r] = s;
                }
                Some(_) => {}
                None => {
                    edges.insert(edge, k);
                }
            }
        }
    }
    let mut piece_of: HashMap<usize, usize> = HashMap::new();
    let mut pieces: Vec<Vec<u32>> = Vec::new();
    for (k, &t) in triangles.iter().enumerate() {
        let r = root(&mut parent, k);
        let p = *piece_of.entry(r).or_insert_with(|| {
            pieces.push(Vec::new());
            pieces.len() - 1
        });
        pieces[p].push(t);
    }
    pieces
}

/// The mesh laid out in its charts: chart `c`'s box has its top-left corner at cell
/// `corners[c]` and `scale` texels per metre; a vertex is duplicated for every chart it is in,
/// and the corners of triangles without area sit at UV (0, 0).
pub(crate) fn lay_out(
    mesh: &Mesh,
    charts: &[Chart],
    degenerate: &[u32],
    corners: &[(u32, u32)],
    scale: f64,
    size: u32,
) -> Mesh {
    let s = f64::from(size);
    let mut chart_of = vec![usize::MAX; mesh.triangles.len()];
    for (c, chart) in charts.iter().enumerate() {
        for &t in &chart.triangles {
            chart_of[t as usize] = c;
        }
    }
    let null_chart = charts.len();
    for &t in degenerate {
        chart_of[t as usize] = null_chart;
    }
    let mut vertex: HashMap<(usize, u32), u32> = HashMap::with_capacity(mesh.positions.len() * 2);
    let (mut positions, mut normals, mut uvs) = (Vec::new(), Vec::new(), Vec::new());
    let triangles = mesh
        .triangles
        .iter()
        .zip(&chart_of)
        .map(|(t, &c)| {
            t.map(|i| {
                *vertex.entry((c, i)).or_insert_with(|| {
                    let p = mesh.positions[i as usize];
                    let uv = match charts.get(c) {
                        Some(chart) => {
                            let (w, h) = chart.extent();
                            let (x, y) = corners[c];
                            // Centred in its cells: half the rounding slack on either side.
                            let (cw, ch) = cells(w, h, scale);
                            let (mx, my) = (
                                0.5 * (f64::from(cw) - w * scale),
                                0.5 * (f64::from(ch) - h * scale),
                            );
                            let q = chart.project(&p);
                            let column = f64::from(x) + mx + (q.x - chart.min.x) * scale;
                            let row = f64::from(y) + my + (chart.max.y - q.y) * scale;
                            Point2::new((column / s) as f32, (1.0 - row / s) as f32)
                        }
                        None => Point2::new(0.0, 0.0),
                    };
                    positions.push(p);
                    normals.push(mesh.normals[i as usize]);
                    uvs.push(uv);
                    (positions.len() - 1) as u32
                })
            })
        })
        .collect();
    Mesh {
        positions,
        normals,
        uvs,
        triangles,
    }
}

/// Cells (columns, rows) a box of `w × h` metres takes at `scale` texels per metre.
pub(crate) fn cells(w: f64, h: f64, scale: f64) -> (u32, u32) {
    let n = |e: f64| ((e * scale).ceil() as u32).max(1);
    (n(w), n(h))
}
