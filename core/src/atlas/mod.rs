//! Texture atlas of a mesh (seed section 7.7.1): every covered texel names the surface point
//! at its centre; meshes whose texture coordinates are usable keep them, others get charts.

use nalgebra::{Point3, Vector3};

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
