//! Hostile but realistic input (issue #11), one test per class: nothing wrong with exit 0,
//! shards that merge, no file outside `--out`, output sets whole or not at all, no panics on a
//! closed or full stdout, validation before any work, and messages a person can act on.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use crank_inerter::identify::{identify, points_per_cycle, IdentifyOptions, TestData};
use crank_inerter::model::device::simulate_test;
use crank_inerter::model::{CrankDevice, CrankGeometry, FrictionLaw, HarmonicMotion};

fn crank(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_crank"))
        .args(args)
        .output()
        .expect("the crank binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crank-robust-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Fails with exit 1 (not a panic), the message naming every word, no part said twice.
fn fails_naming(o: &Output, words: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "expected exit 1: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for w in words {
        assert!(err.contains(w), "stderr does not name `{w}`: {err}");
    }
    let parts: Vec<&str> = err.trim().split(": ").filter(|p| p.len() > 12).collect();
    for (i, p) in parts.iter().enumerate() {
        assert!(!parts[..i].contains(p), "`{p}` said twice: {err}");
    }
    for debug in ["Some(", "None", "{ omega", "untagged enum"] {
        assert!(!err.contains(debug), "Debug text `{debug}` in: {err}");
    }
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", stderr(o));
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// A device test of the paper's 1.787 kg flywheel: `cycles` cycles of a 12 mm, 2 Hz motion at
/// `per_cycle` samples per cycle, force noise of 2 N.
fn device_test(cycles: usize, per_cycle: usize) -> (TestData, IdentifyOptions, [f64; 3]) {
    let truth = [0.0995, 2.1e-3, 6.0];
    let g = CrankGeometry::new(0.015, 0.1, truth[0]).unwrap();
    let dev = CrankDevice::new(g, 1.787, 0.13, truth[1], truth[2]).unwrap();
    let motion = HarmonicMotion::new(0.012, 2.0, &dev).unwrap();
    let rec = simulate_test(&dev, &motion, cycles, per_cycle, FrictionLaw::Coulomb);
    let mut seed = 11u64;
    let mut normal = || {
        let mut u = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let data = TestData {
        t: rec.t.clone(),
        x: rec.x.clone(),
        f: rec.force.iter().map(|p| p.total + 2.0 * normal()).collect(),
        a: None,
    };
    let opts = IdentifyOptions {
        r: 0.015,
        l: 0.1,
        flywheel_mass: 1.787,
        flywheel_radius: 0.13,
        x_b0_guess: None,
        half_window: None,
    };
    (data, opts, truth)
}

fn write_csv(path: &Path, d: &TestData) {
    let mut s = String::from("t,x,f\n");
    for i in 0..d.t.len() {
        s += &format!("{},{},{}\n", d.t[i], d.x[i], d.f[i]);
    }
    std::fs::write(path, s).unwrap();
}

fn identify_cli(path: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "identify",
        path.to_str().unwrap(),
        "--r",
        "0.015",
        "--l",
        "0.1",
        "--flywheel-mass",
        "1.787",
        "--flywheel-radius",
        "0.13",
        "--json",
    ];
    args.extend_from_slice(extra);
    crank(&args)
}

// ---- Wrong results with exit 0 ------------------------------------------------------------

#[test]
fn identification_of_a_long_record_chooses_its_window_from_the_cycle() {
    // 40 cycles at 5000 samples per cycle (10 kHz of a 2 Hz test): 200 000 rows. A window of a
    // fixed share of the record (the old default) spans most of a cycle and bends I_m0 by 40 %.
    let (data, opts, truth) = device_test(40, 5000);
    assert!((points_per_cycle(&data.x).unwrap() - 5000.0).abs() < 1.0);
    let fit = identify(&data, &opts).unwrap();
    assert_eq!(fit.half_window, 313);
    for (est, se, t) in [
        (fit.x_b0, fit.x_b0_se, truth[0]),
        (fit.crankshaft_inertia, fit.crankshaft_inertia_se, truth[1]),
        (fit.friction, fit.friction_se, truth[2]),
    ] {
        assert!((est - t).abs() < 4.0 * se, "{est} vs {t} (se {se})");
    }
}

#[test]
fn identification_refuses_windows_and_fits_that_cannot_work() {
    let dir = scratch("identify");
    let (data, ..) = device_test(4, 400);
    let path = dir.join("test.csv");
    write_csv(&path, &data);
    ok(&identify_cli(&path, &[]));
    fails_naming(
        &identify_cli(&path, &["--half-window", "2"]),
        &["half_window", "quintic"],
    );
    fails_naming(
        &identify_cli(&path, &["--half-window", "5000"]),
        &["half_window", "[3, "],
    );
    // A cycle's worth of samples is the most a window may span; half a cycle here.
    fails_naming(
        &identify_cli(&path, &["--half-window", "150"]),
        &["half_window", "half a cycle"],
    );
    // Twenty rows of one cycle: no window can be chosen from the signal.
    let (short, ..) = device_test(1, 19);
    let p20 = dir.join("short.csv");
    write_csv(&p20, &short);
    fails_naming(&identify_cli(&p20, &[]), &["half_window"]);
    // With a window given, the fit is refused if it gives an unphysical device.
    let o = identify_cli(&p20, &["--half-window", "3"]);
    if !o.status.success() {
        fails_naming(&o, &["no device can have"]);
    } else {
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(v["crankshaft_inertia"].as_f64().unwrap() > 0.0);
        assert!(v["friction"].as_f64().unwrap() >= 0.0);
    }
    // Two columns of one name.
    let dup = dir.join("dup.csv");
    std::fs::write(&dup, "t,x,f,x\n".to_owned() + &"0,0,0,0\n".repeat(30)).unwrap();
    fails_naming(&identify_cli(&dup, &[]), &["two columns are named `x`"]);
}

#[test]
fn a_sweep_at_very_low_frequency_settles_instead_of_blowing_up() {
    // RK4 with 200 steps per period is unstable below Omega ~ 0.0045; the sweep chooses enough.
    let o = crank(&[
        "sweep",
        "--omega-min",
        "0.005",
        "--omega-max",
        "0.006",
        "--omega-step",
        "0.001",
        "--json",
    ]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["end"]["reason"], "range");
    for p in v["points"].as_array().unwrap() {
        // Quasi-static: |y| = F_e / (1 + ...) ~ 0.05.
        assert!((p["y_max"].as_f64().unwrap() - 0.05).abs() < 1e-3, "{p}");
    }
    // Asking for the unstable step says so, with the steps needed.
    let o = crank(&[
        "sweep",
        "--omega-min",
        "0.005",
        "--omega-max",
        "0.006",
        "--omega-step",
        "0.001",
        "--steps-per-period",
        "200",
    ]);
    fails_naming(&o, &["steps_per_period", "2514", "stable"]);
}

#[test]
fn a_frequency_response_at_very_low_frequency_is_quasi_static() {
    let o = crank(&[
        "frc",
        "--omega-min",
        "0.001",
        "--omega-max",
        "0.01",
        "--json",
    ]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let b = &v["branches"][0];
    assert_eq!(b["end_reason"], "range");
    // Far below resonance F_T ~ F: TR = 1 to within Omega^2 (1 + mu_in A).
    let tr = b["peak"]["tr"].as_f64().unwrap();
    assert!((tr - 1.0).abs() < 2e-4, "{tr}");
    let o = crank(&["frc", "--omega-min", "0.0005", "--omega-max", "0.01"]);
    fails_naming(&o, &["omega_min", "[1e-3, 1e3)"]);
}

#[test]
fn inputs_that_cannot_give_a_meaningful_answer_are_refused() {
    fails_naming(
        &crank(&["frc", "--mu-in", "1e15"]),
        &["mu_in", "1e15", "[0, 1e6]"],
    );
    // A damping ratio so large that every time step would have to be that much finer (it
    // panicked in the monodromy's step count, and hung the sweeps, before it was bounded).
    for xi in ["1e300", "1e6"] {
        for cmd in ["frc", "sweep"] {
            fails_naming(&crank(&[cmd, "--xi", xi]), &["xi", "[0, 100]"]);
        }
    }
    // Allowed damping at a frequency so low that fixed-step RK4 would need over a million
    // steps per period: refused before any integration, saying what to change.
    fails_naming(
        &crank(&[
            "sweep",
            "--xi",
            "100",
            "--omega-min",
            "0.001",
            "--omega-max",
            "0.002",
            "--omega-step",
            "0.001",
        ]),
        &["1048576", "adaptive integrator", "omega_min"],
    );
    let dir = scratch("meaningless");
    let bif = std::fs::read_to_string("studies/bifurcation_map.toml")
        .unwrap()
        .replace("stroke_level = 0.9", "stroke_level = 1.5");
    let path = dir.join("bif.toml");
    std::fs::write(&path, bif).unwrap();
    fails_naming(
        &crank(&[
            "study",
            path.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]),
        &["stroke_level", "1.5"],
    );
    // A design-space map whose fixed design is impossible (r > l).
    std::fs::copy("studies/design.toml", dir.join("design.toml")).unwrap();
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "kind = \"design_space\"\nproblem = \"design.toml\"\n\
         fixed = { r = 0.05, l = 0.03, R = 0.1, m0 = 1.0, x_b0 = 0.03 }\n\
         x = { variable = \"r\", range = [0.01, 0.02], cells = 2 }\n\
         y = { variable = \"m0\", range = [1.0, 2.0], cells = 2 }\n",
    )
    .unwrap();
    let out = dir.join("out");
    fails_naming(
        &crank(&[
            "study",
            space.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        &["`fixed`", "> r"],
    );
    assert!(files(&out).is_empty());
}

/// A design-space map takes its fixed design from any design summary that has the optimum and
/// its peak TR, whatever else the summary holds (a field added later must not break it), and
/// refuses, before any work, one without them (naming the file), one whose optimum counted
/// other motions than the problem does (its TR would be set against cells counted otherwise),
/// one whose peak TR or design is impossible, and one whose study found no feasible design
/// (its design is the least-violating one), each naming `fixed_from`.
#[test]
fn a_design_space_takes_its_fixed_design_from_any_design_summary() {
    let dir = scratch("fixed-from");
    std::fs::copy("studies/design.toml", dir.join("design.toml")).unwrap();
    let design = "{\"r\": 0.0245, \"l\": 0.0876, \"R\": 0.104, \"m0\": 1.357, \"x_b0\": 0.0788}";
    let fixture = |name: &str, json: String| {
        let path = dir.join(name);
        std::fs::write(&path, json).unwrap();
        path
    };
    let summary = fixture(
        "summary.json",
        format!("{{\"design\": {design}, \"peak_tr\": 2.5, \"a_later_field\": [1, 2]}}"),
    );
    let partial = fixture("partial.json", format!("{{\"design\": {design}}}"));
    // An optimum that counted other motions than the problem's cells would count.
    let swinging = fixture(
        "swinging.json",
        format!("{{\"design\": {design}, \"peak_tr\": 2.5, \"motions\": \"swinging\"}}"),
    );
    let negative = fixture(
        "negative.json",
        format!("{{\"design\": {design}, \"peak_tr\": -1.0}}"),
    );
    let impossible = fixture(
        "impossible.json",
        format!(
            "{{\"design\": {}, \"peak_tr\": 2.5}}",
            design.replace("0.0245", "-0.01")
        ),
    );
    // A study that found no feasible design writes its least-violating one.
    let infeasible = fixture(
        "infeasible.json",
        format!("{{\"design\": {design}, \"peak_tr\": 2.5, \"feasible\": false}}"),
    );
    let space = |from: &Path| {
        let spec = dir.join("space.toml");
        std::fs::write(
            &spec,
            format!(
                "kind = \"design_space\"\nproblem = \"design.toml\"\nfixed_from = {:?}\n\
                 x = {{ variable = \"r\", range = [0.0240, 0.0250], cells = 2 }}\n\
                 y = {{ variable = \"m0\", range = [1.3, 1.4], cells = 2 }}\n",
                from.to_str().unwrap()
            ),
        )
        .unwrap();
        spec
    };
    let out = dir.join("refused");
    for (from, words) in [
        (
            &partial,
            ["partial.json", "not a design summary", "peak_tr"],
        ),
        (&swinging, ["fixed_from", "swinging", "period_one"]),
        (&negative, ["fixed_from", "peak_tr = -1", ">= 0"]),
        (&impossible, ["fixed_from", "`r` = -0.01", "> 0"]),
        (
            &infeasible,
            ["fixed_from", "least-violating", "feasible optimum"],
        ),
    ] {
        let spec = space(from);
        let run = crank(&[
            "study",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        fails_naming(&run, &words);
        assert!(files(&out).is_empty());
    }
    let out = dir.join("out");
    ok(&crank(&[
        "study",
        space(&summary).to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("design_space_summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(s["optimum_peak_tr"], 2.5);
    assert_eq!(s["fixed"]["l"], 0.0876);
}

// ---- Shards ---------------------------------------------------------------------------------

/// A short design study (one start, two iterations) and a map over r and x_b0 whose x_b0 range
/// leaves the geometry at one end, so some cells fail.
fn failing_space(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string("studies/design.toml").unwrap();
    let head = text.split("[optimiser]").next().unwrap();
    std::fs::write(
        dir.join("design.toml"),
        format!("{head}[optimiser]\nstarts = 1\nsqp = {{ max_iterations = 2 }}\n"),
    )
    .unwrap();
    let spec = dir.join("space.toml");
    std::fs::write(
        &spec,
        "kind = \"design_space\"\nproblem = \"design.toml\"\n\
         fixed = { r = 0.0245, l = 0.0876, R = 0.104, m0 = 1.357, x_b0 = 0.0788 }\n\
         x = { variable = \"r\", range = [0.0235, 0.0255], cells = 2 }\n\
         y = { variable = \"x_b0\", range = [0.0788, 0.115], cells = 2 }\n",
    )
    .unwrap();
    spec
}

#[test]
fn shards_with_failing_cells_merge_to_the_unsharded_run() {
    let dir = scratch("shards");
    let spec = failing_space(&dir);
    let s = spec.to_str().unwrap();
    let (whole, sharded) = (dir.join("whole"), dir.join("sharded"));
    let w = whole.to_str().unwrap();
    let sh = sharded.to_str().unwrap();
    ok(&crank(&["study", s, "--out", w]));
    // A stale set of another n must not block the merge of the current one.
    ok(&crank(&["study", s, "--out", sh, "--shard", "1/3"]));
    for k in ["1/2", "2/2"] {
        ok(&crank(&["study", s, "--out", sh, "--shard", k]));
    }
    ok(&crank(&["study", s, "--out", sh, "--merge"]));
    let read = |d: &Path| std::fs::read_to_string(d.join("design_space_cells.csv")).unwrap();
    let csv = read(&whole);
    assert_eq!(csv, read(&sharded));
    assert!(!csv.contains("NaN"), "{csv}");
    // Some cells failed (x_b0 = 0.115 is beyond l + r), and say why.
    assert!(csv.contains("x_b0"), "{csv}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(whole.join("design_space_summary.json")).unwrap(),
    )
    .unwrap();
    assert!(summary["cells"].as_u64() == Some(4));
    // More shards than cells: refused before any work, naming the flag and the bound.
    fails_naming(
        &crank(&["study", s, "--out", sh, "--shard", "1/5"]),
        &["--shard", "at most the number of cells, 4"],
    );
    // A cell moved off the grid (or taken from another map) is refused on merge.
    let shard = sharded.join("design_space_shards/shard-1-of-2.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&shard).unwrap()).unwrap();
    let x = v["cells"][0]["x"].as_f64().unwrap();
    v["cells"][0]["x"] = serde_json::json!(x * 1.01);
    std::fs::write(&shard, v.to_string()).unwrap();
    fails_naming(
        &crank(&["study", s, "--out", sh, "--merge"]),
        &["cells[index = 0].x", "the map's grid"],
    );
}

// ---- Files outside --out ------------------------------------------------------------------

#[test]
fn no_name_or_label_writes_outside_the_output_folder() {
    let dir = scratch("names");
    let out = dir.join("out");
    let fig15 = std::fs::read_to_string("studies/fig15.toml").unwrap();
    for bad in ["../../x", "/tmp/crank-escape", "", "a/b", "..", ".hidden"] {
        let text = fig15.replace("name = \"fig15\"", &format!("name = {bad:?}"));
        let path = dir.join("study.toml");
        std::fs::write(&path, text).unwrap();
        let o = crank(&[
            "study",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        fails_naming(&o, &["`name`"]);
    }
    assert!(!Path::new("/tmp/crank-escape.png").exists());
    assert!(files(&dir).iter().all(|p| p.starts_with(&dir)));
    // Two curves with one label would write one CSV twice.
    let text = fig15.replace("label = \"classic inerter\"", "label = \"crank inerter\"");
    let path = dir.join("twice.toml");
    std::fs::write(&path, text).unwrap();
    let o = crank(&[
        "study",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    fails_naming(&o, &["curves[1].label", "crank inerter"]);
    // A loops figure's name likewise.
    let loops = std::fs::read_to_string("studies/loops.toml").unwrap();
    let first = loops.find("name = \"").unwrap();
    let end = first + loops[first..].find('\n').unwrap();
    let text = format!(
        "{}name = \"../../escape\"{}",
        &loops[..first],
        &loops[end..]
    );
    let path = dir.join("loops.toml");
    std::fs::write(&path, text).unwrap();
    let o = crank(&[
        "loops",
        "--spec",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    fails_naming(&o, &["figures[0].name"]);
    assert!(files(&out).is_empty(), "{:?}", files(&out));
}

// ---- Output sets ----------------------------------------------------------------------------

#[test]
fn a_set_that_cannot_be_written_whole_leaves_the_earlier_one() {
    let dir = scratch("sets");
    let out = dir.join("frc");
    let o = out.to_str().unwrap();
    ok(&crank(&["frc", "--out", o, "--harmonics", "8"]));
    let csv = std::fs::read(out.join("frc.csv")).unwrap();
    // The summary's place is taken by a directory: the new set cannot be written whole.
    std::fs::remove_file(out.join("frc_summary.json")).unwrap();
    std::fs::create_dir(out.join("frc_summary.json")).unwrap();
    let r = crank(&["frc", "--out", o, "--harmonics", "16"]);
    fails_naming(&r, &["frc_summary.json"]);
    assert_eq!(
        std::fs::read(out.join("frc.csv")).unwrap(),
        csv,
        "frc.csv replaced"
    );
    let names: Vec<String> = files(&out)
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| !n.starts_with('.')),
        "temporaries left: {names:?}"
    );
    // `loops --out DIR` creates DIR.
    let new = dir.join("fresh/nested");
    ok(&crank(&["loops", "--out", new.to_str().unwrap()]));
    assert!(new.join("fig07_test_12mm.png").exists());
}

// ---- Panics ---------------------------------------------------------------------------------

#[test]
fn a_closed_pipe_ends_quietly_and_a_full_device_is_an_error() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_crank"))
        .args([
            "sweep",
            "--omega-min",
            "0.5",
            "--omega-max",
            "1.2",
            "--omega-step",
            "0.01",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader goes away before the command writes anything.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
    if let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") {
        let o = Command::new(env!("CARGO_BIN_EXE_crank"))
            .arg("table2")
            .stdout(full)
            .output()
            .unwrap();
        fails_naming(&o, &["standard output", "No space left"]);
    }
}

#[test]
fn every_count_has_a_bound_that_names_its_key() {
    let dir = scratch("counts");
    let loops = std::fs::read_to_string("studies/loops.toml").unwrap();
    let line = loops
        .lines()
        .find(|l| l.starts_with("samples_per_cycle"))
        .unwrap();
    let text = loops.replace(line, "samples_per_cycle = 1000000000");
    let path = dir.join("loops.toml");
    std::fs::write(&path, text).unwrap();
    let o = crank(&[
        "loops",
        "--spec",
        path.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    fails_naming(&o, &["samples_per_cycle", "[16, 100000]"]);
    let o = crank(&[
        "sweep",
        "--omega-min",
        "0.1",
        "--omega-max",
        "10",
        "--omega-step",
        "1e-6",
    ]);
    fails_naming(&o, &["omega_step", "1e5 frequencies"]);
}

// ---- Work before validation -----------------------------------------------------------------

fn design_with(dir: &Path, name: &str, edit: impl Fn(&str) -> String) -> PathBuf {
    let text = edit(&std::fs::read_to_string("studies/design.toml").unwrap());
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_study_is_checked_whole_before_any_work() {
    let dir = scratch("before");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    // An impossible baseline (l < r) is found before the optimiser runs.
    let p = design_with(&dir, "baseline.toml", |t| {
        let start = t.find("[baseline]").unwrap();
        let end = start + t[start..].find("\n[").unwrap_or(t.len() - start);
        let block = &t[start..end];
        let l_line = block
            .lines()
            .find(|l| l.trim_start().starts_with("l ="))
            .unwrap();
        t.replace(l_line, "l = 0.005")
    });
    fails_naming(
        &crank(&["optimise", p.to_str().unwrap(), "--out", o]),
        &["`baseline`", "`l`"],
    );
    let p = design_with(&dir, "starts.toml", |t| {
        t.replace("starts = 10", "starts = 1000000000")
    });
    fails_naming(
        &crank(&["optimise", p.to_str().unwrap(), "--out", o]),
        &["optimiser.starts"],
    );
    // A flag's bad value is a usage error (exit 2) that lists the allowed values.
    let run = crank(&[
        "optimise",
        "studies/design.toml",
        "--motions",
        "every",
        "--out",
        o,
    ]);
    let err = stderr(&run);
    assert_eq!(run.status.code(), Some(2), "{err}");
    for w in ["--motions", "period_one", "swinging", "all"] {
        assert!(err.contains(w), "stderr does not name `{w}`: {err}");
    }
    let p = design_with(&dir, "band.toml", |t| {
        t.replace("band_hz = [0.2, 20.0]", "band_hz = [0.2, 1e9]")
    });
    fails_naming(
        &crank(&["optimise", p.to_str().unwrap(), "--out", o]),
        &["isolator.band_hz"],
    );
    // Methods and work-precision studies: their sweeps are checked before the solvers run.
    let methods = std::fs::read_to_string("studies/fig15_methods.toml").unwrap();
    let step = methods
        .lines()
        .find(|l| l.starts_with("sweep_step"))
        .unwrap();
    let p = dir.join("methods.toml");
    std::fs::write(&p, methods.replace(step, "sweep_step = 0.0")).unwrap();
    fails_naming(
        &crank(&["study", p.to_str().unwrap(), "--out", o]),
        &["sweep_step"],
    );
    let window = methods.lines().find(|l| l.starts_with("window")).unwrap();
    std::fs::write(&p, methods.replace(window, "window = [0.01, 100.0]")).unwrap();
    fails_naming(
        &crank(&["study", p.to_str().unwrap(), "--out", o]),
        &["window", "model's range"],
    );
    // (The peers' CSV is named relative to the study file: here, from the copy's folder.)
    let peers = std::path::absolute("benches/peers/results.csv").unwrap();
    let wp = std::fs::read_to_string("studies/solvers.toml")
        .unwrap()
        .replace("../benches/peers/results.csv", peers.to_str().unwrap());
    let steps = wp.lines().find(|l| l.starts_with("sweep_steps")).unwrap();
    let p = dir.join("wp.toml");
    std::fs::write(&p, wp.replace(steps, "sweep_steps = [0.0]")).unwrap();
    fails_naming(
        &crank(&["study", p.to_str().unwrap(), "--out", o]),
        &["sweep_steps[0]"],
    );
    assert!(files(&out).is_empty());
}

// ---- Messages -------------------------------------------------------------------------------

#[test]
fn messages_name_the_key_once_in_words_a_person_can_act_on() {
    let dir = scratch("messages");
    let study = |text: &str| {
        let p = dir.join("s.toml");
        std::fs::write(&p, text).unwrap();
        crank(&[
            "study",
            p.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ])
    };
    fails_naming(
        &study("name = \"x\"\n"),
        &["`kind`", "(missing)", "frequency_responses"],
    );
    fails_naming(&study("kind = \"frq\"\n"), &["`kind`", "\"frq\""]);
    fails_naming(&study("kind = 3\n"), &["`kind`", "3"]);
    let fig15 = std::fs::read_to_string("studies/fig15.toml").unwrap();
    fails_naming(
        &study(&fig15.replacen("harmonics = \"auto\"", "harmonics = -3", 1)),
        &["harmonics", "-3", "a whole number"],
    );
    fails_naming(
        &study(&fig15.replacen("\nmu_in = 0.5", "\nmu_in = 1e300", 1)),
        &["curves[0]", "mu_in", "1e300"],
    );
    let bif = std::fs::read_to_string("studies/bifurcation_map.toml").unwrap();
    let l = bif.lines().find(|l| l.starts_with("l_ratio")).unwrap();
    fails_naming(
        &study(&bif.replace(l, "l_ratio = 0.5")),
        &["l_ratio", "0.5", "> 1"],
    );
    fails_naming(
        &crank(&["frc", "--inerter", "classic", "--coordinate", "phi"]),
        &["coordinate", "crank inerter"],
    );
    fails_naming(
        &crank(&["frc", "--start", "1:NaN"]),
        &["starts[0].amplitude", "NaN"],
    );
    fails_naming(
        &crank(&["frc", "--xb0-ratio", "10.995"]),
        &["xb0_ratio", "rest position"],
    );
    fails_naming(
        &crank(&["frc", "--turns", "1"]),
        &["--turns", "--coordinate y"],
    );
    fails_naming(&crank(&["sweep", "--rtol", "1e-6"]), &["rtol", "RK4"]);
    fails_naming(
        &crank(&[
            "sweep",
            "--integrator",
            "adaptive",
            "--steps-per-period",
            "300",
        ]),
        &["steps_per_period", "adaptive"],
    );
    fails_naming(
        &crank(&["frc", "--method", "shooting", "--harmonics", "8"]),
        &["--harmonics", "shooting"],
    );
    fails_naming(
        &crank(&[
            "optimise",
            "studies/fig15.toml",
            "--out",
            dir.to_str().unwrap(),
        ]),
        &["`kind`", "frequency_responses", "crank study"],
    );
    // A sweep that ends at the dead point says so in words.
    let o = crank(&[
        "sweep",
        "--direction",
        "down",
        "--omega-min",
        "0.45",
        "--omega-max",
        "1.0",
        "--omega-step",
        "0.005",
    ]);
    ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("dead-point margin at Omega ="), "{text}");
    assert!(!text.contains("{ omega"), "{text}");
}

#[test]
fn a_branch_that_fails_says_where_and_what_to_try() {
    // A step so large that the corrector cannot follow the fold, with no room to shrink.
    let o = crank(&["frc", "--json", "--harmonics", "16"]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for b in v["branches"].as_array().unwrap() {
        let m = b["end_message"].as_str().unwrap();
        assert!(m.contains("Omega ="), "{m}");
        if b["end_reason"] == "failure" {
            assert!(m.contains("try"), "{m}");
        }
    }
    // JSON and CSV agree on y_max: signed per point; the summary's largest |y| is abs_y_max.
    let b = &v["branches"][0];
    assert!(b.get("abs_y_max").is_some() && b.get("y_max").is_none());
}

#[test]
fn shard_auto_reads_a_slurm_array_task_and_refuses_what_is_not_one() {
    use crank_inerter::study::design_space::shard_from_env;
    let env = |pairs: &'static [(&'static str, &'static str)]| {
        move |k: &str| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    };
    let ok = shard_from_env(env(&[
        ("SLURM_ARRAY_TASK_ID", "3"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "8"),
    ]));
    assert_eq!(ok.unwrap(), (3, 8));
    let zero_based = shard_from_env(env(&[
        ("SLURM_ARRAY_TASK_ID", "0"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ]));
    assert_eq!(zero_based.unwrap(), (1, 4));
    for bad in [
        env(&[("SLURM_ARRAY_TASK_COUNT", "4")]),
        env(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]),
        env(&[
            ("SLURM_ARRAY_TASK_ID", "9"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]),
    ] {
        let e = shard_from_env(bad).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID"), "{e}");
    }
}

// ---- Keys that do not apply, shapes that do not fit ------------------------------------------

/// A copy of a committed study with one edit, in `dir`.
fn edited(dir: &Path, study: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(format!("studies/{study}")).unwrap();
    assert!(text.contains(from), "{study} has no `{from}`");
    let path = dir.join(study);
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path
}

fn study_in(path: &Path, out: &Path) -> Output {
    crank(&[
        "study",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn a_key_that_does_not_apply_is_refused_not_ignored() {
    let dir = scratch("applies");
    let out = dir.join("out");
    for (args, key) in [
        (vec!["frc", "--inerter", "none", "--mu-in", "0.7"], "mu_in"),
        (
            vec!["frc", "--inerter", "classic", "--l-ratio", "5"],
            "l_ratio",
        ),
        (
            vec!["frc", "--coordinate", "phi", "--dead-point-margin", "0.1"],
            "dead_point_margin",
        ),
        (
            vec!["sweep", "--coordinate", "phi", "--dead-point-margin", "0.1"],
            "dead_point_margin",
        ),
    ] {
        fails_naming(&crank(&args), &[key, "not given"]);
    }
    // The same rules hold in study files, where the command line's own checks do not run.
    let fig15 = edited(
        &dir,
        "fig15.toml",
        "harmonics = 3\n",
        "harmonics = 3\nharmonics_tol = 1e-3\n",
    );
    fails_naming(
        &study_in(&fig15, &out),
        &["curves[1].harmonics_tol", "not given"],
    );
    let methods = edited(
        &dir,
        "fig15_methods.toml",
        "[model]\n",
        "[model]\nmethod = \"shooting\"\n",
    );
    fails_naming(
        &study_in(&methods, &out),
        &["model.method", "runs HB, shooting and sweeps"],
    );
    let solvers = edited(
        &dir,
        "solvers.toml",
        "[model]\n",
        "[model]\nmethod = \"shooting\"\n",
    );
    fails_naming(&study_in(&solvers, &out), &["model.method"]);
    assert!(files(&out).is_empty());
}

#[test]
fn with_a_system_the_isolators_keys_and_the_crank_angle_are_refused_by_name() {
    let dir = scratch("system_keys");
    let out = dir.join("out");
    let tid = "system = \"studies/systems/tid_primary.toml\"\n";
    for (extra, words) in [
        (
            "mu_in = 0.3\n",
            vec!["curves[0].mu_in", "not given with a `system`", "parameters"],
        ),
        (
            "excitation = \"base\"\n",
            vec!["curves[0].excitation", "not given with a `system`"],
        ),
        ("cycle = 2\n", vec!["curves[0].cycle", "1 with a system"]),
        ("turns = 1\n", vec!["curves[0].turns", "0 with a system"]),
        (
            "coordinate = \"phi\"\n",
            vec!["curves[0].coordinate", "\"y\" with a system"],
        ),
        (
            "dead_point_margin = 0.9\n",
            vec!["curves[0].dead_point_margin", "[0, 0.5)", "half-stroke"],
        ),
        (
            "harmonics = 8\nharmonics_tol = 1e-3\n",
            vec!["curves[0].harmonics_tol", "not given"],
        ),
    ] {
        let p = edited(&dir, "tid.toml", tid, &format!("{tid}{extra}"));
        fails_naming(&study_in(&p, &out), &words);
    }
    // A system file that is not there: the key that names it, and the path.
    let p = edited(&dir, "tid.toml", tid, "system = \"no/such/system.toml\"\n");
    fails_naming(
        &study_in(&p, &out),
        &["`curves[0].system`", "no/such/system.toml"],
    );
    // On the command line the isolator's flags set the system's parameters, as before.
    ok(&crank(&[
        "frc",
        "--system",
        "studies/systems/isolator.toml",
        "--mu-in",
        "0.4",
        "--omega-min",
        "0.5",
        "--omega-max",
        "1.5",
        "--json",
    ]));
    assert!(files(&out).is_empty());
}

#[test]
fn a_range_is_exactly_two_numbers() {
    let dir = scratch("pairs");
    let out = dir.join("out");
    for (study, from, to) in [
        (
            "fig15_methods.toml",
            "window = [0.5, 0.9]",
            "window = [0.5, 0.9, 2.0]",
        ),
        (
            "bifurcation_map.toml",
            "range = [0.005, 0.08]",
            "range = [0.005, 0.08, 1.0]",
        ),
    ] {
        let p = edited(&dir, study, from, to);
        fails_naming(&study_in(&p, &out), &["invalid length 3", "two numbers"]);
    }
    assert!(files(&out).is_empty());
}

#[test]
fn values_beyond_what_the_model_can_mean_are_refused_up_front() {
    let dir = scratch("beyond");
    let out = dir.join("out");
    // Undamped: no stability, no bounded resonance.
    fails_naming(
        &crank(&["frc", "--inerter", "none", "--xi", "0"]),
        &["xi", "(0, 100]"],
    );
    // A test at 1e300 Hz wrote NaN rows; now the frequency has a bound.
    let loops = edited(&dir, "loops.toml", "frequency = 2.0", "frequency = 1e300");
    fails_naming(
        &crank(&[
            "loops",
            "--spec",
            loops.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        &["frequency", "1e300", "(0, 1000] Hz"],
    );
    // A bifurcation map to F_e = 10 ran on for minutes.
    let bif = edited(
        &dir,
        "bifurcation_map.toml",
        "range = [0.005, 0.08]",
        "range = [0.005, 10.0]",
    );
    fails_naming(&study_in(&bif, &out), &["range", "F_e < 1"]);
    assert!(files(&out).is_empty());
}

#[test]
fn no_csv_holds_a_non_finite_number() {
    use crank_inerter::study::output::OutputSet;
    #[derive(serde::Serialize)]
    struct Row {
        a: f64,
        b: f64,
    }
    let dir = scratch("nonfinite");
    let mut set = OutputSet::new(&dir);
    let e = set
        .csv(
            "x.csv",
            &[
                Row { a: 1.0, b: 2.0 },
                Row {
                    a: 3.0,
                    b: f64::NAN,
                },
            ],
        )
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("x.csv") && e.contains("`b`") && e.contains("row 2"),
        "{e}"
    );
    let e = set
        .csv(
            "y.csv",
            &[Row {
                a: f64::INFINITY,
                b: 0.0,
            }],
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("`a`"), "{e}");
}

#[test]
fn an_output_folder_that_cannot_hold_the_results_is_refused_before_any_work() {
    let dir = scratch("outdir");
    let file = dir.join("a_file");
    std::fs::write(&file, "x").unwrap();
    let long = dir.join("a".repeat(300));
    for out in [&file, &file.join("below"), &long] {
        let t = std::time::Instant::now();
        fails_naming(
            &crank(&[
                "study",
                "studies/fig15.toml",
                "--out",
                out.to_str().unwrap(),
            ]),
            &["--out"],
        );
        // Refused before the responses (which take seconds), not when writing.
        assert!(t.elapsed().as_secs_f64() < 5.0, "refused only after work");
        fails_naming(&crank(&["frc", "--out", out.to_str().unwrap()]), &["--out"]);
    }
    let label = "x".repeat(300);
    let fig15 = edited(
        &dir,
        "fig15.toml",
        "label = \"uncontrolled\"",
        &format!("label = \"{label}\""),
    );
    fails_naming(
        &study_in(&fig15, &dir.join("o")),
        &["curves[2].label", "at most 100"],
    );
    assert!(!dir.join("o").exists());
}

#[test]
fn flags_with_negative_counts_and_help_to_a_full_device_say_so() {
    for (args, flag) in [
        (
            vec!["frc", "--coordinate", "phi", "--cycle", "-1"],
            "--cycle",
        ),
        (
            vec!["sweep", "--steps-per-period", "-5"],
            "--steps-per-period",
        ),
    ] {
        let o = crank(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(flag) && err.contains("-"), "{err}");
        assert!(!err.contains("unexpected argument"), "{err}");
    }
    if let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") {
        let o = Command::new(env!("CARGO_BIN_EXE_crank"))
            .arg("--help")
            .stdout(full)
            .output()
            .unwrap();
        fails_naming(&o, &["standard output", "No space left"]);
    }
    // Shooting has no harmonics, and says so rather than "H = 0".
    let o = crank(&[
        "frc",
        "--method",
        "shooting",
        "--omega-min",
        "0.3",
        "--omega-max",
        "0.5",
    ]);
    ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        !text.contains("H = 0") && text.contains("shooting"),
        "{text}"
    );
}

#[test]
fn a_loops_error_names_its_file_once() {
    let dir = scratch("loops_once");
    let loops = edited(&dir, "loops.toml", "frequency = 2.0", "frequency = -1.0");
    let o = crank(&[
        "loops",
        "--spec",
        loops.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    fails_naming(&o, &["frequency", "loops.toml"]);
    assert_eq!(
        stderr(&o).matches("loops.toml").count(),
        1,
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_start_that_fails_keeps_the_other_starts_branches_and_says_where() {
    use crank_inerter::model::Duffing;
    use crank_inerter::periodic::StartPoint;
    use crank_inerter::response::EndReason;
    use crank_inerter::study::frc::FrcSpec;
    // The strongly forced Duffing oscillator: at the range's lower end the small-amplitude
    // start finds no HB solution, while the given start (the orbit reached from rest at 1.5)
    // traces its branch.
    let duffing = Duffing {
        xi: 0.1,
        alpha: 1.0,
        forcing: 20.0,
    };
    let spec = FrcSpec {
        omega_min: 1.3,
        omega_max: 1.6,
        starts: vec![StartPoint {
            omega: 1.5,
            amplitude: 2.9945780624,
            sine: -0.7592049939 / 1.5,
        }],
        ..FrcSpec::default()
    };
    let resp = spec.run_on(&duffing).expect("the given start traces");
    let failed: Vec<_> = resp
        .branches
        .iter()
        .filter(|b| b.points.is_empty())
        .collect();
    assert!(!failed.is_empty(), "the lower end's start fails");
    for b in &failed {
        assert_eq!(b.end_reason, EndReason::Failure);
        assert!(
            b.end_message
                .starts_with("no branch from the start at Omega = "),
            "{}",
            b.end_message
        );
    }
    assert!(
        resp.branches.iter().any(|b| b.points.len() > 10),
        "the given start's branch is kept"
    );
    // The library's strict driver still refuses the whole response.
    let req = crank_inerter::periodic::FrcRequest {
        omega_min: 1.3,
        omega_max: 1.6,
        limit_margin: 0.01,
        starts: spec.starts.clone(),
    };
    let strict = crank_inerter::periodic::harmonic_balance(
        &duffing,
        &req,
        &crank_inerter::hb::HbOptions::default(),
    );
    assert!(strict.is_err());
}
