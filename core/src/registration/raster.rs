//! Scan-line rasteriser of a mesh's silhouette: the union of its triangles' projections,
//! sampled on an S×S grid per pixel and box-filtered into per-pixel coverage.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::camera::Intrinsics;
use crate::geometry::Mesh;
use crate::registration::contour::{ContourScratch, EdgeFaces};

/// A mesh prepared for silhouette rendering about its centre of gravity `g` (seed eq. 5.2).
#[derive(Debug, Clone)]
pub struct SilhouetteMesh {
    /// Vertex positions minus `g`.
    vertices: Vec<Vector3<f64>>,
    triangles: Vec<[u32; 3]>,
    /// Unnormalised face normals, for drawing only one side of closed meshes.
    face_normals: Vec<Vector3<f64>>,
    closed: bool,
    /// Edge-to-triangle incidence for the contour fill.
    edge_faces: EdgeFaces,
    pub centre_of_gravity: Point3<f64>,
    /// Largest distance of a vertex from `g`.
    pub radius: f64,
}

/// How `rasterise` fills the silhouette.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fill {
    /// Scan lines between the crossings of the outline edges (`contour.rs`).
    Contour,
    /// Every front-facing triangle.
    Triangles,
}

/// Coverage in [0, 1] of the rendered silhouette and the pixel box that holds all of it.
#[derive(Debug, Clone, Default)]
pub struct Coverage {
    pub width: u32,
    pub height: u32,
    pub values: Vec<f32>,
    /// Inclusive-exclusive pixel box (x0, y0, x1, y1) outside which coverage is zero.
    pub bounds: (u32, u32, u32, u32),
    /// Whether part of the mesh projects outside the image or behind the camera.
    pub clipped: bool,
}

/// Reusable buffers of one rasteriser; one per thread.
#[derive(Debug, Default)]
pub struct RasterScratch {
    projected: Vec<[f64; 2]>,
    valid: Vec<bool>,
    samples: Vec<u8>,
    sample_bounds: Option<(usize, usize, usize, usize)>,
    front: Vec<bool>,
    contour: ContourScratch,
}

/// Nearest depth (m) a vertex may have in front of the camera.
const NEAR: f64 = 1e-3;

impl SilhouetteMesh {
    pub fn new(mesh: &Mesh) -> Self {
        let g = mesh.centre_of_gravity();
        let vertices: Vec<Vector3<f64>> =
            mesh.positions.iter().map(|p| p.cast::<f64>() - g).collect();
        let face_normals = face_normals(&vertices, &mesh.triangles);
        let radius = vertices.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let closed = mesh.is_closed();
        Self {
            vertices,
            edge_faces: EdgeFaces::new(&mesh.triangles),
            triangles: mesh.triangles.clone(),
            face_normals,
            closed,
            centre_of_gravity: g,
            radius,
        }
    }

    /// Vertices merged on a grid of `cell` metres (vertex clustering): a cheaper mesh whose
    /// outline moves by less than about half a cell, for the coarse levels.
    pub fn simplified(&self, cell: f64) -> SilhouetteMesh {
        if cell.is_nan() || cell <= 0.0 {
            return self.clone();
        }
        let mut clusters: std::collections::HashMap<[i64; 3], u32> =
            std::collections::HashMap::new();
        let mut sums: Vec<(Vector3<f64>, f64)> = Vec::new();
        let remap: Vec<u32> = self
            .vertices
            .iter()
            .map(|v| {
                let key = [v.x, v.y, v.z].map(|c| (c / cell).floor() as i64);
                let index = *clusters.entry(key).or_insert_with(|| {
                    sums.push((Vector3::zeros(), 0.0));
                    (sums.len() - 1) as u32
                });
                let (sum, count) = &mut sums[index as usize];
                *sum += v;
                *count += 1.0;
                index
            })
            .collect();
        let vertices: Vec<Vector3<f64>> = sums.iter().map(|(sum, n)| sum / *n).collect();
        let mut triangles: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .map(|t| t.map(|i| remap[i as usize]))
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect();
        triangles.sort_unstable();
        triangles.dedup();
        let face_normals = face_normals(&vertices, &triangles);
        SilhouetteMesh {
            vertices,
            edge_faces: EdgeFaces::new(&triangles),
            triangles,
            face_normals,
            closed: self.closed,
            centre_of_gravity: self.centre_of_gravity,
            radius: self.radius,
        }
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Render the silhouette seen through `intrinsics` with x_cam = rotation·(x − g) + t, at
    /// `supersampling`² samples per pixel, into `out`.
    pub fn rasterise(
        &self,
        pose: &Isometry3<f64>,
        intrinsics: &Intrinsics,
        supersampling: u32,
        scratch: &mut RasterScratch,
        out: &mut Coverage,
    ) {
        self.rasterise_filling(pose, intrinsics, supersampling, Fill::Contour, scratch, out);
    }

    /// `rasterise` with the fill chosen: from the outline edges, or every triangle (which
    /// the contour fill falls back to while a vertex lies behind the camera).
    fn rasterise_filling(
        &self,
        pose: &Isometry3<f64>,
        intrinsics: &Intrinsics,
        supersampling: u32,
        fill: Fill,
        scratch: &mut RasterScratch,
        out: &mut Coverage,
    ) {
        let s = supersampling.max(1) as usize;
        let (width, height) = (intrinsics.width as usize, intrinsics.height as usize);
        let (sw, sh) = (width * s, height * s);
        if scratch.samples.len() != sw * sh {
            scratch.samples = vec![0; sw * sh];
            scratch.sample_bounds = None;
        } else if let Some((x0, y0, x1, y1)) = scratch.sample_bounds.take() {
            for row in scratch.samples[y0 * sw..y1 * sw].chunks_mut(sw) {
                row[x0..x1].fill(0);
            }
        }
        let behind = self.project(pose, intrinsics, s as f64, scratch);
        let eye = pose.inverse_transform_point(&Point3::origin()).coords;
        // Outline edges behind the camera do not project: fill triangle by triangle then.
        let fill = if behind { Fill::Triangles } else { fill };
        let (bounds, clipped) = match fill {
            Fill::Contour => {
                scratch.front.clear();
                scratch.front.extend(
                    self.triangles
                        .iter()
                        .zip(&self.face_normals)
                        .map(|(t, n)| n.dot(&(eye - self.vertices[t[0] as usize])) > 0.0),
                );
                self.edge_faces.fill(
                    &scratch.front,
                    &scratch.projected,
                    &mut scratch.samples,
                    (sw, sh),
                    &mut scratch.contour,
                )
            }
            Fill::Triangles => {
                let (bounds, clipped) = self.fill_triangles(&eye, (sw, sh), scratch);
                (bounds, clipped || behind)
            }
        };
        out.width = intrinsics.width;
        out.height = intrinsics.height;
        out.clipped = clipped;
        if out.values.len() != width * height {
            out.values = vec![0.0; width * height];
        } else {
            let (x0, y0, x1, y1) = out.bounds;
            for row in out.values[y0 as usize * width..y1 as usize * width].chunks_mut(width) {
                row[x0 as usize..x1 as usize].fill(0.0);
            }
        }
        let Some(bounds) = bounds else {
            out.bounds = (0, 0, 0, 0);
            return;
        };
        scratch.sample_bounds = Some(bounds);
        let (px0, py0) = (bounds.0 / s, bounds.1 / s);
        let (px1, py1) = (bounds.2.div_ceil(s), bounds.3.div_ceil(s));
        let norm = 1.0 / (s * s) as f32;
        for py in py0..py1 {
            let row = &mut out.values[py * width..(py + 1) * width];
            for sy in py * s..(py + 1) * s {
                let samples = &scratch.samples[sy * sw..(sy + 1) * sw];
                for (px, value) in row.iter_mut().enumerate().take(px1).skip(px0) {
                    let hits: u32 = samples[px * s..(px + 1) * s]
                        .iter()
                        .map(|&v| u32::from(v))
                        .sum();
                    *value += hits as f32 * norm;
                }
            }
        }
        out.bounds = (px0 as u32, py0 as u32, px1 as u32, py1 as u32);
    }

    /// Fill every drawn triangle (a vertex behind the camera): the samples' box
    /// and whether part of the mesh falls outside the grid.
    fn fill_triangles(
        &self,
        eye: &Vector3<f64>,
        (sw, sh): (usize, usize),
        scratch: &mut RasterScratch,
    ) -> (Option<(usize, usize, usize, usize)>, bool) {
        let mut clipped = false;
        let mut bounds: Option<(usize, usize, usize, usize)> = None;
        for (triangle, normal) in self.triangles.iter().zip(&self.face_normals) {
            let [a, b, c] = triangle.map(|i| i as usize);
            if self.closed && normal.dot(&(eye - self.vertices[a])) <= 0.0 {
                continue;
            }
            if !(scratch.valid[a] && scratch.valid[b] && scratch.valid[c]) {
                continue;
            }
            let corners = [
                scratch.projected[a],
                scratch.projected[b],
                scratch.projected[c],
            ];
            match fill_triangle(&mut scratch.samples, sw, sh, corners) {
                Some((x0, y0, x1, y1)) => {
                    bounds = Some(match bounds {
                        None => (x0, y0, x1, y1),
                        Some(b) => (b.0.min(x0), b.1.min(y0), b.2.max(x1), b.3.max(y1)),
                    });
                }
                None => {
                    clipped |= triangle
                        .iter()
                        .any(|&i| off_grid(scratch.projected[i as usize], (sw, sh)));
                }
            }
        }
        (bounds, clipped)
    }

    /// Project every vertex into supersampled pixel coordinates; true when some vertex is behind
    /// the near plane.
    fn project(
        &self,
        pose: &Isometry3<f64>,
        intrinsics: &Intrinsics,
        s: f64,
        scratch: &mut RasterScratch,
    ) -> bool {
        scratch.projected.resize(self.vertices.len(), [0.0; 2]);
        scratch.valid.resize(self.vertices.len(), false);
        let rotation = pose.rotation.to_rotation_matrix();
        let t = pose.translation.vector;
        let plain = intrinsics.distortion.is_zero();
        let mut behind = false;
        for ((v, out), valid) in self
            .vertices
            .iter()
            .zip(&mut scratch.projected)
            .zip(&mut scratch.valid)
        {
            let p = rotation * v + t;
            if p.z <= NEAR {
                *valid = false;
                behind = true;
                continue;
            }
            let (mut x, mut y) = (p.x / p.z, p.y / p.z);
            if !plain {
                (x, y) = intrinsics.distort(x, y);
            }
            let u = intrinsics.fx * x + intrinsics.cx;
            let w = intrinsics.fy * y + intrinsics.cy;
            *out = [(u + 0.5) * s - 0.5, (w + 0.5) * s - 0.5];
            *valid = true;
        }
        behind
    }
}

/// Unnormalised normals of the triangles' planes, by winding.
fn face_normals(vertices: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Vec<Vector3<f64>> {
    triangles
        .iter()
        .map(|&[a, b, c]| {
            let (a, b, c) = (
                vertices[a as usize],
                vertices[b as usize],
                vertices[c as usize],
            );
            (b - a).cross(&(c - a))
        })
        .collect()
}

/// Whether a projected vertex lies outside the `sw`×`sh` sample grid (beyond its outer
/// sample centres by more than half a sample): the mesh is clipped.
pub(super) fn off_grid([x, y]: [f64; 2], (sw, sh): (usize, usize)) -> bool {
    x < -0.5 || y < -0.5 || x > sw as f64 - 0.5 || y > sh as f64 - 0.5
}

/// Set every sample whose centre lies in the triangle; returns the box of rows and columns
/// touched (exclusive ends), or None when no sample was inside the grid.
fn fill_triangle(
    samples: &mut [u8],
    sw: usize,
    sh: usize,
    mut v: [[f64; 2]; 3],
) -> Option<(usize, usize, usize, usize)> {
    v.sort_unstable_by(|a, b| a[1].total_cmp(&b[1]));
    let [top, mid, bottom] = v;
    let y_start = top[1].ceil().max(0.0);
    let y_end = bottom[1].floor().min(sh as f64 - 1.0);
    if y_start > y_end || bottom[1] <= top[1] {
        return None;
    }
    let edge_x = |a: [f64; 2], b: [f64; 2], y: f64| {
        if b[1] == a[1] {
            a[0].min(b[0])
        } else {
            a[0] + (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1])
        }
    };
    let mut touched: Option<(usize, usize, usize, usize)> = None;
    let mut y = y_start;
    while y <= y_end {
        let long = edge_x(top, bottom, y);
        let short = if y < mid[1] {
            edge_x(top, mid, y)
        } else {
            edge_x(mid, bottom, y)
        };
        let (left, right) = if long <= short {
            (long, short)
        } else {
            (short, long)
        };
        let x0 = left.ceil().max(0.0);
        let x1 = right.floor().min(sw as f64 - 1.0);
        if x0 <= x1 {
            let (x0, x1, row) = (x0 as usize, x1 as usize, y as usize);
            samples[row * sw + x0..=row * sw + x1].fill(1);
            touched = Some(match touched {
                None => (x0, row, x1 + 1, row + 1),
                Some((a, b, c, _)) => (a.min(x0), b, c.max(x1 + 1), row + 1),
            });
        }
        y += 1.0;
    }
    touched
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, ObjectCentredPose};
    use crate::objects;
    use crate::registration::Silhouette;
    use crate::render::renderer::{RenderOptions, render};
    use crate::render::scene::{Background, PointLight, Scene, SceneObject};
    use nalgebra::UnitQuaternion;
    use std::sync::Arc;

    /// The rasterised silhouette agrees with the ray tracer's, pixel for pixel but the outline.
    #[test]
    fn rasterised_silhouette_matches_the_ray_traced_one() {
        let object = objects::builtin("figurine").unwrap();
        let mesh = Arc::new(object.mesh.clone());
        let intrinsics = Intrinsics::from_fov(320, 240, 30f64.to_radians());
        let camera = Camera::look_at(
            intrinsics,
            &Point3::new(0.4, -0.5, 0.25),
            &mesh.bounds().centre(),
            &Vector3::z(),
        );
        let scene = Scene {
            object: Some(SceneObject::new(
                mesh.clone(),
                object.brdf.clone(),
                Isometry3::identity(),
            )),
            props: Vec::new(),
            background: Background::BlackFelt,
        };
        let lights = [PointLight {
            position: camera.position(),
            intensity: [5.0; 3],
            radius: 0.01,
        }];
        let options = RenderOptions {
            shadows: false,
            samples_per_axis: 1,
        };
        let traced = Silhouette::segment(&render(&scene, &camera, &lights, &options)).unwrap();

        let silhouette_mesh = SilhouetteMesh::new(&mesh);
        let pose = ObjectCentredPose::from_camera(&camera, &silhouette_mesh.centre_of_gravity);
        let isometry = Isometry3::from_parts(
            pose.t.into(),
            UnitQuaternion::from_rotation_matrix(&pose.rotation()),
        );
        let mut coverage = Coverage::default();
        silhouette_mesh.rasterise(
            &isometry,
            &intrinsics,
            1,
            &mut RasterScratch::default(),
            &mut coverage,
        );
        let differing = traced
            .coverage
            .iter()
            .zip(&coverage.values)
            .filter(|(a, b)| (*a - *b).abs() > 0.5)
            .count();
        let outline = traced.outline_length();
        assert!(traced.area() > 2000.0, "{}", traced.area());
        assert!(
            differing < outline / 5,
            "{differing} pixels differ, outline {outline}"
        );
        assert!(!coverage.clipped);
        let area: f32 = coverage.values.iter().sum();
        assert!((f64::from(area) - traced.area()).abs() < 0.01 * traced.area());
    }

    /// The contour fill covers the same samples as filling every triangle, on the full (open)
    /// mesh and on the simplified, non-manifold meshes of the coarse levels.
    #[test]
    fn contour_fill_matches_the_triangle_fill() {
        use crate::registration::simulated::ViewRange;
        use rand::SeedableRng;
        let mesh = SilhouetteMesh::new(&objects::builtin("figurine").unwrap().mesh);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for (view, cell) in [0.0, 0.002, 0.008].into_iter().cycle().take(6).enumerate() {
            let simplified = mesh.simplified(cell);
            let camera =
                ViewRange::standard().random_camera(&mesh.centre_of_gravity, mesh.radius, &mut rng);
            let intrinsics = camera.intrinsics;
            let pose = Isometry3::from_parts(
                (camera.world_to_camera * mesh.centre_of_gravity)
                    .coords
                    .into(),
                camera.world_to_camera.rotation,
            );
            let [contour, triangles] = [Fill::Contour, Fill::Triangles].map(|fill| {
                let mut coverage = Coverage::default();
                simplified.rasterise_filling(
                    &pose,
                    &intrinsics,
                    2,
                    fill,
                    &mut RasterScratch::default(),
                    &mut coverage,
                );
                coverage
            });
            let area: f32 = triangles.values.iter().sum();
            let differing: f32 = contour
                .values
                .iter()
                .zip(&triangles.values)
                .map(|(a, b)| (a - b).abs())
                .sum();
            assert!(area > 5000.0, "view {view}: area {area}");
            assert!(
                differing <= 1.0,
                "view {view}, cell {cell}: {differing} of {area} differ"
            );
            assert_eq!(contour.bounds, triangles.bounds, "view {view}");
            assert!(!contour.clipped && !triangles.clipped, "view {view}");
        }
    }

    /// An open surface seen from its back still has a silhouette: the back layers' winding.
    #[test]
    fn an_open_mesh_seen_from_behind_is_filled() {
        // A square of two triangles in z = 0, wound to face +z, and a camera on either side.
        let positions = [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]]
            .map(|[x, y]| Point3::new(x, y, 0.0f32))
            .to_vec();
        let square =
            SilhouetteMesh::new(&Mesh::new(positions, vec![[0, 1, 2], [0, 2, 3]]).unwrap());
        let intrinsics = Intrinsics::from_fov(200, 200, 40f64.to_radians());
        for side in [1.0, -1.0] {
            let camera = Camera::look_at(
                intrinsics,
                &Point3::new(0.0, 0.0, side),
                &Point3::origin(),
                &Vector3::y(),
            );
            let pose = Isometry3::from_parts(
                (camera.world_to_camera * square.centre_of_gravity)
                    .coords
                    .into(),
                camera.world_to_camera.rotation,
            );
            let mut coverage = Coverage::default();
            square.rasterise(
                &pose,
                &intrinsics,
                2,
                &mut RasterScratch::default(),
                &mut coverage,
            );
            let area: f32 = coverage.values.iter().sum();
            // 0.2 m at 1 m with f = 100 / tan 20°: a square of 0.2 f pixels a side.
            let expected = (0.2 * intrinsics.fx).powi(2);
            assert!(
                (f64::from(area) / expected - 1.0).abs() < 0.02,
                "side {side}: {area} vs {expected}"
            );
        }
    }
}
