//! Every rig file in `examples/` parses into a rig configuration whose devices' options their
//! drivers accept; a driver this build lacks must say which cargo feature builds it in.

use std::path::PathBuf;

use lumitexel_daemon::{Rig, config};
use lumitexel_drivers::Registry;
use lumitexel_drivers::registry::FEATURE_DRIVERS;

fn examples() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_example_is_a_valid_rig_for_the_drivers_built_in() {
    let files = examples();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for expected in ["all-manual.toml", "dslr-grbl-manual-lamp.toml"] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} in {names:?}"
        );
    }
    let built = Registry::with_builtin_drivers();
    let built = built.driver_names();
    for file in &files {
        let rig = config::load(Some(file)).unwrap_or_else(|e| panic!("{e}"));
        let errors =
            Rig::check_configured(&rig).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        for error in &errors {
            let driver = &rig
                .devices
                .iter()
                .find(|d| d.spec.id == error.device)
                .expect("the error names a configured device")
                .spec
                .driver;
            let feature = FEATURE_DRIVERS
                .iter()
                .find(|(name, _)| name == driver && !built.contains(name))
                .map(|(_, feature)| feature)
                .unwrap_or_else(|| panic!("{}: {error}", file.display()));
            assert!(
                error
                    .message
                    .contains(&format!("built without feature `{feature}`")),
                "{}: {error}",
                file.display()
            );
        }
    }
}

#[test]
fn a_bad_option_in_a_rig_file_is_named() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/dslr-grbl-manual-lamp.toml"),
    )
    .unwrap();
    let text = text.replace("rotary = true", "rotary = true\nrotory = 1");
    let rig = config::parse(&text, "edited example").unwrap();
    let errors = Rig::check_configured(&rig).unwrap();
    let turntable = errors
        .iter()
        .find(|e| e.device == "turntable")
        .expect("the grbl axis is refused");
    assert!(
        turntable.message.contains("unknown option `rotory`"),
        "{turntable}"
    );
}
