//! Stability by Hill's method against independent truth: the closed-form single-harmonic Duffing
//! folds (at H = 1 the approximation changes stability there and nowhere else), the exact
//! Floquet exponents of the linear oscillator, the monodromy at converged H on Fig. 15 in
//! both coordinates, and Liouville's formula (the exponents' real parts sum to minus the period
//! mean of tr(M_e^-1 C_e)), which also rules out a Neimark-Sacker point in one degree of freedom.

use crank_inerter::hb::{self, FrcRequest, Harmonics, HbOptions, StabilityMethod};
use crank_inerter::model::{CrankAngleIsolator, Duffing, Linear, NondimIsolator};
use crank_inerter::periodic::{harmonic_balance, StartPoint};
use crank_inerter::response::{EventKind, FrequencyResponse};

fn request(lo: f64, hi: f64) -> FrcRequest {
    FrcRequest {
        omega_min: lo,
        omega_max: hi,
        limit_margin: 0.01,
        starts: Vec::new(),
    }
}

fn options(h: Harmonics, stability: StabilityMethod) -> HbOptions {
    HbOptions {
        harmonics: h,
        stability,
        ..HbOptions::default()
    }
}

/// The single-harmonic fold (A^2 = p, Omega^2 = s) nearest a guess, by Newton on
/// G = p [(k - s)^2 + 4 xi^2 s] - F^2 = 0 and dG/dp = 0, k = 1 + 3 alpha p / 4.
fn closed_form_fold(d: &Duffing, amp: f64, omega: f64) -> f64 {
    let (a, x2) = (d.alpha, 4.0 * d.xi * d.xi);
    let (mut p, mut s) = (amp * amp, omega * omega);
    for _ in 0..60 {
        let u = 1.0 + 0.75 * a * p - s;
        let g = p * (u * u + x2 * s) - d.forcing * d.forcing;
        let gp = u * u + x2 * s + 1.5 * a * p * u;
        let (g_p, g_s) = (gp, p * (-2.0 * u + x2));
        let (gp_p, gp_s) = (3.0 * a * u + 1.125 * a * a * p, -2.0 * u + x2 - 1.5 * a * p);
        let det = g_p * gp_s - g_s * gp_p;
        let dp = (g * gp_s - g_s * gp) / det;
        let ds = (g_p * gp - gp_p * g) / det;
        p -= dp;
        s -= ds;
        if dp.abs() < 1e-16 * p.abs() && ds.abs() < 1e-16 * s {
            break;
        }
    }
    s.sqrt()
}

/// Checks that every change of stability between neighbouring points of a branch is a fold
/// located between them, and returns the fold frequencies.
fn stability_changes_only_at_folds(r: &FrequencyResponse) -> Vec<f64> {
    let mut folds = Vec::new();
    for b in &r.branches {
        for e in &b.events {
            assert_eq!(
                e.kind,
                EventKind::Fold,
                "event {:?} at Omega {} that the single-harmonic theory does not have",
                e.kind,
                e.omega
            );
            folds.push(e.omega);
        }
        for (i, w) in b.points.windows(2).enumerate() {
            if w[0].stable != w[1].stable {
                assert!(
                    b.events.iter().any(|e| e.after == i),
                    "stability changes between Omega {} and {} with no fold there",
                    w[0].omega,
                    w[1].omega
                );
            }
        }
    }
    folds
}

fn duffing_h1_changes_stability_at_its_closed_form_folds(d: Duffing, lo: f64, hi: f64) {
    let r = harmonic_balance(
        &d,
        &request(lo, hi),
        &options(Harmonics::Fixed(1), StabilityMethod::Hill),
    )
    .unwrap();
    let folds = stability_changes_only_at_folds(&r);
    assert_eq!(folds.len(), 2, "two folds, found {folds:?}");
    for e in r.branches.iter().flat_map(|b| &b.events) {
        let exact = closed_form_fold(&d, e.point.y_max(), e.omega);
        assert!(
            (e.omega - exact).abs() < 1e-9,
            "fold {} vs closed form {exact}",
            e.omega
        );
    }
    // The middle (saddle) branch is unstable throughout, the other two stable: the flags flip
    // at both folds, so a branch traced through both has exactly two changes.
    let flips: usize = r
        .branches
        .iter()
        .map(|b| {
            b.points
                .windows(2)
                .filter(|w| w[0].stable != w[1].stable)
                .count()
        })
        .sum();
    assert_eq!(flips, 2);
}

#[test]
fn duffing_at_h1_changes_stability_only_at_the_closed_form_folds() {
    let d = Duffing {
        xi: 0.025,
        alpha: 0.1,
        forcing: 0.18,
    };
    duffing_h1_changes_stability_at_its_closed_form_folds(d, 0.5, 1.6);
    let exact = [
        closed_form_fold(&d, 1.08, 1.1155859),
        closed_form_fold(&d, 2.84, 1.2675370),
    ];
    assert!((exact[0] - 1.1155859).abs() < 1e-7 && (exact[1] - 1.2675370).abs() < 1e-7);
}

#[test]
fn lightly_damped_strong_duffing_at_h1_changes_stability_only_at_its_folds() {
    let d = Duffing {
        xi: 0.005,
        alpha: 1.0,
        forcing: 0.01,
    };
    duffing_h1_changes_stability_at_its_closed_form_folds(d, 0.5, 1.6);
}

#[test]
fn monodromy_along_a_truncated_orbit_reports_a_change_the_approximation_does_not_have() {
    // The reason for Hill's method: at H = 1 the RK4 monodromy integrates the variational
    // equation along an orbit that is not a solution and reports a spurious change near 1.2389.
    let d = Duffing {
        xi: 0.025,
        alpha: 0.1,
        forcing: 0.18,
    };
    let r = harmonic_balance(
        &d,
        &request(0.5, 1.6),
        &options(Harmonics::Fixed(1), StabilityMethod::Monodromy),
    )
    .unwrap();
    let extra: Vec<f64> = r
        .branches
        .iter()
        .flat_map(|b| &b.events)
        .filter(|e| e.kind != EventKind::Fold)
        .map(|e| e.omega)
        .collect();
    assert!(
        extra.iter().any(|w| (w - 1.2389).abs() < 2e-3),
        "expected the monodromy's spurious change near 1.2389, found {extra:?}"
    );
}

#[test]
fn linear_oscillator_exponents_are_exact() {
    for xi in [0.02, 0.1, 0.5] {
        let lin = Linear { xi, forcing: 0.3 };
        for omega in [0.3, 1.0, 2.7] {
            let (a, b) = lin.steady_state(omega);
            let h = 4;
            let mut x = vec![0.0; 2 * h + 1];
            x[1] = a;
            x[2] = b;
            let s = hb::outputs::hill_exponents(&lin, h, &x, omega)
                .unwrap()
                .expect("Hill exponents");
            let wd = (1.0 - xi * xi).sqrt();
            assert_eq!(s.exponents.len(), 2);
            let mut ims: Vec<f64> = s.exponents.iter().map(|e| e.1).collect();
            ims.sort_by(f64::total_cmp);
            for e in &s.exponents {
                assert!((e.0 + xi).abs() < 1e-12, "xi {xi} Omega {omega}: {e:?}");
            }
            assert!((ims[0] + wd).abs() < 1e-12 && (ims[1] - wd).abs() < 1e-12);
            // Multipliers exp(lambda T): modulus exp(-xi T).
            let t = std::f64::consts::TAU / omega;
            for m in &s.multipliers {
                assert!((m.0.hypot(m.1) - (-xi * t).exp()).abs() < 1e-12);
            }
            // Liouville: tr(M_e^-1 C_e) = 2 xi, the exponents' real parts sum to -2 xi.
            assert!(
                s.liouville_defect.unwrap() < 1e-12,
                "{:?}",
                s.liouville_defect
            );
        }
    }
}

fn fig15() -> NondimIsolator {
    NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap()
}

/// Stable flags of two responses traced with the same continuation, point by point, and the
/// period doublings of both.
fn compare(a: &FrequencyResponse, b: &FrequencyResponse) -> (Vec<f64>, Vec<f64>) {
    assert_eq!(a.branches.len(), b.branches.len());
    for (ba, bb) in a.branches.iter().zip(&b.branches) {
        assert_eq!(ba.points.len(), bb.points.len());
        for (p, q) in ba.points.iter().zip(&bb.points) {
            assert!((p.omega - q.omega).abs() < 1e-9);
            assert_eq!(p.stable, q.stable, "stability at Omega {}", p.omega);
        }
    }
    let pds = |r: &FrequencyResponse| -> Vec<f64> {
        r.branches
            .iter()
            .flat_map(|b| &b.events)
            .filter(|e| e.kind == EventKind::PeriodDoubling)
            .map(|e| e.omega)
            .collect()
    };
    (pds(a), pds(b))
}

#[test]
fn hill_and_monodromy_agree_on_fig15_at_converged_h() {
    let iso = fig15();
    let req = request(0.1, 10.0);
    let hill = harmonic_balance(
        &iso,
        &req,
        &options(Harmonics::Fixed(48), StabilityMethod::Hill),
    )
    .unwrap();
    let mono = harmonic_balance(
        &iso,
        &req,
        &options(Harmonics::Fixed(48), StabilityMethod::Monodromy),
    )
    .unwrap();
    let (ph, pm) = compare(&hill, &mono);
    assert_eq!(ph.len(), 1, "one period doubling: {ph:?}");
    assert_eq!(pm.len(), 1, "one period doubling: {pm:?}");
    // Reference: shooting with DOP853 (tests/reference/REFERENCES.md): 0.569723929385.
    for w in [ph[0], pm[0]] {
        assert!((w - 0.569_723_929_385).abs() < 1e-7, "PD at {w}");
    }
}

#[test]
fn hill_and_monodromy_agree_on_the_turning_crank() {
    let nd = fig15();
    let ca = CrankAngleIsolator::new(&nd).unwrap();
    let start = StartPoint {
        omega: 0.7,
        amplitude: 2.6214,
        sine: 0.974,
    };
    let req = FrcRequest {
        starts: vec![start],
        ..request(0.3, 2.0)
    };
    let run = |s| {
        crank_inerter::periodic::phi_harmonic_balance(
            &ca,
            &req,
            &options(Harmonics::Fixed(40), s),
            1,
            1,
        )
    };
    let hill = run(StabilityMethod::Hill).unwrap();
    let mono = run(StabilityMethod::Monodromy).unwrap();
    let (ph, pm) = compare(&hill, &mono);
    assert_eq!(ph.len(), pm.len());
    assert!(!ph.is_empty(), "the turning branch has a period doubling");
    for (a, b) in ph.iter().zip(&pm) {
        assert!((a - b).abs() < 1e-7, "PD {a} vs {b}");
    }
}

/// Fig. 15's response over [0.1, 10] at H harmonics with Hill's stability.
fn fig15_by_hill(h: usize) -> FrequencyResponse {
    harmonic_balance(
        &fig15(),
        &request(0.1, 10.0),
        &options(Harmonics::Fixed(h), StabilityMethod::Hill),
    )
    .unwrap()
}

#[test]
fn hill_exponents_meet_liouvilles_formula_along_fig15() {
    // det(monodromy) = exp(-integral of tr(M_e^-1 C_e)) over a period: the exponents come from
    // the Hill eigenproblem, the trace from the orbit, so the two are independent.
    let iso = fig15();
    for h in [16, 32] {
        let r = fig15_by_hill(h);
        let mut worst = 0.0f64;
        for p in r.branches.iter().flat_map(|b| &b.points) {
            let s = hb::outputs::hill_exponents(&iso, h, &p.state, p.omega)
                .unwrap()
                .expect("Hill exponents");
            let defect = s
                .liouville_defect
                .expect("the trace is defined off the dead points");
            worst = worst.max(defect);
            assert!(s.consistent());
        }
        // Measured: 3.9e-8 at H = 16, 4.3e-9 at H = 32.
        assert!(worst < 1e-6, "H {h}: largest defect {worst:e}");
    }
}

#[test]
fn one_dof_crank_angle_response_has_no_neimark_sacker_point_by_either_method() {
    // One degree of freedom: mu_1 mu_2 = exp(-integral of R_v / R_a) < 1 with damping, so a
    // complex pair lies inside the unit circle and no Neimark-Sacker point exists. Over the
    // dead points, where the orbits below Omega 0.3 are saddles with multipliers up to 1e30,
    // both methods use that formula: Hill's exponents are checked against it (and re-computed,
    // or replaced by the monodromy, where they contradict it), the monodromy's small
    // multiplier is det / mu_1. The events are then those of shooting in phi (fold 0.758519,
    // period doubling 0.569724 over [0.1, 0.47], crank frc --coordinate phi --method shooting).
    let ca = CrankAngleIsolator::new(&fig15()).unwrap();
    for stability in [StabilityMethod::Hill, StabilityMethod::Monodromy] {
        let opts = HbOptions {
            stability,
            ..HbOptions::default()
        };
        let r =
            crank_inerter::periodic::phi_harmonic_balance(&ca, &request(0.1, 10.0), &opts, 0, 1)
                .unwrap();
        let events: Vec<_> = r
            .branches
            .iter()
            .flat_map(|b| &b.events)
            .map(|e| (e.kind, e.omega))
            .collect();
        let near = |kind, w: f64| events.iter().any(|e| e.0 == kind && (e.1 - w).abs() < 1e-8);
        assert!(
            near(EventKind::Fold, 0.758_518_656_4),
            "{stability:?}: {events:?}"
        );
        assert!(
            near(EventKind::PeriodDoubling, 0.569_723_929_4),
            "{stability:?}: {events:?}"
        );
        assert_eq!(events.len(), 2, "{stability:?}: {events:?}");
        // The stable peaks are those of Fig. 15 in Y (docs/fig15.md): 6.4668 below the fold on
        // the low branch, 10.8534 at the period doubling.
        let mut peaks: Vec<f64> = r.branches.iter().map(|b| b.peak().unwrap().tr).collect();
        peaks.sort_by(f64::total_cmp);
        assert!(
            (peaks[0] - 6.466_797_5).abs() < 1e-6 && (peaks[1] - 10.853_436).abs() < 1e-5,
            "{stability:?}: {peaks:?}"
        );
    }
}

/// The eigenvalues of the linearised Hill pencil [[0, I], [-J2^-1 J0, -J2^-1 J1]], every one,
/// by faer's dense eigendecomposition.
fn whole_spectrum(m: &crank_inerter::hb::hill::HillMatrices) -> Vec<faer::c64> {
    use faer::linalg::solvers::Solve;
    let n = m.j0.nrows();
    let lu = m.j2.partial_piv_lu();
    let (a0, a1) = (lu.solve(&m.j0), lu.solve(&m.j1));
    let a = faer::Mat::<f64>::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => 0.0,
        (true, false) => f64::from(u8::from(j - n == i)),
        (false, true) => -a0[(i - n, j)],
        (false, false) => -a1[(i - n, j - n)],
    });
    a.eigenvalues().expect("eigenvalues")
}

#[test]
fn a_search_from_the_last_points_eigenvectors_finds_the_same_exponents() {
    // Along Fig. 15's response at H = 16 and 32, the Hill exponents from 16 Arnoldi steps
    // started at the previous point's eigenvectors are the ones the search from the fixed
    // start finds (as multipliers, to 1e-8: each search accepts a Ritz pair at a relative
    // residual of 1e-9) and eigenvalues of the pencil (within 1e-8 of its whole spectrum by a
    // dense eigendecomposition), and the short search suffices at most points (measured: at
    // 133 of 134 at either H, all but the first; at 12 steps, 106 of 134).
    use crank_inerter::hb::aft::HarmonicBalance;
    use crank_inerter::hb::hill;
    let iso = fig15();
    let close = |a: (f64, f64), b: (f64, f64)| {
        (a.0 - b.0).hypot(a.1 - b.1) <= 1e-8 * b.0.hypot(b.1).max(1.0)
    };
    for h in [16, 32] {
        let r = fig15_by_hill(h);
        let mut hb = HarmonicBalance::new(&iso, h).unwrap();
        let (mut start, mut points, mut warm) = (Vec::new(), 0, 0);
        for p in r.branches.iter().flat_map(|b| &b.points) {
            let m = hb.hill(&p.state, p.omega).unwrap();
            let fixed = hill::stability(&m).expect("the search's exponents");
            let search = hill::stability_from(&m, Some(&start)).expect("the exponents");
            assert!(search.stability.consistent(), "Omega {}", p.omega);
            let t = std::f64::consts::TAU / m.omega;
            let dense: Vec<(f64, f64)> = whole_spectrum(&m)
                .iter()
                .map(|l| {
                    let z = (*l * t).exp();
                    (z.re, z.im)
                })
                .collect();
            // As sets, each up to its conjugate: a conjugate pair's order is the rounding's,
            // and where a multiplier is real (Im lambda = Omega / 2 or 0) the truncation
            // splits lambda from its conjugate's copy by a little, so either may be chosen.
            // Matched one to one with the fixed start's.
            let conj = |b: &(f64, f64)| (b.0, -b.1);
            let mut unmatched = fixed.multipliers.clone();
            assert_eq!(search.stability.multipliers.len(), unmatched.len());
            for a in &search.stability.multipliers {
                let at = format!("H {h}, Omega {}: {a:?}, {:?}", p.omega, fixed.multipliers);
                let same = |b: &(f64, f64)| close(*a, *b) || close(*a, conj(b));
                let i = unmatched.iter().position(same);
                assert!(i.is_some(), "{at}");
                unmatched.remove(i.unwrap_or_default());
                assert!(dense.iter().any(same), "{at}: not in the spectrum");
            }
            warm += usize::from(search.warm);
            points += 1;
            start = search.start;
        }
        assert!(
            warm * 10 >= points * 9,
            "H {h}: {warm} of {points} from the start"
        );
    }
}

/// Hill's matrices at x from a workspace that last took its Jacobian there (after Jacobians
/// and a residual elsewhere) equal a fresh workspace's, and after a Jacobian elsewhere too.
fn hill_from_the_kept_jacobian_is_a_fresh_ones<S: crank_inerter::model::ForcedSystem>(
    model: &S,
    x: &[f64],
    omega: f64,
) {
    use crank_inerter::hb::aft::HarmonicBalance;
    let h = (x.len() / model.dofs() - 1) / 2;
    let fresh = HarmonicBalance::new(model, h)
        .unwrap()
        .hill(x, omega)
        .unwrap();
    let mut hb = HarmonicBalance::new(model, h).unwrap();
    hb.hill(x, omega).unwrap();
    let n = x.len();
    let (mut r, mut jx, mut jw) = (vec![0.0; n], faer::Mat::zeros(n, n), vec![0.0; n]);
    let y: Vec<f64> = x.iter().map(|v| 0.97 * v).collect();
    let same = |m: &crank_inerter::hb::hill::HillMatrices| {
        m.j0 == fresh.j0
            && m.j1 == fresh.j1
            && m.j2 == fresh.j2
            && m.damping_trace == fresh.damping_trace
    };
    hb.jacobian(&y, omega, &mut r, &mut jx, &mut jw).unwrap();
    hb.jacobian(x, omega, &mut r, &mut jx, &mut jw).unwrap();
    hb.residual(&y, 1.01 * omega, &mut r).unwrap();
    assert!(same(&hb.hill(x, omega).unwrap()), "from the kept Jacobian");
    hb.jacobian(&y, omega, &mut r, &mut jx, &mut jw).unwrap();
    assert!(
        same(&hb.hill(x, omega).unwrap()),
        "after a Jacobian elsewhere"
    );
    assert!(fresh.damping_trace.is_some());
}

#[test]
fn hill_from_the_continuations_last_jacobian_is_hill_from_a_fresh_one() {
    // One DOF: Fig. 15's crank isolator near its fold; two: the crank TID at its resonance.
    let iso = fig15();
    let r = fig15_by_hill(16);
    let p = r.branches[0]
        .points
        .iter()
        .find(|p| p.omega > 0.74 && !p.stable)
        .expect("a point of the upper part");
    hill_from_the_kept_jacobian_is_a_fresh_ones(&iso, &p.state, p.omega);
    // The crank TID of studies/tid_design.toml at its design as given (Den Hartog's k_d and c_d,
    // the crank at the classic TID's inertance): two degrees of freedom, the crank's inertance
    // varying along the orbit (so M_e and Liouville's trace do).
    let spec = crate::common::crank_tid_study();
    let design = spec.problem().expect("the committed problem is valid");
    let given = spec
        .given(&design)
        .expect("the design as given is within its bounds");
    let net = design.network(&given).unwrap();
    let r = harmonic_balance(
        &net,
        &request(0.9, 1.1),
        &options(Harmonics::Fixed(8), StabilityMethod::Hill),
    )
    .unwrap();
    let p = &r.branches[0].points[r.branches[0].points.len() / 2];
    hill_from_the_kept_jacobian_is_a_fresh_ones(&net, &p.state, p.omega);
}
