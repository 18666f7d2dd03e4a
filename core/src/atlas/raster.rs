//! Rasterising texture space: which triangle holds each texel centre, overlap counts, the
//! nearest point of a triangle to a texel, and dilation of per-texel images past the charts.

use nalgebra::Point2;

use crate::atlas::EMPTY;
use crate::geometry::Mesh;

/// The surface point a texel shows: triangle and barycentric weights.
pub(crate) type Sample = (u32, [f64; 2]);

/// How far inside (texel-space barycentric units) a centre must be to count as strictly inside.
const STRICT: f64 = 1e-9;

/// Pixel coordinates (texel centres at integers) of texture coordinates `uv`.
pub(crate) fn uv_to_texel(uv: &Point2<f32>, size: u32) -> Point2<f64> {
    let s = f64::from(size);
    Point2::new(f64::from(uv.x) * s - 0.5, (1.0 - f64::from(uv.y)) * s - 0.5)
}

/// Corners of triangle `t` in pixel coordinates, or None when its UV area is zero.
pub(crate) fn texel_triangle(mesh: &Mesh, t: usize, size: u32) -> Option<[Point2<f64>; 3]> {
    let [a, b, c] = mesh.triangles[t].map(|i| uv_to_texel(&mesh.uvs[i as usize], size));
    ((b - a).perp(&(c - a)).abs() >= 1e-12).then_some([a, b, c])
}

/// Calls `f(x, y)` for every texel centre in the triangle: on its closed area, or strictly inside.
fn for_each_centre(
    [a, b, c]: &[Point2<f64>; 3],
    size: u32,
    strict: bool,
    mut f: impl FnMut(usize, usize),
) {
    let n = size as usize;
    let area = (b - a).perp(&(c - a));
    let lo = a.inf(b).inf(c);
    let hi = a.sup(b).sup(c);
    let range = |lo: f64, hi: f64| {
        let first = lo.ceil().max(0.0) as usize;
        let end = ((hi.floor().max(-1.0) + 1.0) as usize).min(n);
        first..end
    };
    let eps = if strict { STRICT } else { -STRICT };
    for y in range(lo.y, hi.y) {
        for x in range(lo.x, hi.x) {
            let q = Point2::new(x as f64, y as f64);
            let w1 = (q - a).perp(&(c - a)) / area;
            let w2 = (b - a).perp(&(q - a)) / area;
            if w1 >= eps && w2 >= eps && 1.0 - w1 - w2 >= eps {
                f(x, y);
            }
        }
    }
}

/// For every cell, row by row, the last triangle whose closed UV area holds its centre (or
/// `EMPTY`), and for every triangle whether it holds any centre.
pub(crate) fn owners(mesh: &Mesh, size: u32) -> (Vec<u32>, Vec<bool>) {
    let n = size as usize;
    let mut owner = vec![EMPTY; n * n];
    let mut holds = vec![false; mesh.triangles.len()];
    for (t, held) in holds.iter_mut().enumerate() {
        if let Some(tri) = texel_triangle(mesh, t, size) {
            for_each_centre(&tri, size, false, |x, y| {
                owner[y * n + x] = t as u32;
                *held = true;
            });
        }
    }
    (owner, holds)
}

/// For every cell, row by row, how many triangles hold its centre strictly inside (at most 255).
pub(crate) fn overlap_counts(mesh: &Mesh, size: u32) -> Vec<u8> {
    let n = size as usize;
    let mut count = vec![0u8; n * n];
    for t in 0..mesh.triangles.len() {
        if let Some(tri) = texel_triangle(mesh, t, size) {
            for_each_centre(&tri, size, true, |x, y| {
                count[y * n + x] = count[y * n + x].saturating_add(1);
            });
        }
    }
    count
}

/// Whether the triangle strictly holds a centre of a cell that `count` says two triangles hold.
pub(crate) fn on_overlap(tri: &[Point2<f64>; 3], size: u32, count: &[u8]) -> bool {
    let mut hit = false;
    for_each_centre(tri, size, true, |x, y| {
        hit |= count[y * size as usize + x] > 1
    });
    hit
}

/// Give every empty cell that a triangle holding no centre overlaps (by more than a sliver) to
/// that triangle, so thin charts keep texels.
pub(crate) fn cover_slivers(mesh: &Mesh, size: u32, owner: &mut [u32], holds: &[bool]) {
    let n = size as usize;
    for (t, _) in holds.iter().enumerate().filter(|(_, held)| !**held) {
        let Some(tri) = texel_triangle(mesh, t, size) else {
            continue;
        };
        let [a, b, c] = tri;
        let (lo, hi) = (a.inf(&b).inf(&c), a.sup(&b).sup(&c));
        // Cell (x, y) spans [x - 0.5, x + 0.5] × [y - 0.5, y + 0.5] in pixel coordinates.
        let range = |lo: f64, hi: f64| {
            let first = (lo + 0.5).floor().max(0.0) as usize;
            let end = (((hi + 0.5).floor() + 1.0).max(0.0) as usize).min(n);
            first..end
        };
        for y in range(lo.y, hi.y) {
            for x in range(lo.x, hi.x) {
                if owner[y * n + x] == EMPTY && overlaps_cell(&tri, x, y) {
                    owner[y * n + x] = t as u32;
                }
            }
        }
    }
}

/// Whether the triangle overlaps cell (x, y), shrunk by 10⁻⁴ texel so that touching is not
/// overlapping (separating axes: the box's two and the triangle's three edge normals).
fn overlaps_cell(tri: &[Point2<f64>; 3], x: usize, y: usize) -> bool {
    let h = 0.5 - 1e-4;
    let centre = Point2::new(x as f64, y as f64);
    let local = tri.map(|p| p - centre);
    let separated = |axis: nalgebra::Vector2<f64>| {
        let radius = h * (axis.x.abs() + axis.y.abs());
        let d = local.map(|p| p.dot(&axis));
        let (lo, hi) = (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]));
        lo > radius || hi < -radius
    };
    let edges = [tri[1] - tri[0], tri[2] - tri[1], tri[0] - tri[2]];
    !(separated(nalgebra::Vector2::x())
        || separated(nalgebra::Vector2::y())
        || edges
            .iter()
            .any(|e| separated(nalgebra::Vector2::new(-e.y, e.x))))
}

/// Barycentric weights (of the second and third corner) of the triangle's point nearest `q`.
pub(crate) fn nearest_barycentric([a, b, c]: &[Point2<f64>; 3], q: &Point2<f64>) -> [f64; 2] {
    let area = (b - a).perp(&(c - a));
    let w1 = (q - a).perp(&(c - a)) / area;
    let w2 = (b - a).perp(&(q - a)) / area;
    if w1 >= 0.0 && w2 >= 0.0 && w1 + w2 <= 1.0 {
        return [w1, w2];
    }
    // Outside: the nearest point of the three edges, as (t along the edge, squared distance).
    let on_edge = |p: &Point2<f64>, r: &Point2<f64>| {
        let e = r - p;
        let t = ((q - p).dot(&e) / e.norm_squared().max(1e-300)).clamp(0.0, 1.0);
        (t, (p + e * t - q).norm_squared())
    };
    let (tab, dab) = on_edge(a, b);
    let (tbc, dbc) = on_edge(b, c);
    let (tca, dca) = on_edge(c, a);
    if dab <= dbc && dab <= dca {
        [tab, 0.0]
    } else if dbc <= dca {
        [1.0 - tbc, tbc]
    } else {
        [0.0, 1.0 - tca]
    }
}

/// For every texel, row by row, the surface point at its centre, if a triangle covers it.
pub(crate) fn rasterise(mesh: &Mesh, size: u32) -> Vec<Option<Sample>> {
    let n = size as usize;
    let (owner, _) = owners(mesh, size);
    owner
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            if t == EMPTY {
                return None;
            }
            let tri = texel_triangle(mesh, t as usize, size)?;
            let q = Point2::new((k % n) as f64, (k / n) as f64);
            Some((t, nearest_barycentric(&tri, &q)))
        })
        .collect()
}

/// Give each cell equal to `empty` next to a filled one that neighbour's value, `rings` times
/// (the first filled of the four edge neighbours, then the four diagonal ones).
pub(crate) fn dilate_cells<T: Copy + PartialEq>(values: &mut [T], n: usize, empty: T, rings: u32) {
    const NEIGHBOURS: [(isize, isize); 8] = [
        (-1, 0),
        (1, 0),
        (0, -1),
        (0, 1),
        (-1, -1),
        (1, -1),
        (-1, 1),
        (1, 1),
    ];
    assert_eq!(
        values.len(),
        n * n,
        "dilation of an image that is not {n}×{n}"
    );
    let mut updates = Vec::new();
    for _ in 0..rings {
        updates.clear();
        for y in 0..n {
            for x in 0..n {
                if values[y * n + x] != empty {
                    continue;
                }
                let source = NEIGHBOURS.iter().find_map(|(dx, dy)| {
                    let (sx, sy) = (x.checked_add_signed(*dx)?, y.checked_add_signed(*dy)?);
                    let v = *values.get(sy * n + sx).filter(|_| sx < n && sy < n)?;
                    (v != empty).then_some(v)
                });
                if let Some(source) = source {
                    updates.push((y * n + x, source));
                }
            }
        }
        if updates.is_empty() {
            break;
        }
        for &(target, source) in &updates {
            values[target] = source;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dilation_fills_only_near_the_charts() {
        let n = 9;
        let mut cover = vec![None; n * n];
        let mark = (3, [0.25, 0.5]);
        cover[4 * n + 4] = Some(mark);
        dilate_cells(&mut cover, n, None, 2);
        for y in 0..n {
            for x in 0..n {
                let near = x.abs_diff(4) <= 2 && y.abs_diff(4) <= 2;
                assert_eq!(cover[y * n + x] == Some(mark), near, "({x}, {y})");
                assert_eq!(cover[y * n + x].is_some(), near, "({x}, {y})");
            }
        }
    }

    #[test]
    fn nearest_point_and_cell_overlap_agree_with_geometry() {
        let tri = [
            Point2::new(0.0, 0.0),
            Point2::new(4.0, 0.0),
            Point2::new(0.0, 4.0),
        ];
        // Inside: the point's own weights; outside: the foot on the hypotenuse or a corner.
        assert_eq!(
            nearest_barycentric(&tri, &Point2::new(1.0, 2.0)),
            [0.25, 0.5]
        );
        let [w1, w2] = nearest_barycentric(&tri, &Point2::new(3.0, 3.0));
        assert!((w1 - 0.5).abs() < 1e-12 && (w2 - 0.5).abs() < 1e-12);
        assert_eq!(
            nearest_barycentric(&tri, &Point2::new(-1.0, -2.0)),
            [0.0, 0.0]
        );
        assert_eq!(
            nearest_barycentric(&tri, &Point2::new(6.0, -1.0)),
            [1.0, 0.0]
        );
        // Cells (x, y) span [x ± 0.5] × [y ± 0.5]; the hypotenuse x + y = 4 just misses (3, 2).
        assert!(overlaps_cell(&tri, 0, 0) && overlaps_cell(&tri, 2, 1));
        assert!(overlaps_cell(&tri, 3, 1) && !overlaps_cell(&tri, 3, 2));
        assert!(!overlaps_cell(&tri, 5, 0) && !overlaps_cell(&tri, 1, 5));
    }
}
