//! The design of a mechanical network's parameters: the gradients of its critical points
//! against central differences of the whole evaluation, the classic (linear) TID's optimum
//! against a direct minimax of its exact complex frequency response, and bad problems refused
//! by name.

use crate::common::crank_tid;
use crank_inerter::branch::FrcRequest;
use crank_inerter::hb::{Harmonics, HbOptions};
use crank_inerter::model::network::SystemSpec;
use crank_inerter::optimise::system::{system_starts, PointKind, Quantity};
use crank_inerter::optimise::{
    multi_start, DesignSpace, DesignVariable, OptimiseError, OutputLimit, SqpOptions, SystemDesign,
    SystemEvaluation,
};

/// The classic TID on the primary of studies/systems/tid_primary.toml: k_d and c_d free,
/// inertance b = 0.1.
const CLASSIC: &str = r#"
units = "nondimensional"
[parameters]
force = 0.05
k_d = 0.0826446
c_d = 0.0305191
[[nodes]]
name = "primary"
mass = 1.0
[[nodes]]
name = "device"
mass = 0.0
[[elements]]
kind = "spring"
between = ["primary", "ground"]
k = 1.0
[[elements]]
kind = "damper"
between = ["primary", "ground"]
c = 0.02
[[elements]]
kind = "spring"
between = ["primary", "device"]
k = "k_d"
[[elements]]
kind = "damper"
between = ["primary", "device"]
c = "c_d"
[[elements]]
kind = "inerter"
between = ["device", "ground"]
b = 0.1
[excitation]
kind = "force"
forces = [{ node = "primary", amplitude = "force" }]
[[outputs]]
kind = "displacement"
name = "primary_peak"
node = "primary"
[[outputs]]
kind = "displacement"
name = "device_stroke"
node = "device"
"#;

fn band() -> FrcRequest {
    FrcRequest {
        omega_min: 0.6,
        omega_max: 1.4,
        ..FrcRequest::default()
    }
}

fn hb() -> HbOptions {
    let mut o = HbOptions {
        harmonics: Harmonics::Fixed(4),
        ..HbOptions::default()
    };
    o.continuation.max_step = 0.02;
    o
}

fn variable(parameter: &str, min: f64, max: f64) -> DesignVariable {
    DesignVariable {
        parameter: parameter.into(),
        min,
        max,
    }
}

fn classic(limits: Vec<OutputLimit>) -> Result<SystemDesign, OptimiseError> {
    let system: SystemSpec = toml::from_str(CLASSIC).expect("a valid system");
    let vars = vec![variable("k_d", 0.03, 0.15), variable("c_d", 0.005, 0.08)];
    SystemDesign::new(
        system,
        vars,
        "primary_peak".into(),
        limits,
        None,
        band(),
        hb(),
    )
}

/// The value of the critical point of quantity q and kind `kind` nearest `omega`.
fn matching(e: &SystemEvaluation, q: Quantity, kind: PointKind, omega: f64) -> f64 {
    let near = |c: &&crank_inerter::optimise::system::SystemCritical| (c.omega - omega).abs();
    e.candidates
        .iter()
        .filter(|c| c.quantity == q && c.kind == kind)
        .min_by(|a, b| near(a).total_cmp(&near(b)))
        .map(|c| c.value)
        .expect("a matching critical point")
}

/// Checks every regular critical point's IFT gradient (the smooth maxima and the band edges
/// of each quantity) against differences of the whole evaluation: central, or one-sided where
/// z_k sits at a bound.
fn check_gradients(p: &SystemDesign, z: &[f64]) {
    let mut e = p.evaluate(z).expect("evaluates");
    p.gradients(&mut e);
    let regular: Vec<_> = e
        .candidates
        .iter()
        .filter(|c| c.kind != PointKind::End)
        .collect();
    assert!(regular.iter().any(|c| c.kind == PointKind::Interior));
    assert!(regular.iter().any(|c| c.quantity == Quantity::DeadPoint));
    let h = 1e-4;
    let shifted = |k: usize, s: f64| {
        let mut zz = z.to_vec();
        zz[k] += s * h;
        p.evaluate(&zz).expect("evaluates")
    };
    for k in 0..z.len() {
        let (up, down) = match z[k] {
            t if t + h > 1.0 => (0.0, -1.0),
            t if t - h < 0.0 => (1.0, 0.0),
            _ => (1.0, -1.0),
        };
        let (eu, ed) = (shifted(k, up), shifted(k, down));
        for c in &regular {
            let g = c.gradient.as_ref().expect("an IFT gradient");
            let value = |e: &SystemEvaluation| matching(e, c.quantity, c.kind, c.omega);
            let fd = (value(&eu) - value(&ed)) / ((up - down) * h);
            let scale = g.iter().fold(1e-3f64, |a, v| a.max(v.abs()));
            // One-sided differences are first order: h times the curvature.
            let tol = if up - down < 2.0 { 2e-3 } else { 5e-4 };
            assert!(
                (g[k] - fd).abs() <= tol * scale,
                "{:?} {:?} at Omega {}, d/dz_{k}: IFT {} against differences {fd}",
                c.quantity,
                c.kind,
                c.omega,
                g[k]
            );
        }
    }
}

#[test]
fn ift_gradients_of_the_crank_tid_agree_with_differences_of_the_whole_evaluation() {
    let p = crank_tid();
    // The design as given, a detuned one, and the committed optimum (I at its upper bound).
    for values in [
        [0.0826446, 0.0305191, 0.103],
        [0.0713, 0.0511, 0.0855],
        [
            0.09068785783796854,
            0.043077850462918316,
            0.10308204914618908,
        ],
    ] {
        check_gradients(&p, &p.scaled(&values));
    }
}

/// The exact response of the classic TID: |X_p| at Omega from the 2x2 complex system
/// (K - Omega^2 M + i Omega C) X = F.
fn exact_primary(k_d: f64, c_d: f64, w: f64) -> f64 {
    type C = (f64, f64);
    let c = |re: f64, im: f64| -> C { (re, im) };
    let mul = |a: C, b: C| -> C { (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0) };
    let sub = |a: C, b: C| -> C { (a.0 - b.0, a.1 - b.1) };
    let a11 = c(1.0 + k_d - w * w, w * (0.02 + c_d));
    let a12 = c(-k_d, -w * c_d);
    let a22 = c(k_d - 0.1 * w * w, w * c_d);
    let det = sub(mul(a11, a22), mul(a12, a12));
    // X_p = F a22 / det.
    let num = (0.05 * a22.0, 0.05 * a22.1);
    num.0.hypot(num.1) / det.0.hypot(det.1)
}

/// The largest |X_p| over [0.6, 1.4]: a grid of 4001 points, each local maximum refined by
/// golden section.
fn exact_peak(k_d: f64, c_d: f64) -> f64 {
    let n = 4001;
    let w = |i: usize| 0.6 + 0.8 * i as f64 / (n - 1) as f64;
    let v: Vec<f64> = (0..n).map(|i| exact_primary(k_d, c_d, w(i))).collect();
    let mut best = v[0].max(v[n - 1]);
    for i in 1..n - 1 {
        if v[i] >= v[i - 1] && v[i] >= v[i + 1] {
            let (mut a, mut b) = (w(i - 1), w(i + 1));
            for _ in 0..80 {
                let (c, d) = (b - 0.618 * (b - a), a + 0.618 * (b - a));
                if exact_primary(k_d, c_d, c) > exact_primary(k_d, c_d, d) {
                    b = d;
                } else {
                    a = c;
                }
            }
            best = best.max(exact_primary(k_d, c_d, 0.5 * (a + b)));
        }
    }
    best
}

/// Nelder-Mead on f from x0 with initial steps s.
fn nelder_mead(f: impl Fn(&[f64; 2]) -> f64, x0: [f64; 2], s: [f64; 2]) -> ([f64; 2], f64) {
    let mut simplex = [x0, [x0[0] + s[0], x0[1]], [x0[0], x0[1] + s[1]]];
    let mut vals = simplex.map(|x| f(&x));
    for _ in 0..2000 {
        let mut idx = [0, 1, 2];
        idx.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
        simplex = idx.map(|i| simplex[i]);
        vals = idx.map(|i| vals[i]);
        let centre = [
            0.5 * (simplex[0][0] + simplex[1][0]),
            0.5 * (simplex[0][1] + simplex[1][1]),
        ];
        let along = |t: f64| {
            [
                centre[0] + t * (simplex[2][0] - centre[0]),
                centre[1] + t * (simplex[2][1] - centre[1]),
            ]
        };
        let r = along(-1.0);
        let fr = f(&r);
        if fr < vals[0] {
            let e = along(-2.0);
            let fe = f(&e);
            (simplex[2], vals[2]) = if fe < fr { (e, fe) } else { (r, fr) };
        } else if fr < vals[1] {
            (simplex[2], vals[2]) = (r, fr);
        } else {
            let c = along(0.5);
            let fc = f(&c);
            if fc < vals[2] {
                (simplex[2], vals[2]) = (c, fc);
            } else {
                let best = simplex[0];
                for i in 1..3 {
                    simplex[i] = std::array::from_fn(|k| best[k] + 0.5 * (simplex[i][k] - best[k]));
                    vals[i] = f(&simplex[i]);
                }
            }
        }
        if (vals[2] - vals[0]).abs() < 1e-15 {
            break;
        }
    }
    (simplex[0], vals[0])
}

#[test]
fn the_classic_tid_design_is_the_minimax_of_its_exact_frequency_response() {
    let p = classic(Vec::new()).expect("a valid problem");
    let starts = system_starts(&p, 2);
    let opt = multi_start(&p, starts, &SqpOptions::default(), &|| {}).expect("runs");
    assert!(opt.feasible);
    let best = &opt.best.best;
    let (k_d, c_d) = (best.values[0], best.values[1]);
    // The HB peak is the exact response's (linear: one harmonic is exact).
    let exact_here = exact_peak(k_d, c_d);
    assert!(
        (best.peak - exact_here).abs() < 1e-9 * exact_here,
        "HB peak {} against the exact {exact_here}",
        best.peak
    );
    let (x, direct) = nelder_mead(
        |x| exact_peak(x[0], x[1]),
        [0.0826446, 0.0305191],
        [0.01, 0.005],
    );
    assert!(
        (best.peak - direct).abs() < 1e-5 * direct,
        "SQP peak {} at k_d {k_d}, c_d {c_d}; direct minimax {direct} at {x:?}",
        best.peak
    );
    assert!((k_d - x[0]).abs() < 2e-3 * x[0] && (c_d - x[1]).abs() < 2e-2 * x[1]);
}

#[test]
fn a_stroke_limit_on_the_classic_tid_holds_at_its_optimum_and_costs_peak() {
    let free = classic(Vec::new()).expect("valid");
    let limited = classic(vec![OutputLimit {
        output: "device_stroke".into(),
        max: 0.5,
    }])
    .expect("valid");
    let run = |p: &SystemDesign| {
        let opt = multi_start(p, system_starts(p, 2), &SqpOptions::default(), &|| {});
        opt.expect("runs")
    };
    let (a, b) = (run(&free), run(&limited));
    assert!(b.feasible);
    let stroke = &b.best.best.limits[0];
    assert!(
        stroke.value <= 0.5 && stroke.value > 0.5 * (1.0 - 1e-4),
        "{stroke:?}"
    );
    assert!(b.best.active.contains(&"device_stroke".to_owned()));
    assert!(b.best.best.peak > a.best.best.peak);
}

#[test]
fn a_bad_system_design_is_refused_by_name_before_any_work() {
    let system: SystemSpec = toml::from_str(CLASSIC).expect("a valid system");
    let make = |vars: Vec<DesignVariable>, objective: &str, limits: Vec<OutputLimit>| {
        let e = SystemDesign::new(
            system.clone(),
            vars,
            objective.into(),
            limits,
            None,
            band(),
            hb(),
        )
        .expect_err("refused");
        e.to_string()
    };
    let ok = || vec![variable("k_d", 0.03, 0.15)];
    let m = make(vec![variable("k_dd", 0.0, 1.0)], "primary_peak", vec![]);
    assert!(
        m.contains("variables[0].parameter") && m.contains("k_d"),
        "{m}"
    );
    let m = make(vec![variable("k_d", 0.2, 0.1)], "primary_peak", vec![]);
    assert!(m.contains("variables[0].max"), "{m}");
    let m = make(
        vec![variable("k_d", 0.03, 0.15), variable("k_d", 0.03, 0.15)],
        "primary_peak",
        vec![],
    );
    assert!(
        m.contains("variables[1].parameter") && m.contains("once"),
        "{m}"
    );
    let m = make(ok(), "tip", vec![]);
    assert!(m.contains("objective") && m.contains("primary_peak"), "{m}");
    let bad_limit = vec![OutputLimit {
        output: "device_stroke".into(),
        max: -1.0,
    }];
    let m = make(ok(), "primary_peak", bad_limit);
    assert!(m.contains("limits[0].max"), "{m}");
    let m = make(vec![], "primary_peak", vec![]);
    assert!(m.contains("variables") && m.contains("1 to 16"), "{m}");
    // A dead-point margin where there is no crank inerter; other periods; no stability.
    let e = SystemDesign::new(
        system.clone(),
        ok(),
        "primary_peak".into(),
        vec![],
        Some(0.2),
        band(),
        hb(),
    )
    .expect_err("refused");
    assert!(e.to_string().contains("dead_point_margin") && e.to_string().contains("no crank"));
    for (opts, key) in [
        (HbOptions { cycle: 2, ..hb() }, "cycle"),
        (
            HbOptions {
                stability: crank_inerter::hb::StabilityMethod::None,
                ..hb()
            },
            "stability",
        ),
    ] {
        let e = SystemDesign::new(
            system.clone(),
            ok(),
            "primary_peak".into(),
            vec![],
            None,
            band(),
            opts,
        )
        .expect_err("refused");
        assert!(e.to_string().contains(key), "{e}");
    }
    let m = make(
        vec![variable("k_d", f64::NAN, 0.15)],
        "primary_peak",
        vec![],
    );
    assert!(m.contains("variables[0].min"), "{m}");
    // A parameter no element uses is no variable.
    let mut spare = system.clone();
    spare.parameters.insert("unused".into(), 1.0);
    let e = SystemDesign::new(
        spare,
        vec![variable("unused", 0.5, 2.0)],
        "primary_peak".into(),
        vec![],
        None,
        band(),
        hb(),
    )
    .expect_err("refused");
    assert!(e.to_string().contains("variables[0].parameter"), "{e}");
    // A crank inerter needs its dead-point margin stated, and an inertia that can be built
    // at each bound.
    let p = crank_tid();
    let mut vars = p.variables.clone();
    vars[2].min = -0.05;
    let e = SystemDesign::new(
        p.system.clone(),
        vars,
        p.objective.clone(),
        p.limits.clone(),
        p.dead_point_margin,
        p.request.clone(),
        p.hb.clone(),
    )
    .expect_err("refused");
    assert!(e.to_string().contains("variables[2].min"), "{e}");
    let e = SystemDesign::new(
        p.system.clone(),
        p.variables.clone(),
        p.objective.clone(),
        p.limits.clone(),
        None,
        p.request.clone(),
        p.hb.clone(),
    )
    .expect_err("refused");
    assert!(e.to_string().contains("dead_point_margin"), "{e}");
}

/// q(0) and dq/dtheta(0) of every degree of freedom from HB coefficients [c0, a1, b1, ...].
fn phase_zero_state(x: &[f64], dofs: usize) -> Vec<f64> {
    let per = x.len() / dofs;
    let (mut q, mut dq) = (Vec::new(), Vec::new());
    for block in x.chunks(per) {
        let pairs = block[1..].chunks(2);
        q.push(block[0] + pairs.clone().map(|p| p[0]).sum::<f64>());
        dq.push(
            pairs
                .enumerate()
                .map(|(k, p)| (k + 1) as f64 * p[1])
                .sum::<f64>(),
        );
    }
    q.extend(dq);
    q
}

#[test]
fn the_committed_crank_tid_optimum_is_converged_in_h_and_confirmed_by_time_integration() {
    use crank_inerter::sweep::{settle, Integrator, SweepOptions};
    let text = std::fs::read_to_string("figures/data/tid_design_summary.json").expect("committed");
    let summary: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let values: Vec<f64> = summary["variables"]
        .as_array()
        .expect("variables")
        .iter()
        .map(|v| v["optimum"].as_f64().expect("a number"))
        .collect();
    let p = crank_tid();
    let z = p.scaled(&values);
    let e = p.evaluate(&z).expect("evaluates");
    assert!((e.peak - summary["optimum"]["peak"].as_f64().unwrap()).abs() < 1e-12);
    assert!(e.max_violation <= 0.0, "the optimum meets its limits");
    // The same design at twice the harmonics: the peak and the stroke move by less than 1e-9.
    let mut finer = p.clone();
    finer.hb.harmonics = Harmonics::Fixed(32);
    let f = finer.evaluate(&z).expect("evaluates");
    assert!(
        (f.peak - e.peak).abs() < 1e-9 * e.peak,
        "{} {}",
        f.peak,
        e.peak
    );
    let (s, sf) = (e.limits[0].value, f.limits[0].value);
    assert!(
        (s - sf).abs() < 1e-9 * s,
        "stroke {s} at H 16, {sf} at H 32"
    );
    // Time integration from the HB state at the peak stays on it: the primary's largest
    // displacement over the settled period is the HB peak.
    let peak = e
        .candidates
        .iter()
        .find(|c| c.quantity == Quantity::Objective && c.value == e.peak)
        .expect("the peak's critical point");
    let net = p.network(&z).expect("builds");
    let opts = SweepOptions {
        integrator: Integrator::Rk4 {
            steps_per_period: Some(4000),
        },
        ..SweepOptions::default()
    };
    let state = phase_zero_state(&peak.state, 2);
    let point = settle(&net, peak.omega, &state, &opts)
        .expect("integrates")
        .expect("settles");
    let largest = point.y_max.abs().max(point.y_min.abs());
    assert_eq!(point.period, 1);
    assert!(
        (largest - e.peak).abs() < 1e-6 * e.peak,
        "time integration {largest} against HB {}",
        e.peak
    );
}
