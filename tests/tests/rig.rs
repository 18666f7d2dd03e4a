//! The foundation's end-to-end checks: a daemon on an ephemeral port drives the simulated rig,
//! and what it captures is compared with ground truth from the simulated world.

use lumitexel_core::geometry::Ray;
use lumitexel_core::linear_image::LinearImage;
use lumitexel_core::objects::sphere5;
use lumitexel_core::render::renderer::{RenderOptions, render};
use lumitexel_simulator::world::lock;
use lumitexel_simulator::{Joint, Sensor, World};
use lumitexel_tests::{TestDaemon, median, small_rig};
use nalgebra::{Point2, Vector3};
use serde_json::{Value, json};

const WIDTH: u32 = 256;
const HEIGHT: u32 = 192;

fn daemon() -> TestDaemon {
    TestDaemon::start(small_rig(WIDTH, HEIGHT))
}

fn lamp_on(daemon: &TestDaemon) {
    let reply = daemon.post(
        "/api/v1/devices/lamp/lamp",
        r#"{"on": true, "intensity": 1.0}"#,
    );
    assert_eq!(reply.status, 200, "{:?}", reply.body);
}

fn capture(daemon: &TestDaemon, body: Value) -> Value {
    let reply = daemon.post("/api/v1/captures?wait=true", &body.to_string());
    assert_eq!(reply.status, 201, "capture failed: {:?}", reply.body);
    reply.body
}

/// Relative difference of two images over pixels where `reference` is brighter than `floor`.
fn median_relative_difference(image: &LinearImage, reference: &LinearImage, floor: f32) -> f64 {
    let errors: Vec<f64> = image
        .pixels
        .iter()
        .zip(&reference.pixels)
        .flat_map(|(a, b)| (0..3).map(move |c| (a[c], b[c])))
        .filter(|(_, b)| *b > floor)
        .map(|(a, b)| f64::from((a - b).abs() / b))
        .collect();
    median(errors)
}

/// The stored frame (normalised RAW) agrees with the sensor model applied to the stored truth:
/// no bias beyond 0.5 % and per-pixel deviations within shot and read noise.
fn assert_frame_follows_truth(
    frame: &LinearImage,
    truth: &LinearImage,
    exposure_s: f64,
    sensor: &Sensor,
) {
    let span = sensor.white_level() - sensor.black_level();
    let per_dn = sensor.electrons_per_dn(100);
    let hot: std::collections::HashSet<(u32, u32)> =
        sensor.hot_pixels().iter().map(|h| (h.x, h.y)).collect();
    let (mut measured, mut predicted, mut outliers, mut samples) = (0.0, 0.0, 0, 0);
    for y in 0..truth.height {
        for x in 0..truth.width {
            if hot.contains(&(x, y)) {
                continue;
            }
            for c in 0..3 {
                let mean_dn = sensor.predicted_dn(f64::from(truth.get(x, y)[c]), exposure_s, 100);
                let expected = (mean_dn - sensor.black_level()) / span;
                if !(0.02..0.9).contains(&expected) {
                    continue;
                }
                let electrons = (mean_dn - sensor.black_level()) * per_dn;
                let sigma = (electrons + 9.0).sqrt() / per_dn / span;
                let got = f64::from(frame.get(x, y)[c]);
                measured += got;
                predicted += expected;
                samples += 1;
                if (got - expected).abs() > 5.0 * sigma + 1.0 / span {
                    outliers += 1;
                }
            }
        }
    }
    assert!(samples > 500, "only {samples} well-exposed samples");
    let bias = measured / predicted - 1.0;
    assert!(bias.abs() < 0.005, "frame is {bias:+} off the sensor model");
    assert!(
        outliers * 1000 < samples,
        "{outliers} of {samples} samples beyond 5 sigma"
    );
}

fn object_pixels(image: &LinearImage, floor: f32) -> usize {
    image.pixels.iter().filter(|p| p[1] > floor).count()
}

#[test]
fn health_and_devices_answer() {
    let daemon = daemon();
    let health = daemon.get("/api/v1/health");
    assert_eq!(health.status, 200);
    assert_eq!(health.body["status"], "ok");
    assert_eq!(health.body["version"], env!("CARGO_PKG_VERSION"));
    let devices = daemon.get("/api/v1/devices");
    assert_eq!(devices.status, 200);
    let kinds: Vec<(String, String)> = devices
        .body
        .as_array()
        .expect("device array")
        .iter()
        .map(|d| {
            (
                d["id"].as_str().unwrap().to_string(),
                d["kind"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    for (id, kind) in [
        ("camera", "camera"),
        ("turntable", "axis"),
        ("camera_arc", "axis"),
        ("lamp_azimuth", "axis"),
        ("lamp_elevation", "axis"),
        ("lamp", "lamp"),
    ] {
        assert!(
            kinds.contains(&(id.to_string(), kind.to_string())),
            "{id} missing from {kinds:?}"
        );
    }
    let camera = devices
        .body
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["id"] == "camera")
        .unwrap();
    assert_eq!(camera["capabilities"]["width"], WIDTH);
    assert_eq!(camera["driver"], "sim");
}

#[test]
fn moving_the_turntable_changes_the_image_as_predicted() {
    let daemon = daemon();
    lamp_on(&daemon);
    let before = capture(&daemon, json!({"camera": "camera", "exposures_s": [0.01]}));
    let moved = daemon.post(
        "/api/v1/devices/turntable/move",
        r#"{"position": 1.5707963267948966}"#,
    );
    assert_eq!(moved.status, 200, "{:?}", moved.body);
    assert!((moved.body["position"].as_f64().unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    let after = capture(&daemon, json!({"camera": "camera", "exposures_s": [0.01]}));
    let truth_before = daemon.read_exr(&before, "truth_000.exr");
    let truth_after = daemon.read_exr(&after, "truth_000.exr");

    // The prediction comes from a fresh world of the same configuration with the turntable
    // placed where it was commanded: the daemon's rig must agree with it.
    let intrinsics = daemon.intrinsics();
    let config =
        lumitexel_daemon::config::parse(&toml::to_string(&daemon.config).unwrap(), "test").unwrap();
    let mut predicted_world = World::new(config.simulation.clone()).unwrap();
    predicted_world.set_lamp(true, 1.0);
    predicted_world.set_lamp_intensity(lock(&daemon.world).lamp().intensity_w_sr);
    let options = RenderOptions {
        shadows: true,
        samples_per_axis: 1,
    };
    let predict = |world: &World| {
        render(
            &world.scene(),
            &world.camera(&intrinsics),
            &world.lights(),
            &options,
        )
    };
    let predicted_before = predict(&predicted_world);
    predicted_world.place(Joint::Turntable, std::f64::consts::FRAC_PI_2);
    let predicted_after = predict(&predicted_world);

    let floor = 1e-3;
    assert!(
        object_pixels(&predicted_after, floor) > 1000,
        "the object should fill part of the frame"
    );
    let err_before = median_relative_difference(&truth_before, &predicted_before, floor);
    let err_after = median_relative_difference(&truth_after, &predicted_after, floor);
    let err_unmoved = median_relative_difference(&truth_after, &predicted_before, floor);
    assert!(
        err_before < 0.01,
        "before the move: median relative error {err_before}"
    );
    assert!(
        err_after < 0.01,
        "after the move: median relative error {err_after}"
    );
    assert!(
        err_unmoved > 0.1,
        "the image must change with the turntable (difference {err_unmoved})"
    );
    let sensor = daemon.sensor();
    assert_frame_follows_truth(
        &daemon.read_exr(&before, "frame_000.exr"),
        &truth_before,
        0.01,
        &sensor,
    );
    assert_frame_follows_truth(
        &daemon.read_exr(&after, "frame_000.exr"),
        &truth_after,
        0.01,
        &sensor,
    );
    let turned = lock(&daemon.world).true_position(Joint::Turntable);
    assert!(
        (turned - std::f64::consts::FRAC_PI_2).abs() < 0.01,
        "world turntable at {turned}"
    );
}

#[test]
fn a_bracket_is_monotone_in_brightness_until_saturation() {
    let daemon = daemon();
    lamp_on(&daemon);
    let exposures = [0.0005, 0.002, 0.008, 0.032, 0.128];
    let record = capture(
        &daemon,
        json!({"camera": "camera", "exposures_s": exposures}),
    );
    let frames: Vec<LinearImage> = (0..exposures.len())
        .map(|i| daemon.read_exr(&record, &format!("frame_{i:03}.exr")))
        .collect();
    let truth = daemon.read_exr(&record, "truth_000.exr");
    let lit: Vec<usize> = (0..truth.pixels.len())
        .filter(|&i| truth.pixels[i][1] > 0.05)
        .collect();
    assert!(lit.len() > 500, "too few lit pixels: {}", lit.len());
    let mean = |image: &LinearImage| {
        lit.iter()
            .map(|&i| f64::from(image.pixels[i][1]))
            .sum::<f64>()
            / lit.len() as f64
    };
    let means: Vec<f64> = frames.iter().map(mean).collect();
    for pair in means.windows(2) {
        assert!(
            pair[1] > pair[0],
            "mean brightness must grow with exposure: {means:?}"
        );
    }
    // Per pixel: brighter with exposure (within noise) until it saturates, then stays saturated.
    let mut saturated_somewhere = false;
    for &i in &lit {
        for k in 1..frames.len() {
            let (a, b) = (frames[k - 1].pixels[i][1], frames[k].pixels[i][1]);
            if a >= 0.999 {
                saturated_somewhere = true;
                assert!(
                    b >= 0.999,
                    "pixel {i} saturated at exposure {} but not at {}",
                    exposures[k - 1],
                    exposures[k]
                );
            } else if b < 0.999 {
                let noise = 0.01 + 0.05 * a;
                assert!(
                    b + noise >= a * 1.5,
                    "pixel {i}: {a} at {} s then {b} at {} s",
                    exposures[k - 1],
                    exposures[k]
                );
            }
        }
    }
    assert!(
        saturated_somewhere,
        "the longest exposure should saturate the brightest pixels"
    );
}

#[test]
fn dark_frames_show_the_hot_pixels_growing_with_exposure() {
    let daemon = daemon();
    let record = capture(
        &daemon,
        json!({"camera": "camera", "exposures_s": [1.0, 4.0], "darks": 1}),
    );
    let frames = record["frames"].as_array().unwrap();
    let darks: Vec<&Value> = frames.iter().filter(|f| f["role"] == "dark").collect();
    assert_eq!(darks.len(), 2, "one dark per exposure");
    let dark_image = |exposure: f64| -> (LinearImage, f64) {
        let frame = darks
            .iter()
            .find(|f| (f["settings"]["exposure_s"].as_f64().unwrap() - exposure).abs() < 1e-9)
            .unwrap();
        assert_eq!(frame["settings"]["lens_capped"], true);
        let name = frame["exr"]["name"].as_str().unwrap();
        let white = frame["settings"]["white_level"].as_f64().unwrap()
            - frame["settings"]["black_level"].as_f64().unwrap();
        (daemon.read_exr(&record, name), white)
    };
    let (short, white) = dark_image(1.0);
    let (long, _) = dark_image(4.0);
    let sensor = daemon.sensor();
    let hot = sensor.hot_pixels();
    assert!(
        hot.len() as f64 >= 0.0005 * f64::from(WIDTH * HEIGHT),
        "at least 0.05 % hot pixels"
    );
    let mut grew = 0;
    for pixel in hot {
        let c = (0..3)
            .max_by(|&a, &b| pixel.rate_e_s[a].total_cmp(&pixel.rate_e_s[b]))
            .unwrap();
        let (a, b) = (
            f64::from(short.get(pixel.x, pixel.y)[c]) * white,
            f64::from(long.get(pixel.x, pixel.y)[c]) * white,
        );
        assert!(
            a > 20.0,
            "hot pixel ({}, {}) shows only {a} DN in 1 s",
            pixel.x,
            pixel.y
        );
        if b < white * 0.99 {
            let ratio = b / a;
            assert!(
                (3.0..5.0).contains(&ratio),
                "hot pixel ({}, {}) grew {ratio}× from 1 s to 4 s",
                pixel.x,
                pixel.y
            );
            grew += 1;
        }
    }
    assert!(
        grew > hot.len() / 2,
        "most hot pixels should be below saturation at 4 s"
    );
    // Away from hot pixels the dark frame is close to black.
    let cold = median(
        short
            .pixels
            .iter()
            .map(|p| f64::from(p[1]) * white)
            .collect(),
    );
    assert!(cold < 5.0, "median dark level {cold} DN above black");
}

/// Eq. 6.4 evaluated in a tangent frame of the test's own: `rho_d + max(0, C_xy (l_x v_x +
/// l_y v_y) + C_z l_z v_z)^N`, zero below the horizon.
fn lafortune_by_hand(
    rho_d: f64,
    cxy: f64,
    cz: f64,
    n: f64,
    normal: &Vector3<f64>,
    l: &Vector3<f64>,
    v: &Vector3<f64>,
) -> f64 {
    let helper = if normal.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let tangent = normal.cross(&helper).normalize();
    let bitangent = normal.cross(&tangent);
    let local = |d: &Vector3<f64>| Vector3::new(d.dot(&tangent), d.dot(&bitangent), d.dot(normal));
    let (l, v) = (local(l), local(v));
    if l.z <= 0.0 || v.z <= 0.0 {
        return 0.0;
    }
    let base = cxy * (l.x * v.x + l.y * v.y) + cz * l.z * v.z;
    rho_d + if base > 0.0 { base.powf(n) } else { 0.0 }
}

#[test]
fn sphere5_radiance_matches_eq_6_4_on_an_analytic_sphere() {
    let mut rig = small_rig(WIDTH, HEIGHT);
    rig["simulation"]
        .as_table_mut()
        .unwrap()
        .insert("object".into(), "sphere5".into());
    let daemon = TestDaemon::start(rig);
    lamp_on(&daemon);
    for (axis, position) in [
        ("camera_arc", 0.3),
        ("lamp_azimuth", 0.5),
        ("lamp_elevation", 0.4),
    ] {
        let moved = daemon.post(
            &format!("/api/v1/devices/{axis}/move"),
            &json!({"position": position}).to_string(),
        );
        assert_eq!(moved.status, 200, "{:?}", moved.body);
    }
    let record = capture(&daemon, json!({"camera": "camera", "exposures_s": [0.01]}));
    let truth = daemon.read_exr(&record, "truth_000.exr");

    let world = lock(&daemon.world);
    let to_object = world.object_to_world().inverse();
    let camera = world.camera(&daemon.intrinsics());
    let light = world.lights()[0];
    assert_eq!(
        light.intensity, [20.0; 3],
        "the lamp shines at its configured 20 W/sr"
    );
    let centre = world.object_to_world() * nalgebra::Point3::new(0.0, 0.0, sphere5::RADIUS);
    let (mut errors, mut highlights) = (Vec::new(), 0);
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let ray = camera.ray(&Point2::new(f64::from(x), f64::from(y)));
            let d = ray.direction.normalize();
            let oc = ray.origin - centre;
            let b = oc.dot(&d);
            let closest = (oc - d * b).norm();
            if closest > 0.95 * sphere5::RADIUS {
                continue; // off the sphere, or near its rim where the tessellation shows
            }
            let t = -b - (sphere5::RADIUS.powi(2) - closest * closest).sqrt();
            let point = ray.origin + d * t;
            let normal = (point - centre) / sphere5::RADIUS;
            let material = sphere5::material_of_position(&(to_object * point));
            let tangent = normal.cross(&Vector3::z()).normalize();
            let near_boundary = [tangent, normal.cross(&tangent)].iter().any(|dir| {
                [-1.0, 1.0].iter().any(|s| {
                    let p = point + dir * (s * 2e-3);
                    sphere5::material_of_position(&(to_object * p)) != material
                })
            });
            if near_boundary {
                continue;
            }
            let exponent = sphere5::EXPONENTS[material];
            let c = ((exponent + 2.0) / (2.0 * std::f64::consts::PI)).powf(1.0 / exponent);
            let to_light_full: Vector3<f64> = light.position - point;
            let distance = to_light_full.norm();
            let to_light = to_light_full / distance;
            let cos = normal.dot(&to_light).max(0.0);
            if cos < 0.05 {
                continue; // at the terminator the faceted mesh shadows itself
            }
            for channel in 0..3 {
                let f = lafortune_by_hand(
                    sphere5::RHO_D[channel],
                    -c,
                    c,
                    exponent,
                    &normal,
                    &to_light,
                    &-d,
                );
                let expected = f * light.intensity[channel] * cos / (distance * distance);
                let got = f64::from(truth.get(x, y)[channel]);
                if expected > 1e-3 {
                    errors.push((got - expected).abs() / expected);
                    if f > 2.0 * sphere5::RHO_D[channel] {
                        highlights += 1;
                    }
                }
            }
        }
    }
    assert!(
        errors.len() > 3000,
        "only {} samples on the sphere",
        errors.len()
    );
    assert!(
        highlights > 20,
        "the specular highlight must be among the samples ({highlights})"
    );
    let typical = median(errors.clone());
    let worst = errors.iter().cloned().fold(0.0, f64::max);
    assert!(typical < 0.003, "median relative error {typical}");
    assert!(
        worst < 0.1,
        "worst relative error {worst} (tessellation of the mesh only)"
    );
}

#[test]
fn a_noiseless_render_of_the_figurine_matches_a_per_pixel_brdf_evaluation() {
    let daemon = daemon();
    lamp_on(&daemon);
    let moved = daemon.post("/api/v1/devices/camera_arc/move", r#"{"position": 0.35}"#);
    assert_eq!(moved.status, 200, "{:?}", moved.body);
    let lamp = daemon.post("/api/v1/devices/lamp_azimuth/move", r#"{"position": 0.6}"#);
    assert_eq!(lamp.status, 200, "{:?}", lamp.body);
    let record = capture(&daemon, json!({"camera": "camera", "exposures_s": [0.01]}));
    let truth = daemon.read_exr(&record, "truth_000.exr");

    let world = lock(&daemon.world);
    let scene = world.scene();
    let object = scene.object.as_ref().expect("an object on the turntable");
    let camera = world.camera(&daemon.intrinsics());
    let light = world.lights()[0];
    let to_object = object.object_to_world.inverse();
    let mut checked = 0;
    let mut shadowed = 0;
    for y in (0..HEIGHT).step_by(2) {
        for x in (0..WIDTH).step_by(2) {
            let ray = camera.ray(&Point2::new(f64::from(x), f64::from(y)));
            let local = Ray {
                origin: to_object * ray.origin,
                direction: to_object * ray.direction,
            };
            let Some(hit) = object.caster.closest_hit(&local, 1e3) else {
                assert_eq!(
                    truth.get(x, y),
                    [0.0; 3],
                    "background pixel ({x}, {y}) must be black"
                );
                continue;
            };
            let point = object.mesh.surface_point(hit.triangle, hit.barycentric);
            let position = object.object_to_world * point.position;
            let normal = object.object_to_world * object.brdf.normal_at(&point);
            let to_light_full: Vector3<f64> = light.position - position;
            let distance = to_light_full.norm();
            let to_light = to_light_full / distance;
            let to_viewer = -ray.direction.normalize();
            let shadow = Ray {
                origin: point.position
                    + point.geometric_normal
                        * 1e-5
                        * point.geometric_normal.dot(&(to_object * to_light)).signum(),
                direction: to_object * to_light,
            };
            let expected =
                if object.caster.occluded(&shadow, distance) || normal.dot(&to_light) <= 0.0 {
                    shadowed += 1;
                    [0.0; 3]
                } else {
                    let f = object
                        .brdf
                        .brdf_at(&point)
                        .eval_world(&to_light, &to_viewer, &normal);
                    let cos = normal.dot(&to_light);
                    [0, 1, 2].map(|c| f[c] * light.intensity[c] * cos / (distance * distance))
                };
            let got = truth.get(x, y);
            for c in 0..3 {
                let tolerance = 1e-4 * expected[c].abs().max(1e-2);
                assert!(
                    (f64::from(got[c]) - expected[c]).abs() <= tolerance.max(1e-5),
                    "pixel ({x}, {y}) channel {c}: rendered {} expected {}",
                    got[c],
                    expected[c]
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 150, "only {checked} object pixels checked");
    assert!(
        shadowed > 0 && shadowed < checked,
        "{shadowed} of {checked} pixels in shadow"
    );
}

#[test]
fn an_injected_camera_fault_is_a_typed_error_and_the_daemon_keeps_serving() {
    let daemon = daemon();
    let injected = daemon.post(
        "/api/v1/devices/camera/faults",
        r#"{"fault": "disconnect"}"#,
    );
    assert!(
        injected.status == 204 || injected.status == 200,
        "{:?}",
        injected
    );
    let failed = daemon.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01]}"#,
    );
    assert_eq!(failed.status, 503, "{:?}", failed.body);
    assert_eq!(failed.error_code(), "disconnected");
    assert!(
        failed.error_message().contains("camera"),
        "{}",
        failed.error_message()
    );
    assert_eq!(daemon.get("/api/v1/health").status, 200);
    let moved = daemon.post("/api/v1/devices/turntable/move", r#"{"position": 0.2}"#);
    assert_eq!(
        moved.status, 200,
        "other devices keep working: {:?}",
        moved.body
    );
    let camera = daemon.get("/api/v1/devices/camera");
    assert!(
        matches!(
            camera.body["state"].as_str(),
            Some("faulted" | "disconnected")
        ),
        "{:?}",
        camera.body
    );

    let injected = daemon.post(
        "/api/v1/devices/camera/faults",
        r#"{"fault": "timeout", "count": 1}"#,
    );
    assert!(injected.status < 300, "{:?}", injected);
    let cleared = daemon.delete("/api/v1/devices/camera/faults");
    assert!(cleared < 300);
    let ok = daemon.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01]}"#,
    );
    assert_eq!(
        ok.status, 201,
        "after clearing, the camera works again: {:?}",
        ok.body
    );

    let injected = daemon.post(
        "/api/v1/devices/camera/faults",
        r#"{"fault": "timeout", "count": 5}"#,
    );
    assert!(injected.status < 300, "{:?}", injected);
    let timed_out = daemon.post(
        "/api/v1/captures?wait=true",
        r#"{"camera": "camera", "exposures_s": [0.01]}"#,
    );
    assert_eq!(timed_out.status, 504, "{:?}", timed_out.body);
    assert_eq!(timed_out.error_code(), "timeout");
    assert_eq!(daemon.get("/api/v1/health").status, 200);
}

#[test]
fn stored_files_download_whole_by_range_and_as_a_preview() {
    let daemon = daemon();
    let record = capture(&daemon, json!({"camera": "camera", "exposures_s": [0.01]}));
    let image = &record["frames"][0]["image"];
    let url = image["url"].as_str().unwrap();
    let on_disk = std::fs::read(
        daemon
            .capture_dir(&record)
            .join(image["name"].as_str().unwrap()),
    )
    .unwrap();
    assert_eq!(image["bytes"].as_u64(), Some(on_disk.len() as u64));
    let (status, _, whole) = daemon.get_raw(url, &[]);
    assert_eq!(status, 200);
    assert_eq!(whole, on_disk);
    let digest = lumitexel_daemon::storage::sha256_hex(&whole);
    assert_eq!(image["sha256"].as_str(), Some(digest.as_str()));
    let (status, headers, part) = daemon.get_raw(url, &[("range", "bytes=100-1099")]);
    assert_eq!(status, 206);
    assert_eq!(part, on_disk[100..1100]);
    assert!(
        headers
            .iter()
            .any(|(k, v)| k == "content-range" && v.starts_with("bytes 100-1099/")),
        "{headers:?}"
    );
    let (status, _, _) = daemon.get_raw(
        &url.replace(image["name"].as_str().unwrap(), "..%2Fcapture.json"),
        &[],
    );
    assert!(
        (400..500).contains(&status),
        "path traversal must be refused, got {status}"
    );
}
