//! Spatially varying BRDFs: what a surface point reflects, and its true normal.

use nalgebra::Vector3;

use crate::brdf::Lafortune;
use crate::geometry::SurfacePoint;

/// Ground-truth (or fitted) reflectance over a surface.
pub trait SpatialBrdf: Send + Sync {
    /// BRDF at the point.
    fn brdf_at(&self, point: &SurfacePoint) -> Lafortune;
    /// Unit normal the BRDF is evaluated against; may carry detail absent from the mesh.
    fn normal_at(&self, point: &SurfacePoint) -> Vector3<f64> {
        point.shading_normal
    }
    /// Index of the material the point belongs to, into `material_names`.
    fn material_at(&self, point: &SurfacePoint) -> usize;
    fn material_names(&self) -> Vec<String>;
}

/// One BRDF over the whole surface.
#[derive(Debug, Clone, PartialEq)]
pub struct UniformBrdf {
    pub name: String,
    pub brdf: Lafortune,
}

impl SpatialBrdf for UniformBrdf {
    fn brdf_at(&self, _point: &SurfacePoint) -> Lafortune {
        self.brdf.clone()
    }

    fn material_at(&self, _point: &SurfacePoint) -> usize {
        0
    }

    fn material_names(&self) -> Vec<String> {
        vec![self.name.clone()]
    }
}

/// Piecewise-constant materials: a table of named BRDFs and a function giving each point's
/// index into it (indices past the end are clamped to the last material).
pub struct MaterialTable<F> {
    pub materials: Vec<(String, Lafortune)>,
    pub material_of: F,
}

impl<F> MaterialTable<F>
where
    F: Fn(&SurfacePoint) -> usize + Send + Sync,
{
    pub fn new(materials: Vec<(String, Lafortune)>, material_of: F) -> Self {
        Self {
            materials,
            material_of,
        }
    }

    fn index(&self, point: &SurfacePoint) -> usize {
        (self.material_of)(point).min(self.materials.len().saturating_sub(1))
    }
}

impl<F> SpatialBrdf for MaterialTable<F>
where
    F: Fn(&SurfacePoint) -> usize + Send + Sync,
{
    fn brdf_at(&self, point: &SurfacePoint) -> Lafortune {
        self.materials
            .get(self.index(point))
            .map(|(_, brdf)| brdf.clone())
            .unwrap_or_else(|| Lafortune::lambertian([0.0; 3]))
    }

    fn material_at(&self, point: &SurfacePoint) -> usize {
        self.index(point)
    }

    fn material_names(&self) -> Vec<String> {
        self.materials
            .iter()
            .map(|(name, _)| name.clone())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;

    use super::*;
    use crate::brdf::Lobe;

    fn point_at(x: f64) -> SurfacePoint {
        SurfacePoint {
            position: Point3::new(x, 0.0, 0.0),
            geometric_normal: Vector3::z(),
            shading_normal: Vector3::z(),
            uv: None,
            triangle: 0,
            barycentric: [0.0, 0.0],
        }
    }

    #[test]
    fn material_table_picks_by_function_and_clamps() {
        let a = Lafortune::lambertian([0.1, 0.2, 0.3]);
        let b = Lafortune::grey_lobes(
            [0.3; 3],
            vec![Lobe {
                cxy: -1.0,
                cz: 1.0,
                n: 10.0,
            }],
        );
        let table = MaterialTable::new(
            vec![("a".into(), a.clone()), ("b".into(), b.clone())],
            |p: &SurfacePoint| {
                if p.position.x < 0.0 { 0 } else { 7 }
            },
        );
        assert_eq!(table.brdf_at(&point_at(-1.0)), a);
        assert_eq!(table.brdf_at(&point_at(1.0)), b);
        assert_eq!(table.material_at(&point_at(1.0)), 1);
        assert_eq!(
            table.material_names(),
            vec!["a".to_string(), "b".to_string()]
        );
        assert_eq!(table.normal_at(&point_at(0.0)), Vector3::z());
    }

    #[test]
    fn uniform_brdf_is_the_same_everywhere() {
        let brdf = Lafortune::lambertian([0.1, 0.2, 0.3]);
        let uniform = UniformBrdf {
            name: "grey".into(),
            brdf: brdf.clone(),
        };
        assert_eq!(uniform.brdf_at(&point_at(3.0)), brdf);
        assert_eq!(uniform.material_at(&point_at(3.0)), 0);
    }
}
