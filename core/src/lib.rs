//! All computation of lumitexel: geometry and ray casting, the camera model, BRDF models,
//! the renderer, light calibration from mirror spheres, lens calibration, silhouette registration,
//! built-in objects with ground truth, and image files.
//! Pure and synchronous: no device I/O, no tokio.

pub mod atlas;
pub mod brdf;
pub mod camera;
pub mod camera_file;
pub mod cluster;
pub mod export;
pub mod fit;
pub mod geometry;
pub mod hdr;
pub mod kinematics;
pub mod lens;
pub mod light;
pub mod linear_image;
pub mod lumitexel;
pub mod material;
pub mod objects;
pub mod planner;
pub mod projection;
pub mod reconstruct;
pub mod registration;
pub mod render;
