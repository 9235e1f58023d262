//! Harmonic balance against independent truth: analytic responses (linear, classic inerter,
//! mu_in = 0), the closed-form single-harmonic Duffing folds, finite-difference Jacobians, and
//! convergence in H on Fig. 15's parameters.

use crank_inerter::continuation::ContinuationOptions;
use crank_inerter::hb::aft::HarmonicBalance;
use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions};
use crank_inerter::model::{classic_transmissibility, Duffing, Linear, NondimIsolator};
use crank_inerter::periodic::harmonic_balance as frequency_response;
use crank_inerter::response::{EndReason, EventKind, FrequencyResponse};
use faer::Mat;

fn fig15_request() -> FrcRequest {
    FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        limit_margin: 0.01,
        starts: Vec::new(),
    }
}

fn fixed(h: usize) -> HbOptions {
    HbOptions {
        harmonics: Harmonics::Fixed(h),
        ..HbOptions::default()
    }
}

#[test]
fn classic_inerter_matches_analytic_transmissibility() {
    let iso = NondimIsolator::classic(0.5, 0.02, 0.05).unwrap();
    let r = frequency_response(&iso, &fig15_request(), &fixed(3)).unwrap();
    assert_eq!(r.branches.len(), 1, "one branch across the range");
    let b = &r.branches[0];
    assert_eq!(b.end_reason, EndReason::Range);
    assert!(b.points.len() > 50);
    assert!((b.points[0].omega - 0.1).abs() < 1e-12);
    assert!((b.points.last().unwrap().omega - 10.0).abs() < 1e-9);
    for p in &b.points {
        let exact = classic_transmissibility(0.5, 0.02, p.omega);
        assert!(
            (p.output(crank_inerter::model::isolator_outputs::TR_PEAK) - exact).abs()
                < 1e-9 * exact,
            "Omega {}: {} vs {exact}",
            p.omega,
            p.output(crank_inerter::model::isolator_outputs::TR_PEAK)
        );
        assert!(
            (p.output(crank_inerter::model::isolator_outputs::TR_H1) - exact).abs() < 1e-9 * exact
        );
        assert!(p.stable);
    }
}

#[test]
fn crank_with_zero_inertance_matches_uncontrolled_isolator() {
    // F_e = 0.01 keeps the uncontrolled resonance (amplitude F_e / 2 xi = 0.25) inside the stroke.
    let iso = NondimIsolator::crank(0.0, 0.02, 10.0, 10.0, 0.01).unwrap();
    let r = frequency_response(&iso, &fig15_request(), &fixed(3)).unwrap();
    assert_eq!(r.branches.len(), 1);
    for p in &r.branches[0].points {
        let exact = classic_transmissibility(0.0, 0.02, p.omega);
        assert!(
            (p.output(crank_inerter::model::isolator_outputs::TR_PEAK) - exact).abs()
                < 1e-9 * exact,
            "Omega {}",
            p.omega
        );
    }
}

#[test]
fn linear_oscillator_residual_vanishes_at_exact_response() {
    let lin = Linear {
        xi: 0.05,
        forcing: 0.3,
    };
    let mut hb = HarmonicBalance::new(&lin, 5).unwrap();
    for &w in &[0.3, 1.0, 2.7] {
        let (a, b) = lin.steady_state(w);
        let mut x = vec![0.0; 11];
        x[1] = a;
        x[2] = b;
        let mut r = vec![0.0; 11];
        hb.residual(&x, w, &mut r).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-15), "{r:?}");
    }
}

/// Random HB coefficients of a response whose largest |y| is `peak`, with a decaying spectrum.
fn random_state(seed: u64, h: usize, peak: f64) -> Vec<f64> {
    let mut s = seed;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % 1_000_000) as f64 / 1_000_000.0 - 0.5
    };
    let mut x: Vec<f64> = (0..2 * h + 1)
        .map(|i| rnd() * 0.6f64.powi(i.div_ceil(2) as i32))
        .collect();
    x[0] *= 0.2;
    let (y, _, _) = crank_inerter::hb::series_grid(&x, 4096);
    let m = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    x.iter_mut().for_each(|v| *v *= peak / m);
    x
}

#[test]
fn analytic_jacobian_matches_finite_differences() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let h = 7;
    let n = 2 * h + 1;
    let mut hb = HarmonicBalance::new(&iso, h).unwrap();
    for (seed, peak, w) in [
        (1u64, 0.5, 0.7),
        (7, 0.9, 1.3),
        (11, 0.99, 0.55),
        (23, 0.995, 0.75),
    ] {
        let x = random_state(seed, h, peak);
        let mut r = vec![0.0; n];
        let mut jx = Mat::zeros(n, n);
        let mut jw = vec![0.0; n];
        hb.jacobian(&x, w, &mut r, &mut jx, &mut jw).unwrap();
        let scale = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| jx[(i, j)].abs())
            .fold(0.0, f64::max);
        let fd = |f: &mut dyn FnMut(f64) -> Vec<f64>, step: f64| -> Vec<f64> {
            let (p, m) = (f(step), f(-step));
            let (p2, m2) = (f(step / 2.0), f(-step / 2.0));
            (0..n)
                .map(|i| (4.0 * (p2[i] - m2[i]) / step - (p[i] - m[i]) / (2.0 * step)) / 3.0)
                .collect()
        };
        for j in 0..n {
            let mut f = |d: f64| {
                let mut xp = x.clone();
                xp[j] += d;
                let mut rp = vec![0.0; n];
                hb.residual(&xp, w, &mut rp).unwrap();
                rp
            };
            let col = fd(&mut f, 1e-5 * (1.0 - peak).max(1e-3));
            for i in 0..n {
                let err = (col[i] - jx[(i, j)]).abs();
                assert!(
                    err < 1e-6 * scale,
                    "seed {seed} J[{i},{j}] = {} vs fd {}",
                    jx[(i, j)],
                    col[i]
                );
            }
        }
        let mut f = |d: f64| {
            let mut rp = vec![0.0; n];
            hb.residual(&x, w + d, &mut rp).unwrap();
            rp
        };
        let col = fd(&mut f, 1e-5);
        let wscale = jw.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for i in 0..n {
            assert!((col[i] - jw[i]).abs() < 1e-6 * wscale, "dR/dOmega[{i}]");
        }
    }
}

#[test]
fn duffing_single_harmonic_folds_match_closed_form() {
    let d = Duffing {
        xi: 0.05,
        alpha: 0.5,
        forcing: 0.2,
    };
    let req = FrcRequest {
        omega_min: 0.5,
        omega_max: 2.5,
        limit_margin: 0.01,
        starts: Vec::new(),
    };
    let r = frequency_response(&d, &req, &fixed(1)).unwrap();
    let folds: Vec<_> = r
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .filter(|e| e.kind == EventKind::Fold)
        .collect();
    assert_eq!(folds.len(), 2, "a hardening Duffing curve has two folds");
    // At H = 1 the amplitude A = y_max and Omega obey the closed-form relation; at a fold,
    // Omega(A) is extremal, so neighbouring amplitudes give frequencies on one side only.
    for f in folds {
        let a = f.point.y_max();
        let ws = d.single_harmonic_frequencies(a);
        let on_curve = ws.iter().any(|w| (w - f.omega).abs() < 1e-9);
        assert!(
            on_curve,
            "fold at {} not on the closed-form curve {ws:?}",
            f.omega
        );
        let near = |amp: f64| {
            d.single_harmonic_frequencies(amp)
                .into_iter()
                .min_by(|x, y| (x - f.omega).abs().total_cmp(&(y - f.omega).abs()))
                .unwrap_or(f64::NAN)
        };
        let (lo, hi) = (
            near(a * (1.0 - 1e-4)) - f.omega,
            near(a * (1.0 + 1e-4)) - f.omega,
        );
        assert!(
            lo * hi > 0.0 || lo.abs() < 1e-12 || hi.abs() < 1e-12,
            "not an extremum"
        );
    }
}

fn events(r: &FrequencyResponse) -> Vec<(EventKind, f64, f64)> {
    r.branches
        .iter()
        .flat_map(|b| {
            b.events.iter().map(|e| {
                (
                    e.kind,
                    e.omega,
                    e.point
                        .output(crank_inerter::model::isolator_outputs::TR_PEAK),
                )
            })
        })
        .collect()
}

#[test]
fn fig15_events_do_not_depend_on_harmonics() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let a = frequency_response(&iso, &fig15_request(), &fixed(32)).unwrap();
    let b = frequency_response(&iso, &fig15_request(), &fixed(64)).unwrap();
    let (ea, eb) = (events(&a), events(&b));
    assert_eq!(ea.len(), eb.len());
    assert!(
        ea.len() >= 4,
        "fold, period doubling and dead points: {ea:?}"
    );
    for ((ka, wa, ta), (kb, wb, tb)) in ea.iter().zip(&eb) {
        assert_eq!(ka, kb);
        assert!((wa - wb).abs() < 1e-8, "{ka:?}: {wa} vs {wb}");
        assert!((ta - tb).abs() < 1e-6 * ta, "{ka:?}: TR {ta} vs {tb}");
    }
    // No change of stability happens away from a located bifurcation.
    assert!(ea.iter().all(|e| e.0 != EventKind::StabilityChange));
}

#[test]
fn fig15_default_harmonics_place_every_event_as_h64_does() {
    // The default tail tolerance (1e-6 of the amplitude in the top half) against a fixed H = 64:
    // every event agrees to 1e-10 (we see 5e-11, at the dead-point ends) and its TR to 1e-8,
    // with H = 32 at most.
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let auto = frequency_response(&iso, &fig15_request(), &HbOptions::default()).unwrap();
    let reference = frequency_response(&iso, &fig15_request(), &fixed(64)).unwrap();
    let (ea, eb) = (events(&auto), events(&reference));
    assert_eq!(ea.len(), eb.len());
    for ((ka, wa, ta), (kb, wb, tb)) in ea.iter().zip(&eb) {
        assert_eq!(ka, kb);
        assert!((wa - wb).abs() < 1e-10, "{ka:?}: {wa} vs {wb}");
        assert!((ta - tb).abs() < 1e-8 * tb, "{ka:?}: TR {ta} vs {tb}");
    }
    let most = auto
        .branches
        .iter()
        .flat_map(|b| b.points.iter().filter_map(|p| p.harmonics))
        .max();
    assert!(most <= Some(32), "largest H chosen: {most:?}");
}

#[test]
fn fig15_matches_independent_shooting_reference() {
    // Reference: single shooting with DOP853 (rtol 1e-11) and Newton on the periodicity and
    // bifurcation conditions, in both the Y and the crank-angle form (tests/reference/README.md).
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let r = frequency_response(&iso, &fig15_request(), &fixed(48)).unwrap();
    let ev = events(&r);
    let fold = ev.iter().find(|e| e.0 == EventKind::Fold).expect("a fold");
    let pd = ev
        .iter()
        .find(|e| e.0 == EventKind::PeriodDoubling)
        .expect("a period doubling");
    assert!((fold.1 - 0.7585186564).abs() < 1e-9, "fold at {}", fold.1);
    assert!((fold.2 - 6.466797096).abs() < 1e-6, "TR at fold {}", fold.2);
    assert!(
        (pd.1 - 0.5697239294).abs() < 1e-9,
        "period doubling at {}",
        pd.1
    );
}

#[test]
fn options_are_validated() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let bad = FrcRequest {
        omega_min: 2.0,
        omega_max: 1.0,
        limit_margin: 0.01,
        starts: Vec::new(),
    };
    let e = frequency_response(&iso, &bad, &fixed(8)).unwrap_err();
    assert!(e.to_string().contains("omega_max"), "{e}");
    let mut opts = fixed(8);
    opts.continuation = ContinuationOptions {
        max_step: -1.0,
        ..ContinuationOptions::default()
    };
    let e = frequency_response(&iso, &fig15_request(), &opts).unwrap_err();
    assert!(e.to_string().contains("max_step"), "{e}");
    assert!(HarmonicBalance::new(&iso, 0).is_err());
}

#[test]
fn a_start_on_a_known_branch_adds_no_branch() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let mut req = fig15_request();
    let plain = frequency_response(&iso, &req, &fixed(16)).unwrap();
    // A rough guess on the resonant (upper) branch and one on the low branch.
    req.starts = vec![
        crank_inerter::hb::StartPoint {
            omega: 0.7,
            amplitude: 0.9,
            sine: 0.0,
        },
        crank_inerter::hb::StartPoint {
            omega: 0.65,
            amplitude: 0.05,
            sine: 0.0,
        },
    ];
    let started = frequency_response(&iso, &req, &fixed(16)).unwrap();
    assert_eq!(plain.branches.len(), started.branches.len());
}

#[test]
fn reversing_a_branch_twice_restores_it() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let r = frequency_response(&iso, &fig15_request(), &fixed(16)).unwrap();
    for b in &r.branches {
        let back = b.clone().reversed();
        assert_eq!(back.points.first(), b.points.last());
        for e in &back.events {
            // Each event sits between its neighbours in the new order too.
            let (p, q) = (&back.points[e.after], &back.points[e.after + 1]);
            let (lo, hi) = (p.omega.min(q.omega) - 1e-9, p.omega.max(q.omega) + 1e-9);
            assert!(e.omega >= lo && e.omega <= hi || e.kind == EventKind::Fold);
        }
        assert_eq!(&back.reversed(), b);
    }
}

#[test]
fn crossing_with_the_uncontrolled_curve_is_located_exactly() {
    use crank_inerter::study::frc::crossings;
    let iso = NondimIsolator::classic(0.5, 0.02, 0.05).unwrap();
    let r = frequency_response(&iso, &fig15_request(), &fixed(3)).unwrap();
    let c = crossings(Some(&iso), &r, |w| classic_transmissibility(0.0, 0.02, w));
    // Analytic crossings of |1 - 0.5 W^2 + 0.04 i W| / |1 - 1.5 W^2 + 0.04 i W| with the
    // uncontrolled TR (scipy brentq to 1e-15).
    let exact = [0.873407465196, 2.289881961966];
    assert_eq!(c.len(), 2);
    for (x, e) in c.iter().zip(exact) {
        assert!(
            x.refined && (x.omega - e).abs() < 1e-9,
            "{} vs {e}",
            x.omega
        );
    }
}

#[test]
fn hb_backbone_agrees_with_energy_quadrature() {
    use crank_inerter::hb::free::backbone;
    use crank_inerter::model::backbone::backbone_frequency;
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let pts = backbone(&iso, 32, 0.01, 0.9).unwrap();
    assert!(pts.len() > 20);
    let mut checked = 0;
    for p in pts.iter().filter(|p| p.amplitude < 0.95) {
        let w = backbone_frequency(&iso, p.amplitude).unwrap();
        // Two independent methods: they agree to rounding (we see 1e-15).
        assert!(
            (p.omega - w).abs() < 1e-10,
            "a = {}: HB {} vs quadrature {w}",
            p.amplitude,
            p.omega
        );
        checked += 1;
    }
    assert!(checked > 20, "checked {checked}");
}

#[test]
fn a_view_of_some_outputs_gives_those_outputs_and_the_limits_unchanged() {
    // Fig. 15's resonant response at H = 32: the view with TR alone (as the design evaluation's
    // refinement uses it) reports TR, the extremes and the dead-point distances bit for bit as
    // the full outputs do, and nothing of the inerter force.
    use crank_inerter::hb::{self, ModelView, StabilityMethod};
    use crank_inerter::model::isolator_outputs::TR_PEAK;
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let r = frequency_response(&iso, &fig15_request(), &fixed(32)).unwrap();
    let none = StabilityMethod::None;
    let mut compared = 0;
    for p in r.branches.iter().flat_map(|b| b.points.iter().step_by(7)) {
        let mut samples = hb::samples_for(1, 32);
        let full = hb::cycle_point_outputs(&iso, &p.state, p.omega, 1, &mut samples, none).unwrap();
        let mut view = ModelView::of(&iso);
        view.outputs.truncate(TR_PEAK + 1);
        let part = hb::view_point_outputs(&iso, &view, &p.state, (p.omega, 1), &mut samples, none)
            .unwrap();
        assert_eq!(part.outputs, vec![full.output(TR_PEAK)]);
        assert_eq!((&part.q_max, &part.q_min), (&full.q_max, &full.q_min));
        assert_eq!(part.limits, full.limits);
        assert_eq!(full.output(TR_PEAK), p.output(TR_PEAK));
        compared += 1;
    }
    assert!(compared > 10, "compared {compared} points");
}

/// Counts the full branches a solver traces (not the one-step probes of a start).
struct CountingSolver<'m> {
    inner: crank_inerter::hb::HbSolver<'m, NondimIsolator>,
    full: std::sync::atomic::AtomicUsize,
}

impl crank_inerter::periodic::BranchSolver for CountingSolver<'_> {
    type Error = crank_inerter::hb::HbError;
    fn method(&self) -> String {
        self.inner.method()
    }
    fn names(&self) -> crank_inerter::branch::Names {
        self.inner.names()
    }
    fn branch(
        &self,
        start: &crank_inerter::periodic::Start,
        direction: f64,
        request: &crank_inerter::periodic::BranchRequest,
    ) -> Result<crank_inerter::response::ResponseBranch, Self::Error> {
        if request.max_points.is_none() {
            self.full.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        self.inner.branch(start, direction, request)
    }
}

#[test]
fn a_branch_that_joins_both_range_ends_is_traced_once_and_the_skipped_start_retraces_it() {
    use crank_inerter::periodic::{frequency_response, BranchSolver, Start};
    // Classic inerter (linear): one branch from Omega_min to Omega_max.
    let iso = NondimIsolator::classic(0.5, 0.02, 0.05).unwrap();
    let req = FrcRequest::default();
    let counting = CountingSolver {
        inner: crank_inerter::hb::HbSolver::new(&iso, fixed(8)).unwrap(),
        full: 0.into(),
    };
    let r = frequency_response(&counting, &req).unwrap();
    assert_eq!(r.branches.len(), 1);
    assert_eq!(counting.full.load(std::sync::atomic::Ordering::Relaxed), 1);
    // The start that was skipped, traced in full, is the same branch.
    let upper = Start::Linear {
        omega: req.omega_max,
    };
    let again = counting
        .inner
        .branch(&upper, -1.0, &req.branch_request())
        .unwrap();
    assert!(r.branches[0].shares_end_with(&again));
    // Fig. 15's crank isolator: the branches from the two ends stop at dead points, and both
    // are traced.
    let crank = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let counting = CountingSolver {
        inner: crank_inerter::hb::HbSolver::new(&crank, fixed(16)).unwrap(),
        full: 0.into(),
    };
    let r = frequency_response(&counting, &fig15_request()).unwrap();
    assert_eq!(r.branches.len(), 2);
    assert_eq!(counting.full.load(std::sync::atomic::Ordering::Relaxed), 2);
}

#[test]
fn starts_traced_at_once_give_the_response_of_starts_traced_in_turn() {
    use crank_inerter::periodic::{frequency_response_of_each_ordered, StartOrder};
    // At once (on rayon's global pool from the test's own thread, where it has two threads or
    // more) and in turn, the responses are equal in every number: a branch that joins both
    // ends (the classic inerter's), two branches that end at dead points (Fig. 15's), and the
    // same with a start point on the first one's unstable middle.
    let classic = NondimIsolator::classic(0.5, 0.02, 0.05).unwrap();
    let crank = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let mut with_start = fig15_request();
    with_start.starts = vec![crank_inerter::periodic::StartPoint {
        omega: 0.75,
        amplitude: 0.62,
        sine: 0.0,
    }];
    let cases = [
        (&classic, FrcRequest::default(), 1),
        (&crank, fig15_request(), 2),
        (&crank, with_start, 2),
    ];
    for (iso, req, branches) in cases {
        let solver = crank_inerter::hb::HbSolver::new(iso, HbOptions::default()).unwrap();
        let at_once =
            frequency_response_of_each_ordered(&solver, &req, StartOrder::AtOnce).unwrap();
        let in_turn =
            frequency_response_of_each_ordered(&solver, &req, StartOrder::InTurn).unwrap();
        assert_eq!(at_once.0.branches.len(), branches);
        assert!(at_once.1.is_empty() && in_turn.1.is_empty());
        assert_eq!(at_once.0, in_turn.0);
    }
}

#[test]
fn refined_extremes_and_peaks_are_the_maxima_of_a_fine_sampling() {
    // Fig. 15 at H = 8 and H = 32, up to the dead-point margin: the extremes and TR's peak (a
    // nonlinear signal, sharp near the dead points) read off the output grid and refined equal
    // the maxima found by brute force, 20000 samples of the series and of the exactly
    // evaluated signal, then 2000 more across the best one's cell (a spacing of 3e-7, so the
    // sampling misses the maximum by f'' 1e-14 / 8): to 1e-10, and never below them. TR's
    // first harmonic, a quadrature on the output grid, equals a 20000-sample one to 1e-10.
    for h in [8, 32] {
        compare_with_fine_sampling(h);
    }
}

fn compare_with_fine_sampling(h: usize) {
    use crank_inerter::hb::{self, StabilityMethod};
    use crank_inerter::model::isolator_outputs::{TR_H1, TR_PEAK};
    use crank_inerter::model::ForcedSystem;
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let r = frequency_response(&iso, &fig15_request(), &fixed(h)).unwrap();
    let tr = &iso.outputs()[TR_PEAK];
    let mut compared = 0;
    for p in r.branches.iter().flat_map(|b| b.points.iter().step_by(5)) {
        let mut samples = hb::samples_for(1, h);
        let pt = hb::point_outputs(&iso, &p.state, p.omega, &mut samples, StabilityMethod::None)
            .unwrap();
        let w = p.omega;
        let signals = |t: f64| {
            let d = hb::series(&p.state, t);
            let (y, v, a) = (d[0], w * d[1], w * w * d[2]);
            let tr = tr.signal.value(&iso, &[y], &[v], &[a], t) * tr.scale.abs();
            [y, -y, tr.abs(), tr]
        };
        let brute = |k: usize| {
            let n = 20_000;
            let dt = std::f64::consts::TAU / n as f64;
            let (i, _) = (0..n)
                .map(|i| signals(i as f64 * dt)[k])
                .enumerate()
                .fold((0, f64::MIN), |b, (i, v)| if v > b.1 { (i, v) } else { b });
            let t0 = (i as f64 - 1.0) * dt;
            (0..=2000)
                .map(|j| signals(t0 + 2.0 * dt * j as f64 / 2000.0)[k])
                .fold(f64::MIN, f64::max)
        };
        let first_harmonic = {
            let n = 20_000;
            let (re, im) = (0..n).fold((0.0, 0.0), |(re, im), i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let v = signals(t)[3];
                (re + v * t.cos(), im + v * t.sin())
            });
            2.0 * re.hypot(im) / n as f64
        };
        let found = [pt.q_max[0], -pt.q_min[0], pt.output(TR_PEAK)];
        for (k, f) in found.iter().enumerate() {
            let b = brute(k);
            let scale = b.abs().max(1.0);
            assert!(
                *f >= b - 1e-13 * scale && f - b < 1e-10 * scale,
                "H {h}, signal {k} at Omega {}: refined {f}, brute force {b}",
                p.omega
            );
        }
        let h1 = pt.output(TR_H1);
        assert!(
            (h1 - first_harmonic).abs() < 1e-10 * first_harmonic.max(1.0),
            "H {h}, TR's first harmonic at Omega {}: {h1} on the output grid, {first_harmonic} from 20000 samples",
            p.omega
        );
        compared += 1;
    }
    assert!(compared > 20, "H {h}: compared {compared} points");
}
