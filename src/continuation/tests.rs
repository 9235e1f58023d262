//! The tracer on small problems whose branches and events are known in closed form.

use super::*;

/// A scalar problem r(x, p) with its derivatives, and an optional domain limit.
struct Scalar {
    r: fn(f64, f64) -> (f64, f64, f64),
    monitor: Option<fn(f64, f64) -> f64>,
    domain: Option<f64>,
    /// The monitor's spec (with `monitor`): [`MONITOR`] unless a test gives another.
    spec: &'static [MonitorSpec],
}

impl Scalar {
    /// r alone: no monitor, no domain limit.
    fn plain(r: fn(f64, f64) -> (f64, f64, f64)) -> Self {
        Self {
            r,
            monitor: None,
            domain: None,
            spec: &MONITOR,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Error)]
#[error("x = {x} left the domain")]
struct OutOfDomain {
    x: f64,
}

const MONITOR: [MonitorSpec; 1] = [MonitorSpec {
    name: "m",
    terminal: false,
    locate: true,
}];

impl Problem for Scalar {
    type Error = OutOfDomain;
    type Info = (f64, f64);

    fn dim(&self) -> usize {
        1
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), OutOfDomain> {
        if self.domain.is_some_and(|d| x[0] > d) {
            return Err(OutOfDomain { x: x[0] });
        }
        r[0] = (self.r)(x[0], p).0;
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), OutOfDomain> {
        self.residual(x, p, r)?;
        let (_, dx, dp) = (self.r)(x[0], p);
        jx[(0, 0)] = dx;
        jp[0] = dp;
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        if self.monitor.is_some() {
            self.spec
        } else {
            &[]
        }
    }

    fn inspect(&mut self, x: &[f64], p: f64, out: &mut [f64]) -> Result<(f64, f64), OutOfDomain> {
        if let Some(m) = self.monitor {
            out[0] = m(x[0], p);
        }
        Ok((x[0], p))
    }
}

fn circle(x: f64, p: f64) -> (f64, f64, f64) {
    (x * x + p * p - 1.0, 2.0 * x, 2.0 * p)
}

/// x^3 - x - p: an S-shaped branch with folds at x = -+1/sqrt(3), p = +-2/(3 sqrt(3)).
fn cubic(x: f64, p: f64) -> (f64, f64, f64) {
    (x * x * x - x - p, 3.0 * x * x - 1.0, -1.0)
}

/// x^3 - p x: the trivial branch x = 0 meets the branch x^2 = p at a pitchfork (p = 0).
fn pitchfork(x: f64, p: f64) -> (f64, f64, f64) {
    (x * x * x - p * x, 3.0 * x * x - p, -x)
}

fn opts(p_min: f64, p_max: f64) -> ContinuationOptions {
    ContinuationOptions {
        p_min,
        p_max,
        max_step: 0.05,
        ..ContinuationOptions::default()
    }
}

fn folds<I>(b: &Branch<I, OutOfDomain>) -> Vec<&Event<I, OutOfDomain>> {
    b.events
        .iter()
        .filter(|e| e.kind == EventKind::Fold)
        .collect()
}

#[test]
fn every_point_of_the_circle_solves_it_and_the_fold_sits_at_p_equal_one() {
    let mut problem = Scalar::plain(circle);
    let o = ContinuationOptions {
        max_points: 400,
        ..opts(-2.0, 2.0)
    };
    // From (x, p) = (1, 0) towards increasing p: over the fold at (0, 1) and round.
    let b = trace(&mut problem, &[0.9], 0.0, 1.0, &o).unwrap();
    for pt in &b.points {
        assert!((pt.x[0].powi(2) + pt.p.powi(2) - 1.0).abs() < 1e-12);
    }
    let f = folds(&b);
    assert!(f.len() >= 2, "both folds of the circle: {:?}", f.len());
    assert!((f[0].point.p - 1.0).abs() < 1e-10 && f[0].point.x[0].abs() < 1e-5);
    assert!((f[1].point.p + 1.0).abs() < 1e-10);
    assert!(f.iter().all(|e| e.converged));
}

#[test]
fn the_circle_is_traced_once_round_and_ends_closed() {
    let mut problem = Scalar::plain(circle);
    let o = ContinuationOptions {
        max_points: 5000,
        ..opts(-2.0, 2.0)
    };
    let b = trace(&mut problem, &[0.9], 0.0, 1.0, &o).unwrap();
    assert_eq!(b.end, EndReason::Closed);
    // Once round: two folds, and the chords (an inscribed polygon) add up to the
    // circumference.
    assert_eq!(folds(&b).len(), 2);
    let length: f64 = b
        .points
        .windows(2)
        .map(|w| (w[1].x[0] - w[0].x[0]).hypot(w[1].p - w[0].p))
        .sum();
    let two_pi = std::f64::consts::TAU;
    assert!(
        length > two_pi - 1e-3 && length <= two_pi,
        "length {length}"
    );
    // It ends on its first point.
    let (first, last) = (&b.points[0], b.points.last().unwrap());
    assert_eq!((first.x[0], first.p), (last.x[0], last.p));
}

#[test]
fn the_cubic_folds_are_located_at_their_closed_form() {
    let mut problem = Scalar::plain(cubic);
    // From x = -2 (p = -6) up to p = 6: both folds of the S.
    let b = trace(&mut problem, &[-2.0], -6.0, 1.0, &opts(-6.5, 6.0)).unwrap();
    assert_eq!(b.end, EndReason::ParameterBound);
    assert!((b.points.last().unwrap().p - 6.0).abs() < 1e-12);
    let f = folds(&b);
    assert_eq!(f.len(), 2);
    let pf = 2.0 / (3.0 * 3f64.sqrt());
    assert!((f[0].point.p - pf).abs() < 1e-10, "{}", f[0].point.p);
    assert!((f[0].point.x[0] + 1.0 / 3f64.sqrt()).abs() < 1e-5);
    assert!((f[1].point.p + pf).abs() < 1e-10, "{}", f[1].point.p);
    // No bound event is reported among the events: the bound is the end.
    assert!(b.events.iter().all(|e| e.kind == EventKind::Fold));
}

#[test]
fn a_monitor_zero_is_located_on_the_branch() {
    let mut problem = Scalar {
        r: cubic,
        monitor: Some(|x, _| x - 0.25),
        domain: None,
        spec: &MONITOR,
    };
    let b = trace(&mut problem, &[-2.0], -6.0, 1.0, &opts(-6.5, 6.0)).unwrap();
    let m: Vec<_> = b
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Monitor(0))
        .collect();
    assert_eq!(m.len(), 1);
    let x = m[0].point.x[0];
    assert!((x - 0.25).abs() < 1e-10);
    assert!((m[0].point.p - (x * x * x - x)).abs() < 1e-12);
}

/// A terminal monitor that is not located on its own.
const UNLOCATED: [MonitorSpec; 1] = [MonitorSpec {
    name: "m",
    terminal: true,
    locate: false,
}];

#[test]
fn a_terminal_monitor_not_located_ends_the_branch_at_the_first_point_past_its_zero() {
    let mut problem = Scalar {
        r: cubic,
        monitor: Some(|x, _| x - 0.25),
        domain: None,
        spec: &UNLOCATED,
    };
    let b = trace(&mut problem, &[-2.0], -6.0, 1.0, &opts(-6.5, 6.0)).unwrap();
    assert!(
        matches!(b.end, EndReason::Terminal { monitor: 0 }),
        "{:?}",
        b.end
    );
    let [.., before, last] = &b.points[..] else {
        panic!("a branch of at least two points");
    };
    // The last point is a step's own point past the zero, not a located one.
    assert!(before.x[0] < 0.25 && last.x[0] > 0.25);
    assert!(last.x[0] - 0.25 > 1e-6, "{}", last.x[0]);
    let ev = b.events.last().expect("the terminal event");
    assert_eq!(ev.kind, EventKind::Monitor(0));
    assert_eq!(ev.point.x, last.x);
    assert!((last.p - (last.x[0].powi(3) - last.x[0])).abs() < 1e-10);
}

#[test]
fn a_monitor_not_located_is_located_when_its_step_has_another_event() {
    // The monitor's zero a millionth past the cubic's first fold (x = -1/sqrt(3)): the step
    // over the fold crosses both, so the monitor is located and the fold comes before it.
    let mut problem = Scalar {
        r: cubic,
        monitor: Some(|x, _| x - (1e-6 - 1.0 / 3f64.sqrt())),
        domain: None,
        spec: &UNLOCATED,
    };
    let b = trace(&mut problem, &[-2.0], -6.0, 1.0, &opts(-6.5, 6.0)).unwrap();
    assert!(
        matches!(b.end, EndReason::Terminal { monitor: 0 }),
        "{:?}",
        b.end
    );
    let last = b.points.last().expect("points");
    assert!(
        (last.x[0] - (1e-6 - 1.0 / 3f64.sqrt())).abs() < 1e-9,
        "{}",
        last.x[0]
    );
    let kinds: Vec<EventKind> = b.events.iter().map(|e| e.kind).collect();
    assert_eq!(kinds, [EventKind::Fold, EventKind::Monitor(0)]);
}

#[test]
fn the_trivial_branch_of_a_pitchfork_reports_a_branch_point_at_zero() {
    let mut problem = Scalar::plain(pitchfork);
    let b = trace(&mut problem, &[0.0], -1.0, 1.0, &opts(-1.5, 1.0)).unwrap();
    let bp: Vec<_> = b
        .events
        .iter()
        .filter(|e| e.kind == EventKind::BranchPoint)
        .collect();
    assert_eq!(bp.len(), 1);
    let i = bp[0].after;
    assert!(b.points[i].p < 0.0 && b.points[i + 1].p > 0.0);
    assert!(b.points.iter().all(|pt| pt.x[0].abs() < 1e-12));
}

#[test]
fn a_problem_error_ends_the_branch_with_that_error_typed() {
    let mut problem = Scalar {
        r: cubic,
        monitor: None,
        domain: Some(1.5),
        spec: &MONITOR,
    };
    let b = trace(&mut problem, &[-2.0], -6.0, 1.0, &opts(-6.5, 6.0)).unwrap();
    match &b.end {
        EndReason::Failure {
            cause: StepFailure::Problem(OutOfDomain { x }),
            p,
            ..
        } => {
            assert!(*x > 1.5);
            assert!(*p > 0.0 && *p < 1.5f64.powi(3) - 1.5 + 1e-9, "{p}");
        }
        other => panic!("expected the problem's error, got {other:?}"),
    }
    // Every point kept before the failure is a solution inside the domain.
    assert!(b.points.iter().all(|pt| pt.x[0] <= 1.5));
}

#[test]
fn a_start_without_a_solution_is_a_typed_start_error() {
    let mut problem = Scalar::plain(circle);
    // x^2 + 4 - 1 = 0 has no real solution at p = 2.
    let err = trace(&mut problem, &[0.5], 2.0, 1.0, &opts(-3.0, 3.0)).unwrap_err();
    assert!(
        matches!(err, ContinuationError::Start { p, .. } if p == 2.0),
        "{err:?}"
    );
    let bad = ContinuationOptions {
        max_angle: 2.0,
        ..opts(-3.0, 3.0)
    };
    let err = trace(&mut problem, &[1.0], 0.0, 1.0, &bad).unwrap_err();
    assert!(matches!(
        err,
        ContinuationError::InvalidOption {
            field: "max_angle",
            ..
        }
    ));
}

/// x = p, with no solution for p in `blind` (a corrector that cannot solve there, as single
/// shooting whose residual stalls at the integration error), and, if `monitor` is `Some(c)`,
/// the monitor p - c.
struct BlindLine {
    blind: (f64, f64),
    monitor: Option<f64>,
}

impl Problem for BlindLine {
    type Error = OutOfDomain;
    type Info = ();

    fn dim(&self) -> usize {
        1
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), OutOfDomain> {
        if p > self.blind.0 && p < self.blind.1 {
            return Err(OutOfDomain { x: x[0] });
        }
        r[0] = x[0] - p;
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), OutOfDomain> {
        self.residual(x, p, r)?;
        jx[(0, 0)] = 1.0;
        jp[0] = -1.0;
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        match self.monitor {
            Some(_) => &MONITOR,
            None => &[],
        }
    }

    fn inspect(&mut self, _: &[f64], p: f64, out: &mut [f64]) -> Result<(), OutOfDomain> {
        if let Some(c) = self.monitor {
            out[0] = p - c;
        }
        Ok(())
    }
}

#[test]
fn a_bound_the_corrector_cannot_solve_on_still_ends_the_branch_just_past_it() {
    // No solution within 1e-3 of the bound p = 1: the bound cannot be located, and the branch
    // ends at the first point past it instead of running on out of the range.
    let mut problem = BlindLine {
        blind: (1.0 - 1e-3, 1.0 + 1e-3),
        monitor: None,
    };
    let b = trace(&mut problem, &[0.0], 0.0, 1.0, &opts(-1.0, 1.0)).unwrap();
    assert_eq!(b.end, EndReason::ParameterBound);
    let last = b.points.last().unwrap().p;
    assert!(last > 1.0 + 1e-3 && last < 1.1, "ends at {last}");
    assert!(b.points.iter().rev().skip(1).all(|pt| pt.p < 1.0));
}

/// scale (x - p) = 0, with a residual that carries noise of size between 0.75 and 1 times
/// `quiet` (`loud` where p > `loud_above`), alternating in sign, as an integrated residual
/// carries the integration error.
struct NoisyLine {
    scale: f64,
    quiet: f64,
    loud: f64,
    loud_above: f64,
    calls: u32,
}

impl NoisyLine {
    fn quiet(noise: f64) -> Self {
        Self {
            scale: 1.0,
            quiet: noise,
            loud: noise,
            loud_above: f64::INFINITY,
            calls: 0,
        }
    }
}

impl Problem for NoisyLine {
    type Error = OutOfDomain;
    type Info = ();

    fn dim(&self) -> usize {
        1
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), OutOfDomain> {
        self.calls += 1;
        let size = 0.75 + 0.25 * (f64::from(self.calls) * 0.618_034).fract();
        let sign = if self.calls.is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        let noise = if p > self.loud_above {
            self.loud
        } else {
            self.quiet
        };
        r[0] = self.scale * (x[0] - p) + sign * size * noise;
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), OutOfDomain> {
        self.residual(x, p, r)?;
        jx[(0, 0)] = self.scale;
        jp[0] = -self.scale;
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        &[]
    }

    fn inspect(&mut self, _: &[f64], _: f64, _: &mut [f64]) -> Result<(), OutOfDomain> {
        Ok(())
    }
}

#[test]
fn a_residual_at_its_noise_floor_above_residual_tol_is_accepted_and_the_branch_is_right() {
    // Noise of 5e-12 against residual_tol 1e-12: no iterate meets residual_tol, but Newton's
    // step is down to the noise (5e-12 < step_tol) and the residual no longer falls.
    let mut problem = NoisyLine::quiet(5e-12);
    let b = trace(&mut problem, &[0.0], 0.0, 1.0, &opts(-1.0, 1.0)).unwrap();
    assert_eq!(b.end, EndReason::ParameterBound);
    let last = b.points.last().unwrap().p;
    assert!((last - 1.0).abs() < 1e-10, "ends at {last}");
    for pt in &b.points {
        assert!((pt.x[0] - pt.p).abs() < 2e-11, "{} at {}", pt.x[0], pt.p);
    }
}

#[test]
fn a_residual_stalled_above_noise_residual_tol_is_a_noise_floor_start_error() {
    // Noise of 1e-7 on a residual of slope 1e4: Newton's step is down to 1e-11 (below
    // step_tol) but the residual stays above noise_residual_tol (1e-9).
    let mut problem = NoisyLine {
        scale: 1e4,
        ..NoisyLine::quiet(1e-7)
    };
    let err = trace(&mut problem, &[0.0], 0.0, 1.0, &opts(-1.0, 1.0)).unwrap_err();
    assert!(
        matches!(
            err,
            ContinuationError::Start {
                cause: StepFailure::NoiseFloor { .. },
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn a_noise_floor_met_along_the_branch_ends_it_at_once() {
    // Quiet up to p = 1/2, then noise of 1e-7 on a slope of 1e4: the first corrector beyond
    // 1/2 stalls, and the branch ends there without halving its step to min_step.
    let mut problem = NoisyLine {
        scale: 1e4,
        loud: 1e-7,
        loud_above: 0.5,
        ..NoisyLine::quiet(1e-13)
    };
    let b = trace(&mut problem, &[0.0], 0.0, 1.0, &opts(-1.0, 1.0)).unwrap();
    let EndReason::Failure { p, step, cause } = &b.end else {
        panic!("ends {:?}", b.end);
    };
    assert!(matches!(cause, StepFailure::NoiseFloor { .. }), "{cause:?}");
    assert!(*p < 0.5 && *p > 0.4, "last point at {p}");
    assert!(*step > 1e-3, "the step {step} was not shrunk");
    assert!(b.points.iter().all(|pt| pt.p <= 0.5));
}

#[test]
fn an_event_that_cannot_be_located_is_kept_with_why() {
    // The monitor's zero p = 1/2 lies where the corrector cannot solve.
    let mut problem = BlindLine {
        blind: (0.5 - 1e-3, 0.5 + 1e-3),
        monitor: Some(0.5),
    };
    let b = trace(&mut problem, &[0.0], 0.0, 1.0, &opts(-1.0, 1.0)).unwrap();
    assert_eq!(b.end, EndReason::ParameterBound);
    let zeros: Vec<_> = b
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Monitor(0))
        .collect();
    assert_eq!(zeros.len(), 1);
    let e = zeros[0];
    assert!(!e.converged);
    assert!(
        matches!(e.failure, Some(StepFailure::Problem(OutOfDomain { .. }))),
        "{:?}",
        e.failure
    );
    // At the step's end, past the zero.
    assert!(e.point.p > 0.5 + 1e-3, "at {}", e.point.p);
}

/// The pitchfork r = x^3 - p x: its trivial branch x = 0 meets the parabola p = x^2 at the
/// origin. The branch point is located there (to the event tolerance), its direction is the
/// parabola's tangent (1, 0) up to sign, and a switch along it traces points on p = x^2.
#[test]
fn a_pitchfork_branch_point_is_located_and_the_switch_traces_the_other_branch() {
    let mut problem = Scalar::plain(pitchfork);
    let o = opts(-1.5, 1.0);
    let b = trace(&mut problem, &[0.0], -1.0, 1.0, &o).unwrap();
    let bp = b
        .events
        .iter()
        .find(|e| e.kind == EventKind::BranchPoint)
        .expect("a branch point");
    assert!(
        bp.converged,
        "{:?} {:?}",
        bp,
        b.points.iter().map(|p| p.p).collect::<Vec<_>>()
    );
    assert!(bp.point.p.abs() < o.event_tol, "p = {:e}", bp.point.p);
    assert!(bp.point.x[0].abs() < 1e-12);
    let d = bp.direction.clone().expect("a direction");
    assert!(
        (d[0].abs() - 1.0).abs() < 1e-8 && d[1].abs() < 1e-8,
        "{d:?}"
    );
    let u = [bp.point.x[0], bp.point.p];
    for sign in [1.0, -1.0] {
        let along: Vec<f64> = d.iter().map(|v| sign * v).collect();
        let begin = Begin::Along {
            u: &u,
            along: &along,
            step: 0.05,
        };
        let other = trace_from(&mut problem, begin, &o).unwrap();
        assert!(other.points.len() > 10);
        assert!(other.points[0].x[0] * sign > 0.0);
        for pt in &other.points {
            assert!(
                (pt.p - pt.x[0] * pt.x[0]).abs() < 1e-10,
                "{} {}",
                pt.x[0],
                pt.p
            );
        }
        assert_eq!(other.end, EndReason::ParameterBound);
    }
}

/// A transcritical branch point, r = x (x - p): the branches x = 0 and x = p cross at the
/// origin, not at right angles to each other in (x, p); the switch from x = 0 still lands on
/// x = p.
#[test]
fn a_transcritical_branch_point_switches_onto_the_crossing_branch() {
    let mut problem = Scalar::plain(|x, p| (x * (x - p), 2.0 * x - p, -x));
    let o = opts(-1.0, 1.0);
    let b = trace(&mut problem, &[0.0], -0.9, 1.0, &o).unwrap();
    let bp = b
        .events
        .iter()
        .find(|e| e.kind == EventKind::BranchPoint)
        .expect("a branch point");
    assert!(bp.converged && bp.point.p.abs() < o.event_tol);
    let d = bp.direction.clone().expect("a direction");
    let u = [bp.point.x[0], bp.point.p];
    let begin = Begin::Along {
        u: &u,
        along: &d,
        step: 0.05,
    };
    let other = trace_from(&mut problem, begin, &o).unwrap();
    assert!(other.points.len() > 10);
    for pt in &other.points {
        assert!((pt.x[0] - pt.p).abs() < 1e-10, "{} {}", pt.x[0], pt.p);
    }
}

#[test]
fn a_start_on_a_bound_heading_out_ends_there_and_heading_in_goes_on() {
    let mut problem = Scalar::plain(cubic);
    // x = -2 solves the cubic at p = -6, the lower bound: towards decreasing p it would leave
    // the range at once (a step's bound test sees crossings only).
    let o = opts(-6.0, 6.0);
    let out = trace(&mut problem, &[-2.0], -6.0, -1.0, &o).unwrap();
    assert_eq!(out.end, EndReason::ParameterBound);
    assert_eq!(out.points.len(), 1, "the start alone");
    let inward = trace(&mut problem, &[-2.0], -6.0, 1.0, &o).unwrap();
    assert_eq!(inward.end, EndReason::ParameterBound);
    assert!((inward.points.last().unwrap().p - 6.0).abs() < 1e-12);
    assert!(inward.points.iter().all(|q| (-6.0..=6.0).contains(&q.p)));
}
