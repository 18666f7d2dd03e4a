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
