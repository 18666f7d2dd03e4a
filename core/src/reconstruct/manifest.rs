//! The views manifest (`views.json`): the mesh and, per view, a linear HDR EXR, intrinsics, an
//! OpenCV pose and a point light, so photos from other rigs and renderers can be reconstructed.
//! Paths are relative to the manifest's folder; lengths in metres, intensities in W/sr.

use std::fmt;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::camera::Camera;
use crate::camera_file::{CameraFileError, IntrinsicsFile, PoseFile};
use crate::geometry::{Mesh, MeshError, Ray, RayCaster};
use crate::linear_image::{ImageError, LinearImage, write_exr_layers};
use crate::reconstruct::View;

/// Name `write_manifest` gives the manifest.
pub const FILE_NAME: &str = "views.json";
/// Layer of a view's EXR that `write_manifest` puts the variance in.
pub const VARIANCE_LAYER: &str = "variance";
/// Largest |RᵀR − I| accepted of a rotation given as rows.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// Why a views manifest could not be read or written: the manifest, the JSON field at fault
/// (`views[3].image`; empty for the file as a whole) and what is wrong with it.
#[derive(Debug)]
pub struct ManifestError {
    pub manifest: PathBuf,
    pub field: String,
    pub problem: Problem,
}

/// What is wrong with a manifest's field.
#[derive(Debug, thiserror::Error)]
pub enum Problem {
    #[error("cannot read the manifest: {0}")]
    Read(#[source] std::io::Error),
    #[error("{0}")]
    Json(String),
    #[error("units {0:?} are not supported; give lengths in \"metres\"")]
    Units(String),
    #[error("the manifest lists no views")]
    NoViews,
    #[error("file {file} not found (relative to {dir})")]
    NotFound { file: String, dir: String },
    #[error("{0}")]
    Image(#[source] ImageError),
    #[error("{0}")]
    Mesh(#[source] MeshError),
    #[error("mesh {file} has no faces; a mesh needs triangles")]
    NoFaces { file: String },
    #[error("{0}")]
    CameraFile(#[source] CameraFileError),
    #[error("{0}")]
    Intrinsics(String),
    #[error("give variance or variance_layer, not both")]
    TwoVariances,
    #[error("{what} is {width}×{height} pixels, {against} {expected_width}×{expected_height}")]
    Size {
        what: &'static str,
        against: &'static str,
        width: u32,
        height: u32,
        expected_width: u32,
        expected_height: u32,
    },
    #[error(
        "R is not a rotation: |RᵀR − I| reaches {error:.2e} (at most {ROTATION_TOLERANCE:e}, determinant +1)"
    )]
    NotARotation { error: f64 },
    #[error(
        "the object's centre lies {depth:.4} m along the optical axis, not in front of the camera; the pose maps object to camera coordinates (x_cam = R·x_obj + t)"
    )]
    ObjectBehindCamera { depth: f64 },
    #[error("the light's intensity must be finite and positive (W/sr), got {0:?}")]
    LightIntensity([f64; 3]),
    #[error(
        "the light at ({:.4}, {:.4}, {:.4}) m lies inside the object's mesh (rays from it cross the surface an odd number of times); positions are in object coordinates",
        .0.x, .0.y, .0.z
    )]
    LightInside(Point3<f64>),
    #[error("cannot write {file}: {message}")]
    Write { file: String, message: String },
}

impl fmt::Display for ManifestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.manifest.display())?;
        if !self.field.is_empty() {
            write!(f, "{}: ", self.field)?;
        }
        write!(f, "{}", self.problem)
    }
}

impl std::error::Error for ManifestError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.problem)
    }
}

/// The manifest as stored.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestFile {
    /// Mesh file (.obj or .ply, metres).
    mesh: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    units: Option<String>,
    views: Vec<ViewFile>,
}

/// One view as stored.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ViewFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    /// Linear HDR EXR (RGB layer), W m⁻² sr⁻¹.
    image: String,
    /// Layer of `image` holding the variance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    variance_layer: Option<String>,
    /// EXR file holding the variance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    variance: Option<String>,
    intrinsics: IntrinsicsSource,
    pose: PoseFile,
    light: LightFile,
    /// Image whose nonzero pixels are used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mask: Option<String>,
}

/// An intrinsics file's name, or the same object inline.
enum IntrinsicsSource {
    File(String),
    Inline(IntrinsicsFile),
}

/// A point light in object coordinates.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LightFile {
    /// Metres.
    position: [f64; 3],
    /// W/sr, one number for all three channels or one per channel.
    intensity: Intensity,
}

#[derive(Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "a radiant intensity in W/sr: a number or [r, g, b]"
)]
enum Intensity {
    Grey(f64),
    Rgb([f64; 3]),
}

impl Serialize for IntrinsicsSource {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            IntrinsicsSource::File(name) => s.serialize_str(name),
            IntrinsicsSource::Inline(file) => file.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for IntrinsicsSource {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Source;
        impl<'de> Visitor<'de> for Source {
            type Value = IntrinsicsSource;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an intrinsics file name or an intrinsics object")
            }

            fn visit_str<E: de::Error>(self, name: &str) -> Result<Self::Value, E> {
                Ok(IntrinsicsSource::File(name.to_owned()))
            }

            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
                IntrinsicsFile::deserialize(de::value::MapAccessDeserializer::new(map))
                    .map(IntrinsicsSource::Inline)
            }
        }
        d.deserialize_any(Source)
    }
}

/// Read a views manifest: the mesh and every view, each checked (files present, sizes agreeing
/// with the intrinsics, a rotation, the object in front of the camera, a positive light outside
/// the object); an error names the manifest and the field.
pub fn read_manifest(path: &Path) -> Result<(Mesh, Vec<View>), ManifestError> {
    let error = |field: &str, problem| ManifestError {
        manifest: path.to_owned(),
        field: field.to_owned(),
        problem,
    };
    let text = std::fs::read_to_string(path).map_err(|e| error("", Problem::Read(e)))?;
    let file: ManifestFile = serde_path_to_error::deserialize(
        &mut serde_json::Deserializer::from_str(&text),
    )
    .map_err(|e| {
        let field = e.path().to_string();
        let field = if field == "." { String::new() } else { field };
        error(&field, Problem::Json(e.into_inner().to_string()))
    })?;
    if let Some(units) = file.units.as_deref().filter(|u| *u != "metres") {
        return Err(error("units", Problem::Units(units.to_owned())));
    }
    if file.views.is_empty() {
        return Err(error("views", Problem::NoViews));
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let resolve = |field: &str, name: &str| {
        let full = dir.join(name);
        if full.is_file() {
            Ok(full)
        } else {
            Err(error(
                field,
                Problem::NotFound {
                    file: name.to_owned(),
                    dir: dir.display().to_string(),
                },
            ))
        }
    };
    let mesh = Mesh::load(&resolve("mesh", &file.mesh)?).map_err(|e| match e {
        MeshError::NoFaces { .. } => error(
            "mesh",
            Problem::NoFaces {
                file: file.mesh.clone(),
            },
        ),
        e => error("mesh", Problem::Mesh(e)),
    })?;
    let caster = RayCaster::new(&mesh);
    let centre = mesh.bounds().centre();
    let mut views = Vec::with_capacity(file.views.len());
    for (i, v) in file.views.into_iter().enumerate() {
        let field = |name: &str| format!("views[{i}].{name}");
        let fail = |name: &str, problem| error(&field(name), problem);
        let intrinsics = match &v.intrinsics {
            IntrinsicsSource::File(name) => {
                IntrinsicsFile::read(&resolve(&field("intrinsics"), name)?)
                    .map_err(|e| fail("intrinsics", Problem::CameraFile(e)))?
            }
            IntrinsicsSource::Inline(file) => file
                .intrinsics()
                .map_err(|m| fail("intrinsics", Problem::Intrinsics(m)))?,
        };
        let world_to_camera = v.pose.isometry().map_err(|e| match e {
            CameraFileError::NotARotation { error } => {
                fail("pose.R", Problem::NotARotation { error })
            }
            e => fail("pose", Problem::CameraFile(e)),
        })?;
        let depth = (world_to_camera * centre).z;
        if depth.is_nan() || depth <= 0.0 {
            return Err(fail("pose.t", Problem::ObjectBehindCamera { depth }));
        }
        let light_intensity = match v.light.intensity {
            Intensity::Grey(c) => [c; 3],
            Intensity::Rgb(rgb) => rgb,
        };
        if !light_intensity.iter().all(|c| c.is_finite() && *c > 0.0) {
            return Err(fail(
                "light.intensity",
                Problem::LightIntensity(light_intensity),
            ));
        }
        let light_position = Point3::from(v.light.position);
        if inside(&caster, &light_position) {
            return Err(fail("light.position", Problem::LightInside(light_position)));
        }
        let image_path = resolve(&field("image"), &v.image)?;
        let radiance =
            LinearImage::read_exr(&image_path).map_err(|e| fail("image", Problem::Image(e)))?;
        let size_check = |name: &str, what, against, image: &LinearImage, w: u32, h: u32| {
            if (image.width, image.height) == (w, h) {
                Ok(())
            } else {
                Err(fail(
                    name,
                    Problem::Size {
                        what,
                        against,
                        width: image.width,
                        height: image.height,
                        expected_width: w,
                        expected_height: h,
                    },
                ))
            }
        };
        let (w, h) = (intrinsics.width, intrinsics.height);
        size_check("image", "the image", "the intrinsics say", &radiance, w, h)?;
        let variance = match (&v.variance_layer, &v.variance) {
            (Some(_), Some(_)) => return Err(fail("variance", Problem::TwoVariances)),
            (Some(layer), None) => Some(("variance_layer", {
                LinearImage::read_exr_layer(&image_path, layer)
                    .map_err(|e| fail("variance_layer", Problem::Image(e)))?
            })),
            (None, Some(name)) => Some(("variance", {
                LinearImage::read_exr(&resolve(&field("variance"), name)?)
                    .map_err(|e| fail("variance", Problem::Image(e)))?
            })),
            (None, None) => None,
        };
        if let Some((name, image)) = &variance {
            size_check(name, "the variance", "the image is", image, w, h)?;
        }
        let mask = match &v.mask {
            Some(name) => {
                let image = LinearImage::read(&resolve(&field("mask"), name)?)
                    .map_err(|e| fail("mask", Problem::Image(e)))?;
                size_check("mask", "the mask", "the image is", &image, w, h)?;
                Some(
                    image
                        .pixels
                        .iter()
                        .map(|p| p.iter().any(|c| *c > 0.0))
                        .collect(),
                )
            }
            None => None,
        };
        views.push(View {
            name: v.name.unwrap_or_else(|| i.to_string()),
            camera: Camera {
                intrinsics,
                world_to_camera,
            },
            light_position,
            light_intensity,
            radiance,
            variance: variance.map(|(_, image)| image),
            mask,
        });
    }
    Ok((mesh, views))
}

/// Whether `p` lies inside the mesh by ray parity: of six rays from it (three skew axes, both
/// ways), at least five cross the surface an odd number of times. Rays through an edge may
/// count it twice, hence the vote; an open mesh encloses nothing most rays agree on.
fn inside(caster: &RayCaster, p: &Point3<f64>) -> bool {
    const AXES: [[f64; 3]; 3] = [
        [0.5257, 0.3090, 0.7925],
        [-0.6947, 0.5878, 0.4145],
        [0.2113, -0.9135, 0.3478],
    ];
    let odd = AXES
        .iter()
        .flat_map(|a| [Vector3::from(*a), -Vector3::from(*a)])
        .filter(|d| crossings(caster, p, &d.normalize()) % 2 == 1)
        .count();
    odd >= 5
}

/// How often the ray from `origin` along unit `direction` crosses the surface.
fn crossings(caster: &RayCaster, origin: &Point3<f64>, direction: &Vector3<f64>) -> usize {
    let mut ray = Ray::new(*origin, *direction);
    let mut count = 0;
    while let Some(hit) = caster.closest_hit(&ray, f64::INFINITY) {
        count += 1;
        ray.origin = ray.at(hit.t) + direction * caster.epsilon();
        if count > 100_000 {
            break;
        }
    }
    count
}

/// Write `views` into `dir` as a manifest naming `mesh_file` (relative to `dir`; the caller
/// writes the mesh): per view `NNNN.exr` (radiance, with the variance as layer "variance"),
/// `NNNN_mask.png` where it has a mask, and the intrinsics inline. Gives the manifest's path.
pub fn write_manifest(
    dir: &Path,
    mesh_file: &str,
    views: &[View],
) -> Result<PathBuf, ManifestError> {
    let manifest = dir.join(FILE_NAME);
    let error = |field: String, file: &str, message: String| ManifestError {
        manifest: manifest.clone(),
        field,
        problem: Problem::Write {
            file: file.to_owned(),
            message,
        },
    };
    let mut files = Vec::with_capacity(views.len());
    for (i, view) in views.iter().enumerate() {
        let image = format!("{i:04}.exr");
        let mut layers = vec![("", &view.radiance)];
        if let Some(variance) = &view.variance {
            layers.push((VARIANCE_LAYER, variance));
        }
        write_exr_layers(&dir.join(&image), &layers)
            .map_err(|e| error(format!("views[{i}].image"), &image, e.to_string()))?;
        let mask = match &view.mask {
            Some(mask) => {
                let name = format!("{i:04}_mask.png");
                write_mask(&dir.join(&name), mask, &view.radiance)
                    .map_err(|e| error(format!("views[{i}].mask"), &name, e))?;
                Some(name)
            }
            None => None,
        };
        files.push(ViewFile {
            name: Some(view.name.clone()),
            image,
            variance_layer: view.variance.as_ref().map(|_| VARIANCE_LAYER.to_owned()),
            variance: None,
            intrinsics: IntrinsicsSource::Inline(IntrinsicsFile::from(&view.camera.intrinsics)),
            pose: PoseFile::from_camera(&view.camera),
            light: LightFile {
                position: view.light_position.coords.into(),
                intensity: Intensity::Rgb(view.light_intensity),
            },
            mask,
        });
    }
    let file = ManifestFile {
        mesh: mesh_file.to_owned(),
        units: Some("metres".to_owned()),
        views: files,
    };
    let json = serde_json::to_vec_pretty(&file)
        .map_err(|e| error(String::new(), FILE_NAME, e.to_string()))?;
    std::fs::write(&manifest, json).map_err(|e| error(String::new(), FILE_NAME, e.to_string()))?;
    Ok(manifest)
}

/// A mask as an 8-bit grey PNG: 255 where used, 0 elsewhere.
fn write_mask(path: &Path, mask: &[bool], size: &LinearImage) -> Result<(), String> {
    if mask.len() != size.pixels.len() {
        return Err(format!(
            "the mask has {} pixels, the image {}×{}",
            mask.len(),
            size.width,
            size.height
        ));
    }
    let bytes: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    image::save_buffer_with_format(
        path,
        &bytes,
        size.width,
        size.height,
        image::ColorType::L8,
        image::ImageFormat::Png,
    )
    .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use nalgebra::Point2;
    use serde_json::{Value, json};

    use super::*;
    use crate::camera::{Distortion, Intrinsics};

    /// A 10 cm cube about the origin and two views of it: one with distortion and a variance,
    /// one with a mask and a coloured light.
    fn scene() -> (Mesh, Vec<View>) {
        let mesh = Mesh::cube([-0.05; 3], 0.1);
        let intrinsics = |w: u32, h: u32, k1: f64| Intrinsics {
            width: w,
            height: h,
            fx: 12.5,
            fy: 12.25,
            cx: 4.25,
            cy: 2.75,
            distortion: Distortion {
                k1,
                p2: 1e-3,
                ..Distortion::default()
            },
        };
        let image = |w: u32, h: u32, scale: f32| {
            let mut image = LinearImage::new(w, h);
            for (k, p) in image.pixels.iter_mut().enumerate() {
                let k = k as f32;
                *p = [scale * (k + 0.1), scale / (k + 1.0), scale * k.sin().abs()];
            }
            image
        };
        let camera =
            |i, eye: [f64; 3]| Camera::look_at(i, &eye.into(), &Point3::origin(), &Vector3::z());
        let views = vec![
            View {
                name: "front".into(),
                camera: camera(intrinsics(9, 6, -0.1), [0.1, -0.8, 0.3]),
                light_position: Point3::new(0.3, -0.5, 0.4),
                light_intensity: [2.0; 3],
                radiance: image(9, 6, 0.01),
                variance: Some(image(9, 6, 1e-6)),
                mask: None,
            },
            View {
                name: "side".into(),
                camera: camera(intrinsics(8, 5, 0.0), [0.9, 0.2, -0.1]),
                light_position: Point3::new(0.06, 0.0, 0.0),
                light_intensity: [1.0, 1.5, 0.25],
                radiance: image(8, 5, 3.0),
                variance: None,
                mask: Some((0..40).map(|k| k % 3 != 0).collect()),
            },
        ];
        (mesh, views)
    }

    /// The scene written to a fresh folder: the folder and the manifest's path.
    fn written() -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let (mesh, views) = scene();
        mesh.save(&dir.path().join("object.obj")).unwrap();
        let path = write_manifest(dir.path(), "object.obj", &views).unwrap();
        (dir, path)
    }

    fn edit_json(path: &Path, edit: impl FnOnce(&mut Value)) {
        let mut value: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
        edit(&mut value);
        std::fs::write(path, serde_json::to_vec_pretty(&value).unwrap()).unwrap();
    }

    /// Change the written scene by `edit` (its folder, the manifest's JSON) and check that reading
    /// fails with a message holding each of `expected`.
    fn check(edit: impl FnOnce(&Path, &mut Value), expected: &[&str]) -> ManifestError {
        let (dir, path) = written();
        edit_json(&path, |v| edit(dir.path(), v));
        let Err(err) = read_manifest(&path) else {
            panic!("the manifest should be refused")
        };
        let message = err.to_string();
        assert!(
            message.starts_with(&path.display().to_string()),
            "{message}"
        );
        for e in expected {
            assert!(message.contains(e), "{message:?} lacks {e:?}");
        }
        err
    }

    fn assert_same_camera(a: &Camera, b: &Camera) {
        assert_eq!(a.intrinsics, b.intrinsics);
        let d = a.world_to_camera.to_homogeneous() - b.world_to_camera.to_homogeneous();
        assert!(d.abs().max() < 1e-12, "{a:?} vs {b:?}");
    }

    #[test]
    fn written_views_read_back_equal() {
        let (_dir, path) = written();
        let (mesh, views) = read_manifest(&path).unwrap();
        let (truth_mesh, truth) = scene();
        assert_eq!(mesh.triangles.len(), truth_mesh.triangles.len());
        assert_eq!(views.len(), truth.len());
        for (v, t) in views.iter().zip(&truth) {
            assert_eq!(v.name, t.name);
            assert_same_camera(&v.camera, &t.camera);
            assert_eq!(v.light_position, t.light_position);
            assert_eq!(v.light_intensity, t.light_intensity);
            assert_eq!(v.radiance, t.radiance);
            assert_eq!(v.variance, t.variance);
            assert_eq!(v.mask, t.mask);
        }
    }

    #[test]
    fn paths_resolve_against_the_manifests_folder() {
        let (dir, path) = written();
        // Move the manifest one folder down and the intrinsics of view 0 into a file beside it.
        let set = dir.path().join("set");
        std::fs::create_dir_all(set.join("cams")).unwrap();
        let moved = set.join(FILE_NAME);
        std::fs::rename(&path, &moved).unwrap();
        edit_json(&moved, |v| {
            let intrinsics = v["views"][0]["intrinsics"].take();
            std::fs::write(set.join("cams/camera.json"), intrinsics.to_string()).unwrap();
            v["views"][0]["intrinsics"] = json!("cams/camera.json");
            v["mesh"] = json!("../object.obj");
            for view in v["views"].as_array_mut().unwrap() {
                for key in ["image", "mask"] {
                    if let Some(name) = view[key].as_str() {
                        view[key] = json!(format!("../{name}"));
                    }
                }
            }
        });
        let (_, views) = read_manifest(&moved).unwrap();
        assert_same_camera(&views[0].camera, &scene().1[0].camera);
        assert_eq!(views[1].mask, scene().1[1].mask);
    }

    #[test]
    fn rvec_and_rows_give_the_same_pose() {
        let (_dir, path) = written();
        let truth = scene().1;
        edit_json(&path, |v| {
            for (view, t) in v["views"].as_array_mut().unwrap().iter_mut().zip(&truth) {
                let pose = view["pose"].as_object_mut().unwrap();
                pose.remove("R");
                let rvec = t.camera.world_to_camera.rotation.scaled_axis();
                pose.insert("rvec".into(), json!([rvec.x, rvec.y, rvec.z]));
            }
        });
        let (_, views) = read_manifest(&path).unwrap();
        for (v, t) in views.iter().zip(&truth) {
            assert_same_camera(&v.camera, &t.camera);
        }
    }

    #[test]
    fn defaults_a_name_a_grey_light_and_a_variance_file() {
        let (dir, path) = written();
        let variance = scene().1[0].variance.clone().unwrap();
        variance.write_exr(&dir.path().join("var.exr")).unwrap();
        edit_json(&path, |v| {
            let view = v["views"][0].as_object_mut().unwrap();
            view.remove("name");
            view.remove("variance_layer");
            view.insert("variance".into(), json!("var.exr"));
            v["views"][0]["light"]["intensity"] = json!(3);
        });
        let (_, views) = read_manifest(&path).unwrap();
        assert_eq!(views[0].name, "0");
        assert_eq!(views[0].light_intensity, [3.0; 3]);
        assert_eq!(views[0].variance.as_ref(), Some(&variance));
    }

    #[test]
    fn malformed_json_names_the_field() {
        check(
            |_, v| v["views"][1]["light"]["position"] = json!("above"),
            &["views[1].light.position", "invalid type"],
        );
        check(
            |_, v| v["views"][0]["intrinsics"]["fy"] = json!(null),
            &["views[0].intrinsics.fy"],
        );
        check(
            |_, v| {
                let pose = v["views"][0]["pose"].as_object_mut().unwrap();
                let r = pose.remove("R").unwrap();
                pose.insert("rotation".into(), r);
            },
            &["views[0].pose", "give R (rows) or rvec"],
        );
        check(
            |_, v| v["views"][0]["lamp"] = json!([0, 0, 0]),
            &["views[0]", "unknown field `lamp`"],
        );
        check(
            |_, v| v["views"][0]["light"]["intensity"] = json!("bright"),
            &["views[0].light.intensity", "W/sr"],
        );
        check(|_, v| v["units"] = json!("inches"), &["units", "metres"]);
        check(|_, v| v["views"] = json!([]), &["views", "no views"]);
        let (_dir, path) = written();
        std::fs::write(&path, "{ \"mesh\": \"object.obj\", \"views\": [").unwrap();
        let err = read_manifest(&path).unwrap_err();
        assert!(matches!(err.problem, Problem::Json(_)), "{err}");
        assert!(err.to_string().contains("line 1"), "{err}");
    }

    #[test]
    fn missing_files_name_the_field_and_the_folder() {
        let err = check(
            |dir, _| std::fs::remove_file(dir.join("0001.exr")).unwrap(),
            &["views[1].image: file 0001.exr not found (relative to "],
        );
        let Problem::NotFound { dir, .. } = &err.problem else {
            panic!("{err}")
        };
        assert_eq!(Path::new(dir), err.manifest.parent().unwrap());
        check(
            |dir, _| std::fs::remove_file(dir.join("object.obj")).unwrap(),
            &["mesh: file object.obj not found"],
        );
        check(
            |_, v| v["views"][0]["intrinsics"] = json!("nowhere.json"),
            &["views[0].intrinsics: file nowhere.json not found"],
        );
        check(
            |_, v| v["views"][1]["mask"] = json!("nomask.png"),
            &["views[1].mask: file nomask.png not found"],
        );
    }

    #[test]
    fn sizes_must_agree_with_the_intrinsics() {
        check(
            |_, v| v["views"][0]["intrinsics"]["width"] = json!(10),
            &["views[0].image", "9×6", "10×6"],
        );
        check(
            |dir, v| {
                LinearImage::new(7, 5)
                    .write_exr(&dir.join("small.exr"))
                    .unwrap();
                let view = v["views"][0].as_object_mut().unwrap();
                view.remove("variance_layer");
                view.insert("variance".into(), json!("small.exr"));
            },
            &["views[0].variance", "7×5", "9×6"],
        );
        check(
            |dir, v| {
                let mask = dir.join("big_mask.png");
                image::save_buffer(&mask, &[255; 9 * 5], 9, 5, image::ColorType::L8).unwrap();
                v["views"][1]["mask"] = json!("big_mask.png");
            },
            &["views[1].mask", "9×5", "8×5"],
        );
        check(
            |_, v| v["views"][1]["variance_layer"] = json!("variance"),
            &["views[1].variance_layer"],
        );
        check(
            |_, v| v["views"][0]["intrinsics"]["cx"] = json!(-3.0),
            &["views[0].intrinsics", "cx"],
        );
    }

    #[test]
    fn a_mesh_needs_faces() {
        let err = check(
            |dir, _| std::fs::write(dir.join("object.obj"), "v 0 0 0\nv 1 0 0\n").unwrap(),
            &["mesh: mesh object.obj has no faces"],
        );
        assert!(matches!(err.problem, Problem::NoFaces { .. }));
    }

    #[test]
    fn the_light_must_be_positive_and_outside() {
        for bad in [json!(0.0), json!([1.0, -0.5, 1.0])] {
            check(
                |_, v| v["views"][1]["light"]["intensity"] = bad,
                &["views[1].light.intensity", "finite and positive"],
            );
        }
        for inner in [[0.0, 0.0, 0.0], [0.049, -0.049, 0.03]] {
            check(
                |_, v| v["views"][0]["light"]["position"] = json!(inner),
                &["views[0].light.position", "inside the object"],
            );
        }
        // Just outside a face, and within the bounding box's slab on the other two axes.
        let (_dir, path) = written();
        edit_json(&path, |v| {
            v["views"][0]["light"]["position"] = json!([0.0501, 0.01, -0.02])
        });
        read_manifest(&path).unwrap();
    }

    /// JSON has no infinity: a number too large for f64 is refused by the parser, at the field.
    #[test]
    fn huge_numbers_name_the_field() {
        let (_dir, path) = written();
        let text = std::fs::read_to_string(&path).unwrap();
        let text = text.replacen("\"intensity\": [", "\"intensity\": [1e999, ", 1);
        std::fs::write(&path, text).unwrap();
        let err = read_manifest(&path).unwrap_err().to_string();
        assert!(err.contains("views[0].light.intensity"), "{err}");
    }

    #[test]
    fn the_pose_must_be_a_rotation_with_the_object_in_front() {
        check(
            |_, v| {
                let r = &mut v["views"][1]["pose"]["R"][0];
                for k in 0..3 {
                    r[k] = json!(r[k].as_f64().unwrap() * 1.00001);
                }
            },
            &["views[1].pose.R", "not a rotation"],
        );
        check(
            |_, v| {
                let t = &mut v["views"][0]["pose"]["t"];
                t[2] = json!(-t[2].as_f64().unwrap());
            },
            &["views[0].pose.t", "not in front of the camera"],
        );
        // The object's centre projects into the image of every written view.
        let (_, views) = read_manifest(&written().1).unwrap();
        for v in &views {
            let p: Point2<f64> = v.camera.project(&Point3::origin()).unwrap();
            assert!(p.x > 0.0 && p.y > 0.0, "{p}");
        }
    }
}
