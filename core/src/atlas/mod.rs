//! Texture atlas of a mesh (seed section 7.7.1): every covered texel names the surface point
//! at its centre; meshes whose texture coordinates are usable keep them, others get charts.

mod charts;
mod pack;
pub(crate) mod raster;

use nalgebra::{Point2, Point3, Vector3};
use rayon::prelude::*;

use crate::geometry::Mesh;

/// Marks an atlas cell no chart covers, in `Atlas::index`.
pub const EMPTY: u32 = u32::MAX;

/// Why an atlas could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AtlasError {
    #[error("atlas size {size} is outside 8..={max}")]
    Size { size: u32, max: u32 },
    #[error("the mesh has no triangle of positive area to lay out")]
    NoArea,
    #[error(
        "{charts} charts do not fit an atlas of size {size} with gutters of {gutter} texels; \
         use a larger size or narrower gutters"
    )]
    Full {
        charts: usize,
        size: u32,
        gutter: u32,
    },
}

/// How to lay out an atlas.
#[derive(Debug, Clone, PartialEq)]
pub struct AtlasOptions {
    /// Empty texels between charts that the atlas makes.
    pub gutter_texels: u32,
    /// Keep the mesh's own texture coordinates when they are usable.
    pub keep_uvs: bool,
}

impl Default for AtlasOptions {
    fn default() -> Self {
        Self {
            gutter_texels: 2,
            keep_uvs: true,
        }
    }
}

/// Largest atlas side accepted.
pub const MAX_ATLAS_SIZE: u32 = 8192;

/// One covered texel: its cell and the surface point at its centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtlasTexel {
    /// Column and row (row 0 at the top, as in the exported images).
    pub x: u32,
    pub y: u32,
    pub triangle: u32,
    /// Weights of the triangle's second and third vertex.
    pub barycentric: [f64; 2],
    /// Object coordinates (m).
    pub position: Point3<f64>,
    /// Unit interpolated vertex normal.
    pub normal: Vector3<f64>,
}

/// A square atlas over a mesh that carries the texture coordinates the atlas is laid out in.
#[derive(Debug, Clone)]
pub struct Atlas {
    pub size: u32,
    /// The mesh with the texture coordinates of this atlas (the input's own when usable).
    pub mesh: Mesh,
    /// Covered texels, row by row.
    pub texels: Vec<AtlasTexel>,
    /// `size × size` cells, row by row: index into `texels`, or `EMPTY`.
    pub index: Vec<u32>,
    /// Texel side on the chart planes (m) when the atlas made charts; None with the mesh's UVs.
    pub texel_size: Option<f64>,
    /// Chart of each triangle when the atlas made charts (`EMPTY` for triangles without area),
    /// else empty.
    pub chart_of: Vec<u32>,
}

impl Atlas {
    /// Index into `texels` of cell (x, y), if covered.
    pub fn texel_at(&self, x: u32, y: u32) -> Option<usize> {
        if x >= self.size || y >= self.size {
            return None;
        }
        let i = self.index[(y * self.size + x) as usize];
        (i != EMPTY).then_some(i as usize)
    }
}

/// The atlas of `mesh` at `size`² texels: the mesh's own texture coordinates if `keep_uvs` and
/// they are usable (present, in [0, 1], no texel centre strictly inside two triangles), else
/// charts at one texel density, packed with `gutter_texels` empty texels between them.
pub fn build(mesh: &Mesh, size: u32, options: &AtlasOptions) -> Result<Atlas, AtlasError> {
    if !(8..=MAX_ATLAS_SIZE).contains(&size) {
        return Err(AtlasError::Size {
            size,
            max: MAX_ATLAS_SIZE,
        });
    }
    let floor = charts::area_floor(mesh);
    if !(0..mesh.triangles.len()).any(|t| charts::cross(mesh, t).norm() > floor) {
        return Err(AtlasError::NoArea);
    }
    let (laid_out, texel_size, chart_of) = if options.keep_uvs && uvs_usable(mesh, size) {
        (mesh.clone(), None, Vec::new())
    } else {
        let (laid_out, scale, chart_of) = make_charts(mesh, size, options.gutter_texels)?;
        (laid_out, Some(1.0 / scale), chart_of)
    };
    let (mut owner, holds) = raster::owners(&laid_out, size);
    raster::cover_slivers(&laid_out, size, &mut owner, &holds);
    let n = size as usize;
    let rows: Vec<Vec<AtlasTexel>> = owner
        .par_chunks(n)
        .enumerate()
        .map(|(y, row)| {
            let texel = |(x, &t): (usize, &u32)| {
                let tri = raster::texel_triangle(&laid_out, t as usize, size)?;
                let centre = Point2::new(x as f64, y as f64);
                let barycentric = raster::nearest_barycentric(&tri, &centre);
                let point = laid_out.surface_point(t, barycentric);
                Some(AtlasTexel {
                    x: x as u32,
                    y: y as u32,
                    triangle: t,
                    barycentric,
                    position: point.position,
                    normal: point.shading_normal,
                })
            };
            row.iter()
                .enumerate()
                .filter(|(_, t)| **t != EMPTY)
                .filter_map(texel)
                .collect()
        })
        .collect();
    let texels: Vec<AtlasTexel> = rows.into_iter().flatten().collect();
    let mut index = vec![EMPTY; n * n];
    for (k, texel) in texels.iter().enumerate() {
        index[texel.y as usize * n + texel.x as usize] = k as u32;
    }
    Ok(Atlas {
        size,
        mesh: laid_out,
        texels,
        index,
        texel_size,
        chart_of,
    })
}

/// Give each cell of a `size`² image (row by row) equal to `empty` and next to a filled one that
/// neighbour's value, `rings` times, so that filtering across the gutters finds chart values.
pub fn dilate<T: Copy + PartialEq>(atlas: &Atlas, values: &mut [T], empty: T, rings: u32) {
    raster::dilate_cells(values, atlas.size as usize, empty, rings);
}

/// Whether the mesh's texture coordinates can be the atlas at `size`.
fn uvs_usable(mesh: &Mesh, size: u32) -> bool {
    !mesh.uvs.is_empty()
        && mesh
            .uvs
            .iter()
            .all(|uv| (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y))
        && raster::overlap_counts(mesh, size).iter().all(|&c| c <= 1)
}

/// Most rounds of cutting charts whose projection folds over itself.
const MAX_ROUNDS: usize = 6;

/// The mesh laid out in charts, the scale (texels per metre) and the chart of each triangle.
fn make_charts(mesh: &Mesh, size: u32, gutter: u32) -> Result<(Mesh, f64, Vec<u32>), AtlasError> {
    let (mut charts, degenerate) = charts::segment(mesh);
    for round in 0..=MAX_ROUNDS {
        let extents: Vec<(f64, f64)> = charts.iter().map(charts::Chart::extent).collect();
        let (scale, corners) = pack::pack(&extents, size, gutter).ok_or(AtlasError::Full {
            charts: charts.len(),
            size,
            gutter,
        })?;
        let laid_out = charts::lay_out(mesh, &charts, &degenerate, &corners, scale, size);
        // Charts lie in boxes of their own: only a chart folding over itself can overlap.
        let count = raster::overlap_counts(&laid_out, size);
        let folded: Vec<bool> = charts
            .iter()
            .map(|chart| {
                chart.triangles.len() > 1
                    && chart.triangles.iter().any(|&t| {
                        raster::texel_triangle(&laid_out, t as usize, size)
                            .is_some_and(|tri| raster::on_overlap(&tri, size, &count))
                    })
            })
            .collect();
        if round == MAX_ROUNDS || !folded.contains(&true) {
            let mut chart_of = vec![EMPTY; mesh.triangles.len()];
            for (c, chart) in charts.iter().enumerate() {
                for &t in &chart.triangles {
                    chart_of[t as usize] = c as u32;
                }
            }
            return Ok((laid_out, scale, chart_of));
        }
        charts = charts
            .into_iter()
            .zip(folded)
            .flat_map(|(chart, folded)| {
                if folded {
                    charts::split(mesh, &chart)
                } else {
                    vec![chart]
                }
            })
            .collect();
    }
    unreachable!("the rounds end at MAX_ROUNDS")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::builtin;

    /// Corners of triangle `t` in pixel coordinates (texel centres at integers).
    fn pixel_triangle(mesh: &Mesh, t: usize, size: u32) -> [Point2<f64>; 3] {
        let s = f64::from(size);
        mesh.triangles[t].map(|i| {
            let uv = mesh.uvs[i as usize].cast::<f64>();
            Point2::new(uv.x * s - 0.5, (1.0 - uv.y) * s - 0.5)
        })
    }

    /// Twice the signed area of (a, b, c).
    fn orient(a: &Point2<f64>, b: &Point2<f64>, c: &Point2<f64>) -> f64 {
        (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
    }

    /// Texel centres strictly inside two or more UV triangles, counted by brute force.
    fn overlapping_centres(mesh: &Mesh, size: u32) -> usize {
        let n = size as usize;
        let mut count = vec![0u32; n * n];
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = pixel_triangle(mesh, t, size);
            let sign = orient(&a, &b, &c).signum();
            for (k, hits) in count.iter_mut().enumerate() {
                let q = Point2::new((k % n) as f64, (k / n) as f64);
                let inside = [(&a, &b), (&b, &c), (&c, &a)]
                    .iter()
                    .all(|(p, r)| sign * orient(p, r, &q) > 1e-9);
                *hits += u32::from(sign != 0.0 && inside);
            }
        }
        count.iter().filter(|&&c| c > 1).count()
    }

    /// Surface area per texel of triangle `t`: its area over its UV area in texels.
    fn area_per_texel(mesh: &Mesh, t: usize, size: u32) -> f64 {
        let [a, b, c] = pixel_triangle(mesh, t, size);
        let p = mesh.triangles[t].map(|i| mesh.positions[i as usize].cast::<f64>());
        (p[1] - p[0]).cross(&(p[2] - p[0])).norm() / orient(&a, &b, &c).abs()
    }

    /// Checks an atlas that made charts for `input`: corners, UV range, overlaps, gutters,
    /// uniform density, texel points and covered area; returns the covered fraction.
    fn check_charts(input: &Mesh, atlas: &Atlas, gutter: u32, brute_force: bool) -> f64 {
        let (mesh, size, n) = (&atlas.mesh, atlas.size, atlas.size as usize);
        assert_eq!(mesh.triangles.len(), input.triangles.len());
        for (out, inp) in mesh.triangles.iter().zip(&input.triangles) {
            for (&o, &i) in out.iter().zip(inp) {
                assert_eq!(mesh.positions[o as usize], input.positions[i as usize]);
                assert_eq!(mesh.normals[o as usize], input.normals[i as usize]);
            }
        }
        assert!(
            mesh.uvs
                .iter()
                .all(|uv| (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y))
        );
        if brute_force {
            assert_eq!(overlapping_centres(mesh, size), 0);
        } else {
            assert!(raster::overlap_counts(mesh, size).iter().all(|&c| c <= 1));
        }
        // Triangles sharing an output vertex are in one chart.
        let mut chart_of_vertex = vec![EMPTY; mesh.positions.len()];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for &v in tri {
                let c = atlas.chart_of[t];
                assert!(chart_of_vertex[v as usize] == EMPTY || chart_of_vertex[v as usize] == c);
                chart_of_vertex[v as usize] = c;
            }
        }
        // Any two texels of different charts are more than `gutter` apart (Chebyshev).
        let chart = |k: u32| atlas.chart_of[atlas.texels[k as usize].triangle as usize];
        let g = gutter as i64;
        for texel in &atlas.texels {
            let own = atlas.chart_of[texel.triangle as usize];
            for dy in -g..=g {
                for dx in -g..=g {
                    let (x, y) = (texel.x as i64 + dx, texel.y as i64 + dy);
                    if (0..n as i64).contains(&x) && (0..n as i64).contains(&y) {
                        let k = atlas.index[y as usize * n + x as usize];
                        assert!(
                            k == EMPTY || chart(k) == own,
                            "texel {texel:?} near chart {}",
                            chart(k)
                        );
                    }
                }
            }
        }
        // One density: projected area (on the chart's axis plane) per texel is texel_size².
        let texel_area = atlas.texel_size.expect("charts have a texel size").powi(2);
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = pixel_triangle(mesh, t, size);
            let p = mesh.triangles[t].map(|i| mesh.positions[i as usize].cast::<f64>());
            let normal = (p[1] - p[0]).cross(&(p[2] - p[0]));
            let uv_area = orient(&a, &b, &c).abs();
            if uv_area > 1.0 {
                let projected = normal[normal.iamax()].abs() / uv_area;
                assert!(
                    (projected / texel_area - 1.0).abs() < 1e-3,
                    "triangle {t}: {projected} m² per texel, not {texel_area}"
                );
            }
        }
        // Texels name their surface point; their summed areas are the surface's.
        let mut area = 0.0;
        for (k, texel) in atlas.texels.iter().enumerate() {
            assert_eq!(
                atlas.index[texel.y as usize * n + texel.x as usize],
                k as u32
            );
            let point = mesh.surface_point(texel.triangle, texel.barycentric);
            assert_eq!(point.position, texel.position);
            area += area_per_texel(mesh, texel.triangle as usize, size);
        }
        let covered = atlas.index.iter().filter(|&&k| k != EMPTY).count();
        assert_eq!(covered, atlas.texels.len());
        let relative = area / input.surface_area() - 1.0;
        assert!(
            relative.abs() < 0.03,
            "texel area {area} vs surface {}",
            input.surface_area()
        );
        covered as f64 / (n * n) as f64
    }

    #[test]
    fn builtin_objects_keep_their_uvs() {
        let sphere = builtin("sphere5").expect("sphere5").mesh;
        let atlas = build(&sphere, 128, &AtlasOptions::default()).expect("atlas");
        assert_eq!(atlas.mesh, sphere);
        assert_eq!(atlas.texel_size, None);
        assert!(
            atlas.texels.len() > 128 * 120,
            "{} texels",
            atlas.texels.len()
        );
        let centre = Point3::new(0.0, 0.0, 0.1);
        for (k, texel) in atlas.texels.iter().enumerate() {
            let r = (texel.position - centre).norm();
            assert!((r - 0.1).abs() < 1e-3, "texel {texel:?} at radius {r}");
            assert!(texel.normal.dot(&(texel.position - centre)) > 0.0);
            assert_eq!(atlas.texel_at(texel.x, texel.y), Some(k));
            // The texel shows the point at its centre (or the nearest one, beside a chart).
            let uv = atlas
                .mesh
                .surface_point(texel.triangle, texel.barycentric)
                .uv
                .unwrap();
            let centre_uv = Point2::new(
                (texel.x as f64 + 0.5) / 128.0,
                1.0 - (texel.y as f64 + 0.5) / 128.0,
            );
            assert!(
                (uv - centre_uv).amax() <= 0.5 / 128.0 + 1e-9,
                "texel {texel:?} shows {uv:?}"
            );
        }
    }

    #[test]
    fn cube_charts_pack_and_dilate() {
        let mesh = Mesh::cube([0.0, 0.0, 0.0], 0.05);
        let options = AtlasOptions::default();
        let atlas = build(&mesh, 128, &options).expect("atlas");
        let covered = check_charts(&mesh, &atlas, options.gutter_texels, true);
        assert_eq!(
            atlas.chart_of.iter().max(),
            Some(&5),
            "six faces, six charts"
        );
        // Six squares in a 2 × 3 grid with gutters of 2: 6 · 41² / 128² = 0.62.
        assert!(covered > 0.6, "covered {covered}");
        let big = build(&mesh, 512, &options).expect("atlas");
        let covered = check_charts(&mesh, &big, options.gutter_texels, false);
        assert!(covered > 0.64, "covered {covered}");

        // Dilation fills exactly the cells within two rings of a texel, from a neighbour.
        let n = atlas.size as usize;
        let mut values: Vec<u32> = atlas
            .index
            .iter()
            .map(|&k| {
                if k == EMPTY {
                    EMPTY
                } else {
                    atlas.texels[k as usize].triangle
                }
            })
            .collect();
        dilate(&atlas, &mut values, EMPTY, 2);
        for y in 0..n {
            for x in 0..n {
                let near = atlas
                    .texels
                    .iter()
                    .any(|t| (t.x as usize).abs_diff(x) <= 2 && (t.y as usize).abs_diff(y) <= 2);
                assert_eq!(values[y * n + x] != EMPTY, near, "({x}, {y})");
            }
        }
    }

    #[test]
    fn figurine_without_uvs_gets_charts() {
        let mut mesh = builtin("figurine").expect("figurine").mesh;
        mesh.uvs.clear();
        let options = AtlasOptions::default();
        let atlas = build(&mesh, 512, &options).expect("atlas");
        let covered = check_charts(&mesh, &atlas, options.gutter_texels, false);
        assert!(covered > 0.4, "covered {covered}");
    }

    #[test]
    fn sphere_without_its_uvs_gets_new_charts() {
        let sphere = builtin("sphere5").expect("sphere5").mesh;
        let options = AtlasOptions {
            keep_uvs: false,
            ..AtlasOptions::default()
        };
        let atlas = build(&sphere, 256, &options).expect("atlas");
        assert_ne!(atlas.mesh.uvs, sphere.uvs);
        assert!(atlas.mesh.positions.len() > sphere.positions.len());
        let charts = atlas
            .chart_of
            .iter()
            .filter(|&&c| c != EMPTY)
            .max()
            .unwrap()
            + 1;
        assert!(charts >= 6, "{charts} charts");
        check_charts(&sphere, &atlas, options.gutter_texels, false);
        for texel in &atlas.texels {
            let r = (texel.position - Point3::new(0.0, 0.0, 0.1)).norm();
            assert!((r - 0.1).abs() < 1e-3, "texel {texel:?} at radius {r}");
        }
    }

    /// Texels of triangles from `first` on, checked to show the point of their triangle
    /// nearest the texel centre (within the texel's cell).
    fn texels_from(atlas: &Atlas, first: u32) -> Vec<AtlasTexel> {
        let s = f64::from(atlas.size);
        let texels: Vec<AtlasTexel> = atlas
            .texels
            .iter()
            .copied()
            .filter(|t| t.triangle >= first)
            .collect();
        for texel in &texels {
            let uv = atlas
                .mesh
                .surface_point(texel.triangle, texel.barycentric)
                .uv
                .unwrap();
            let centre = Point2::new((texel.x as f64 + 0.5) / s, 1.0 - (texel.y as f64 + 0.5) / s);
            assert!(
                (uv - centre).amax() <= 0.5 / s + 1e-9,
                "texel {texel:?} shows {uv:?}"
            );
        }
        texels
    }

    #[test]
    fn thin_triangles_keep_texels() {
        // A square, and a strip a fifth of a texel high between two rows of texel centres
        // (rows 18 and 19 of 64 meet at v = 1 − 19/64), u from 0.6 to 0.9: no centre falls
        // inside the strip, yet both rows of cells along it become its texels.
        let positions = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(2.0, 1.0, 0.0),
            Point3::new(2.0, 1.0, 0.003),
            Point3::new(2.0, 0.0, 0.003),
        ];
        let (v0, v1) = (1.0 - 19.1 / 64.0, 1.0 - 18.9 / 64.0);
        let uvs = vec![
            Point2::new(0.0, 0.0),
            Point2::new(0.5, 0.0),
            Point2::new(0.5, 0.5),
            Point2::new(0.0, 0.5),
            Point2::new(0.6, v0),
            Point2::new(0.9, v0),
            Point2::new(0.9, v1),
            Point2::new(0.6, v1),
        ];
        let triangles = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        let mesh = Mesh::new(positions, triangles)
            .unwrap()
            .with_uvs(uvs)
            .unwrap();
        let atlas = build(&mesh, 64, &AtlasOptions::default()).expect("atlas");
        assert_eq!(atlas.mesh, mesh);
        let (_, holds) = raster::owners(&atlas.mesh, 64);
        assert_eq!(
            holds,
            [true, true, false, false],
            "the strip holds no centre"
        );
        let strip = texels_from(&atlas, 2);
        // Columns 38 (centre u = 0.6016) to 57 (u = 0.8984), two rows each.
        assert_eq!(strip.len(), 2 * 20, "{strip:?}");
        assert!(
            strip
                .iter()
                .all(|t| (38..=57).contains(&t.x) && (18..=19).contains(&t.y))
        );
        assert!(strip.iter().all(|t| (t.position.x - 2.0).abs() < 1e-12));
        // The square's texels are just those whose centres it holds: 32².
        assert_eq!(atlas.texels.len() - strip.len(), 32 * 32);

        // Laid out in charts, the strip (centred in its one row of cells) keeps a texel per
        // column and the gutter.
        let options = AtlasOptions {
            keep_uvs: false,
            ..AtlasOptions::default()
        };
        let atlas = build(&mesh, 64, &options).expect("atlas");
        let texel_size = atlas.texel_size.unwrap();
        assert!(
            0.003 / texel_size < 0.25,
            "strip is {} texels wide",
            0.003 / texel_size
        );
        let length = (1.0 / texel_size).floor() as usize;
        let strip = texels_from(&atlas, 2);
        assert!(
            strip.len() >= length,
            "{} strip texels, {length} long",
            strip.len()
        );
        check_charts(&mesh, &atlas, options.gutter_texels, true);
    }

    #[test]
    fn charts_folding_over_themselves_are_cut() {
        // A ramp winding one and a half turns round the z axis: every normal is within 10° of
        // +z and the ramp is one connected piece, but its projection covers the first half
        // turn twice.
        let (turns, steps, rise) = (1.5, 72, 0.05);
        let mut positions = Vec::new();
        for k in 0..=steps {
            let angle = 2.0 * std::f32::consts::PI * turns * k as f32 / steps as f32;
            let z = rise * k as f32 / steps as f32;
            for r in [0.5, 1.0] {
                positions.push(Point3::new(r * angle.cos(), r * angle.sin(), z));
            }
        }
        let triangles = (0..steps as u32)
            .flat_map(|k| [[2 * k, 2 * k + 1, 2 * k + 3], [2 * k, 2 * k + 3, 2 * k + 2]])
            .collect();
        let ramp = Mesh::new(positions, triangles).unwrap();
        let (whole, _) = charts::segment(&ramp);
        assert_eq!(whole.len(), 1);
        let options = AtlasOptions::default();
        let atlas = build(&ramp, 128, &options).expect("atlas");
        let charts = atlas.chart_of.iter().max().unwrap() + 1;
        assert!(charts >= 2, "{charts} charts");
        check_charts(&ramp, &atlas, options.gutter_texels, true);
    }

    #[test]
    fn bad_sizes_and_meshes_are_rejected() {
        let mesh = Mesh::cube([0.0; 3], 1.0);
        let err = build(&mesh, 4, &AtlasOptions::default()).unwrap_err();
        assert!(
            matches!(
                err,
                AtlasError::Size {
                    size: 4,
                    max: MAX_ATLAS_SIZE
                }
            ),
            "{err}"
        );
        assert_eq!(err.to_string(), "atlas size 4 is outside 8..=8192");
        assert!(matches!(
            build(&mesh, MAX_ATLAS_SIZE + 1, &AtlasOptions::default()),
            Err(AtlasError::Size { .. })
        ));
        // Collinear corners and a repeated vertex: no area anywhere.
        let positions = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 1.0),
            Point3::new(2.0, 2.0, 2.0),
        ];
        let flat = Mesh::new(positions, vec![[0, 1, 2], [0, 1, 1]]).unwrap();
        for keep_uvs in [true, false] {
            let options = AtlasOptions {
                keep_uvs,
                ..AtlasOptions::default()
            };
            assert!(matches!(
                build(&flat, 64, &options),
                Err(AtlasError::NoArea)
            ));
        }
        // Too many charts for the atlas: a cube's six faces with gutters of 8 in 8².
        let options = AtlasOptions {
            gutter_texels: 8,
            keep_uvs: false,
        };
        assert!(matches!(
            build(&mesh, 8, &options),
            Err(AtlasError::Full {
                charts: 6,
                size: 8,
                gutter: 8
            })
        ));
    }
}
