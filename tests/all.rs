//! The integration tests, one module a file, built as one test binary (`autotests = false` in
//! Cargo.toml): `cargo test --test all` runs them all, `cargo test --test all hill::` one file.

mod common;

mod base;
mod cli;
mod crank_angle;
mod crank_angle_hb;
mod families;
mod fold_curve;
mod friction;
mod hb;
mod hb_switch;
mod hill;
mod identify;
mod model_properties;
mod network;
mod optimise;
mod rig;
mod robustness;
mod shooting;
mod study_fuzz;
mod subharmonic;
mod sweep;
mod switch;
mod system_design;

/// A file in tests/ that no `mod` line above declares is compiled into no binary and never
/// runs (`autotests = false`): every test file and folder with a `mod.rs` must be declared.
#[test]
fn every_test_file_in_the_folder_is_declared_a_module_here() {
    use std::collections::BTreeSet;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests");
    let declared: BTreeSet<String> = include_str!("all.rs")
        .lines()
        .filter_map(|line| line.strip_prefix("mod "))
        .map(|name| name.trim_end_matches(';').to_owned())
        .collect();
    let mut files = BTreeSet::new();
    for entry in std::fs::read_dir(&dir).expect("tests/ is readable") {
        let path = entry.expect("an entry of tests/").path();
        let name = path.file_stem().and_then(|s| s.to_str()).map(str::to_owned);
        let module = if path.is_dir() {
            path.join("mod.rs").is_file()
        } else {
            path.extension().is_some_and(|e| e == "rs")
        };
        if let (true, Some(name)) = (module, name) {
            if name != "all" {
                files.insert(name);
            }
        }
    }
    assert_eq!(
        files, declared,
        "tests/*.rs against the mod lines of tests/all.rs"
    );
}
