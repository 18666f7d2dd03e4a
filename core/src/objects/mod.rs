//! Built-in objects with known spatially varying BRDFs: `sphere5`, `figurine`, `tile`.
//! Ground truth takes surface points in object coordinates (metres, z up, resting on z = 0).

pub mod figurine;
mod parametric;
pub mod sphere5;
pub mod tile;

use std::sync::Arc;

use nalgebra::Isometry3;

use crate::brdf::{Lafortune, SpatialBrdf};
use crate::geometry::Mesh;
use crate::render::scene::{Background, Scene, SceneObject};

/// Names accepted by `builtin`.
pub const BUILTIN_NAMES: [&str; 3] = ["sphere5", "figurine", "tile"];

/// A built-in object: mesh in metres (z up, resting on z = 0, centred on the z axis) and its
/// ground-truth reflectance.
#[derive(Clone)]
pub struct BuiltinObject {
    pub name: &'static str,
    pub mesh: Mesh,
    pub brdf: Arc<dyn SpatialBrdf>,
    /// The base BRDF of each material, by material index.
    pub materials: Vec<(String, Lafortune)>,
}

impl BuiltinObject {
    /// The object alone at the origin, on black felt.
    pub fn scene(&self) -> Scene {
        Scene {
            object: Some(SceneObject::new(
                Arc::new(self.mesh.clone()),
                self.brdf.clone(),
                Isometry3::identity(),
            )),
            props: Vec::new(),
            background: Background::BlackFelt,
        }
    }
}

/// The built-in object of that name, or None.
pub fn builtin(name: &str) -> Option<BuiltinObject> {
    match name {
        "sphere5" => Some(sphere5::build()),
        "figurine" => Some(figurine::build()),
        "tile" => Some(tile::build()),
        _ => None,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use nalgebra::{Point2, Point3, Vector3};

    use super::*;
    use crate::geometry::{Aabb, SurfacePoint};

    /// The surface point at barycentric (b1, b2), computed here so these tests need no other module.
    pub fn surface_point(mesh: &Mesh, triangle: u32, barycentric: [f64; 2]) -> SurfacePoint {
        let [a, b, c] = mesh.triangles[triangle as usize].map(|i| i as usize);
        let [b1, b2] = barycentric;
        let b0 = 1.0 - b1 - b2;
        let p = |i: usize| mesh.positions[i].cast::<f64>();
        let n = |i: usize| mesh.normals[i].cast::<f64>();
        let uv = |i: usize| mesh.uvs[i].cast::<f64>().coords;
        let position = Point3::from(b0 * p(a).coords + b1 * p(b).coords + b2 * p(c).coords);
        SurfacePoint {
            position,
            geometric_normal: (p(b) - p(a)).cross(&(p(c) - p(a))).normalize(),
            shading_normal: (b0 * n(a) + b1 * n(b) + b2 * n(c)).normalize(),
            uv: (!mesh.uvs.is_empty()).then(|| Point2::from(b0 * uv(a) + b1 * uv(b) + b2 * uv(c))),
            triangle,
            barycentric,
        }
    }

    pub fn bounds(mesh: &Mesh) -> Aabb {
        let mut min = Point3::from([f64::MAX; 3]);
        let mut max = Point3::from([f64::MIN; 3]);
        for p in &mesh.positions {
            let p = p.cast::<f64>();
            min = min.inf(&p);
            max = max.sup(&p);
        }
        Aabb { min, max }
    }

    /// Texel centres of a `size`² grid that lie strictly inside more than one UV triangle.
    fn overlapping_texels(mesh: &Mesh, size: usize) -> usize {
        let mut cover = vec![0u8; size * size];
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.uvs[i as usize].cast::<f64>() * size as f64);
            let area = (b - a).perp(&(c - a));
            let lo = a.inf(&b).inf(&c);
            let hi = a.sup(&b).sup(&c);
            for y in (lo.y.floor().max(0.0) as usize)..(hi.y.ceil() as usize).min(size) {
                for x in (lo.x.floor().max(0.0) as usize)..(hi.x.ceil() as usize).min(size) {
                    let q = Point2::new(x as f64 + 0.5, y as f64 + 0.5);
                    let w1 = (c - b).perp(&(q - b)) / area;
                    let w2 = (a - c).perp(&(q - c)) / area;
                    let w3 = 1.0 - w1 - w2;
                    if w1 > 1e-9 && w2 > 1e-9 && w3 > 1e-9 {
                        cover[y * size + x] = cover[y * size + x].saturating_add(1);
                    }
                }
            }
        }
        cover.iter().filter(|&&c| c > 1).count()
    }

    /// What every built-in object must satisfy.
    pub fn check_common(object: &BuiltinObject, min_triangles: usize, min_materials: usize) {
        let mesh = &object.mesh;
        let vertices = mesh.positions.len();
        assert!(
            mesh.triangles.len() >= min_triangles,
            "{} triangles",
            mesh.triangles.len()
        );
        assert_eq!(mesh.normals.len(), vertices);
        assert_eq!(mesh.uvs.len(), vertices);
        assert!(
            mesh.triangles
                .iter()
                .flatten()
                .all(|&i| (i as usize) < vertices)
        );
        for n in &mesh.normals {
            assert!((n.norm() - 1.0).abs() < 1e-5);
        }
        for uv in &mesh.uvs {
            assert!(
                (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y),
                "uv {uv}"
            );
        }
        assert_eq!(overlapping_texels(mesh, 512), 0, "UV charts overlap");
        let b = bounds(mesh);
        assert!(b.min.z.abs() < 1e-6, "rests on z = 0, min z {}", b.min.z);
        let centre = b.centre();
        assert!(
            centre.x.abs() < 1e-6 && centre.y.abs() < 1e-6,
            "centred on the z axis: {centre}"
        );
        let largest = b.size().max();
        assert!((0.15..=0.25).contains(&largest), "size {largest} m");
        // Outward winding: positive enclosed volume, and vertex normals agree with the faces.
        let mut volume = 0.0;
        let mut disagreeing = 0;
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize].cast::<f64>().coords);
            volume += a.dot(&b.cross(&c)) / 6.0;
            let face = (b - a).cross(&(c - a));
            let vertex: Vector3<f64> = t
                .iter()
                .map(|&i| mesh.normals[i as usize].cast::<f64>())
                .sum();
            if face.dot(&vertex) <= 0.0 {
                disagreeing += 1;
            }
        }
        assert!(volume > 0.0, "volume {volume}");
        assert!(
            disagreeing * 1000 < mesh.triangles.len(),
            "{disagreeing} faces disagree with their vertex normals"
        );
        assert!(object.materials.len() >= min_materials);
        let names: Vec<String> = object.materials.iter().map(|(n, _)| n.clone()).collect();
        assert_eq!(object.brdf.material_names(), names);
    }

    #[test]
    fn builtin_knows_every_name() {
        for name in BUILTIN_NAMES {
            let object = builtin(name).expect("built-in object");
            assert_eq!(object.name, name);
        }
        assert!(builtin("teapot").is_none());
    }
}
