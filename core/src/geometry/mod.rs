//! Triangle meshes, their file formats, and ray casting against them.

pub mod mesh;
pub mod mesh_io;
mod obj;
mod ply;
pub mod raycast;

pub use mesh::{Aabb, Mesh, MeshError, SurfacePoint};
pub use raycast::{Hit, Ray, RayCaster};
