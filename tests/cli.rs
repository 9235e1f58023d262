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

/// Asserts that a command succeeded, its stderr in the failure message.
fn assert_succeeded(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The JSON a command that must succeed printed (its stderr in the failure message).
fn succeeded_json(out: &Output) -> serde_json::Value {
    assert_succeeded(out);
    serde_json::from_slice(&out.stdout).expect("the command prints JSON")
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
    assert_succeeded(&out);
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
    let v = succeeded_json(&out);
    let rows = &v["readings"][0]["rows"];
    assert_eq!(rows.as_array().unwrap().len(), 3);
    assert_eq!(rows[1]["paper_inertance_kg"], 356.9);
    assert!(rows[1]["inertance_kg"].as_f64().unwrap() > 0.0);
}

#[test]
fn frc_rejects_bad_flags_naming_the_field() {
    let dir = scratch("frc-bad");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["--xi", "-0.1"], vec!["xi", ">= 0"]),
        (vec!["--l-ratio", "1.0"], vec!["l_ratio", "> 1"]),
        (vec!["--xb0-ratio", "11.5"], vec!["xb0_ratio", "(9, 11)"]),
        (
            vec!["--omega-min", "2", "--omega-max", "1"],
            vec!["omega_max", "above `omega_min`"],
        ),
        (vec!["--harmonics", "0"], vec!["harmonics", "[1, 1024]"]),
        (vec!["--harmonics", "many"], vec!["--harmonics"]),
        (vec!["--fe", "nan"], vec!["fe"]),
        (vec!["--mu-in", "-1"], vec!["mu_in"]),
        (
            vec!["--dead-point-margin", "1.5"],
            vec!["dead_point_margin"],
        ),
        (vec!["--inerter", "magic"], vec!["--inerter"]),
    ];
    for (flags, words) in cases {
        let mut args = vec!["frc", "--out", o, "--json"];
        args.extend(flags);
        let res = crank(&args);
        assert_fails_naming(&res, &words);
        assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none());
    }
}

#[test]
fn frc_json_summary_has_the_documented_keys() {
    let res = crank(&["frc", "--inerter", "classic", "--harmonics", "3", "--json"]);
    let v = succeeded_json(&res);
    let b = &v["branches"][0];
    for key in [
        "end_reason",
        "points",
        "harmonics",
        "abs_y_max",
        "peak",
        "peak_all",
        "events",
    ] {
        assert!(b.get(key).is_some(), "missing {key}");
    }
    assert_eq!(b["end_reason"], "range");
    assert_eq!(b["harmonics"], 3);
}

#[test]
fn study_rejects_bad_files_and_leaves_nothing() {
    let dir = scratch("study-bad");
    let good = "kind = \"frequency_responses\"\nname = \"f\"\nzoom = [0.5, 1.2]\n[[curves]]\nlabel = \"c\"\ninerter = \"classic\"\nharmonics = 3\n";
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            good.replace("harmonics = 3", "harmonics = 3\nharmonix = 4"),
            vec!["harmonix"],
        ),
        (
            good.replace("harmonics = 3", "harmonics = 0"),
            vec!["harmonics"],
        ),
        (good.replace("harmonics = 3", "xi = \"small\""), vec!["xi"]),
        (good.replace("harmonics = 3", "xi = -1.0"), vec!["xi"]),
        (
            good.replace(
                "inerter = \"classic\"",
                "inerter = \"crank\"\nl_ratio = 0.5",
            ),
            vec!["l_ratio"],
        ),
        (
            good.replace(
                "inerter = \"classic\"",
                "inerter = \"crank\"\nxb0_ratio = 12.0",
            ),
            vec!["xb0_ratio"],
        ),
        (
            good.replace("harmonics = 3", "omega_min = 3.0\nomega_max = 1.0"),
            vec!["omega_max"],
        ),
        (
            good.replace("zoom = [0.5, 1.2]", "zoom = [1.2, 0.5]"),
            vec!["zoom"],
        ),
    ];
    for (spec, words) in cases {
        let path = dir.join("s.toml");
        std::fs::write(&path, spec).unwrap();
        let out = dir.join("out");
        let res = crank(&[
            "study",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_fails_naming(&res, &words);
        assert!(!out.exists(), "output left behind");
    }
    // And the good file works.
    let path = dir.join("s.toml");
    std::fs::write(&path, good).unwrap();
    let out = dir.join("out");
    let res = crank(&[
        "study",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_succeeded(&res);
    assert!(out.join("f.png").exists() && out.join("f.svg").exists());
}

#[test]
fn shooting_and_sweep_reject_bad_input_like_frc() {
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["frc", "--method", "shooting", "--xi", "-1"],
            vec!["xi"],
        ),
        (
            vec!["frc", "--method", "shooting", "--xb0-ratio", "12"],
            vec!["xb0_ratio"],
        ),
        (
            vec![
                "frc",
                "--method",
                "shooting",
                "--omega-min",
                "3",
                "--omega-max",
                "1",
            ],
            vec!["omega_max"],
        ),
        (vec!["sweep", "--xi", "-1"], vec!["xi"]),
        (vec!["sweep", "--l-ratio", "0.5"], vec!["l_ratio"]),
        (vec!["sweep", "--omega-step", "0"], vec!["omega_step"]),
        (
            vec!["sweep", "--omega-min", "3", "--omega-max", "1"],
            vec!["omega_max"],
        ),
        (
            vec!["sweep", "--steps-per-period", "2"],
            vec!["steps_per_period"],
        ),
        (
            vec!["sweep", "--direction", "sideways"],
            vec!["--direction"],
        ),
    ];
    for (args, words) in cases {
        assert_fails_naming(&crank(&args), &words);
    }
}

#[test]
fn sweep_json_has_points_and_jumps() {
    let res = crank(&[
        "sweep",
        "--omega-min",
        "0.75",
        "--omega-max",
        "0.765",
        "--json",
    ]);
    let v = succeeded_json(&res);
    let p = &v["points"][0];
    for key in ["omega", "tr", "y_max"] {
        assert!(p.get(key).is_some(), "missing {key}");
    }
    let j = &v["jumps"][0];
    for key in ["omega_from", "omega_to", "tr_from", "tr_to"] {
        assert!(j.get(key).is_some(), "missing {key}");
    }
}

/// studies/design.toml with a short optimiser run (two iterations from the optimum with every
/// swing counted, docs/design.md) and a small rig test.
fn short_design_spec(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string("studies/design.toml").unwrap();
    // Everything from the [optimiser] table on is replaced (it is the file's last table).
    let head = text
        .split("[optimiser]")
        .next()
        .expect("studies/design.toml has an [optimiser] table");
    // A small rig test: four frequencies, eight states each; a coarse crank-angle check (the
    // default's 300 sweep steps and 33 census frequencies are most of this test's time).
    let text = format!(
        "{head}[rig]\ncount = 4\nstates = 8\n\n[crank_angle_check]\nsweep_steps = 60\ncensus_frequencies = 9\n\n[tolerance]\nm = 0.0\nk = 0.0\nfriction = [0.0]\n\n\
         [reachability]\nangle_max = 0.1\nspeed_max = 1.0\nfrequencies_hz = [0.2, 2.0]\nstates = 8\n\n[optimiser]\nstarts = 1\nsqp = {{ max_iterations = 2 }}\n\
         initial = [{{ r = 0.008000000000616785, l = 0.12494635689174986, R = 0.1399999999841908, m0 = 2.4999999999484372, x_b0 = 0.12506794793532033 }}]\n"
    );
    let path = dir.join("design.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// An optimisation that finds no feasible design is an outcome, not an error: every file is
/// written, the summary says `feasible: false` and holds the least-violating design with the
/// limit it breaks, and the command says so.
#[test]
fn an_infeasible_optimisation_writes_its_least_violating_design() {
    let dir = scratch("optimise-infeasible");
    let spec = short_design_spec(&dir);
    // A 0.5 mm stroke: no design can meet it, since at the band's lower end (Omega = 0.1) every
    // design moves by about the static deflection f_e / k = 0.75 mm.
    let text = std::fs::read_to_string(&spec).unwrap();
    let tight = text.replace("stroke_max = 0.018 ", "stroke_max = 0.0005 ");
    assert_ne!(tight, text);
    std::fs::write(&spec, tight).unwrap();
    let out = dir.join("out");
    let run = optimise_swinging(&spec, &out);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("NO FEASIBLE DESIGN"), "{stdout}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["feasible"], false);
    assert_eq!(s["optimum"]["feasible"], false);
    let violation = s["optimum"]["max_violation"].as_f64().unwrap();
    assert!(violation > 0.0, "max_violation {violation}");
    let limit = s["optimum"]["worst_limit"].as_str().unwrap();
    assert_eq!(limit, "stroke");
    assert!(stdout.contains("breaks `stroke`"), "{stdout}");
    // The design written is the best start's end, and every file of the set is there.
    let best = s["best_start"].as_u64().unwrap() as usize;
    assert_eq!(s["starts"][best]["end"], s["design"]);
    for f in DESIGN_FILES {
        assert!(out.join(f).exists(), "{f}");
    }
}

/// `crank study` on a design file runs the same optimisation as `crank optimise` (the file's
/// own `motions`), into the study's named folder: the same design, summary values and files.
#[test]
fn study_on_a_design_file_optimises_as_optimise_does_into_its_named_folder() {
    let dir = scratch("study-design");
    let spec = short_design_spec(&dir);
    let (by_study, by_optimise) = (dir.join("study"), dir.join("optimise"));
    let spec_arg = spec.to_str().unwrap();
    for args in [
        ["study", spec_arg, "--out", by_study.to_str().unwrap()],
        ["optimise", spec_arg, "--out", by_optimise.to_str().unwrap()],
    ] {
        let run = crank(&args);
        assert!(
            run.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    // The study writes into <out>/<name>/, the file's name being "design".
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (read(&by_study.join("design")), read(&by_optimise));
    for key in [
        "design", "peak_tr", "feasible", "motions", "optimum", "starts",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
    for f in DESIGN_FILES {
        assert!(by_study.join("design").join(f).exists(), "{f}");
    }
}

/// `crank optimise SPEC --motions swinging --out OUT`, which must succeed.
fn optimise_swinging(spec: &Path, out: &Path) -> Output {
    let run = crank(&[
        "optimise",
        spec.to_str().unwrap(),
        "--motions",
        "swinging",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_succeeded(&run);
    run
}

/// The files `crank optimise` writes for a study named `design`.
const DESIGN_FILES: [&str; 8] = [
    "summary.json",
    "design_history.csv",
    "design_frc.png",
    "design_frc.svg",
    "design_basins.png",
    "design_basins.svg",
    "design_convergence.png",
    "design_convergence.svg",
];

#[test]
fn optimise_writes_the_documented_summary() {
    let dir = scratch("optimise");
    let spec = short_design_spec(&dir);
    let out = dir.join("out");
    // The file leaves `optimiser.evaluation.motions` at its default; the flag replaces it.
    optimise_swinging(&spec, &out);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in ["r", "l", "R", "m0", "x_b0"] {
        assert!(s["design"][k].is_f64(), "design.{k}");
    }
    for k in ["peak_tr", "baseline_peak_tr", "classic_peak_tr"] {
        assert!(s[k].is_f64(), "{k}");
    }
    for c in ["stroke", "force"] {
        assert!(s["constraints"][c]["value"].is_f64() && s["constraints"][c]["limit"].is_f64());
    }
    // The limits on the steady motions name the motion and frequency that set them; the
    // budgets do not.
    for c in ["stroke", "force", "dead_point"] {
        let at = &s["constraints"][c]["set_by"];
        let hz = at["hz"].as_f64().unwrap();
        assert!((0.2..=20.0).contains(&hz), "{c} set at {hz} Hz");
        assert!(
            [1, 2, 4].contains(&at["period"].as_u64().unwrap()),
            "{c}: {at}"
        );
        assert!(at["kind"].is_string(), "{c}: {at}");
    }
    assert!(s["constraints"]["flywheel_mass"].get("set_by").is_none());
    assert!([1, 2, 4].contains(&s["optimum"]["peak_period"].as_u64().unwrap()));
    assert!(s["active"].is_array() && s["iterations"].is_u64() && s["evaluations"].is_u64());
    assert_eq!(s["motions"], "swinging");
    for k in ["m", "k", "c", "f_e"] {
        assert!(s["isolator"][k].is_f64(), "isolator.{k}");
    }
    assert_eq!(s["isolator"]["band_hz"], serde_json::json!([0.2, 20.0]));
    // The crank-angle check: four sweeps and a census of 9 frequencies, each with a motion.
    let c = &s["crank_angle_check"];
    assert_eq!(c["sweeps"].as_array().unwrap().len(), 4);
    let census = c["census"].as_array().unwrap();
    assert_eq!(census.len(), 9);
    assert!(census
        .iter()
        .all(|p| !p["attractors"].as_array().unwrap().is_empty()));
    // The classic inerter of the prototype's inertance (mu_in = 0.5): 1 / (2 xi sqrt(1.5)).
    assert!((s["classic_peak_tr"].as_f64().unwrap() - 20.4477).abs() < 1e-3);
    // The rig test: four frequencies of eight states, every state accounted for; the families
    // start with the period-one swing; the verdict over all of them.
    let rig = s["rig_test"]["points"].as_array().unwrap();
    assert_eq!(rig.len(), 4);
    for p in rig {
        let counted: u64 = p["attractors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["count"].as_u64().unwrap())
            .sum::<u64>()
            + p["unsettled"].as_u64().unwrap()
            + p["failed"].as_u64().unwrap();
        assert_eq!(counted, 8);
    }
    assert_eq!(s["families"][0]["motion"], "swinging");
    assert_eq!(s["families"][0]["period"], 1);
    assert!(s["all_motions"]["broken"].is_array() && s["rig_unlisted"].is_array());
    // The tolerance study (x_B0 and r only): the nominal design without friction (the optimum
    // itself, evaluated again to the same number), then the 4 corners; the worst re-evaluated
    // by shooting.
    let t = &s["tolerance"];
    let scenarios = t["scenarios"].as_array().unwrap();
    assert_eq!(scenarios.len(), 5);
    assert_eq!(scenarios[0]["report"]["peak_tr"], s["peak_tr"]);
    assert!(scenarios
        .iter()
        .all(|c| c["report"].is_object() != c["failure"].is_string()));
    assert!(t["friction_by_shooting"].is_null());
    // Reachability from rest within 0.1 rad and 1 rad/s, eight states at 0.2 and 2 Hz (the
    // default frequencies, with every family's stable range, are checked in the library's
    // tests); at 0.2 Hz, far below resonance, every state settles on the period-one swing
    // (family 0); a family no state reached has a share below the Wilson bound of 0 in 8.
    let r = &s["reachability"];
    let hz: Vec<f64> = r["rig"]["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["hz"].as_f64().unwrap())
        .collect();
    assert_eq!(hz, [0.2, 2.0]);
    let families = s["families"].as_array().unwrap();
    let reach = r["families"].as_array().unwrap();
    assert_eq!(reach.len(), families.len());
    let first = &reach[0]["shares"][0];
    assert!((first[0].as_f64().unwrap() - 0.2).abs() < 1e-12 && first[1] == 1.0);
    assert!((r["unreached_share_bound"].as_f64().unwrap() - 0.3244).abs() < 1e-4);
    assert!(r["velocity_max"].as_f64().unwrap() > 0.0);
    for f in reach {
        assert_eq!(f["reached"], !f["shares"].as_array().unwrap().is_empty());
    }
    for f in DESIGN_FILES {
        assert!(out.join(f).exists(), "{f}");
    }
}

#[test]
fn optimise_rejects_bad_specs_naming_the_field() {
    let dir = scratch("optimise-bad");
    let good = std::fs::read_to_string("studies/design.toml").unwrap();
    let cases = [
        (
            good.replace("stroke_max =", "stroke_mx ="),
            vec!["stroke_mx"],
        ),
        (
            good.replace("r = [0.008, 0.030]", "r = [0.030, 0.008]"),
            vec!["bounds.r", "inverted"],
        ),
        (
            good.replace("m = 134.22355555555555", "m = -1.0"),
            vec!["isolator.m", "> 0"],
        ),
        (
            good.replace("rod_crank_ratio_min = 3.0", "rod_crank_ratio_min = 40.0"),
            vec!["rod_crank_ratio"],
        ),
        (
            good.replace("[optimiser]", "[rig]\nstates = 0\n\n[optimiser]"),
            vec!["rig.states", "1 to 100000"],
        ),
        (
            good.replace(
                "[optimiser]",
                "[rig]\nfrequencies_hz = [1e9]\n\n[optimiser]",
            ),
            vec!["rig.frequencies_hz[0]", "2000"],
        ),
        (
            good.replace("census_frequencies = 33", "census_frequencies = 1"),
            vec!["crank_angle_check.census_frequencies", "2 to 10000"],
        ),
        (
            good.replace("sweep_steps = 300", "sweep_steps = 0"),
            vec!["crank_angle_check.sweep_steps", "10 to 100000"],
        ),
        (
            good.replace("m = 0.10\n", "m = 1.5\n"),
            vec!["tolerance.m", "[0, 1)"],
        ),
        (
            good.replace("friction = [0.0, 1.0, 2.0, 4.0]", "friction = [1.0, -2.0]"),
            vec!["tolerance.friction[1]", "[0, f_e = "],
        ),
        (
            good.replace("friction = [0.0, 1.0, 2.0, 4.0]", "friction = []"),
            vec!["tolerance.friction", "1 to 16"],
        ),
        (
            good.replace("x_b0 = 0.0005\n", "x_b0 = nan\n"),
            vec!["tolerance.x_b0", ">= 0 m"],
        ),
        (
            good.replace(
                "band_hz = [0.2, 20.0]",
                "band_hz = [0.2, 20.0]\nfriction = -1.0",
            ),
            vec!["isolator.friction", "[0, f_e = "],
        ),
        // Above the forcing the device sticks; a huge value is printed as a number is read.
        (
            good.replace(
                "band_hz = [0.2, 20.0]",
                "band_hz = [0.2, 20.0]\nfriction = 1e300",
            ),
            vec!["isolator.friction", "= 1e300 ", "sticks"],
        ),
        (
            good.replace(
                "friction_smoothing = 0.001",
                "friction = 1.0\nfriction_smoothing = 0.0",
            ),
            vec!["isolator.friction_smoothing", "> 0 m/s"],
        ),
        (
            good.replace("starts = 10", "starts = 10\nrobust = { k = -0.05 }"),
            vec!["optimiser.robust.k", "[0, 1)"],
        ),
        (
            good.replace("starts = 10", "starts = 10\nrobust = { mass = 0.1 }"),
            vec!["mass"],
        ),
        (good.replace("speed_max = 5.0\n", ""), vec!["speed_max"]),
        (
            good.replace("angle_max = 0.3", "angle_max = 4.0"),
            vec!["reachability.angle_max", "[0, pi]"],
        ),
        (
            good.replace("speed_max = 5.0", "speed_max = 1e300"),
            vec!["reachability.speed_max", "= 1e300 "],
        ),
        (
            good.replace("speed_max = 5.0", "speed_max = 5.0\nfrequencies_hz = [1e9]"),
            vec!["reachability.frequencies_hz[0]", "2000"],
        ),
    ];
    for (i, (text, words)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = dir.join(format!("out{i}"));
        let run = crank(&[
            "optimise",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_fails_naming(&run, words);
        assert!(!out.join("summary.json").exists(), "no summary on failure");
    }
}

/// A little-endian f64 `.npy` file (format 1.0, C order): its shape and values.
fn read_npy_f64(path: &Path) -> (Vec<usize>, Vec<f64>) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..6], b"\x93NUMPY", "numpy's magic");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
    assert!(header.contains("'descr': '<f8'") && header.contains("'fortran_order': False"));
    let inside = &header[header.find("'shape': (").unwrap() + 10..];
    let shape: Vec<usize> = inside[..inside.find(')').unwrap()]
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().unwrap())
        .collect();
    let data = &bytes[10 + len..];
    let values = data
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (shape, values)
}

#[test]
fn design_space_shards_merge_to_the_whole_grid() {
    let dir = scratch("space");
    short_design_spec(&dir);
    let spec = dir.join("space.toml");
    std::fs::write(
        &spec,
        "kind = \"design_space\"\nproblem = \"design.toml\"\n\
         fixed = { r = 0.0245, l = 0.0876, R = 0.104, m0 = 1.357, x_b0 = 0.0788 }\n\
         x = { variable = \"r\", range = [0.0235, 0.0255], cells = 2 }\n\
         y = { variable = \"m0\", range = [1.3, 1.4], cells = 2 }\n",
    )
    .unwrap();
    let s = spec.to_str().unwrap();
    let whole = dir.join("whole");
    let sharded = dir.join("sharded");
    let ok = |o: Output| assert_succeeded(&o);
    ok(crank(&["study", s, "--out", whole.to_str().unwrap()]));
    ok(crank(&[
        "study",
        s,
        "--out",
        sharded.to_str().unwrap(),
        "--shard",
        "1/2",
    ]));
    // One shard is not the whole grid.
    let early = crank(&["study", s, "--out", sharded.to_str().unwrap(), "--merge"]);
    assert_fails_naming(&early, &["missing [2]"]);
    ok(crank(&[
        "study",
        s,
        "--out",
        sharded.to_str().unwrap(),
        "--shard",
        "2/2",
    ]));
    ok(crank(&[
        "study",
        s,
        "--out",
        sharded.to_str().unwrap(),
        "--merge",
    ]));
    let read = |d: &Path| std::fs::read_to_string(d.join("design_space_cells.csv")).unwrap();
    assert_eq!(read(&whole), read(&sharded));
    // The peak-TR grid as .npy (read here by hand from numpy's format): rows of y by columns
    // of x, each value the CSV's cell (NaN where a cell has none).
    let (shape, grid) = read_npy_f64(&whole.join("design_space_peak_tr.npy"));
    assert_eq!(shape, [2, 2]);
    let csv = read(&whole);
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let (i, j): (usize, usize) = (f[col("i")].parse().unwrap(), f[col("j")].parse().unwrap());
        let v = grid[j * 2 + i];
        match f[col("peak_tr")] {
            "" => assert!(v.is_nan()),
            t => assert_eq!(v, t.parse::<f64>().unwrap(), "cell ({i}, {j})"),
        }
    }
    assert!(sharded.join("design_space.png").exists());
    let bad = crank(&[
        "study",
        s,
        "--out",
        sharded.to_str().unwrap(),
        "--shard",
        "3/2",
    ]);
    assert_fails_naming(&bad, &["`--shard` = \"3/2\"", "1 <= k <= n"]);
}

#[test]
fn new_commands_reject_bad_input_naming_the_field() {
    // The crank angle takes force excitation and a crank; a turning crank needs a start.
    let out = crank(&["frc", "--coordinate", "phi", "--excitation", "base"]);
    assert_fails_naming(&out, &["coordinate", "force"]);
    let out = crank(&["sweep", "--coordinate", "phi", "--excitation", "base"]);
    assert_fails_naming(&out, &["coordinate", "force"]);
    let out = crank(&["sweep", "--coordinate", "phi", "--inerter", "classic"]);
    assert_fails_naming(&out, &["inerter", "crank"]);
    let out = crank(&["frc", "--coordinate", "phi", "--turns", "1"]);
    assert_fails_naming(&out, &["starts"]);
    // A subharmonic response needs the crank angle, and a start.
    let out = crank(&["frc", "--cycle", "2"]);
    assert_fails_naming(&out, &["--cycle", "--coordinate y"]);
    let out = crank(&[
        "frc",
        "--coordinate",
        "phi",
        "--method",
        "shooting",
        "--cycle",
        "2",
    ]);
    assert_fails_naming(&out, &["starts"]);
    let out = crank(&[
        "frc",
        "--coordinate",
        "phi",
        "--method",
        "shooting",
        "--cycle",
        "0",
    ]);
    assert_fails_naming(&out, &["cycle"]);
    let out = crank(&[
        "frc",
        "--coordinate",
        "phi",
        "--method",
        "shooting",
        "--turns",
        "1",
    ]);
    assert_fails_naming(&out, &["starts"]);
    let out = crank(&[
        "frc",
        "--coordinate",
        "phi",
        "--method",
        "shooting",
        "--inerter",
        "classic",
    ]);
    assert_fails_naming(&out, &["inerter", "crank"]);
    // Base excitation needs a positive amplitude.
    let out = crank(&["frc", "--excitation", "base", "--fe", "-0.1"]);
    assert_fails_naming(&out, &["fe"]);
    // A bifurcation map with an impossible range names it.
    let dir = scratch("bifurcation-bad");
    let text = std::fs::read_to_string("studies/bifurcation_map.toml")
        .unwrap()
        .replace("range = [0.005, 0.08]", "range = [0.08, 0.005]");
    let spec = dir.join("map.toml");
    std::fs::write(&spec, text).unwrap();
    let out = crank(&[
        "study",
        spec.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_fails_naming(&out, &["`range`"]);
    // Identification of a file that is not there names it.
    let out = crank(&[
        "identify",
        "/nonexistent/test.csv",
        "--r",
        "0.015",
        "--l",
        "0.1",
        "--flywheel-mass",
        "1.787",
        "--flywheel-radius",
        "0.13",
    ]);
    assert_fails_naming(&out, &["/nonexistent/test.csv"]);
}

#[test]
fn crank_angle_commands_trace_and_sweep_past_the_dead_points() {
    // HB in phi: both swinging branches of Fig. 15 reach the end of the range, classified.
    let out = crank(&[
        "frc",
        "--coordinate",
        "phi",
        "--omega-min",
        "0.3",
        "--omega-max",
        "1.25",
        "--json",
    ]);
    let v = succeeded_json(&out);
    let branches = v["branches"].as_array().unwrap();
    assert_eq!(branches.len(), 2);
    assert!(branches.iter().all(|b| b["end_reason"] == "range"));
    // A downward sweep in phi writes the crank's motion, turns and dead-point crossings.
    let dir = scratch("phi-sweep");
    let out = crank(&[
        "sweep",
        "--coordinate",
        "phi",
        "--direction",
        "down",
        "--omega-min",
        "0.56",
        "--omega-max",
        "0.58",
        "--omega-step",
        "0.002",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_succeeded(&out);
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.ends_with("period,motion,turns,q0,dq0,dead_point_crossings"),
        "{header}"
    );
    assert!(
        csv.lines().skip(1).all(|l| l.contains(",1,swinging,0,")),
        "{csv}"
    );
}

#[test]
fn every_study_file_parses() {
    let mut n = 0;
    for entry in std::fs::read_dir("studies").unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            // loops.toml is `crank loops`' own file; every other one is a `crank study` file.
            let read = if path.file_stem().is_some_and(|s| s == "loops") {
                crank_inerter::study::read_spec::<crank_inerter::study::loops::LoopsSpec>(&path)
                    .map(|_| ())
            } else {
                crank_inerter::study::StudyFile::read(&path).map(|_| ())
            };
            if let Err(e) = read {
                panic!("{}: {e}", path.display());
            }
            n += 1;
        }
    }
    assert!(n >= 9, "{n} study files");
}

/// The one period-2 branch of a `crank frc --switch --json` run: it ends at the dead-point
/// margin with no stable point; its margin's Omega.
fn period_two_margin(out: &Output) -> f64 {
    let v = succeeded_json(out);
    let doubled: Vec<_> = v["branches"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| b["cycle"] == 2)
        .collect();
    assert_eq!(doubled.len(), 1, "one period-2 branch");
    let b = doubled[0];
    assert_eq!(b["end_reason"], "dead_point");
    assert!(b["peak"].is_null(), "no stable point on it");
    b["events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["kind"] == "dead_point")
        .expect("the dead-point margin")["omega"]
        .as_f64()
        .unwrap()
}

#[test]
fn frc_switch_starts_the_period_two_branch_at_fig15s_period_doubling() {
    // Against the independent Python shooting code (tests/reference/REFERENCES.md, section 1):
    // the period-2 branch born at the period doubling 0.569723929385 is unstable all the way
    // to the dead-point margin, which it reaches at 0.570407998744; by shooting and by HB.
    let args = ["frc", "--switch", "--omega-min", "0.3", "--json"];
    let shooting = crank(&[&args[..], &["--method", "shooting"]].concat());
    let hb = crank(&args);
    for (name, out) in [("shooting", &shooting), ("hb", &hb)] {
        let end = period_two_margin(out);
        assert!(
            (end - 0.570407998744).abs() < 1e-9,
            "{name}: margin at {end}"
        );
    }
    // In the crank angle --switch switches at branch points (Fig. 15's swing has none located).
    let phi = crank(&["frc", "--switch", "--coordinate", "phi", "--json"]);
    assert_succeeded(&phi);
}

/// A hardening Duffing oscillator (x'' + 0.2 x' + x + x^3 = 20 cos(Omega t)) as a network.
const DUFFING_NETWORK: &str = r#"
units = "nondimensional"
[parameters]
force = 20.0
[[nodes]]
name = "mass"
mass = 1.0
[[elements]]
kind = "spring"
between = ["mass", "ground"]
k = 1.0
[[elements]]
kind = "cubic_spring"
between = ["mass", "ground"]
k3 = 1.0
[[elements]]
kind = "damper"
between = ["mass", "ground"]
c = 0.2
[excitation]
kind = "force"
forces = [{ node = "mass", amplitude = "force" }]
[[outputs]]
kind = "displacement"
name = "peak"
node = "mass"
"#;

#[test]
fn frc_switch_leaves_the_symmetric_duffing_orbit_at_its_branch_point_for_the_asymmetric_one() {
    // The range end traces the symmetric orbit through its symmetry-breaking branch point
    // (1.15566707797, as tests/hb_switch.rs locates it); the switch there traces the asymmetric
    // orbit, both mirror images, with the period doublings of the independent reference
    // (tests/reference/REFERENCES.md, section 2), where the period-2 branches start.
    let dir = scratch("duffing-switch");
    let system = dir.join("duffing.toml");
    std::fs::write(&system, DUFFING_NETWORK).unwrap();
    let sys = system.to_str().unwrap();
    let args = [
        "frc",
        "--system",
        sys,
        "--omega-min",
        "1.0",
        "--omega-max",
        "1.6",
    ];
    let out = crank(&[&args[..], &["--switch", "--json"]].concat());
    let v = succeeded_json(&out);
    let branches = v["branches"].as_array().unwrap();
    let events = |b: &serde_json::Value, kind: &str| -> Vec<f64> {
        let all = b["events"].as_array().unwrap().iter();
        all.filter(|e| e["kind"] == kind && e["located"] == true)
            .map(|e| e["omega"].as_f64().unwrap())
            .collect()
    };
    let one = |b: &&serde_json::Value| b["cycle"].is_null() || b["cycle"] == 1;
    let symmetric: Vec<_> = branches
        .iter()
        .filter(one)
        .filter(|b| {
            !events(b, "branch_point").is_empty() && events(b, "period_doubling").is_empty()
        })
        .collect();
    assert_eq!(
        symmetric.len(),
        1,
        "the symmetric orbit through the branch point"
    );
    let bp = events(symmetric[0], "branch_point")[0];
    assert!((bp - 1.15566707797).abs() < 1e-9, "branch point at {bp}");
    let asymmetric: Vec<_> = branches
        .iter()
        .filter(one)
        .filter(|b| !events(b, "period_doubling").is_empty())
        .collect();
    assert_eq!(asymmetric.len(), 1, "one branch switched onto");
    let passes = events(asymmetric[0], "branch_point");
    assert!(
        passes.iter().any(|w| (w - bp).abs() < 1e-12),
        "it passes the branch point"
    );
    let mut pds = events(asymmetric[0], "period_doubling");
    pds.sort_by(f64::total_cmp);
    assert_eq!(
        pds.len(),
        4,
        "two period doublings on each mirror image: {pds:?}"
    );
    for (pd, reference) in pds.iter().zip([
        1.209264422941,
        1.209264422941,
        1.423300205200,
        1.423300205200,
    ]) {
        assert!(
            (pd - reference).abs() < 1e-8,
            "period doubling at {pd} (reference {reference})"
        );
    }
    // Without --switch neither the asymmetric orbit nor a doubled branch is traced.
    let plain = crank(&[&args[..], &["--json"]].concat());
    let v: serde_json::Value = serde_json::from_slice(&plain.stdout).unwrap();
    let plain = v["branches"].as_array().unwrap();
    assert!(plain
        .iter()
        .all(|b| events(b, "period_doubling").is_empty()));
    let _ = std::fs::remove_dir_all(&dir);
}
