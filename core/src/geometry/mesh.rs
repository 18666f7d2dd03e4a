//! Indexed triangle meshes with per-vertex normals and optional texture coordinates.

use nalgebra::{Point2, Point3, Vector3};

/// Why a mesh could not be built or read.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("triangle {triangle} refers to vertex {index}, but the mesh has {vertices} vertices")]
    BadIndex {
        triangle: usize,
        index: u32,
        vertices: usize,
    },
    #[error("mesh has no triangles")]
    Empty,
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite { vertex: usize },
    #[error("{what} count {got} does not match vertex count {expected}")]
    AttributeCount {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{path}: the file has no faces, only vertices; a mesh needs triangles")]
    NoFaces { path: String },
    #[error("{path}: unknown mesh format (use .obj or .ply)")]
    UnknownFormat { path: String },
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Point3<f64>,
    pub max: Point3<f64>,
}

/// An indexed triangle mesh in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Point3<f32>>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<Vector3<f32>>,
    /// Texture coordinates, one per position, or empty.
    pub uvs: Vec<Point2<f32>>,
    pub triangles: Vec<[u32; 3]>,
}

/// A point on a mesh surface found by a ray or by rasterising texture space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    pub position: Point3<f64>,
    /// Unit normal of the triangle's plane, facing the side its winding gives.
    pub geometric_normal: Vector3<f64>,
    /// Unit interpolated vertex normal.
    pub shading_normal: Vector3<f64>,
    /// Interpolated texture coordinates, when the mesh has them.
    pub uv: Option<Point2<f64>>,
    pub triangle: u32,
    /// Weights of the triangle's second and third vertex.
    pub barycentric: [f64; 2],
}

impl Aabb {
    pub fn size(&self) -> Vector3<f64> {
        self.max - self.min
    }

    pub fn centre(&self) -> Point3<f64> {
        nalgebra::center(&self.min, &self.max)
    }
}

impl Mesh {
    /// The axis-aligned box `min + [0, size]³` with outward winding; `size` positive and finite.
    pub fn cube(min: [f32; 3], size: f32) -> Mesh {
        let positions = (0..8)
            .map(|i| {
                let bit = |k: u32| ((i >> k) & 1) as f32 * size;
                Point3::new(min[0] + bit(0), min[1] + bit(1), min[2] + bit(2))
            })
            .collect();
        Mesh::new(positions, Self::CUBE_TRIANGLES.to_vec()).expect("a cube is a valid mesh")
    }

    /// Triangles of a cube whose vertex i sits at the corner (i & 1, i >> 1 & 1, i >> 2 & 1).
    const CUBE_TRIANGLES: [[u32; 3]; 12] = [
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ];

    /// Build a mesh from positions and triangles, computing area-weighted vertex normals.
    pub fn new(positions: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if let Some(vertex) = positions
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(MeshError::NonFinite { vertex });
        }
        let vertices = positions.len();
        for (triangle, indices) in triangles.iter().enumerate() {
            if let Some(&index) = indices.iter().find(|&&i| i as usize >= vertices) {
                return Err(MeshError::BadIndex {
                    triangle,
                    index,
                    vertices,
                });
            }
        }
        let mut mesh = Mesh {
            normals: vec![Vector3::z(); vertices],
            positions,
            uvs: Vec::new(),
            triangles,
        };
        mesh.compute_vertex_normals();
        Ok(mesh)
    }

    /// Attach texture coordinates, one per vertex.
    pub fn with_uvs(mut self, uvs: Vec<Point2<f32>>) -> Result<Self, MeshError> {
        if uvs.len() != self.positions.len() {
            return Err(MeshError::AttributeCount {
                what: "uv",
                got: uvs.len(),
                expected: self.positions.len(),
            });
        }
        self.uvs = uvs;
        Ok(self)
    }

    /// Replace the vertex normals, one per vertex; they are normalised, and zero ones recomputed.
    pub fn with_normals(mut self, normals: Vec<Vector3<f32>>) -> Result<Self, MeshError> {
        if normals.len() != self.positions.len() {
            return Err(MeshError::AttributeCount {
                what: "normal",
                got: normals.len(),
                expected: self.positions.len(),
            });
        }
        let computed = std::mem::replace(&mut self.normals, normals);
        for (n, fallback) in self.normals.iter_mut().zip(computed) {
            // Unit normals stay bit for bit; others are normalised, zero or non-finite ones replaced.
            let unit = (n.norm() - 1.0).abs() <= 1e-6;
            if !unit {
                *n = n
                    .try_normalize(1e-12)
                    .filter(|n| n.iter().all(|c| c.is_finite()))
                    .unwrap_or(fallback);
            }
        }
        Ok(self)
    }

    /// Recompute area-weighted vertex normals from the triangles.
    pub fn compute_vertex_normals(&mut self) {
        let mut sums = vec![Vector3::<f64>::zeros(); self.positions.len()];
        for t in &self.triangles {
            // The cross product's length is twice the area: area weighting for free.
            let n = self.triangle_cross(t);
            for &i in t {
                sums[i as usize] += n;
            }
        }
        self.normals = sums
            .iter()
            .map(|s| {
                s.try_normalize(0.0)
                    .map_or(Vector3::z(), |n| n.cast::<f32>())
            })
            .collect();
    }

    pub fn bounds(&self) -> Aabb {
        let mut min = Point3::from([f64::INFINITY; 3]);
        let mut max = Point3::from([f64::NEG_INFINITY; 3]);
        for p in &self.positions {
            let p = p.cast::<f64>();
            min = min.inf(&p);
            max = max.sup(&p);
        }
        Aabb { min, max }
    }

    /// Whether every edge is shared by exactly two triangles (a watertight surface).
    pub fn is_closed(&self) -> bool {
        let mut edges: Vec<(u32, u32)> = self
            .triangles
            .iter()
            .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        edges.sort_unstable();
        edges.chunk_by(|a, b| a == b).all(|run| run.len() == 2)
    }

    /// Centre of gravity of the enclosed volume (closed meshes), else of the surface.
    pub fn centre_of_gravity(&self) -> Point3<f64> {
        let bounds = self.bounds();
        // Work relative to the box centre to keep the sums well conditioned.
        let origin = bounds.centre();
        let local = |i: u32| self.positions[i as usize].cast::<f64>() - origin;
        let diagonal = bounds.size().norm();
        if self.is_closed() {
            let mut volume = 0.0;
            let mut moment = Vector3::zeros();
            for &[a, b, c] in &self.triangles {
                let (p0, p1, p2) = (local(a), local(b), local(c));
                // Signed volume of the tetrahedron (origin, p0, p1, p2) and its centroid.
                let v = p0.dot(&p1.cross(&p2)) / 6.0;
                volume += v;
                moment += (p0 + p1 + p2) * (v / 4.0);
            }
            if volume.abs() > 1e-9 * diagonal.powi(3) {
                return origin + moment / volume;
            }
        }
        let mut area = 0.0;
        let mut moment = Vector3::zeros();
        for &[a, b, c] in &self.triangles {
            let (p0, p1, p2) = (local(a), local(b), local(c));
            let w = (p1 - p0).cross(&(p2 - p0)).norm() / 2.0;
            area += w;
            moment += (p0 + p1 + p2) * (w / 3.0);
        }
        if area > 0.0 {
            origin + moment / area
        } else {
            origin
        }
    }

    pub fn surface_area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| self.triangle_cross(t).norm() / 2.0)
            .sum()
    }

    /// The surface point at barycentric (b1, b2) of triangle `triangle`.
    pub fn surface_point(&self, triangle: u32, barycentric: [f64; 2]) -> SurfacePoint {
        let t = self.triangles[triangle as usize];
        let [b1, b2] = barycentric;
        let b0 = 1.0 - b1 - b2;
        let p = |k: usize| self.positions[t[k] as usize].cast::<f64>();
        let position = Point3::from(p(0).coords * b0 + p(1).coords * b1 + p(2).coords * b2);
        let geometric_normal = self
            .triangle_cross(&t)
            .try_normalize(0.0)
            .unwrap_or_else(Vector3::z);
        let n = |k: usize| self.normals[t[k] as usize].cast::<f64>();
        let shading_normal = (n(0) * b0 + n(1) * b1 + n(2) * b2)
            .try_normalize(1e-12)
            .unwrap_or(geometric_normal);
        let uv = (!self.uvs.is_empty()).then(|| {
            let uv = |k: usize| self.uvs[t[k] as usize].cast::<f64>().coords;
            Point2::from(uv(0) * b0 + uv(1) * b1 + uv(2) * b2)
        });
        SurfacePoint {
            position,
            geometric_normal,
            shading_normal,
            uv,
            triangle,
            barycentric,
        }
    }

    /// `(p1 - p0) × (p2 - p0)` in f64: along the winding's normal, twice the area long.
    fn triangle_cross(&self, t: &[u32; 3]) -> Vector3<f64> {
        let p = |k: usize| self.positions[t[k] as usize].cast::<f64>();
        (p(1) - p(0)).cross(&(p(2) - p(0)))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        let positions = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
        ];
        Mesh::new(positions, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
    }

    fn check_vec(got: Vector3<f64>, expected: [f64; 3], tolerance: f64) {
        let expected = Vector3::from(expected);
        assert!(
            (got - expected).norm() < tolerance,
            "got {got:?}, expected {expected:?}"
        );
    }

    #[test]
    fn tetrahedron_normals_are_area_weighted() {
        let mesh = tetrahedron();
        let s = 1.0 / 3f64.sqrt();
        // At the origin three right triangles of equal area meet.
        check_vec(mesh.normals[0].cast(), [-s, -s, -s], 1e-6);
        // At (1,0,0): 0.5·(-z) + 0.5·(-y) + (√3/2)·(1,1,1)/√3 = (0.5, 0, 0).
        check_vec(mesh.normals[1].cast(), [1.0, 0.0, 0.0], 1e-6);
        check_vec(mesh.normals[3].cast(), [0.0, 0.0, 1.0], 1e-6);
    }

    #[test]
    fn tetrahedron_centre_area_and_closedness() {
        let mesh = tetrahedron();
        assert!(mesh.is_closed());
        check_vec(mesh.centre_of_gravity().coords, [0.25, 0.25, 0.25], 1e-12);
        let area = 1.5 + 3f64.sqrt() / 2.0;
        assert!((mesh.surface_area() - area).abs() < 1e-12);
    }

    #[test]
    fn cube_centre_area_and_bounds() {
        let mesh = Mesh::cube([1.0, 0.0, 0.0], 2.0);
        check_vec(mesh.centre_of_gravity().coords, [2.0, 1.0, 1.0], 1e-12);
        assert!((mesh.surface_area() - 24.0).abs() < 1e-12);
        let b = mesh.bounds();
        assert_eq!(b.min, Point3::new(1.0, 0.0, 0.0));
        assert_eq!(b.max, Point3::new(3.0, 2.0, 2.0));
        for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
            // Corners' normals point away from the centre.
            assert!((p.cast::<f64>() - Point3::new(2.0, 1.0, 1.0)).dot(&n.cast()) > 0.0);
        }
    }

    #[test]
    fn open_box_falls_back_to_surface_centroid() {
        let closed = Mesh::cube([1.0, 0.0, 0.0], 2.0);
        // Without the top: bottom (z = 0) and four sides (z = 1), each of area 4.
        let triangles = closed
            .triangles
            .iter()
            .copied()
            .filter(|t| !t.iter().all(|&i| i >= 4))
            .collect();
        let open = Mesh::new(closed.positions.clone(), triangles).unwrap();
        assert!(!open.is_closed());
        check_vec(open.centre_of_gravity().coords, [2.0, 1.0, 0.8], 1e-12);
    }

    #[test]
    fn surface_point_interpolates() {
        let mesh = tetrahedron()
            .with_uvs(vec![
                Point2::new(0.0, 0.0),
                Point2::new(1.0, 0.0),
                Point2::new(0.0, 1.0),
                Point2::new(1.0, 1.0),
            ])
            .unwrap();
        // Triangle 3 is (1,0,0), (0,1,0), (0,0,1).
        let sp = mesh.surface_point(3, [0.25, 0.5]);
        check_vec(sp.position.coords, [0.25, 0.25, 0.5], 1e-12);
        let s = 1.0 / 3f64.sqrt();
        check_vec(sp.geometric_normal, [s, s, s], 1e-12);
        let n0 = mesh.normals[1].cast::<f64>() * 0.25
            + mesh.normals[2].cast() * 0.25
            + mesh.normals[3].cast() * 0.5;
        check_vec(sp.shading_normal, n0.normalize().into(), 1e-9);
        let uv = sp.uv.unwrap();
        assert!(
            (uv.x - 0.75).abs() < 1e-12 && (uv.y - 0.75).abs() < 1e-12,
            "uv {uv:?}"
        );
    }

    #[test]
    fn bad_input_is_rejected() {
        let p = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        assert!(matches!(
            Mesh::new(p.clone(), vec![]),
            Err(MeshError::Empty)
        ));
        let err = Mesh::new(p.clone(), vec![[0, 1, 2], [0, 3, 1]]).unwrap_err();
        assert!(
            matches!(
                err,
                MeshError::BadIndex {
                    triangle: 1,
                    index: 3,
                    vertices: 3
                }
            ),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            "triangle 1 refers to vertex 3, but the mesh has 3 vertices"
        );
        let mut bad = p.clone();
        bad[2].y = f32::NAN;
        assert!(matches!(
            Mesh::new(bad, vec![[0, 1, 2]]),
            Err(MeshError::NonFinite { vertex: 2 })
        ));
        let mesh = Mesh::new(p, vec![[0, 1, 2]]).unwrap();
        let err = mesh.with_uvs(vec![Point2::new(0.0, 0.0)]).unwrap_err();
        assert!(matches!(
            err,
            MeshError::AttributeCount {
                what: "uv",
                got: 1,
                expected: 3
            }
        ));
    }
}
