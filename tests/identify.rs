//! Identification from device tests: synthetic data with noise and a known answer, and the
//! errors of malformed CSV files.

use crank_inerter::identify::{identify, IdentifyError, IdentifyOptions, TestData};
use crank_inerter::model::device::simulate_test;
use crank_inerter::model::{CrankDevice, CrankGeometry, FrictionLaw, HarmonicMotion};

/// Deterministic standard normal samples (LCG + Box-Muller), so the test cannot flake.
fn normals(n: usize, mut seed: u64) -> Vec<f64> {
    let mut u = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        })
        .collect()
}

const TRUE_X_B0: f64 = 0.0995;
const TRUE_I_M0: f64 = 2.1e-3;
const TRUE_F_C: f64 = 6.0;

/// A 12 mm, 2 Hz test of the 1.787 kg flywheel with known x_B0, I_m0 and f_c; force noise of
/// 2 N standard deviation.
fn synthetic(with_acceleration: bool) -> (TestData, IdentifyOptions) {
    let g = CrankGeometry::new(0.015, 0.1, TRUE_X_B0).unwrap();
    let dev = CrankDevice::new(g, 1.787, 0.13, TRUE_I_M0, TRUE_F_C).unwrap();
    let motion = HarmonicMotion::new(0.012, 2.0, &dev).unwrap();
    let rec = simulate_test(&dev, &motion, 5, 400, FrictionLaw::Coulomb);
    let noise = normals(rec.t.len(), 7);
    let data = TestData {
        t: rec.t.clone(),
        x: rec.x.clone(),
        f: rec
            .force
            .iter()
            .zip(&noise)
            .map(|(p, e)| p.total + 2.0 * e)
            .collect(),
        a: with_acceleration.then(|| rec.acc.clone()),
    };
    let opts = IdentifyOptions {
        r: 0.015,
        l: 0.1,
        flywheel_mass: 1.787,
        flywheel_radius: 0.13,
        x_b0_guess: None,
        half_window: None,
    };
    (data, opts)
}

fn check_recovers(with_acceleration: bool) {
    let (data, opts) = synthetic(with_acceleration);
    let fit = identify(&data, &opts).expect("the fit converges");
    for (name, est, se, truth) in [
        ("x_b0", fit.x_b0, fit.x_b0_se, TRUE_X_B0),
        (
            "I_m0",
            fit.crankshaft_inertia,
            fit.crankshaft_inertia_se,
            TRUE_I_M0,
        ),
        ("f_c", fit.friction, fit.friction_se, TRUE_F_C),
    ] {
        assert!(
            se > 0.0 && se < 0.05 * truth.abs(),
            "{name}: standard error {se}"
        );
        assert!(
            (est - truth).abs() < 3.0 * se,
            "{name}: {est} vs {truth} (standard error {se})"
        );
    }
    // The noise, plus the friction's sign at the turning points (where x' = 0 exactly).
    assert!(
        (fit.rms - 2.0).abs() < 0.15,
        "residual rms {} vs the 2 N noise",
        fit.rms
    );
    assert_eq!(fit.differentiated, !with_acceleration);
}

#[test]
fn identification_recovers_known_parameters_within_standard_errors() {
    check_recovers(true);
}

#[test]
fn identification_from_displacement_only_recovers_them_too() {
    check_recovers(false);
}

fn csv_error(text: &str) -> String {
    match TestData::from_csv(text, "data.csv") {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

fn rows(n: usize) -> String {
    (0..n)
        .map(|i| format!("{},{},{}\n", 0.01 * i as f64, 0.001 * i as f64, 1.0))
        .collect()
}

#[test]
fn malformed_csv_names_the_line_and_column() {
    let e = csv_error(&format!("t,x\n{}", "0,0\n".repeat(30)));
    assert!(e.contains("no column `f`"), "{e}");
    let e = csv_error(&format!("t,x,f\n{}0.5,abc,1\n", rows(25)));
    assert!(
        e.contains("line 27") && e.contains("column `x`") && e.contains("abc"),
        "{e}"
    );
    let e = csv_error(&format!("t,x,f\n{}0.5,0.1,NaN\n", rows(25)));
    assert!(
        e.contains("line 27") && e.contains("column `f`") && e.contains("finite"),
        "{e}"
    );
    let e = csv_error(&format!("t,x,f\n{}", rows(5)));
    assert!(
        e.contains("5 data rows") && e.contains("at least 20"),
        "{e}"
    );
    let e = csv_error(&format!("t,x,f\n{}0.0,0.1,1\n", rows(25)));
    assert!(
        e.contains("line 27") && e.contains("column `t`") && e.contains("does not increase"),
        "{e}"
    );
    let e = csv_error(&format!("t,x,f\n{}0.5,0.1\n", rows(25)));
    assert!(e.contains("line 27"), "{e}");
}

#[test]
fn identification_rejects_impossible_geometry() {
    let (data, mut opts) = synthetic(true);
    opts.l = 0.01; // l <= r
    assert!(matches!(
        identify(&data, &opts),
        Err(IdentifyError::Model(_))
    ));
}

#[test]
fn identify_command_fits_a_csv_and_rejects_a_bad_one() {
    let (data, _) = synthetic(false);
    let dir = std::env::temp_dir().join(format!("crank-identify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("test.csv");
    let mut text = String::from("t,x,f\n");
    for i in 0..data.t.len() {
        text.push_str(&format!(
            "{:e},{:e},{:e}\n",
            data.t[i], data.x[i], data.f[i]
        ));
    }
    std::fs::write(&good, &text).unwrap();
    let run = |path: &std::path::Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_crank"))
            .args([
                "identify",
                path.to_str().unwrap(),
                "--r",
                "0.015",
                "--l",
                "0.1",
            ])
            .args([
                "--flywheel-mass",
                "1.787",
                "--flywheel-radius",
                "0.13",
                "--json",
            ])
            .output()
            .unwrap()
    };
    let out = run(&good);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fit: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let x_b0 = fit["x_b0"].as_f64().unwrap();
    assert!(
        (x_b0 - TRUE_X_B0).abs() < 3.0 * fit["x_b0_se"].as_f64().unwrap(),
        "{fit}"
    );
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, text.replacen("\n0e0,", "\nzero,", 1)).unwrap();
    let out = run(&bad);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("line 2") && err.contains("column `t`"),
        "{err}"
    );
}
