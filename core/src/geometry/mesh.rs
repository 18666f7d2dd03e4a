//! Indexed triangle meshes with per-vertex normals and optional texture coordinates.

use nalgebra::{Point2, Point3, Vector3};

/// Why a mesh could not be built or read.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("triangle {triangle} refers to vertex {index}, but the mesh has {vertices} vertices")]
    BadIndex { triangle: usize, index: u32, vertices: usize },
    #[error("mesh has no triangles")]
    Empty,
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite { vertex: usize },
    #[error("{what} count {got} does not match vertex count {expected}")]
    AttributeCount { what: &'static str, got: usize, expected: usize },
    #[error("{path}: {message}")]
    File { path: String, message: String },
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
    /// Build a mesh from positions and triangles, computing area-weighted vertex normals.
    pub fn new(positions: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        let _ = (positions, triangles);
        todo!()
    }

    /// Attach texture coordinates, one per vertex.
    pub fn with_uvs(self, uvs: Vec<Point2<f32>>) -> Result<Self, MeshError> {
        let _ = uvs;
        todo!()
    }

    /// Recompute area-weighted vertex normals from the triangles.
    pub fn compute_vertex_normals(&mut self) {
        todo!()
    }

    pub fn bounds(&self) -> Aabb {
        todo!()
    }

    /// Centre of gravity of the enclosed volume (closed meshes), else of the surface.
    pub fn centre_of_gravity(&self) -> Point3<f64> {
        todo!()
    }

    pub fn surface_area(&self) -> f64 {
        todo!()
    }

    /// The surface point at barycentric (b1, b2) of triangle `triangle`.
    pub fn surface_point(&self, triangle: u32, barycentric: [f64; 2]) -> SurfacePoint {
        let _ = (triangle, barycentric);
        todo!()
    }
}
