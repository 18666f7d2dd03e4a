//! `lumitexel acquire` end to end on a small simulated rig: a session plans, moves, captures,
//! registers and reconstructs, and its report holds what the simulator's truth says; killed
//! with SIGKILL anywhere, it resumes from its folder and takes every view exactly once; a
//! manual one, answered by the simulated person, registers every view, finds the lamp from the
//! mirror spheres and models the object about as well as the automated one.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{flash_rig, small_rig};
use serde_json::Value;

const VIEWS: usize = 4;

fn acquire(rig: &str, out: &Path, seed: u64) -> Command {
    acquire_judged_on(rig, out, seed, 1)
}

/// `acquire` with `heldout` views to judge the model on.
fn acquire_judged_on(rig: &str, out: &Path, seed: u64, heldout: u32) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_lumitexel"));
    command.args(["acquire", "--config", rig, "--object", "figurine"]);
    command.args(["--views", &VIEWS.to_string(), "--seed", &seed.to_string()]);
    command.args([
        "--planning-atlas",
        "32",
        "--model-atlas",
        "64",
        "--heldout",
        &heldout.to_string(),
    ]);
    command.arg("--out").arg(out);
    command
}

fn resume(out: &Path) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_lumitexel"));
    command.arg("acquire").arg("--resume").arg(out);
    command
}

fn finished(output: Output) {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

fn report(out: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

/// The journal's entries (complete lines only).
fn journal(out: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(out.join("journal.jsonl")).unwrap_or_default();
    text.lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// Every view journalled once, it and its silhouette each in a folder of their own holding a
/// complete capture whose frames are each stored once; no other folder under views/ or
/// silhouettes/.
fn check_views_once(out: &Path) {
    let captured: Vec<Value> = journal(out)
        .into_iter()
        .filter(|e| e["step"] == "captured")
        .collect();
    let numbers: Vec<u64> = captured
        .iter()
        .map(|e| e["view"].as_u64().unwrap())
        .collect();
    assert_eq!(
        numbers,
        (0..VIEWS as u64).collect::<Vec<_>>(),
        "{captured:?}"
    );
    let folders: BTreeSet<String> = captured
        .iter()
        .map(|e| e["folder"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(folders.len(), VIEWS);
    let silhouettes: BTreeSet<String> = captured
        .iter()
        .map(|e| e["silhouette"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(silhouettes.len(), VIEWS);
    let on_disk = |parent: &str| -> BTreeSet<String> {
        std::fs::read_dir(out.join(parent))
            .unwrap()
            .map(|e| format!("{parent}/{}", e.unwrap().file_name().to_string_lossy()))
            .collect()
    };
    assert_eq!(
        on_disk("views"),
        folders,
        "views/ holds the journalled views"
    );
    assert_eq!(on_disk("silhouettes"), silhouettes);
    for folder in folders.iter().chain(&silhouettes) {
        let dir = out.join(folder);
        let record: Value =
            serde_json::from_slice(&std::fs::read(dir.join("capture.json")).unwrap()).unwrap();
        let frames = record["frames"].as_array().unwrap();
        let names: BTreeSet<&str> = frames
            .iter()
            .map(|f| f["image"]["name"].as_str().unwrap())
            .collect();
        assert_eq!(names.len(), frames.len(), "{folder}: a frame stored twice");
        for entry in std::fs::read_dir(&dir).unwrap() {
            let name = entry.unwrap().file_name().to_string_lossy().into_owned();
            assert!(
                !name.starts_with(".part-") && name != "incomplete.json",
                "{folder}/{name} left over"
            );
        }
    }
}

/// The session measures the object: every view registered, coverage growing view by view,
/// the diffuse albedo near the truth, the model and its glTF export written; and `lumitexel
/// reconstruct` reads the session folder again.
#[test]
fn a_session_on_the_simulated_rig_measures_and_models_the_object() {
    let dir = tempfile::tempdir().unwrap();
    let rig = small_rig(dir.path(), 320, 240);
    let out = dir.path().join("session");
    finished(acquire(&rig, &out, 3).output().unwrap());
    let report = report(&out);
    assert_eq!(report["object"], "figurine");
    assert_eq!(report["planner"], "uncertainty");
    assert_eq!(report["views_captured"], VIEWS);
    assert_eq!(report["views_registered"], VIEWS, "{report:#}");
    assert_eq!(report["stop"], "budget_spent");
    let imaged: Vec<f64> = report["coverage"]["imaged_fraction"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(imaged.len(), VIEWS);
    assert!(imaged.windows(2).all(|w| w[1] >= w[0]), "{imaged:?}");
    assert!(imaged[VIEWS - 1] > 1.5 * imaged[0], "{imaged:?}");
    let kd = report["truth"]["kd_rel_error_median"].as_f64().unwrap();
    assert!(kd < 0.15, "diffuse albedo {kd} off the truth");
    for stage in ["capture", "registration", "planning", "resampling", "total"] {
        assert!(
            report["timings_s"][stage].as_f64().unwrap() > 0.0,
            "{stage}: {}",
            report["timings_s"]
        );
    }
    assert!(
        report["heldout"]["relative_rms"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    assert!(out.join("model/model.gltf").is_file());
    assert!(out.join("model/model.json").is_file());
    check_views_once(&out);

    let again = dir.path().join("again");
    let output = Command::new(env!("CARGO_BIN_EXE_lumitexel"))
        .arg("reconstruct")
        .arg(&out)
        .args(["--atlas", "64", "--out"])
        .arg(&again)
        .output()
        .unwrap();
    finished(output);
    let again: Value =
        serde_json::from_slice(&std::fs::read(again.join("report.json")).unwrap()).unwrap();
    assert_eq!(again["views"], VIEWS);

    // A folder that holds a session is not taken for a new one.
    let output = acquire(&rig, &out, 3).output().unwrap();
    assert!(!output.status.success());
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("--resume"),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// SIGKILL at ten random points of a session (in captures, between steps, in the
/// reconstruction), resumed after each: the session completes with every view taken exactly
/// once and a model as good as an uninterrupted run's.
#[test]
fn a_session_killed_anywhere_resumes_and_takes_every_view_once() {
    use rand::{RngExt, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let rig = small_rig(dir.path(), 320, 240);
    let whole = dir.path().join("whole");
    let started = Instant::now();
    finished(acquire(&rig, &whole, 5).output().unwrap());
    let uninterrupted = started.elapsed();
    let out = dir.path().join("session");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let mut child = acquire(&rig, &out, 5)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // A kill before the folder exists would leave nothing to resume.
    while !out.join("journal.jsonl").exists() {
        assert!(child.try_wait().unwrap().is_none(), "acquire ended early");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut kills = 0;
    while kills < 10 {
        // Up to 30 % of an uninterrupted run after each start: some kills fall before the
        // first view is taken again, some in captures, some between steps.
        let delay = uninterrupted.mul_f64(rng.random_range(0.03..0.3));
        let deadline = Instant::now() + delay;
        while Instant::now() < deadline && child.try_wait().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(10));
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
        child = resume(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
    }
    let status = child.wait().unwrap();
    if !status.success() {
        finished(resume(&out).output().unwrap());
    }
    assert!(
        kills >= 5,
        "only {kills} kills landed before the session ended"
    );
    check_views_once(&out);
    let (report, whole) = (report(&out), report(&whole));
    assert_eq!(report["views_registered"], VIEWS);
    let kd = |r: &Value| r["truth"]["kd_rel_error_median"].as_f64().unwrap();
    assert!(
        (kd(&report) - kd(&whole)).abs() < 0.05,
        "albedo error {} resumed against {} uninterrupted",
        kd(&report),
        kd(&whole)
    );
    let heldout = |r: &Value| r["heldout"]["relative_rms"].as_f64().unwrap();
    assert!(
        (heldout(&report) - heldout(&whole)).abs() < 0.25 * heldout(&whole),
        "held-out error {} resumed against {} uninterrupted",
        heldout(&report),
        heldout(&whole)
    );
}

/// `acquire --manual` on a rig with a ring flash and the mirror-sphere bar: the simulated person
/// places camera and lamp off by up to ±5° per joint and ±10 % of the distance; every view
/// registers, light calibration finds each lamp, and the model's held-out error stays within
/// 1.5× an automated session's on the same rig and seed.
#[test]
fn a_manual_session_answered_by_the_simulated_person_registers_and_finds_every_lamp() {
    let dir = tempfile::tempdir().unwrap();
    let rig = flash_rig(dir.path(), 640, 480);
    let (manual, automated) = (dir.path().join("manual"), dir.path().join("automated"));
    finished(acquire(&rig, &automated, 3).output().unwrap());
    finished(acquire(&rig, &manual, 3).arg("--manual").output().unwrap());
    let (report, baseline) = (report(&manual), report(&automated));
    assert_eq!(report["views_registered"], VIEWS, "{report:#}");
    let captured: Vec<Value> = journal(&manual)
        .into_iter()
        .filter(|e| e["step"] == "captured")
        .collect();
    assert_eq!(captured.len(), VIEWS);
    let mut middles = Vec::new();
    for view in &captured {
        let fix = &view["light_fix"];
        assert!(fix["confidence"].as_f64().unwrap() > 0.5, "{view}");
        // The simulator's bar in the rig's frame, whatever the person turned the table to:
        // six spheres 2.2 cm apart along y (first and last in the image's order).
        let end = |k: usize| -> Vec<f64> {
            (0..3)
                .map(|i| view["bar_m"][k][i].as_f64().unwrap())
                .collect()
        };
        let (first, last) = (end(0), end(1));
        let along: Vec<f64> = (0..3).map(|i| last[i] - first[i]).collect();
        let length = along.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((length - 0.11).abs() < 0.003, "bar {length} m long: {view}");
        assert!(
            along[1].abs() / length > 2f64.to_radians().cos(),
            "bar along {along:?}: {view}"
        );
        middles.push(
            (0..3)
                .map(|i| (first[i] + last[i]) / 2.0)
                .collect::<Vec<f64>>(),
        );
    }
    // The bar stands still in the rig: every view finds it in one place (the table's turn read
    // off the registration, not where the person was asked to turn it), beside the object at x 0.
    for middle in &middles {
        let apart = (0..3)
            .map(|i| (middle[i] - middles[0][i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(apart < 0.003, "bar found {apart} m apart: {middles:?}");
        assert!(middle[0].abs() < 0.01, "{middles:?}");
    }
    let truth = &report["truth"];
    let light = truth["light_position_error_rel_p95"].as_f64().unwrap();
    let rotation = truth["rotation_error_deg_p95"].as_f64().unwrap();
    // The person's own errors: up to 5° per joint and 10 % of the distance.
    assert!(
        light < 0.05,
        "light calibration {light} of the distance off: {truth}"
    );
    assert!(rotation < 1.0, "registration {rotation}° off: {truth}");
    assert_unit_normal(&light_z_scores(&manual), "the lamp from the mirror spheres");
    let heldout = |r: &Value| r["heldout"]["relative_rms"].as_f64().unwrap();
    assert!(
        heldout(&report) <= 1.5 * heldout(&baseline),
        "held-out error {} manual against {} automated",
        heldout(&report),
        heldout(&baseline)
    );
}

/// A mixed rig: a person turns the turntable (a `manual` axis; the simulated person turns it
/// up to ±5° off) while the rig moves camera and lamp. One prompt per turn with its previews
/// answers the axis too (the axis's own prompt would time out in 20 s and pause the session);
/// registration finds the real turn, the lamp is turned with it, and the model stays within
/// 1.5× an automated session's held-out error.
#[test]
fn a_mixed_rig_asks_for_its_manual_turntable_and_plans_on_from_the_registered_turn() {
    let dir = tempfile::tempdir().unwrap();
    let rig = small_rig(dir.path(), 640, 480);
    let automated = dir.path().join("automated");
    // Three held-out views: one alone judges a 4-view model too noisily to compare two runs.
    finished(acquire_judged_on(&rig, &automated, 5, 3).output().unwrap());
    let text = std::fs::read_to_string(&rig).unwrap();
    let start = text.find("[devices.turntable]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    let manual_turntable = "[devices.turntable]\nkind = \"axis\"\ndriver = \"manual\"\nmin_deg = -360.0\nmax_deg = 360.0\nlabel = \"the turntable\"\nprompt_timeout_s = 20\n";
    let mixed_rig = dir.path().join("mixed.toml");
    std::fs::write(
        &mixed_rig,
        format!("{}{manual_turntable}{}", &text[..start], &text[end..]),
    )
    .unwrap();
    let mixed = dir.path().join("mixed");
    finished(
        acquire_judged_on(mixed_rig.to_str().unwrap(), &mixed, 5, 3)
            .output()
            .unwrap(),
    );
    let (report, baseline) = (report(&mixed), report(&automated));
    assert_eq!(report["views_registered"], VIEWS, "{report:#}");
    assert!(mixed.join("plan/prompt_camera.png").is_file());
    let turns: BTreeSet<String> = journal(&mixed)
        .iter()
        .filter(|e| e["step"] == "planned")
        .filter_map(|e| Some(format!("{:.6}", e["positions"]["turntable"].as_f64()?)))
        .collect();
    assert!(
        turns.len() > 1,
        "the turntable was asked to turn: {turns:?}"
    );
    let truth = &report["truth"];
    let light = truth["light_position_error_rel_p95"].as_f64().unwrap();
    // Uncorrected, a 5° turn error puts the lamp up to ~8 % of its distance off.
    assert!(light < 0.02, "lamp {light} of its distance off: {truth}");
    let rotation = truth["rotation_error_deg_p95"].as_f64().unwrap();
    assert!(rotation < 1.0, "registration {rotation}° off: {truth}");
    assert_unit_normal(
        &light_z_scores(&mixed),
        "the lamp turned with the registered turn",
    );
    assert_unit_normal(
        &light_z_scores(&automated),
        "the lamp where the axes put it",
    );
    let heldout = |r: &Value| r["heldout"]["relative_rms"].as_f64().unwrap();
    assert!(
        heldout(&report) <= 1.5 * heldout(&baseline),
        "held-out error {} mixed against {} automated",
        heldout(&report),
        heldout(&baseline)
    );
}

/// Each view's lamp error along x, y, z over its journalled σ (`light_sigma_m`), against the
/// simulator's truth.
fn light_z_scores(out: &Path) -> Vec<f64> {
    let mut z = Vec::new();
    for view in journal(out).iter().filter(|e| e["step"] == "captured") {
        let at = |v: &Value, k: usize| v[k].as_f64().unwrap();
        let (found, truth) = (
            &view["light_position_m"],
            &view["truth"]["light_position_m"],
        );
        let sigma = &view["light_sigma_m"];
        z.extend((0..3).map(|k| (at(found, k) - at(truth, k)) / at(sigma, k)));
    }
    z
}

/// Errors over σ behave like a unit normal: their RMS near 1 (a few views' worth), none wild.
fn assert_unit_normal(z: &[f64], what: &str) {
    assert!(!z.is_empty(), "{what}: no views");
    let rms = (z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64).sqrt();
    let worst = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        (0.35..2.0).contains(&rms) && worst < 4.5,
        "{what}: error/σ RMS {rms:.2}, worst {worst:.2}: {z:.2?}"
    );
}

/// A write that fails in the middle of a session (here the views folder replaced by a file, as
/// a full or failing disk refuses writes) pauses it with a message naming the folder and what
/// to do; once the folder is back, `--resume` completes it with every view taken once.
#[test]
fn a_write_error_pauses_the_session_and_resume_completes_it() {
    let dir = tempfile::tempdir().unwrap();
    let rig = small_rig(dir.path(), 320, 240);
    let out = dir.path().join("session");
    let mut child = acquire(&rig, &out, 6)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    while !journal(&out).iter().any(|e| e["step"] == "captured") {
        assert!(child.try_wait().unwrap().is_none(), "acquire ended early");
        assert!(Instant::now() < deadline, "no view captured");
        std::thread::sleep(Duration::from_millis(20));
    }
    let (views, moved) = (out.join("views"), dir.path().join("views-moved"));
    std::fs::rename(&views, &moved).unwrap();
    std::fs::write(&views, b"not a folder").unwrap();
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(stderr.contains("the session paused"), "{stderr}");
    assert!(
        stderr.contains("free space or fix the folder's permissions"),
        "{stderr}"
    );
    assert!(
        stderr.contains("views"),
        "the message names the folder: {stderr}"
    );
    std::fs::remove_file(&views).unwrap();
    std::fs::rename(&moved, &views).unwrap();
    finished(resume(&out).output().unwrap());
    check_views_once(&out);
    assert_eq!(report(&out)["views_captured"], VIEWS);
}
