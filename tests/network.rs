//! Mechanical networks through every solver, against independent truths: the one-node isolator
//! against the dedicated model, linear networks against their exact complex frequency
//! response, a 2-DOF Duffing chain by HB, shooting and sweeps (and an independent Python
//! shooting code, tests/reference/chain2.py), and a system with a Neimark-Sacker bifurcation
//! (tests/reference/ns.py) located by HB, confirmed by shooting and by a sweep that turns
//! quasi-periodic there.

use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions, StabilityMethod};
use crank_inerter::model::network::{Network, SystemSpec};
use crank_inerter::model::{ForcedSystem, NondimIsolator};
use crank_inerter::periodic::{harmonic_balance, shooting};
use crank_inerter::response::{EventKind, FrequencyResponse, ResponsePoint};
use crank_inerter::shooting::ShootingOptions;
use crank_inerter::sweep::{self, Integrator, SweepOptions};

fn network(text: &str) -> Network {
    let spec: SystemSpec = toml::from_str(text).expect("a valid system");
    spec.build().expect("builds")
}

fn request(lo: f64, hi: f64) -> FrcRequest {
    FrcRequest {
        omega_min: lo,
        omega_max: hi,
        ..FrcRequest::default()
    }
}

fn events(r: &FrequencyResponse, kind: EventKind) -> Vec<f64> {
    let mut v: Vec<f64> = r
        .branches
        .iter()
        .flat_map(|b| &b.events)
        .filter(|e| e.kind == kind)
        .map(|e| e.omega)
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

#[test]
fn the_one_node_system_is_fig15s_isolator() {
    let net: SystemSpec =
        toml::from_str(&std::fs::read_to_string("studies/systems/isolator.toml").unwrap()).unwrap();
    let net = net.build().unwrap();
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let opts = HbOptions {
        harmonics: Harmonics::Fixed(64),
        ..HbOptions::default()
    };
    let a = harmonic_balance(&iso, &FrcRequest::default(), &opts).unwrap();
    let b = harmonic_balance(&net, &FrcRequest::default(), &opts).unwrap();
    assert_eq!(a.outputs, b.outputs);
    assert_eq!(a.branches.len(), b.branches.len());
    for (x, y) in a.branches.iter().zip(&b.branches) {
        assert_eq!(x.events.len(), y.events.len());
        for (e, f) in x.events.iter().zip(&y.events) {
            assert_eq!(e.kind, f.kind);
            assert!(
                (e.omega - f.omega).abs() < 1e-10,
                "{:?} {} {}",
                e.kind,
                e.omega,
                f.omega
            );
            assert!((e.point.output(0) - f.point.output(0)).abs() < 1e-9 * e.point.output(0));
        }
        for (p, q) in x.points.iter().zip(&y.points) {
            assert!((p.output(0) - q.output(0)).abs() < 1e-9 * p.output(0));
            assert_eq!(p.stable, q.stable);
        }
    }
}

/// The exact steady response (a_j, b_j) of q = a cos + b sin of a linear system.
fn exact(net: &Network, omega: f64) -> Vec<f64> {
    crank_inerter::model::system::linear_response(net, omega)
        .into_iter()
        .map(|(a, b)| a.hypot(b))
        .collect()
}

const TWO_DOF: &str = r#"
nodes = [{ name = "a", mass = 1.0 }, { name = "b", mass = 0.5 }]
[[elements]]
kind = "spring"
between = ["a", "ground"]
k = 1.0
[[elements]]
kind = "spring"
between = ["a", "b"]
k = 0.6
[[elements]]
kind = "damper"
between = ["a", "ground"]
c = 0.05
[[elements]]
kind = "damper"
between = ["b", "a"]
c = 0.03
[[elements]]
kind = "inerter"
between = ["b", "ground"]
b = 0.2
[excitation]
kind = "force"
forces = [{ node = "a", amplitude = 0.1 }, { node = "b", amplitude = 0.05, phase_deg = 30.0 }]
"#;

#[test]
fn forces_that_all_vanish_are_refused_naming_the_key() {
    let zero = TWO_DOF
        .replace("amplitude = 0.1", "amplitude = 0.0")
        .replace("amplitude = 0.05", "amplitude = 0.0");
    let spec: SystemSpec = toml::from_str(&zero).expect("parses");
    let e = spec.build().unwrap_err().to_string();
    assert!(
        e.contains("excitation.forces") && e.contains("non-zero"),
        "{e}"
    );
}

#[test]
fn a_linear_two_dof_network_has_its_exact_complex_response() {
    let net = network(TWO_DOF);
    assert_eq!(net.dofs(), 2);
    let opts = HbOptions {
        harmonics: Harmonics::Fixed(3),
        ..HbOptions::default()
    };
    let r = harmonic_balance(&net, &request(0.2, 3.0), &opts).unwrap();
    let mut checked = 0;
    for p in r.branches.iter().flat_map(|b| &b.points) {
        let x = exact(&net, p.omega);
        for (j, xj) in x.iter().enumerate() {
            assert!((p.amplitude(j) - xj).abs() < 1e-10 * xj, "{} {j}", p.omega);
        }
        assert!(p.stable);
        checked += 1;
    }
    assert!(checked > 20);
    // The exact amplitude from the complex response itself, by hand at one frequency:
    // (K - w^2 M + i w C) X = F with M = [[1, 0], [0, 0.7]], C = [[0.08, -0.03], [-0.03, 0.03]],
    // K = [[1.6, -0.6], [-0.6, 0.6]].
    let w: f64 = 1.3;
    let z = |re: f64, im: f64| (re, im);
    let a11 = z(1.6 - w * w, 0.08 * w);
    let a12 = z(-0.6, -0.03 * w);
    let a22 = z(0.6 - 0.7 * w * w, 0.03 * w);
    let f2 = (
        0.05 * 30f64.to_radians().cos(),
        0.05 * 30f64.to_radians().sin(),
    );
    let mul = |p: (f64, f64), q: (f64, f64)| (p.0 * q.0 - p.1 * q.1, p.0 * q.1 + p.1 * q.0);
    let sub = |p: (f64, f64), q: (f64, f64)| (p.0 - q.0, p.1 - q.1);
    let div = |p: (f64, f64), q: (f64, f64)| {
        let d = q.0 * q.0 + q.1 * q.1;
        ((p.0 * q.0 + p.1 * q.1) / d, (p.1 * q.0 - p.0 * q.1) / d)
    };
    let det = sub(mul(a11, a22), mul(a12, a12));
    let x1 = div(sub(mul((0.1, 0.0), a22), mul(a12, f2)), det);
    let x2 = div(sub(mul(a11, f2), mul(a12, (0.1, 0.0))), det);
    let e = exact(&net, w);
    assert!((e[0] - x1.0.hypot(x1.1)).abs() < 1e-12 && (e[1] - x2.0.hypot(x2.1)).abs() < 1e-12);
}

const CHAIN: &str = r#"
nodes = [{ name = "q1", mass = 1.0 }, { name = "q2", mass = 1.0 }]
[[elements]]
kind = "spring"
between = ["q1", "ground"]
k = 1.0
[[elements]]
kind = "spring"
between = ["q2", "q1"]
k = 1.0
[[elements]]
kind = "damper"
between = ["q1", "ground"]
c = 0.02
[[elements]]
kind = "damper"
between = ["q2", "q1"]
c = 0.02
[[elements]]
kind = "cubic_spring"
between = ["q1", "ground"]
k3 = 0.5
[excitation]
kind = "force"
forces = [{ node = "q1", amplitude = 0.1 }]
"#;

#[test]
fn a_duffing_chain_agrees_by_hb_shooting_sweeps_and_an_independent_code() {
    let net = network(CHAIN);
    let req = request(0.3, 2.0);
    let hb_opts = HbOptions {
        harmonics: Harmonics::Fixed(12),
        ..HbOptions::default()
    };
    let hb = harmonic_balance(&net, &req, &hb_opts).unwrap();
    let sh = shooting(&net, &req, &ShootingOptions::default()).unwrap();
    // Four folds, the independent shooting code's to 1e-8 (tests/reference/chain2.py).
    let reference = [
        0.675325567206,
        0.775554822596,
        1.675377978695,
        1.686066448319,
    ];
    for r in [&hb, &sh] {
        let f = events(r, EventKind::Fold);
        assert_eq!(f.len(), 4, "{} {f:?}", r.method);
        for (a, b) in f.iter().zip(reference) {
            assert!((a - b).abs() < 1e-8, "{}: fold {a} vs {b}", r.method);
        }
        assert!(events(r, EventKind::PeriodDoubling).is_empty());
        assert!(events(r, EventKind::NeimarkSacker).is_empty());
    }
    // Point by point: HB re-solved at each shooting point's frequency, from the HB point nearest
    // in (Omega, amplitude), has the shooting amplitudes (1e-6) and stability (away from the
    // folds, where the stability changes).
    let mut compared = 0;
    for b in &sh.branches {
        for p in b.points.iter().step_by(4) {
            let near = hb
                .branches
                .iter()
                .flat_map(|b| &b.points)
                .min_by(|u, v| {
                    let d = |w: &ResponsePoint| {
                        (w.omega - p.omega).abs() + (w.amplitude(0) - p.amplitude(0)).abs()
                    };
                    d(u).total_cmp(&d(v))
                })
                .unwrap();
            // Newton from a neighbour may fail next to a fold: those points are not compared.
            let Some(q) = hb_at(&net, &near.state, p.omega) else {
                continue;
            };
            for j in 0..2 {
                assert!(
                    (q.q_max[j] - p.q_max[j]).abs() < 1e-6 * (1.0 + q.q_max[j]),
                    "Omega {} dof {j}: HB {} vs shooting {}",
                    p.omega,
                    q.q_max[j],
                    p.q_max[j]
                );
            }
            if reference.iter().all(|f| (f - p.omega).abs() > 1e-3) {
                assert_eq!(near.stable, p.stable, "Omega {}", p.omega);
            }
            compared += 1;
        }
    }
    assert!(compared > 20, "{compared}");
    // A sweep settles on the stable responses: below the first resonance, between the modes
    // and above the second, its amplitude is the HB branch's to 1e-6.
    for omega in [0.4, 1.2, 1.8] {
        let opts = SweepOptions {
            integrator: Integrator::Adaptive { rtol: 1e-11 },
            steady_tol: 1e-11,
            ..SweepOptions::default()
        };
        let p = sweep::settle(&net, omega, &[0.0; 4], &opts)
            .unwrap()
            .unwrap();
        let hbp = hb
            .branches
            .iter()
            .flat_map(|b| b.points.windows(2))
            .find(|w| (w[0].omega - omega) * (w[1].omega - omega) <= 0.0 && w[0].stable)
            .unwrap();
        let q = hb_at(&net, &hbp[0].state, omega).unwrap();
        assert!(
            (p.y_max - q.q_max[0]).abs() < 1e-6,
            "{omega}: {} vs {}",
            p.y_max,
            q.q_max[0]
        );
        assert_eq!(p.period, 1);
    }
}

const SINK: &str = r#"
nodes = [{ name = "primary", mass = 1.0 }, { name = "sink", mass = 0.05 }]
[[elements]]
kind = "spring"
between = ["primary", "ground"]
k = 1.0
[[elements]]
kind = "damper"
between = ["primary", "ground"]
c = 0.02
[[elements]]
kind = "damper"
between = ["primary", "sink"]
c = 0.01
[[elements]]
kind = "cubic_spring"
between = ["primary", "sink"]
k3 = 1.0
[excitation]
kind = "force"
forces = [{ node = "primary", amplitude = 0.005 }]
"#;

#[test]
fn a_neimark_sacker_point_is_located_by_hb_and_confirmed_by_shooting_and_a_sweep() {
    let net = network(SINK);
    let req = request(0.9, 1.1);
    let opts = HbOptions {
        harmonics: Harmonics::Fixed(9),
        ..HbOptions::default()
    };
    let hb = harmonic_balance(&net, &req, &opts).unwrap();
    let ns: Vec<_> = hb
        .branches
        .iter()
        .flat_map(|b| &b.events)
        .filter(|e| e.kind == EventKind::NeimarkSacker)
        .collect();
    assert_eq!(ns.len(), 2, "{:?}", events(&hb, EventKind::NeimarkSacker));
    // The independent shooting code (tests/reference/ns.py): NS at 0.996695438790 (ratio
    // 0.1182237550) and 1.020948134390 (0.1180965965).
    let reference = [
        (0.996695438790, 0.1182237550),
        (1.020948134390, 0.1180965965),
    ];
    for (e, (w, ratio)) in ns.iter().zip(reference) {
        assert!(e.located);
        assert!((e.omega - w).abs() < 1e-6, "HB NS {} vs {w}", e.omega);
        let got = e.frequency_ratio.expect("a frequency ratio");
        assert!((got.abs() - ratio).abs() < 1e-5, "{got} vs {ratio}");
    }
    // Two degrees of freedom: Hill's four exponents meet Liouville's formula (their real parts
    // sum to minus the period mean of tr(M_e^-1 C_e), the N-DOF trace by dense solves) at
    // every point, so the located pair is the orbit's (measured: 1.0e-10 at most).
    let mut worst = 0.0f64;
    for p in hb.branches.iter().flat_map(|b| &b.points) {
        let s = crank_inerter::hb::outputs::hill_exponents(&net, 9, &p.state, p.omega)
            .unwrap()
            .expect("Hill exponents");
        worst = worst.max(s.liouville_defect.expect("a regular mass matrix"));
    }
    assert!(worst < 1e-6, "largest Liouville defect {worst:e}");
    // Shooting locates the same points: a complex pair crosses |mu| = 1 at the same Omega.
    let sh = shooting(&net, &req, &ShootingOptions::default()).unwrap();
    let ns_sh = events(&sh, EventKind::NeimarkSacker);
    assert_eq!(ns_sh.len(), 2);
    for (a, (w, _)) in ns_sh.iter().zip(reference) {
        assert!((a - w).abs() < 1e-6, "shooting NS {a} vs {w}");
    }
    for e in sh.branches.iter().flat_map(|b| &b.events) {
        if e.kind == EventKind::NeimarkSacker {
            let pair = e.point.multipliers.iter().filter(|m| m.1.abs() > 1e-6);
            assert!(pair.clone().count() >= 2);
            for m in pair.take(2) {
                assert!((m.0.hypot(m.1) - 1.0).abs() < 1e-6);
            }
        }
    }
    // Just past the first point a time integration does not settle on a periodic response:
    // its Poincare points fill a closed curve about the unstable orbit.
    let omega = 0.99694;
    let hbp = hb
        .branches
        .iter()
        .flat_map(|b| b.points.windows(2))
        .find(|w| (w[0].omega - omega) * (w[1].omega - omega) <= 0.0)
        .unwrap();
    let mut problem =
        crank_inerter::hb::HbProblem::new(&net, 9, 0.01, StabilityMethod::Hill).unwrap();
    let mut x = hbp[0].state.clone();
    crank_inerter::continuation::newton(&mut problem, &mut x, omega, &Default::default()).unwrap();
    let fixed = poincare_state(&x, 2, omega);
    let start: Vec<f64> = fixed
        .iter()
        .enumerate()
        .map(|(i, v)| v + if i == 1 { 1e-4 } else { 0.0 })
        .collect();
    let points = poincare_points(&net, omega, &start, 6000, 2000);
    let dist: Vec<f64> = points
        .iter()
        .map(|p| {
            p.iter()
                .zip(&fixed)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    let (lo, hi) = dist
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), d| (a.min(*d), b.max(*d)));
    // A closed curve about the fixed point: away from it (not a point), bounded (not a blow-up),
    // and no point repeats with a short period.
    assert!(lo > 1e-4 && hi < 0.05, "distances {lo} .. {hi}");
    for p in 1..30 {
        let d = points[points.len() - 1]
            .iter()
            .zip(&points[points.len() - 1 - p])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(d > 1e-6, "period {p} repeats");
    }
}

/// The state (q, dq/dtheta) at phase 0 of HB coefficients (one block per degree of freedom).
fn poincare_state(x: &[f64], dofs: usize, _omega: f64) -> Vec<f64> {
    let m = x.len() / dofs;
    let h = (m - 1) / 2;
    let mut z = vec![0.0; 2 * dofs];
    for j in 0..dofs {
        let b = &x[j * m..(j + 1) * m];
        z[j] = b[0] + (1..=h).map(|k| b[2 * k - 1]).sum::<f64>();
        z[dofs + j] = (1..=h).map(|k| k as f64 * b[2 * k]).sum::<f64>();
    }
    z
}

/// The last `keep` of `periods` once-per-period states from z by RK4 (2000 steps a period).
fn poincare_points(
    net: &Network,
    omega: f64,
    z: &[f64],
    periods: usize,
    keep: usize,
) -> Vec<Vec<f64>> {
    let opts = SweepOptions {
        integrator: Integrator::Rk4 {
            steps_per_period: Some(2000),
        },
        min_periods: 1,
        max_periods: 3,
        ..SweepOptions::default()
    };
    let mut out = Vec::new();
    let mut state = z.to_vec();
    for k in 0..periods {
        state = sweep::advance(net, omega, &state, &opts).unwrap().unwrap();
        if k + keep >= periods {
            out.push(state.clone());
        }
    }
    out
}

/// HB (H = 24) solved at omega by Newton from the coefficients x0: its outputs, if it converges.
fn hb_at(net: &Network, x0: &[f64], omega: f64) -> Option<ResponsePoint> {
    // H = 12 truncates the peak amplitude at 2e-6; H = 24 is converged to well below 1e-6.
    let h = 24;
    let mut x = crank_inerter::hb::resize(x0, 2, h);
    let mut problem =
        crank_inerter::hb::HbProblem::new(net, h, 0.01, StabilityMethod::Hill).unwrap();
    crank_inerter::continuation::newton(&mut problem, &mut x, omega, &Default::default()).ok()?;
    Some(problem.outputs(&x, omega))
}

/// The curves of studies/tid.toml.
fn tid_curves() -> Vec<crank_inerter::study::frc::FrcSpec> {
    match crank_inerter::study::StudyFile::read(std::path::Path::new("studies/tid.toml")) {
        Ok(crank_inerter::study::StudyFile::Systems(s)) => s.curves,
        other => panic!("studies/tid.toml is a system_responses study: {other:?}"),
    }
}

#[test]
fn the_classic_tid_has_its_exact_complex_response() {
    let curves = tid_curves();
    let classic = curves.iter().find(|c| c.label == "classic TID").unwrap();
    let net = classic.network().unwrap().unwrap();
    assert_eq!(net.dofs(), 2, "primary and the massless device node");
    let r = classic.run().unwrap();
    // By hand: z = k_d + i w c_d, X = F / (1 - w^2 + 0.02 i w + z - z^2 / (z - b w^2)),
    // D = z X / (z - b w^2).
    let (kd, cd, b, f) = (0.0826446, 0.0305191, 0.1, 0.05);
    type C = (f64, f64);
    let mul = |p: C, q: C| (p.0 * q.0 - p.1 * q.1, p.0 * q.1 + p.1 * q.0);
    let div = |p: C, q: C| {
        let d = q.0 * q.0 + q.1 * q.1;
        ((p.0 * q.0 + p.1 * q.1) / d, (p.1 * q.0 - p.0 * q.1) / d)
    };
    let mut checked = 0;
    for p in r.branches.iter().flat_map(|b| &b.points) {
        let w = p.omega;
        let z = (kd, w * cd);
        let s = (kd - b * w * w, w * cd);
        let zz = div(mul(z, z), s);
        let den = (1.0 - w * w + z.0 - zz.0, 0.02 * w + z.1 - zz.1);
        let x = div((f, 0.0), den);
        let d = div(mul(z, x), s);
        let (xa, da) = (x.0.hypot(x.1), d.0.hypot(d.1));
        assert!((p.amplitude(0) - xa).abs() < 1e-10 * xa, "primary at {w}");
        assert!((p.amplitude(1) - da).abs() < 1e-10 * da, "device at {w}");
        assert!(p.stable);
        checked += 1;
    }
    assert!(checked > 15, "{checked} points");
}

#[test]
fn a_crank_tid_at_small_stroke_is_the_classic_tid() {
    // The crank's inertance I a(u) equals I a(0) = b at u = 0, so as the forcing goes to zero
    // its response tends to the classic TID's (the first harmonics' relative difference of order
    // stroke^2).
    let curves = tid_curves();
    let pick = |label: &str| curves.iter().find(|c| c.label.starts_with(label)).unwrap();
    let mut crank = pick("crank TID").clone();
    let mut classic = pick("classic TID").clone();
    let mut worst = [0.0f64; 2];
    for (i, force) in [1e-3, 1e-4].into_iter().enumerate() {
        for c in [&mut crank, &mut classic] {
            c.parameters.insert("force".into(), force);
        }
        let (a, b) = (
            crank.network().unwrap().unwrap(),
            classic.network().unwrap().unwrap(),
        );
        for omega in [0.8, 0.9, 1.0, 1.1] {
            let (pa, pb) = (hb_at(&a, &[], omega), hb_at(&b, &[], omega));
            let (pa, pb) = (pa.unwrap(), pb.unwrap());
            // The first harmonic (the peak also sees the crank's quadratic offset, of order
            // stroke^2 against an amplitude of order stroke: first order in the forcing).
            let h1 = |p: &ResponsePoint| p.state[1].hypot(p.state[2]);
            let rel = (h1(&pa) - h1(&pb)).abs() / h1(&pb);
            worst[i] = worst[i].max(rel);
        }
    }
    assert!(worst[1] < 1e-4, "{worst:?}");
    // Quadratic in the stroke: ten times less forcing, about a hundred times closer.
    assert!(worst[0] / worst[1] > 50.0, "{worst:?}");
}

#[test]
fn names_that_are_not_identifiers_are_refused_naming_the_key() {
    for (text, key) in [
        (
            TWO_DOF.replacen("name = \"a\"", "name = \"../x\"", 1),
            "nodes[0].name",
        ),
        (
            TWO_DOF.replacen("kind = \"spring\"", "kind = \"spring\"\nname = \"k,1\"", 1),
            "elements[0].name",
        ),
    ] {
        let spec: SystemSpec = toml::from_str(&text).expect("parses");
        let e = spec.build().expect_err("refused").to_string();
        assert!(e.contains(key) && e.contains("letters, digits"), "{e}");
    }
}
