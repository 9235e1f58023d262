//! The `crank` binary on good and bad input: clear messages naming the field, no panics, no
//! partial files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn crank(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_crank"))
        .args(args)
        .output()
        .expect("the crank binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crank-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn assert_fails_naming(out: &Output, words: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for w in words {
        assert!(err.contains(w), "stderr does not name `{w}`: {err}");
    }
}

fn loops_spec(device: &str, extra: &str) -> String {
    format!(
        "samples_per_cycle = 64\n{extra}\n[devices.d]\n{device}\n\n[[figures]]\nkind = \"test\"\nname = \"t\"\ndevice = \"d\"\namplitude = 0.005\nfrequency = 2.0\n"
    )
}

const GOOD_DEVICE: &str =
    "geometry = { r = 0.015, l = 0.1, x_b0 = 0.1 }\nflywheel_mass = 1.0\nflywheel_radius = 0.13";

fn run_loops(dir: &Path, spec: &str) -> Output {
    let path = dir.join("spec.toml");
    std::fs::write(&path, spec).unwrap();
    let out = dir.join("out");
    crank(&[
        "loops",
        "--spec",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn loops_runs_on_a_good_spec() {
    let dir = scratch("good");
    let out = run_loops(&dir, &loops_spec(GOOD_DEVICE, ""));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.join("out/t.png").exists() && dir.join("out/t.svg").exists());
    assert!(dir.join("out/data/t_record.csv").exists());
}

#[test]
fn loops_rejects_bad_specs_naming_the_field() {
    let dir = scratch("bad");
    let cases: Vec<(String, Vec<&str>)> = vec![
        (loops_spec(GOOD_DEVICE, "sampels = 3"), vec!["sampels"]),
        (
            loops_spec(&GOOD_DEVICE.replace("l = 0.1", "l = 0.01"), ""),
            vec!["`l`", "> r"],
        ),
        (
            loops_spec(&GOOD_DEVICE.replace("x_b0 = 0.1", "x_b0 = 0.2"), ""),
            vec!["x_b0", "(0.085, 0.115)"],
        ),
        (
            loops_spec(
                &GOOD_DEVICE.replace("flywheel_mass = 1.0", "flywheel_mass = -1.0"),
                "",
            ),
            vec!["flywheel_mass"],
        ),
        (
            loops_spec(
                &GOOD_DEVICE.replace("flywheel_mass = 1.0", "flywheel_mass = nan"),
                "",
            ),
            vec!["flywheel_mass"],
        ),
        (
            loops_spec(
                &GOOD_DEVICE.replace("flywheel_mass = 1.0", "flywheel_mass = \"heavy\""),
                "",
            ),
            vec!["flywheel_mass"],
        ),
        (
            loops_spec(GOOD_DEVICE, "").replace("amplitude = 0.005", "amplitude = 0.02"),
            vec!["amplitude"],
        ),
    ];
    for (spec, words) in cases {
        let out = run_loops(&dir, &spec);
        assert_fails_naming(&out, &words);
        let written: Vec<_> = std::fs::read_dir(dir.join("out"))
            .map(|d| d.flatten().map(|e| e.file_name()).collect())
            .unwrap_or_default();
        assert!(
            written.is_empty(),
            "partial output left behind: {written:?}"
        );
    }
}

#[test]
fn table2_prints_json_beside_the_paper() {
    let out = crank(&["table2", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = &v["readings"][0]["rows"];
    assert_eq!(rows.as_array().unwrap().len(), 3);
    assert_eq!(rows[1]["paper_inertance_kg"], 356.9);
    assert!(rows[1]["inertance_kg"].as_f64().unwrap() > 0.0);
}
