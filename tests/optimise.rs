//! The design optimiser: IFT gradients against finite differences of the whole evaluation,
//! determinism across thread counts, the shooting re-evaluation of a converged design, and clear
//! errors for bad problems.

use std::path::Path;

use crank_inerter::optimise::evaluate::{CriticalKind, Functional, Motions};
use crank_inerter::optimise::{
    self, evaluate, gradients, Design, DesignProblem, EvalOptions, Evaluator, Limit, OptimiseError,
    OptimiseOptions, Scenario, SqpOptions, Tolerances,
};
use crank_inerter::study::design::{report, shooting_check, DesignSpec};
use crank_inerter::study::read_spec;

fn spec() -> DesignSpec {
    read_spec(Path::new("studies/design.toml")).expect("studies/design.toml parses")
}

/// An offset crank whose worst stable response is a fold.
fn fold_design() -> Design {
    Design {
        r: 0.009,
        l: 0.19,
        flywheel_radius: 0.135,
        m0: 2.4,
        x_b0: 0.1875,
    }
}

fn problem() -> DesignProblem {
    spec().problem().expect("the study's problem is valid")
}

/// The whole evaluation (frequency response, refinement and all) at z +- h e_i for every design
/// variable i, evaluated once so that every functional's central difference reads the same ten
/// evaluations.
struct CentralDifferences {
    h: f64,
    pairs: Vec<(optimise::Evaluation, optimise::Evaluation)>,
}

impl CentralDifferences {
    fn new(p: &DesignProblem, z: &[f64; 5], h: f64, opts: &EvalOptions) -> Self {
        let pairs = (0..5)
            .map(|i| {
                let (mut zp, mut zm) = (*z, *z);
                zp[i] += h;
                zm[i] -= h;
                let ep = evaluate(p, &zp, opts).expect("evaluates");
                let em = evaluate(p, &zm, opts).expect("evaluates");
                (ep, em)
            })
            .collect();
        Self { h, pairs }
    }

    /// d f / d z_i by central differences.
    fn derivative(&self, i: usize, f: impl Fn(&optimise::Evaluation) -> f64) -> f64 {
        let (ep, em) = &self.pairs[i];
        (f(ep) - f(em)) / (2.0 * self.h)
    }

    /// Asserts that the IFT gradient of the critical point `c` agrees with the central
    /// differences of `value` (the same point's value in each evaluation) to 5e-4 of its
    /// largest component.
    fn assert_agrees(
        &self,
        c: &optimise::evaluate::Critical,
        value: impl Fn(&optimise::Evaluation) -> f64,
        what: &str,
    ) {
        let g = c.gradient.expect("gradient computed");
        let scale = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (i, gi) in g.iter().enumerate() {
            let num = self.derivative(i, &value);
            assert!(
                (gi - num).abs() <= 5e-4 * scale,
                "{what} ({:?}) d/dz{i}: IFT {gi} vs FD {num}",
                c.kind
            );
        }
    }
}

fn check_gradients(d: Design, kinds: &[CriticalKind]) {
    let p = problem();
    let z = p.scaled(&d);
    let opts = EvalOptions::default();
    let mut e = evaluate(&p, &z, &opts).expect("evaluates");
    gradients(&p, &mut e, &opts);
    let worst = |e: &optimise::Evaluation, f: Functional| {
        e.candidates
            .iter()
            .filter(|c| c.functional == f)
            .max_by(|a, b| a.value.total_cmp(&b.value))
            .cloned()
    };
    let tr = worst(&e, Functional::Tr).expect("a TR peak");
    assert!(kinds.contains(&tr.kind), "peak kind {:?}", tr.kind);
    let fd = CentralDifferences::new(&p, &z, 1e-5, &opts);
    for f in [Functional::Tr, Functional::Stroke, Functional::Force] {
        let c = worst(&e, f).expect("a critical point");
        let value = |e: &optimise::Evaluation| worst(e, f).map_or(f64::NAN, |c| c.value);
        fd.assert_agrees(&c, value, &format!("{f:?}"));
    }
}

#[test]
fn gradient_agrees_with_finite_differences_at_a_period_doubling_peak() {
    // The paper's prototype: the worst stable response ends at a period doubling.
    check_gradients(
        Design {
            r: 0.015,
            l: 0.1,
            flywheel_radius: 0.13,
            m0: 1.787,
            x_b0: 0.1,
        },
        &[CriticalKind::PeriodDoubling],
    );
}

#[test]
fn gradient_agrees_with_finite_differences_at_a_fold_and_an_interior_peak() {
    // An offset crank whose worst stable response is a fold; and a mildly nonlinear design
    // whose peak is a smooth maximum.
    check_gradients(fold_design(), &[CriticalKind::Fold]);
    check_gradients(
        Design {
            r: 0.028,
            l: 0.14,
            flywheel_radius: 0.094,
            m0: 1.5,
            x_b0: 0.141,
        },
        &[CriticalKind::Interior],
    );
}

#[test]
fn gradients_of_the_period_two_and_four_critical_points_agree_with_finite_differences() {
    // The offset optimum of the period-one evaluation committed until 2026-12-24 (l = 147.69
    // mm): its stable upper branch ends at a supercritical period doubling, whose period-2
    // swing (and its period 4) come closer to the dead point and carry more force than any
    // period-one response.
    let p = problem();
    let d = Design {
        r: 0.00800000001669533,
        l: 0.1476872981337656,
        flywheel_radius: 0.13999999950293895,
        m0: 2.4999999975493163,
        x_b0: 0.14516332384027456,
    };
    let z = p.scaled(&d);
    let opts = EvalOptions {
        motions: Motions::Swinging,
        ..EvalOptions::default()
    };
    let mut e = evaluate(&p, &z, &opts).expect("evaluates");
    gradients(&p, &mut e, &opts);
    let of = |e: &optimise::Evaluation, f: Functional, cycle: usize| {
        e.candidates
            .iter()
            .filter(|c| c.functional == f && c.cycle == cycle)
            .max_by(|a, b| a.value.total_cmp(&b.value))
            .cloned()
    };
    // The worst clearance is the period-4 swing's, at its own period doubling (0.7980 Hz, as
    // shooting's families found it), and the report names that motion as the one setting it.
    let worst = e
        .worst(Functional::DeadPoint)
        .expect("a dead-point critical point");
    assert_eq!((worst.cycle, worst.kind), (4, CriticalKind::PeriodDoubling));
    let set_by = report(&p, &e, 1e-6)
        .constraints
        .dead_point
        .set_by
        .expect("the clearance names its motion");
    assert_eq!(
        (set_by.period, set_by.kind),
        (4, CriticalKind::PeriodDoubling)
    );
    assert!((set_by.hz - 0.7980).abs() < 5e-4, "{set_by:?}");
    assert!(
        e.dead_point.violation > 0.0,
        "the period-4 swing breaks the margin"
    );
    // Shooting, switched at the same period doublings, finds the same worst values.
    let check = shooting_check(&p, &e).expect("shooting runs");
    assert!(check.max_relative_difference < 1e-6, "{check:?}");
    assert!(!check.satisfies_limits, "{check:?}");
    let fd = CentralDifferences::new(&p, &z, 1e-5, &opts);
    for (f, cycle) in [
        (Functional::DeadPoint, 2),
        (Functional::DeadPoint, 4),
        (Functional::Force, 2),
        (Functional::Stroke, 4),
    ] {
        let c = of(&e, f, cycle).expect("a critical point of the doubled branch");
        let value = |e: &optimise::Evaluation| of(e, f, cycle).map_or(f64::NAN, |c| c.value);
        fd.assert_agrees(&c, value, &format!("{f:?} of period {cycle}"));
    }
}

#[test]
fn coverage_gap_gradient_agrees_with_finite_differences() {
    let p = problem();
    let d = fold_design();
    let z = p.scaled(&d);
    let opts = EvalOptions::default();
    let mut e = evaluate(&p, &z, &opts).expect("evaluates");
    gradients(&p, &mut e, &opts);
    // The gap (or overlap) between the stable parts nearest to closing.
    let gap = |e: &optimise::Evaluation| {
        e.coverage
            .iter()
            .filter(|g| g.left.is_some() && g.right.is_some())
            .max_by(|a, b| a.value.total_cmp(&b.value))
            .cloned()
    };
    let g0 = gap(&e).expect("two stable parts meet");
    let grad = g0.gradient().expect("gradient computed");
    let fd = CentralDifferences::new(&p, &z, 1e-5, &opts);
    for i in 0..5 {
        let num = fd.derivative(i, |e| gap(e).map_or(f64::NAN, |g| g.value));
        let scale = grad.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(
            (grad[i] - num).abs() <= 5e-4 * scale,
            "d gap/dz{i}: {} vs {num}",
            grad[i]
        );
    }
}

fn short_opts(starts: usize, iterations: usize) -> OptimiseOptions {
    OptimiseOptions {
        starts,
        sqp: SqpOptions {
            max_iterations: iterations,
            ..SqpOptions::default()
        },
        ..OptimiseOptions::default()
    }
}

#[test]
fn multistart_is_the_same_for_any_number_of_threads() {
    let p = problem();
    let opts = short_opts(3, 3);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| optimise::optimise(&p, &opts, &|| {}))
    };
    // Each run must succeed (two failures would compare equal and prove nothing); every start's
    // outcome is compared, feasible or not.
    let key = |r: Result<optimise::Optimum, OptimiseError>| {
        let o = r.expect("the optimisation runs");
        let runs: Vec<String> = o
            .outcomes
            .iter()
            .map(|s| {
                let r = s.run.as_ref().expect("each start runs");
                format!("{:?} {:?} {}", r.best.design, r.best.peak_tr, r.evaluations)
            })
            .collect();
        format!("{} {} {runs:?}", o.feasible, o.best_start)
    };
    let (a, b) = (key(run(1)), key(run(2)));
    assert_eq!(a, b);
    assert_eq!(a, key(run(2)), "a second run agrees too");
}

#[test]
fn converged_design_meets_every_limit_by_shooting() {
    let p = problem();
    // Start near the offset-crank region (start 4 of studies/design.toml's multi-start).
    let z0 = p.scaled(&Design {
        r: 0.0245,
        l: 0.0876,
        flywheel_radius: 0.104,
        m0: 1.357,
        x_b0: 0.0788,
    });
    // The period-one evaluation (counting the period-2 swings too, this start ends at an
    // infeasible point: l at its bound, a period-2 swing 0.28 mm from the dead point).
    let opts = EvalOptions::default();
    assert_eq!(opts.motions, Motions::PeriodOne);
    let run = optimise::sqp(&p, &z0, &opts, &SqpOptions::default(), &|| {}).expect("runs");
    assert!(run.converged, "{}", run.message);
    assert!(
        run.best.max_violation <= 1e-6,
        "feasible: {}",
        run.best.max_violation
    );
    let check = shooting_check(&p, &run.best).expect("shooting runs");
    assert!(check.satisfies_limits, "{check:?}");
    assert!(check.max_relative_difference < 1e-6, "{check:?}");
    // It beats the classic inerter of the prototype's nominal inertance by a wide margin.
    assert!(
        run.best.peak_tr < 0.5 * 20.4477,
        "peak TR {}",
        run.best.peak_tr
    );
}

#[test]
fn bad_problems_name_the_field_or_the_tightest_limit() {
    let s = spec();
    let mut inverted = s.clone();
    inverted.bounds.r = [0.03, 0.008];
    let e = inverted.problem().unwrap_err().chain();
    assert!(e.contains("bounds.r") && e.contains("inverted"), "{e}");

    let mut nan = s.clone();
    nan.isolator.m = f64::NAN;
    assert!(nan.problem().unwrap_err().chain().contains("isolator.m"));

    let mut both = s.clone();
    both.isolator.c = Some(67.0);
    assert!(both.problem().unwrap_err().chain().contains("exactly one"));

    let mut ratio = s.clone();
    ratio.limits.rod_crank_ratio_min = 1.0;
    assert!(ratio
        .problem()
        .unwrap_err()
        .chain()
        .contains("rod_crank_ratio_min"));

    // No design in the box can have l >= 30 r: the linear limits are infeasible.
    let mut tight = s.clone();
    tight.limits.rod_crank_ratio_min = 30.0;
    let p = tight.problem().expect("each field is valid");
    let e = optimise::optimise(&p, &short_opts(1, 1), &|| {}).unwrap_err();
    assert!(
        matches!(
            &e,
            OptimiseError::LinearInfeasible {
                limit: Limit::RodCrankRatio,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("rod_crank_ratio"), "{e}");

    // A stroke limit no design can meet: the message names it.
    let mut stroke = s.clone();
    stroke.limits.stroke_max = 1e-4;
    let p = stroke.problem().expect("each field is valid");
    let o = optimise::optimise(&p, &short_opts(2, 2), &|| {}).expect("runs");
    assert!(!o.feasible);
    assert_eq!(o.best.best.worst_limit, Limit::Stroke);
}

#[test]
fn when_no_start_can_be_evaluated_the_error_says_so_with_the_first_cause_typed() {
    // A corrector allowed one iteration to a residual no arithmetic reaches (nor accepted at
    // its noise floor): no design's response can start, so no start runs at all (not "no
    // feasible design").
    let p = problem();
    let mut opts = short_opts(2, 1);
    opts.evaluation.continuation.max_iterations = 1;
    opts.evaluation.continuation.residual_tol = 1e-300;
    opts.evaluation.continuation.noise_residual_tol = 1e-300;
    let e = optimise::optimise(&p, &opts, &|| {}).unwrap_err();
    match &e {
        OptimiseError::NoStartRan { starts, first } => {
            assert_eq!(*starts, 2);
            assert!(
                matches!(
                    &**first,
                    OptimiseError::Design { reason, .. }
                        if matches!(**reason, optimise::DesignFailure::Solver(_))
                ),
                "{first}"
            );
        }
        other => panic!("expected NoStartRan, got {other}"),
    }
}

#[test]
fn robust_evaluation_is_the_worst_case_of_its_scenarios_with_their_gradients() {
    let p = problem();
    let d = fold_design();
    let z = p.scaled(&d);
    let opts = EvalOptions::default();
    let tol = Tolerances {
        x_b0: 5e-4,
        m: 0.1,
        ..Tolerances::default()
    };
    let ev = Evaluator::robust(&p, &opts, &tol);
    // The nominal design and the four corners of two tolerances, each once.
    assert_eq!(ev.scenarios().len(), 5);
    assert_eq!(ev.scenarios()[0], Scenario::NOMINAL);
    let e = ev.evaluate(&z).expect("evaluates");
    let alone: Vec<(f64, optimise::Evaluation)> = ev
        .scenarios()
        .iter()
        .map(|s| {
            let (ps, ds) = s.apply(&p, &d);
            let ratio = ps.isolator.omega0() / p.isolator.omega0();
            (
                ratio,
                evaluate(&ps, &ps.scaled(&ds), &opts).expect("evaluates"),
            )
        })
        .collect();
    let most = |f: fn(&optimise::Evaluation) -> f64| {
        alone
            .iter()
            .map(|(_, a)| f(a))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    assert_eq!(e.peak_tr, most(|a| a.peak_tr));
    assert_eq!(e.max_violation, most(|a| a.max_violation));
    assert_eq!(e.design, d);
    assert_eq!(
        e.response, alone[0].1.response,
        "the nominal design's response"
    );
    // The uncovered intervals are the widest scenario's, not a sum over scenarios.
    let width = |a: &optimise::Evaluation| a.uncovered_hz.iter().map(|(lo, hi)| hi - lo).sum();
    assert_eq!(width(&e), most(width));
    let count: usize = alone.iter().map(|(_, a)| a.candidates.len()).sum();
    assert_eq!(e.candidates.len(), count);
    // Every scenario's coverage gaps, in the nominal Omega.
    for (ratio, a) in &alone {
        for g in &a.coverage {
            assert!(
                e.coverage.iter().any(|m| m.value == g.value * ratio),
                "gap {} (x {ratio}) missing",
                g.value
            );
        }
    }
    // The worst TR critical point's gradient is its scenario's, and that is the gradient of the
    // robust peak: the scenarios move with the design one for one.
    let worst = e
        .candidates
        .iter()
        .filter(|c| c.functional == Functional::Tr)
        .max_by(|a, b| a.value.total_cmp(&b.value))
        .expect("a TR peak");
    let g = worst.gradient.expect("gradient computed");
    let scale = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..5 {
        let h = 1e-5;
        let (mut zp, mut zm) = (z, z);
        zp[i] += h;
        zm[i] -= h;
        let num = (ev.evaluate(&zp).expect("evaluates").peak_tr
            - ev.evaluate(&zm).expect("evaluates").peak_tr)
            / (2.0 * h);
        assert!(
            (g[i] - num).abs() <= 5e-4 * scale,
            "robust peak TR d/dz{i}: IFT {} vs FD {num}",
            g[i]
        );
    }
}

/// With a stroke limit that no design meets, the robust (worst-case) optimiser says so:
/// `feasible` is false, the design returned is the least violating of its starts' ends, and
/// its worst case is what each tolerance scenario evaluated alone gives there (the largest
/// violation and peak TR over them), the stroke the worst limit.
#[test]
fn robust_optimisation_with_no_feasible_design_returns_the_least_violating_worst_case() {
    let mut s = spec();
    s.limits.stroke_max = 1e-4;
    let p = s.problem().expect("each field is valid");
    let tol = Tolerances {
        x_b0: 5e-4,
        r: 2e-4,
        ..Tolerances::default()
    };
    let opts = OptimiseOptions {
        robust: Some(tol.clone()),
        ..short_opts(2, 2)
    };
    let o = optimise::optimise(&p, &opts, &|| {}).expect("runs");
    assert!(!o.feasible);
    let best = &o.best.best;
    assert_eq!(best.worst_limit, Limit::Stroke);
    let ends = o.outcomes.iter().filter_map(|r| r.run.as_ref().ok());
    for run in ends {
        assert!(
            run.best.max_violation >= best.max_violation,
            "{}",
            run.message
        );
    }
    let ev = Evaluator::robust(&p, &opts.evaluation, &tol);
    let alone: Vec<optimise::Evaluation> = ev
        .scenarios()
        .iter()
        .map(|sc| {
            let (ps, ds) = sc.apply(&p, &best.design);
            evaluate(&ps, &ps.scaled(&ds), &opts.evaluation).expect("evaluates")
        })
        .collect();
    let most =
        |f: fn(&optimise::Evaluation) -> f64| alone.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(best.max_violation, most(|a| a.max_violation));
    assert_eq!(best.peak_tr, most(|a| a.peak_tr));
    assert!(best.max_violation > 1.0, "{}", best.max_violation);
}

#[test]
fn robust_tolerances_are_checked_naming_the_key() {
    let p = problem();
    for (t, key) in [
        (
            Tolerances {
                m: 1.5,
                ..Tolerances::default()
            },
            "optimiser.robust.m",
        ),
        (
            Tolerances {
                friction: vec![],
                ..Tolerances::default()
            },
            "optimiser.robust.friction",
        ),
        (
            Tolerances {
                r: f64::NAN,
                ..Tolerances::default()
            },
            "optimiser.robust.r",
        ),
        // From f_c = f_e on the friction holds the mass still.
        (
            Tolerances {
                friction: vec![0.0, 1.01 * p.isolator.f_e],
                ..Tolerances::default()
            },
            "optimiser.robust.friction[1]",
        ),
    ] {
        let opts = OptimiseOptions {
            robust: Some(t),
            ..short_opts(1, 1)
        };
        match optimise::optimise(&p, &opts, &|| {}) {
            Err(OptimiseError::InvalidInput { field, .. }) => assert_eq!(field, key),
            other => panic!("{key}: {other:?}"),
        }
    }
}

#[test]
fn a_bad_continuation_option_of_the_evaluation_is_refused_naming_its_key_and_value() {
    let p = problem();
    let mut opts = short_opts(2, 1);
    opts.evaluation.continuation.max_step = -0.5;
    match optimise::optimise(&p, &opts, &|| {}).unwrap_err() {
        OptimiseError::InvalidInput { field, value, .. } => {
            assert_eq!(field, "evaluation.continuation.max_step");
            assert_eq!(value, -0.5);
        }
        other => panic!("expected InvalidInput, got {other}"),
    }
}

/// The committed period-one optimum (figures/design/summary.json).
fn period_one_optimum() -> Design {
    Design {
        r: 0.008000000000097412,
        l: 0.12659313309700265,
        flywheel_radius: 0.13999999999780616,
        m0: 2.4999999999918545,
        x_b0: 0.1267850223837217,
    }
}

/// With `motions = "all"` the turning crank counts: at the period-one optimum its stable part
/// (0.76-4.75 Hz, ending at a fold; TR 73 just below it, about 1 kN of inerter force) sets the
/// peak TR and breaks the force limit; shooting in the crank angle finds the same family (stable
/// ranges, worst values), and the IFT gradients of its peak's TR and force agree with central
/// differences of the whole evaluation.
#[test]
fn turning_crank_counts_with_all_motions_as_shooting_confirms() {
    let p = problem();
    let z = p.scaled(&period_one_optimum());
    let opts = EvalOptions {
        motions: Motions::All,
        ..EvalOptions::default()
    };
    let mut e = evaluate(&p, &z, &opts).expect("evaluates");
    gradients(&p, &mut e, &opts);
    let turning = |e: &optimise::Evaluation, f: Functional| {
        e.candidates
            .iter()
            .filter(|c| c.functional == f && c.turns == 1)
            .max_by(|a, b| a.value.total_cmp(&b.value))
            .cloned()
    };
    // The peak is just below the fold, where TR turns over (refined between the fold and the
    // last continuation point).
    let tr = turning(&e, Functional::Tr).expect("the turning crank's peak");
    assert_eq!(tr.kind, CriticalKind::Interior);
    assert_eq!(e.worst(Functional::Tr).map(|c| c.turns), Some(1));
    assert_eq!(e.worst(Functional::Force).map(|c| c.turns), Some(1));
    assert!(e.peak_tr > 50.0 && e.force.violation > 1.0, "{e:?}");
    assert!(turning(&e, Functional::DeadPoint).is_none());
    assert_eq!(report(&p, &e, 1e-6).turning_traced, Some(true));
    shooting_confirms_the_turning_crank(&p, &e);
    let fd = CentralDifferences::new(&p, &z, 1e-5, &opts);
    for f in [Functional::Tr, Functional::Force] {
        let c = turning(&e, f).expect("a critical point of the turning crank");
        let value = |e: &optimise::Evaluation| turning(e, f).map_or(f64::NAN, |c| c.value);
        fd.assert_agrees(&c, value, &format!("{f:?} of the turning crank"));
    }
}

/// A turning crank can be an isola, a closed curve between two folds reached only from seeds
/// near it: at the end of one of the all-motions SQP starts (figures/design_all, the first run)
/// only the seeds at 0.75 of the energy bound converge, onto a stable isola at 2.12-2.37 Hz with
/// TR about 100 and 1.56 kN. The evaluation counts it; shooting in the crank angle, seeded from
/// the HB's isola, traces the same closed curve and stable range and gives the same worst values.
#[test]
fn a_turning_isola_is_counted_as_shooting_confirms() {
    let p = problem();
    let d = isola_design();
    let opts = EvalOptions {
        motions: Motions::All,
        ..EvalOptions::default()
    };
    let e = evaluate(&p, &p.scaled(&d), &opts).expect("evaluates");
    let turning = e.turning.as_ref().expect("the isola is found");
    let folds = turning.branches[0]
        .events
        .iter()
        .filter(|ev| ev.kind == crank_inerter::response::EventKind::Fold)
        .count();
    assert_eq!(folds, 2, "{:?}", turning.branches[0].events);
    assert_eq!(e.worst(Functional::Tr).map(|c| c.turns), Some(1));
    assert_eq!(e.worst(Functional::Force).map(|c| c.turns), Some(1));
    assert!(e.peak_tr > 90.0 && e.force.value > 1000.0, "{e:?}");
    shooting_confirms_the_turning_crank(&p, &e);
}

/// The shooting check gives the evaluation's worst values to 1e-6 and the turning crank's
/// stable range (one, in both) to 1e-6 Hz.
fn shooting_confirms_the_turning_crank(p: &DesignProblem, e: &optimise::Evaluation) {
    let check = shooting_check(p, e).expect("shooting runs");
    assert!(check.max_relative_difference < 1e-6, "{check:?}");
    let hz = p.isolator.omega0() / (2.0 * std::f64::consts::PI);
    let hb_stable: Vec<(f64, f64)> = e
        .turning
        .as_ref()
        .expect("traced")
        .branches
        .iter()
        .flat_map(|b| b.stable_ranges())
        .map(|(a, b)| (a * hz, b * hz))
        .collect();
    assert_eq!(hb_stable.len(), 1, "{hb_stable:?}");
    assert_eq!(check.turning_stable_hz.len(), 1, "{check:?}");
    let (a, b) = (hb_stable[0], check.turning_stable_hz[0]);
    assert!(
        (a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6,
        "{a:?} vs {b:?}"
    );
}

/// The end of one all-motions SQP start (figures/design_all, the first run), where the turning
/// crank is an isola and a family over a dead point swings nearly a turn either way.
fn isola_design() -> Design {
    Design {
        r: 0.012687571329599353,
        l: 0.19768324502272538,
        flywheel_radius: 0.1215853506757389,
        m0: 1.9556139469562783,
        x_b0: 0.20887351172917334,
    }
}

/// The families over a dead point take their harmonics as their tails need, up to 128: at the
/// isola design a stable part of the family that swings nearly a turn either way needs 128
/// (at 64 its tail share is above the automatic harmonics' tolerance, 1e-6). Every motion over
/// a dead point the evaluation counts, and every event bounding one, is resolved (tail share
/// within 1e-6), and shooting in the crank angle, seeded from the HB's families, gives their
/// peak TR to 1e-6.
#[test]
fn every_counted_motion_over_a_dead_point_is_resolved_as_shooting_confirms() {
    use crank_inerter::hb::DEFAULT_TAIL_TOL;
    use crank_inerter::optimise::evaluate::{counted_runs, Family};
    let p = problem();
    let opts = EvalOptions {
        motions: Motions::All,
        ..EvalOptions::default()
    };
    let e = evaluate(&p, &p.scaled(&isola_design()), &opts).expect("evaluates");
    let mut counted = Vec::new();
    for b in &e.over_dead_point {
        for (first, last) in counted_runs(b, Family::OverDeadPoint) {
            counted.extend(&b.points[first..=last]);
            let bounding = b
                .events
                .iter()
                .filter(|ev| ev.after + 1 >= first && ev.after <= last);
            counted.extend(bounding.map(|ev| &ev.point));
        }
    }
    let tail = |q: &&crank_inerter::response::ResponsePoint| q.tail_share.expect("HB's tail");
    let worst = counted.iter().map(tail).fold(0.0, f64::max);
    assert!(
        worst <= DEFAULT_TAIL_TOL,
        "a counted tail share of {worst:e}"
    );
    let at_128 = counted.iter().filter(|q| q.harmonics == Some(128)).count();
    assert!(at_128 > 0, "no counted motion needed 128 harmonics");
    let peak = e
        .candidates
        .iter()
        .filter(|c| c.functional == Functional::Tr && c.family == Family::OverDeadPoint)
        .map(|c| c.value)
        .fold(f64::NEG_INFINITY, f64::max);
    let check = shooting_check(&p, &e).expect("shooting runs");
    let shot = check.over_dead_point_peak_tr.expect("shot");
    assert!((shot - peak).abs() < 1e-6 * peak, "{shot} vs {peak}");
}

/// The earlier offset optimum (l = 142.18 mm; `tests/subharmonic.rs`,
/// `studies/optimum_phi.toml`), whose crank a sweep throws onto a period-2 motion over the
/// upper dead point.
fn offset_optimum() -> Design {
    Design {
        r: 0.008,
        l: 0.008 * 17.772923664413998,
        flywheel_radius: 0.14,
        m0: 2.5,
        x_b0: 0.008 * 17.457082622800066,
    }
}

/// With `motions = "all"` the motions over a dead point and back count: at the offset optimum
/// the evaluation's seeds at the dead points reach the period-2 family the sweep settles on,
/// whose stable part ends at the fold Omega = 0.5237044 with TR 4.11446 (HB with 256 harmonics
/// and shooting over two periods, `tests/subharmonic.rs`). Shooting in the crank angle,
/// seeded from the HB's families, gives the same peak TR and the same upper end of their
/// stable ranges; the IFT gradients of the family's TR and stroke at the fold agree with
/// central differences of the whole evaluation. Its clearance is no measure of it.
#[test]
fn motions_over_a_dead_point_count_with_all_motions_as_shooting_confirms() {
    use crank_inerter::optimise::evaluate::{counted_runs, Family};
    let p = problem();
    let z = p.scaled(&offset_optimum());
    // Every critical point kept: the turning crank's TR of 70 would leave these out of the
    // list the SQP takes.
    let opts = EvalOptions {
        motions: Motions::All,
        candidate_share: 1.0,
        ..EvalOptions::default()
    };
    let mut e = evaluate(&p, &z, &opts).expect("evaluates");
    gradients(&p, &mut e, &opts);
    let over = |e: &optimise::Evaluation, f: Functional| {
        e.candidates
            .iter()
            .filter(|c| c.functional == f && c.family == Family::OverDeadPoint)
            .max_by(|a, b| a.value.total_cmp(&b.value))
            .cloned()
    };
    let tr = over(&e, Functional::Tr).expect("a motion over a dead point counted");
    assert_eq!((tr.kind, tr.cycle, tr.turns), (CriticalKind::Fold, 2, 0));
    assert!((tr.omega - 0.5237044).abs() < 1e-6, "{}", tr.omega);
    assert!((tr.value - 4.11446).abs() < 1e-5, "{}", tr.value);
    assert!(over(&e, Functional::DeadPoint).is_none());
    assert!(!e.over_dead_point.is_empty());
    let families = report(&p, &e, 1e-6).over_dead_point_families;
    assert_eq!(families, Some(e.over_dead_point.len()));
    let check = shooting_check(&p, &e).expect("shooting runs");
    let shot = check.over_dead_point_peak_tr.expect("shot");
    assert!(
        (shot - tr.value).abs() < 1e-6 * tr.value,
        "{shot} vs {}",
        tr.value
    );
    let hz = p.isolator.omega0() / (2.0 * std::f64::consts::PI);
    let hb_top = e
        .over_dead_point
        .iter()
        .flat_map(|b| b.ranges_of(&counted_runs(b, Family::OverDeadPoint)))
        .map(|r| r.1 * hz)
        .fold(f64::NEG_INFINITY, f64::max);
    let shot_top = check.over_dead_point_stable_hz.last().expect("ranges").1;
    assert!((hb_top - shot_top).abs() < 1e-6, "{hb_top} vs {shot_top}");
    // At the fold (the family the seeds reach at every design; a smaller family born at a
    // branch point of another, near 0.96 Hz, is reached by the switch there).
    let at_fold = |e: &optimise::Evaluation, f: Functional| {
        e.candidates
            .iter()
            .find(|c| {
                c.functional == f
                    && c.family == Family::OverDeadPoint
                    && c.kind == CriticalKind::Fold
                    && (c.omega - 0.5237).abs() < 1e-3
            })
            .cloned()
    };
    let fd = CentralDifferences::new(&p, &z, 1e-5, &opts);
    for f in [Functional::Tr, Functional::Stroke] {
        let c = at_fold(&e, f).expect("a critical point at the fold");
        let value = |e: &optimise::Evaluation| at_fold(e, f).map_or(f64::NAN, |c| c.value);
        fd.assert_agrees(&c, value, &format!("{f:?} over a dead point"));
    }
}

/// At the offset optimum two families of two periods over a dead point cross at a branch point
/// near Omega = 0.48161 (0.9632 Hz: the stable family above it and the small one of
/// 0.954-0.960 Hz). HB (the evaluation's branch) and shooting in the crank angle locate it at the
/// same Omega; the switch there by HB lands on the branch shooting finds at each of its points
/// (TR to 1e-6, the same stability), and the switch by shooting on the one HB finds.
#[test]
fn hb_and_shooting_locate_a_crank_angle_branch_point_alike_and_switch_onto_the_same_branch() {
    use crank_inerter::branch::{trace_through, BranchRequest, BranchSolver, Start};
    use crank_inerter::hb::phi::{phase_zero_state, PhiSolver};
    use crank_inerter::hb::HbOptions;
    use crank_inerter::model::CrankAngleIsolator;
    use crank_inerter::response::{EventKind, ResponsePoint};
    use crank_inerter::shooting::crank_angle::PhiShootingSolver;
    use crank_inerter::shooting::ShootingOptions;
    let p = problem();
    let design = offset_optimum();
    let opts = EvalOptions {
        motions: Motions::All,
        ..EvalOptions::default()
    };
    let e = evaluate(&p, &p.scaled(&design), &opts).expect("evaluates");
    let (b, bp) = e
        .over_dead_point
        .iter()
        .flat_map(|b| b.events.iter().map(move |ev| (b, ev)))
        .find(|(_, ev)| {
            ev.kind == EventKind::BranchPoint && ev.located && (ev.omega - 0.48161).abs() < 1e-4
        })
        .expect("the evaluation locates the branch point");
    let direction = bp
        .direction
        .clone()
        .expect("and its other branch's direction");
    let model = p.nondim(&design).expect("the design is valid");
    let phi = CrankAngleIsolator::new(&model).expect("a crank");
    let shooter = PhiShootingSolver::new(&phi, 0, b.cycle, ShootingOptions::default())
        .expect("a shooting solver");
    let near = BranchRequest {
        omega_min: bp.omega - 0.03,
        omega_max: bp.omega + 0.03,
        margin: 0.0,
        max_points: Some(200),
    };
    let guess = |q: &ResponsePoint| {
        let [phi0, rate] = phase_zero_state(&q.state, 0, b.cycle);
        Start::Guess {
            omega: q.omega,
            amplitude: phi0,
            sine: rate,
        }
    };
    // Shooting along the same family through the branch point.
    let shot = trace_through(&shooter, &guess(&b.points[bp.after]), &near).expect("shoots");
    let shot_bp = shot
        .events
        .iter()
        .filter(|ev| ev.kind == EventKind::BranchPoint && ev.located)
        .min_by(|x, y| {
            (x.omega - bp.omega)
                .abs()
                .total_cmp(&(y.omega - bp.omega).abs())
        })
        .expect("shooting locates the branch point");
    assert!(
        (shot_bp.omega - bp.omega).abs() < 1e-9,
        "HB {} vs shooting {}",
        bp.omega,
        shot_bp.omega
    );
    // Either method's solution at Omega of a point of the other's switched branch, from it.
    let first = |s: &dyn Fn(&Start) -> Option<ResponsePoint>, q: &ResponsePoint| {
        s(&guess(q)).unwrap_or_else(|| panic!("no solution at Omega = {}", q.omega))
    };
    let one = BranchRequest {
        max_points: Some(2),
        ..near
    };
    let hb = PhiSolver::new(&phi, 0, b.cycle, HbOptions::default()).expect("an HB solver");
    let by_shooting = |st: &Start| Some(shooter.branch(st, 1.0, &one).ok()?.points[0].clone());
    let by_hb = |st: &Start| Some(hb.branch(st, 1.0, &one).ok()?.points[0].clone());
    let agree = |q: &ResponsePoint, r: &ResponsePoint, what: &str| {
        let (a, c) = (q.outputs[0], r.outputs[0]);
        assert!(
            (a - c).abs() < 1e-6 * a.max(1.0),
            "{what} at {}: TR {a} vs {c}",
            q.omega
        );
        assert_eq!(q.stable, r.stable, "{what} at {}: stability", q.omega);
    };
    let short = BranchRequest {
        max_points: Some(8),
        ..near
    };
    let hb_switch = Start::Switch {
        omega: bp.omega,
        state: bp.point.state.clone(),
        direction,
    };
    let shot_switch = Start::Switch {
        omega: shot_bp.omega,
        state: shot_bp.point.state.clone(),
        direction: shot_bp.direction.clone().expect("shooting's direction"),
    };
    // Points 0.005 or more from the branch point in Omega (nearer, the two branches are so
    // close that Newton at a fixed Omega from the other method's state may land on either).
    let away = |b: &crank_inerter::response::ResponseBranch| -> Vec<ResponsePoint> {
        let far = |q: &&ResponsePoint| (q.omega - bp.omega).abs() > 5e-3;
        b.points.iter().filter(far).cloned().collect()
    };
    // A point off the family switched from: HB from that family's nearest state at its Omega
    // converges elsewhere.
    let off_b = |q: &ResponsePoint| {
        let nearest = b
            .points
            .iter()
            .min_by(|x, y| {
                (x.omega - q.omega)
                    .abs()
                    .total_cmp(&(y.omega - q.omega).abs())
            })
            .expect("points");
        let from = Start::State {
            omega: q.omega,
            state: nearest.state.clone(),
        };
        by_hb(&from).is_none_or(|r| (r.outputs[0] - q.outputs[0]).abs() > 1e-4)
    };
    let mut hb_points = Vec::new();
    for sign in [1.0, -1.0] {
        let by_hb_switch = away(&hb.branch(&hb_switch, sign, &short).expect("HB switches"));
        assert!(!by_hb_switch.is_empty());
        assert!(
            by_hb_switch.iter().all(off_b),
            "HB's switch {sign} left the family"
        );
        for q in &by_hb_switch {
            agree(q, &first(&by_shooting, q), "HB's switch, shot");
        }
        hb_points.extend(by_hb_switch);
    }
    // Each point of shooting's switch against HB's solution at its Omega, from the nearest
    // point of HB's switch on the same side of the branch point.
    for sign in [1.0, -1.0] {
        let shot = shooter.branch(&shot_switch, sign, &short);
        let by_shot_switch = away(&shot.expect("shooting switches"));
        assert!(!by_shot_switch.is_empty());
        for q in &by_shot_switch {
            let side = |r: &&ResponsePoint| (r.omega - bp.omega) * (q.omega - bp.omega) > 0.0;
            let nearest = hb_points
                .iter()
                .filter(side)
                .min_by(|a, b| {
                    (a.omega - q.omega)
                        .abs()
                        .total_cmp(&(b.omega - q.omega).abs())
                })
                .expect("HB's switch reaches that side");
            let from = Start::State {
                omega: q.omega,
                state: nearest.state.clone(),
            };
            let r = by_hb(&from).expect("HB solves there");
            agree(q, &r, "shooting's switch, by HB");
        }
    }
}
