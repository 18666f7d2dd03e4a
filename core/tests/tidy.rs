//! ARCHITECTURE.md stays a map of core: every module of `core/src` is named there.

use std::path::Path;

#[test]
fn architecture_names_every_core_module() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let map = std::fs::read_to_string(root.join("../ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(root.join("src")).expect("core/src") {
        let path = entry.expect("entry").path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let module = name.trim_end_matches(".rs");
        if module != "lib"
            && !map.contains(&format!("`{module}`"))
            && !map.contains(&format!("`{name}`"))
        {
            missing.push(name);
        }
    }
    missing.sort();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md does not name core modules {missing:?}"
    );
}

/// `.ci/run` reruns with `--all-features` only the daemon tests that open feature-built drivers;
/// that is sound while no daemon or simulator source switches on a cargo feature.
#[test]
fn daemon_and_simulator_sources_switch_on_no_feature() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut switched = Vec::new();
    for dir in ["daemon/src", "simulator/src"] {
        let mut stack = vec![root.join(dir)];
        while let Some(path) = stack.pop() {
            if path.is_dir() {
                for entry in std::fs::read_dir(&path).expect("source folder") {
                    stack.push(entry.expect("entry").path());
                }
            } else if path.extension().is_some_and(|ext| ext == "rs") {
                let text = std::fs::read_to_string(&path).expect("source file");
                if text.contains("feature =") || text.contains("feature=") {
                    switched.push(path.display().to_string());
                }
            }
        }
    }
    assert!(
        switched.is_empty(),
        "these sources switch on a cargo feature; run all their tests in .ci/run's \
         --all-features pass: {switched:?}"
    );
}
