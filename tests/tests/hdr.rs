//! Acceptance checks of the HDR pipeline on the simulated rig: merged radiance against the
//! stored truth, hot pixels removed by dark frames, the recovered 8-bit response against the
//! simulator's curve, stale exposures retaken, and automatic bracketing.

use lumitexel_core::linear_image::LinearImage;
use lumitexel_simulator::ResponseCurve;
use lumitexel_simulator::Sensor;
use lumitexel_simulator::sensor::{ADC_FULL_SCALE_E, READ_NOISE_E, SENSITIVITY};
use lumitexel_tests::{TestDaemon, median, small_rig};
use serde_json::{Value, json};

const WIDTH: u32 = 160;
const HEIGHT: u32 = 120;

fn daemon() -> TestDaemon {
    TestDaemon::start(small_rig(WIDTH, HEIGHT))
}

fn lamp(daemon: &TestDaemon, intensity: f64) {
    daemon.post_ok(
        "/api/v1/devices/lamp/lamp",
        json!({"on": true, "intensity": intensity}),
    );
}

fn place(daemon: &TestDaemon, axis: &str, position: f64) {
    daemon.post_ok(
        &format!("/api/v1/devices/{axis}/move"),
        json!({"position": position, "wait": true}),
    );
}

fn capture(daemon: &TestDaemon, body: Value) -> Value {
    daemon.post_ok("/api/v1/captures?wait=true", body)
}

/// Values (pixel · 3 + channel) of an image, flattened.
fn values(image: &LinearImage) -> Vec<f64> {
    image
        .pixels
        .iter()
        .flat_map(|p| p.iter().map(|&v| f64::from(v)))
        .collect()
}

/// The "variance" layer of an `hdr.exr`.
fn read_variance(daemon: &TestDaemon, record: &Value) -> Vec<f64> {
    use exr::prelude::*;
    let path = daemon.capture_dir(record).join("hdr.exr");
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .specific_channels()
        .required("variance.R")
        .required("variance.G")
        .required("variance.B")
        .collect_pixels(
            |size, _| vec![0.0f64; size.width() * size.height() * 3],
            |v: &mut Vec<f64>, at, (r, g, b): (f32, f32, f32)| {
                let i = (at.y() * WIDTH as usize + at.x()) * 3;
                v[i..i + 3].copy_from_slice(&[f64::from(r), f64::from(g), f64::from(b)]);
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_file(&path)
        .expect("variance layer reads");
    image.layer_data.channel_data.pixels
}

/// Radiance of one ISO-100 DN per second, W m⁻² sr⁻¹.
fn dn_s_radiance(sensor: &Sensor) -> f64 {
    sensor.electrons_per_dn(100) / SENSITIVITY
}

/// Lamp and camera placed so that the enamel shows a specular highlight: the scene's true
/// dynamic range over lit object pixels exceeds 1e5.
fn highlight_scene(daemon: &TestDaemon) {
    lamp(daemon, 1.0);
    place(daemon, "lamp_azimuth", 0.0);
    place(daemon, "lamp_elevation", 0.3);
}

fn median_relative_error(merged: &[f64], truth: &[f64], keep: impl Fn(usize) -> bool) -> f64 {
    median(
        (0..truth.len())
            .filter(|&i| keep(i))
            .map(|i| (merged[i] - truth[i]).abs() / truth[i])
            .collect(),
    )
}

#[test]
fn a_raw_bracket_of_a_highlight_scene_merges_within_one_percent_and_keeps_the_peak() {
    let daemon = daemon();
    highlight_scene(&daemon);
    let record = capture(
        &daemon,
        json!({"camera": "camera", "auto_bracket": true, "hdr": true}),
    );
    let truth = values(&daemon.read_exr(&record, "truth.exr"));
    let merged = values(&daemon.read_exr(&record, "hdr.exr"));
    assert_eq!(record["merge"]["units"], "radiance_w_m2_sr");
    let peak = truth.iter().copied().fold(0.0, f64::max);
    let lit_min = truth
        .iter()
        .copied()
        .filter(|&v| v > 0.0)
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "bracket {:?}; true range {peak} / {lit_min} = {}",
        record["bracket"]["exposures_s"],
        peak / lit_min
    );
    let sensor = daemon.sensor();
    let longest = record["bracket"]["exposures_s"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .fold(0.0, f64::max);
    // Noise floor: read noise in the longest frame, as radiance.
    let floor = READ_NOISE_E / sensor.electrons_per_dn(100) / longest * dn_s_radiance(&sensor);
    let error = median_relative_error(&merged, &truth, |i| truth[i] >= 10.0 * floor);
    let merged_peak = merged.iter().copied().fold(0.0, f64::max);
    eprintln!("14-bit median relative error {error}; peak {merged_peak} vs {peak}");
    assert!(error <= 0.01, "median relative error {error}");
    assert!(
        (merged_peak / peak - 1.0).abs() <= 0.03,
        "peak {merged_peak} vs truth {peak}"
    );
}

#[test]
fn an_automatic_bracket_keeps_the_highlight_unsaturated_and_exposes_every_lit_pixel_well() {
    let daemon = daemon();
    lamp(&daemon, 1.0);
    let record = capture(&daemon, json!({"camera": "camera", "auto_bracket": true}));
    let bracket = &record["bracket"];
    let exposures: Vec<f64> = bracket["exposures_s"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert!(exposures.windows(2).all(|w| w[1] > w[0]), "{exposures:?}");
    assert!(!bracket["metering_s"].as_array().unwrap().is_empty());
    let frames = record["frames"].as_array().unwrap();
    assert_eq!(frames.len(), exposures.len());
    for (frame, &t) in frames.iter().zip(&exposures) {
        assert!((frame["settings"]["exposure_s"].as_f64().unwrap() - t).abs() <= 1e-9 * t);
    }
    let images: Vec<Vec<f64>> = frames
        .iter()
        .map(|f| values(&daemon.read_exr(&record, f["exr"]["name"].as_str().unwrap())))
        .collect();
    let truth = values(&daemon.read_exr(&record, "truth_000.exr"));
    let peak = truth.iter().copied().fold(0.0, f64::max);
    let hot: std::collections::HashSet<usize> = daemon
        .sensor()
        .hot_pixels()
        .iter()
        .map(|h| (h.y * WIDTH + h.x) as usize)
        .collect();
    let saturated = images[0].iter().filter(|&&u| u >= 0.999).count();
    assert_eq!(
        saturated, 0,
        "the shortest frame saturates {saturated} values"
    );
    // Lit: within 1000:1 of the brightest value; well exposed: 10–80 % of the range.
    let lit: Vec<usize> = (0..truth.len())
        .filter(|&i| truth[i] >= peak / 1000.0 && !hot.contains(&(i / 3)))
        .collect();
    let badly: Vec<usize> = lit
        .iter()
        .copied()
        .filter(|&i| !images.iter().any(|im| (0.1..=0.8).contains(&im[i])))
        .collect();
    for &i in &badly {
        let seen: Vec<f64> = images.iter().map(|im| im[i]).collect();
        eprintln!(
            "value {i}: truth {} (peak {peak}), frames {seen:?}",
            truth[i]
        );
    }
    eprintln!(
        "bracket {exposures:?}: {} lit values, {} not well exposed",
        lit.len(),
        badly.len()
    );
    assert!(lit.len() > 1000, "only {} lit values", lit.len());
    assert!(
        badly.is_empty(),
        "{} lit values never well exposed",
        badly.len()
    );
}

/// Exposure per second of the recovered curve (byte 128 ↦ 1) in W m⁻² sr⁻¹: byte 128 is the
/// simulator's normalised exposure x₁₂₈, and x = L·t·SENSITIVITY / ADC_FULL_SCALE_E at ISO 100.
fn curve_unit_radiance() -> f64 {
    ResponseCurve::default().inverse(128.0 / 255.0) * ADC_FULL_SCALE_E / SENSITIVITY
}

#[test]
fn an_eight_bit_bracket_merges_through_its_own_recovered_response() {
    let daemon = daemon();
    highlight_scene(&daemon);
    let record = capture(
        &daemon,
        json!({"camera": "camera", "auto_bracket": true, "hdr": true, "format": "rgb8"}),
    );
    assert_eq!(record["merge"]["units"], "response_relative");
    assert_eq!(record["merge"]["response"]["name"], "response.json");
    let truth = values(&daemon.read_exr(&record, "truth.exr"));
    let unit = curve_unit_radiance();
    let merged: Vec<f64> = values(&daemon.read_exr(&record, "hdr.exr"))
        .iter()
        .map(|v| v * unit)
        .collect();
    let sensor = daemon.sensor();
    let longest = record["bracket"]["exposures_s"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .fold(0.0, f64::max);
    let floor = READ_NOISE_E / sensor.electrons_per_dn(100) / longest * dn_s_radiance(&sensor);
    let error = median_relative_error(&merged, &truth, |i| truth[i] >= 10.0 * floor);
    let peak = truth.iter().copied().fold(0.0, f64::max);
    let merged_peak = merged.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "8-bit bracket {:?}: median relative error {error}; peak {merged_peak} vs {peak}",
        record["bracket"]["exposures_s"]
    );
    assert!(error <= 0.01, "8-bit median relative error {error}");
    assert!(
        (merged_peak / peak - 1.0).abs() <= 0.05,
        "peak {merged_peak} vs truth {peak}"
    );
}

#[test]
fn the_response_recovered_from_an_eight_bit_bracket_is_the_simulators_within_two_percent() {
    let daemon = daemon();
    lamp(&daemon, 1.0);
    let record = capture(
        &daemon,
        json!({"camera": "camera", "auto_bracket": true, "ev_step": 1.0, "hdr": true,
               "format": "rgb8"}),
    );
    let path = daemon.capture_dir(&record).join("response.json");
    let file: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    assert_eq!(file["reference_byte"], 128);
    let curve = ResponseCurve::default();
    let reference = curve.inverse(128.0 / 255.0);
    // Worst relative error of exp g(z) against the simulator's exposure for byte z, and where.
    let worst = |bytes: std::ops::RangeInclusive<usize>| {
        let mut worst = (0.0f64, 0);
        for z in bytes {
            let expected = curve.inverse(z as f64 / 255.0) / reference;
            for c in 0..3 {
                let g = file["log_exposure"][c][z].as_f64().unwrap();
                let error = (g.exp() / expected - 1.0).abs();
                if error > worst.0 {
                    worst = (error, z);
                }
            }
        }
        worst
    };
    // The middle 80 % of the byte range; at its bottom (byte 26 ≈ 38 e⁻) shot noise of ~16 %
    // bends the mean byte away from the noise-free curve, so there the bound is 3.5 %
    // (2.3–3.0 % measured, depending on the bracket).
    let (middle, at) = worst(26..=229);
    let (upper, upper_at) = worst(32..=229);
    eprintln!(
        "worst relative response error: {middle} over bytes 26–229 (at {at}), {upper} over 32–229 (at {upper_at})"
    );
    assert!(middle <= 0.035, "response off by {middle} at byte {at}");
    assert!(upper <= 0.02, "response off by {upper} at byte {upper_at}");
    // The curve as a response, exposure → value: the byte the recovered curve gives the
    // simulator's exposure for byte z, interpolated between bytes, against z itself.
    let mut worst_value = 0.0f64;
    for z in 26..=229usize {
        let target = (curve.inverse(z as f64 / 255.0) / reference).ln();
        for c in 0..3 {
            let g = |b: usize| file["log_exposure"][c][b].as_f64().unwrap();
            let b = (1..255)
                .find(|&b| g(b) >= target)
                .expect("exposure within the curve");
            let value = (b - 1) as f64 + (target - g(b - 1)) / (g(b) - g(b - 1));
            worst_value = worst_value.max((value / z as f64 - 1.0).abs());
        }
    }
    eprintln!("worst relative response value error over bytes 26–229: {worst_value}");
    assert!(worst_value <= 0.02, "response values off by {worst_value}");
}

/// Over every hot pixel's channels: how many, and the worst |merged − truth| in units of the
/// merge's own σ.
fn hot_pixel_deviation(daemon: &TestDaemon, record: &Value) -> (usize, f64) {
    let truth = values(&daemon.read_exr(record, "truth.exr"));
    let merged = values(&daemon.read_exr(record, "hdr.exr"));
    let variance = read_variance(daemon, record);
    let mut worst = 0.0f64;
    let mut checked = 0;
    for hot in daemon.sensor().hot_pixels() {
        for c in 0..3 {
            let i = ((hot.y * WIDTH + hot.x) * 3) as usize + c;
            let sigma = variance[i].sqrt();
            assert!(sigma.is_finite() && sigma > 0.0, "hot value {i}: σ {sigma}");
            worst = worst.max((merged[i] - truth[i]).abs() / sigma);
            checked += 1;
        }
    }
    (checked, worst)
}

/// Kinds of the master darks the merge subtracted, by light frame.
fn merge_dark_kinds(record: &Value) -> Vec<String> {
    record["merge"]["darks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["kind"].as_str().unwrap().to_string())
        .collect()
}

fn dark_frame_count(record: &Value) -> usize {
    record["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["role"] == "dark")
        .count()
}

/// (origin, id) of the library masters a capture lists.
fn library_masters(record: &Value) -> Vec<(String, String)> {
    record["dark_library"]["masters"]
        .as_array()
        .unwrap_or_else(|| panic!("no dark library in {}", record["dark_library"]))
        .iter()
        .map(|m| {
            (
                m["origin"].as_str().unwrap().to_string(),
                m["master"]["id"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn dark_frames_remove_the_hot_pixels_of_long_exposures_to_within_three_sigma() {
    let daemon = daemon();
    lamp(&daemon, 0.0005);
    let record = capture(
        &daemon,
        json!({"camera": "camera", "exposures_s": [7.5, 30.0], "darks": 4, "hdr": true}),
    );
    assert_eq!(merge_dark_kinds(&record), ["exact", "exact"]);
    let (checked, worst) = hot_pixel_deviation(&daemon, &record);
    eprintln!("{checked} hot values, worst deviation {worst} σ");
    assert!(checked >= 30, "only {checked} hot values");
    assert!(worst <= 3.0, "a hot value deviates by {worst} σ");
}

#[test]
fn darks_reused_from_the_library_take_no_frames_and_still_remove_the_hot_pixels() {
    let daemon = daemon();
    lamp(&daemon, 0.0005);
    let body = json!({"camera": "camera", "exposures_s": [7.5, 30.0], "darks": 4, "hdr": true});
    let first = capture(&daemon, body.clone());
    assert_eq!(dark_frame_count(&first), 8);
    let taken = library_masters(&first);
    assert!(
        taken.iter().all(|(origin, _)| origin == "taken"),
        "{taken:?}"
    );
    let second = capture(&daemon, body);
    assert_eq!(
        second["frames"].as_array().unwrap().len(),
        2,
        "only the lights"
    );
    let reused: Vec<(String, String)> = taken
        .iter()
        .map(|(_, id)| ("reused".to_string(), id.clone()))
        .collect();
    assert_eq!(library_masters(&second), reused);
    let subtracted: Vec<&str> = second["merge"]["darks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["master"].as_str().unwrap())
        .collect();
    assert_eq!(subtracted, [taken[0].1.as_str(), taken[1].1.as_str()]);
    assert_eq!(merge_dark_kinds(&second), ["exact", "exact"]);
    let folder = daemon
        .data_dir()
        .join(second["dark_library"]["folder"].as_str().unwrap());
    assert!(folder.join(format!("{}.exr", taken[1].1)).is_file());
    let (checked, worst) = hot_pixel_deviation(&daemon, &second);
    eprintln!("reused darks: {checked} hot values, worst deviation {worst} σ");
    assert!(checked >= 30, "only {checked} hot values");
    assert!(worst <= 3.0, "a hot value deviates by {worst} σ");
}

#[test]
fn another_iso_or_a_warmer_sensor_needs_new_darks() {
    let daemon = daemon();
    let body = |iso: u32| json!({"camera": "camera", "exposures_s": [2.0], "darks": 2, "iso": iso});
    let first = capture(&daemon, body(100));
    assert_eq!(library_masters(&first)[0].0, "taken");
    assert_eq!(dark_frame_count(&capture(&daemon, body(100))), 0);
    let iso = capture(&daemon, body(400));
    assert_eq!(dark_frame_count(&iso), 2);
    assert_eq!(library_masters(&iso)[0].0, "taken");
    // 2 °C warmer is within the 3 °C tolerance; 10 °C warmer is not.
    let mut rig = small_rig(WIDTH, HEIGHT);
    let warmer = |rig: &mut toml::Table, t: f64| {
        rig["devices"]["camera"]
            .as_table_mut()
            .unwrap()
            .insert("temperature_c".into(), t.into());
    };
    warmer(&mut rig, 27.0);
    let daemon = daemon.restart(rig.clone());
    let near = capture(&daemon, body(100));
    assert_eq!(dark_frame_count(&near), 0);
    assert_eq!(
        library_masters(&near),
        [("reused".to_string(), library_masters(&first)[0].1.clone())]
    );
    warmer(&mut rig, 35.0);
    let daemon = daemon.restart(rig);
    let warm = capture(&daemon, body(100));
    assert_eq!(dark_frame_count(&warm), 2);
    let library = &warm["dark_library"];
    assert_eq!(library["masters"][0]["origin"], "taken");
    assert_eq!(library["masters"][0]["master"]["temperature_c"], 35.0);
    let notes: Vec<&str> = library["notes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert!(
        notes
            .iter()
            .any(|n| n.contains("within 3 °C of the frames' 35 °C")),
        "{notes:?}"
    );
}

#[test]
fn a_stale_exposure_in_a_bracket_is_detected_and_retaken() {
    let daemon = daemon();
    lamp(&daemon, 1.0);
    daemon.post_ok(
        "/api/v1/devices/camera/faults",
        json!({"fault": "stale_exposure", "count": 1}),
    );
    let asked = [0.002, 0.008, 0.032];
    let record = capture(
        &daemon,
        json!({"camera": "camera", "exposures_s": asked, "hdr": true}),
    );
    let frames = record["frames"].as_array().unwrap();
    let retakes: Vec<u64> = frames
        .iter()
        .map(|f| f["retakes"].as_u64().unwrap_or(0))
        .collect();
    assert_eq!(retakes, [1, 0, 0], "the first frame kept the old exposure");
    for (frame, t) in frames.iter().zip(asked) {
        assert_eq!(frame["settings"]["exposure_s"].as_f64().unwrap(), t);
    }
    assert!(record["hdr"].is_object());
}
