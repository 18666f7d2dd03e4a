//! What the renderer sees: one object on the turntable, calibration props, lights, background.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3};

use crate::brdf::SpatialBrdf;
use crate::geometry::{Mesh, RayCaster};
use crate::render::props::Prop;

/// An isotropic point light; `radius` only matters where a mirror reflects it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLight {
    pub position: Point3<f64>,
    /// Radiant intensity, W/sr per RGB channel.
    pub intensity: [f64; 3],
    /// Radius of the emitter in metres (seen in mirror spheres).
    pub radius: f64,
}

/// What rays that miss everything see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Background {
    /// Black felt: no light returns.
    BlackFelt,
    /// A uniformly lit backdrop behind the object, for silhouette images (seed section 8.1.1).
    LitBackdrop { radiance: [f64; 3] },
}

/// A mesh with its reflectance, placed in the world.
#[derive(Clone)]
pub struct SceneObject {
    pub mesh: Arc<Mesh>,
    pub caster: Arc<RayCaster>,
    pub brdf: Arc<dyn SpatialBrdf>,
    /// Object coordinates to world coordinates (the turntable's rotation).
    pub object_to_world: Isometry3<f64>,
}

/// Everything in front of the camera.
#[derive(Clone)]
pub struct Scene {
    pub object: Option<SceneObject>,
    pub props: Vec<Prop>,
    pub background: Background,
}

impl SceneObject {
    /// Place `mesh` with its reflectance, building its ray caster.
    pub fn new(
        mesh: Arc<Mesh>,
        brdf: Arc<dyn SpatialBrdf>,
        object_to_world: Isometry3<f64>,
    ) -> Self {
        let caster = Arc::new(RayCaster::new(&mesh));
        SceneObject {
            mesh,
            caster,
            brdf,
            object_to_world,
        }
    }
}

impl Background {
    /// Radiance of a ray that meets nothing.
    pub fn radiance(&self) -> [f64; 3] {
        match *self {
            Background::BlackFelt => [0.0; 3],
            Background::LitBackdrop { radiance } => radiance,
        }
    }
}
