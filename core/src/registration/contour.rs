//! Silhouette fill from the outlines alone. The edges of the front-facing triangles that no other
//! front triangle cancels (the contour, and the mesh's own boundary), oriented as in their
//! triangles, wind once around a point for each front layer that covers it; the same for the
//! back-facing ones. A scan line through their crossings fills each sample once where either
//! winding is nonzero, instead of filling every triangle (most of them a few samples each).

use std::collections::HashMap;

use super::raster::off_grid;

/// Every undirected edge of a mesh with the triangles that use it and in which direction.
#[derive(Debug, Clone, Default)]
pub struct EdgeFaces {
    /// Edges of exactly two triangles, one each way: (a, b, triangle a → b, triangle b → a).
    paired: Vec<[u32; 4]>,
    /// The others (boundary, non-manifold, inconsistently wound) as vertex pairs (a < b) ...
    edges: Vec<[u32; 2]>,
    /// ... and for edge `e`, `uses[offsets[e]..offsets[e + 1]]`: (triangle, +1 when it runs a → b).
    offsets: Vec<u32>,
    uses: Vec<(u32, i8)>,
}

/// Per-thread buffers of the contour fill.
#[derive(Debug, Default, Clone)]
pub struct ContourScratch {
    /// (sample row, x of the crossing, change of the front and back windings).
    crossings: Vec<(u32, f64, [i32; 2])>,
    /// Crossings ordered by row, and where each row's start.
    sorted: Vec<(f64, [i32; 2])>,
    row_starts: Vec<u32>,
    cursor: Vec<u32>,
}

impl EdgeFaces {
    pub fn new(triangles: &[[u32; 3]]) -> Self {
        let mut index: HashMap<[u32; 2], u32> = HashMap::with_capacity(triangles.len() * 3 / 2);
        let mut edges: Vec<[u32; 2]> = Vec::new();
        let mut by_edge: Vec<Vec<(u32, i8)>> = Vec::new();
        for (face, triangle) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (triangle[k], triangle[(k + 1) % 3]);
                let key = [a.min(b), a.max(b)];
                let e = *index.entry(key).or_insert_with(|| {
                    edges.push(key);
                    by_edge.push(Vec::with_capacity(2));
                    (edges.len() - 1) as u32
                });
                by_edge[e as usize].push((face as u32, if a < b { 1 } else { -1 }));
            }
        }
        let mut this = Self {
            offsets: vec![0],
            ..Self::default()
        };
        for (key, list) in edges.into_iter().zip(by_edge) {
            match list[..] {
                [(f, 1), (g, -1)] | [(g, -1), (f, 1)] => this.paired.push([key[0], key[1], f, g]),
                _ => {
                    this.edges.push(key);
                    this.uses.extend(list);
                    this.offsets.push(this.uses.len() as u32);
                }
            }
        }
        this
    }

    /// Fill the samples that some triangle covers, with vertices projected to sample coordinates
    /// (sample centres at integers) and `front` telling each triangle's facing, into the
    /// `sw` × `sh` grid. Returns the box of samples set (exclusive ends), None when none, and
    /// whether an outline leaves the grid.
    pub fn fill(
        &self,
        front: &[bool],
        projected: &[[f64; 2]],
        samples: &mut [u8],
        (sw, sh): (usize, usize),
        scratch: &mut ContourScratch,
    ) -> (Option<(usize, usize, usize, usize)>, bool) {
        scratch.crossings.clear();
        let mut outside = false;
        let mut cross = |a: u32, b: u32, multiplicity: [i32; 2]| {
            let (p, q) = (projected[a as usize], projected[b as usize]);
            outside |= off_grid(p, (sw, sh)) || off_grid(q, (sw, sh));
            // Rows whose centre y satisfies min ≤ y < max: a vertex shared by two edges counts once.
            let (lo, hi, sign) = if p[1] < q[1] {
                (p, q, multiplicity)
            } else {
                (q, p, multiplicity.map(|m| -m))
            };
            let first = lo[1].ceil().max(0.0);
            let end = hi[1].ceil().min(sh as f64);
            let slope = (hi[0] - lo[0]) / (hi[1] - lo[1]);
            let mut y = first;
            while y < end {
                let x = lo[0] + slope * (y - lo[1]);
                scratch.crossings.push((y as u32, x, sign));
                y += 1.0;
            }
        };
        for &[a, b, forward, backward] in &self.paired {
            let (f, g) = (front[forward as usize], front[backward as usize]);
            if f != g {
                let m = i32::from(f) - i32::from(g);
                cross(a, b, [m, -m]);
            }
        }
        for (e, &[a, b]) in self.edges.iter().enumerate() {
            let mut multiplicity = [0i32; 2];
            for &(face, direction) in
                &self.uses[self.offsets[e] as usize..self.offsets[e + 1] as usize]
            {
                multiplicity[usize::from(!front[face as usize])] += i32::from(direction);
            }
            if multiplicity != [0, 0] {
                cross(a, b, multiplicity);
            }
        }
        (self.sweep(samples, sw, sh, scratch), outside)
    }

    /// Order the crossings by row (counting sort) then by x, and fill the spans where a winding
    /// is nonzero.
    fn sweep(
        &self,
        samples: &mut [u8],
        sw: usize,
        sh: usize,
        scratch: &mut ContourScratch,
    ) -> Option<(usize, usize, usize, usize)> {
        let ContourScratch {
            crossings,
            sorted,
            row_starts,
            cursor,
        } = scratch;
        row_starts.clear();
        row_starts.resize(sh + 1, 0);
        for &(row, _, _) in crossings.iter() {
            row_starts[row as usize + 1] += 1;
        }
        for row in 0..sh {
            row_starts[row + 1] += row_starts[row];
        }
        sorted.clear();
        sorted.resize(crossings.len(), (0.0, [0, 0]));
        cursor.clear();
        cursor.extend_from_slice(&row_starts[..sh]);
        for &(row, x, sign) in crossings.iter() {
            let slot = &mut cursor[row as usize];
            sorted[*slot as usize] = (x, sign);
            *slot += 1;
        }
        let mut touched: Option<(usize, usize, usize, usize)> = None;
        for row in 0..sh {
            let line = &mut sorted[row_starts[row] as usize..row_starts[row + 1] as usize];
            if line.is_empty() {
                continue;
            }
            line.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
            let mut winding = [0, 0];
            for pair in line.windows(2) {
                winding[0] += pair[0].1[0];
                winding[1] += pair[0].1[1];
                if winding == [0, 0] {
                    continue;
                }
                let x0 = pair[0].0.ceil().max(0.0);
                let x1 = pair[1].0.ceil().min(sw as f64);
                if x0 < x1 {
                    let (x0, x1) = (x0 as usize, x1 as usize);
                    samples[row * sw + x0..row * sw + x1].fill(1);
                    touched = Some(match touched {
                        None => (x0, row, x1, row + 1),
                        Some((a, b, c, _)) => (a.min(x0), b, c.max(x1), row + 1),
                    });
                }
            }
        }
        touched
    }
}
