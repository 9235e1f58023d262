//! Generic pseudo-arclength continuation: it knows only a residual r(x, p), its Jacobians and one
//! parameter p. Harmonic balance, shooting and later two-parameter problems all use it.
//!
//! Predictor: the unit tangent. Corrector: Newton on the bordered (Keller) system
//! [r(x, p); t . (u - u_pred)] = 0, solved with faer's LU. Step control: corrector iterations
//! and the angle between successive tangents. Events: folds (the tangent's p component changes
//! sign), simple branch points (the bordered determinant changes sign), and the problem's own
//! monitors (period doubling, dead points, ...), each located by a bracketing secant search.
//!
//! ```
//! use crank_inerter::continuation::{trace, ContinuationOptions, EventKind, Problem};
//! use faer::Mat;
//!
//! /// x^3 - x - p = 0: an S-shaped branch with folds at p = +-2 / (3 sqrt 3).
//! struct Cubic;
//! impl Problem for Cubic {
//!     type Error = std::fmt::Error;
//!     type Info = ();
//!     fn dim(&self) -> usize { 1 }
//!     fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), Self::Error> {
//!         r[0] = x[0].powi(3) - x[0] - p;
//!         Ok(())
//!     }
//!     fn jacobian(&mut self, x: &[f64], p: f64, r: &mut [f64], jx: &mut Mat<f64>,
//!                 jp: &mut [f64]) -> Result<(), Self::Error> {
//!         self.residual(x, p, r)?;
//!         jx[(0, 0)] = 3.0 * x[0] * x[0] - 1.0;
//!         jp[0] = -1.0;
//!         Ok(())
//!     }
//!     fn inspect(&mut self, _: &[f64], _: f64, _: &mut [f64]) -> Result<(), Self::Error> {
//!         Ok(())
//!     }
//! }
//!
//! let opts = ContinuationOptions { p_min: -1.0, p_max: 1.0, max_step: 0.05,
//!                                  ..ContinuationOptions::default() };
//! let x0 = -1.3247179572447460; // the root at p = -1
//! let branch = trace(&mut Cubic, &[x0], -1.0, 1.0, &opts).unwrap();
//! let folds: Vec<f64> = branch.events.iter()
//!     .filter(|e| e.kind == EventKind::Fold).map(|e| e.point.p).collect();
//! assert_eq!(folds.len(), 2);
//! assert!((folds[0] - 2.0 / (3.0 * 3f64.sqrt())).abs() < 1e-9);
//! ```

mod options;

pub use options::{ContinuationOptions, InvalidOption};

use faer::Mat;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::linalg::DenseLu;

/// A problem's test function, sampled at every point: continuation locates its sign changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MonitorSpec {
    /// Name used in events.
    pub name: &'static str,
    /// True if a zero ends the branch (e.g. the response reaches a dead-point margin).
    pub terminal: bool,
    /// True if its zero is located (regula falsi along the arclength); false if the first
    /// point past the sign change will do (a terminal monitor that asks for a change of
    /// discretisation, say, which needs no precise place): the event is then that point,
    /// unless the same step has other events, which it is then located among.
    pub locate: bool,
}

/// What continuation needs from a problem: a residual in n unknowns and one parameter.
pub trait Problem {
    /// The problem's own failure (e.g. the state left the model's domain).
    type Error: std::error::Error + Clone;
    /// Number of unknowns n (without the parameter).
    fn dim(&self) -> usize;
    /// r(x, p), n values.
    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), Self::Error>;
    /// r(x, p), dr/dx (n x n) and dr/dp (n values).
    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), Self::Error>;
    /// The problem's monitors.
    fn monitors(&self) -> &[MonitorSpec] {
        &[]
    }
    /// The parameter's name in messages (a frequency response says "Omega").
    fn parameter_name(&self) -> &'static str {
        "p"
    }
    /// What the problem reports at each converged point (its outputs), kept with the point.
    type Info: Clone + std::fmt::Debug;
    /// Describes a converged point: fills the monitor values and returns the point's info.
    fn inspect(
        &mut self,
        x: &[f64],
        p: f64,
        monitors: &mut [f64],
    ) -> Result<Self::Info, Self::Error>;
    /// Monitor k alone at a converged point: what locating a zero of it evaluates at each
    /// iterate (only the located point is inspected in full). The same value as
    /// [`Problem::inspect`] gives; by default that inspection. A problem whose monitor costs
    /// less than the whole description (a limit without the stability) overrides it.
    fn monitor(&mut self, x: &[f64], p: f64, k: usize) -> Result<f64, Self::Error> {
        let mut values = vec![0.0; self.monitors().len()];
        self.inspect(x, p, &mut values)?;
        Ok(values[k])
    }
}

/// The test function whose zero `locate` finds: the tangent's parameter component (a fold), a
/// monitor, or the distance to a parameter bound.
#[derive(Debug, Clone, Copy)]
enum Test {
    Fold,
    Monitor(usize),
    Bound(f64),
}

/// A converged point of a branch, with the problem's info `I`.
#[derive(Debug, Clone, PartialEq)]
pub struct Point<I> {
    /// The unknowns.
    pub x: Vec<f64>,
    /// The parameter.
    pub p: f64,
    /// The parameter component of the unit tangent (zero at a fold).
    pub tangent_p: f64,
    /// Newton iterations the corrector took.
    pub iterations: usize,
    /// Residual norm at convergence.
    pub residual: f64,
    /// The problem's monitor values.
    pub monitors: Vec<f64>,
    /// The problem's description of the point.
    pub info: I,
}

/// What kind of event continuation found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// A fold (limit point) in the parameter.
    Fold,
    /// A simple branch point (the bordered Jacobian changes determinant sign).
    BranchPoint,
    /// A zero of the problem's monitor with this index.
    Monitor(usize),
    /// The parameter reached `p_min` or `p_max` (the branch ends on it).
    ParameterBound,
}

/// A located event.
#[derive(Debug, Clone, PartialEq)]
pub struct Event<I, E: std::error::Error> {
    /// The kind.
    pub kind: EventKind,
    /// Index of the branch point just before the event.
    pub after: usize,
    /// The located point.
    pub point: Point<I>,
    /// False if the location search did not meet its tolerance (the point is the best found).
    pub converged: bool,
    /// Why the location search failed, if it did: the point is then the step's end, past the
    /// event.
    pub failure: Option<StepFailure<E>>,
    /// At a located branch point, the direction a switch to the other branch starts along
    /// ([`Begin::Along`]): the unit null vector of the Jacobian [r_x r_p] orthogonal to this
    /// branch's tangent, in (x, p). It is the other branch's tangent where the branches cross
    /// at right angles (a symmetry-breaking pitchfork); otherwise it points off this branch, and
    /// the corrector on its hyperplane finds the other one. None for other events, or if the
    /// null vector could not be found.
    pub direction: Option<Vec<f64>>,
}

/// Why a corrector run, a tangent or a problem evaluation failed: the numerical cause, or the
/// problem's own error `E` (e.g. the state left the model's domain).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StepFailure<E: std::error::Error> {
    /// Newton on the bordered system did not reach its tolerance.
    #[error(
        "the corrector did not converge (residual {residual:.3e} after {iterations} iterations)"
    )]
    Diverged {
        /// The last residual 2-norm.
        residual: f64,
        /// Iterations taken.
        iterations: usize,
    },
    /// Newton's full step is below `step_tol` but the residual, no longer falling, is above
    /// `noise_residual_tol`: the problem cannot be solved more accurately here, at any step
    /// (an integrated residual, amplified by a strongly unstable orbit's multipliers). Ends
    /// the branch at once.
    #[error(
        "the residual stalled at {residual:.3e}, above `noise_residual_tol`, with Newton's step down to {step:.1e}"
    )]
    NoiseFloor {
        /// The residual 2-norm it stalled at.
        residual: f64,
        /// The last Newton step's 2-norm.
        step: f64,
    },
    /// The residual is not a finite number.
    #[error("the residual is not finite")]
    NotFinite,
    /// The (bordered) Jacobian is singular.
    #[error("the Jacobian is singular")]
    Singular,
    /// No unit tangent could be formed.
    #[error("no tangent could be formed")]
    NoTangent,
    /// Every step down to `min_step` turned the tangent by more than `max_angle`.
    #[error("the branch turns more sharply than `max_angle` allows")]
    TurnedTooSharply,
    /// The problem's own failure.
    #[error(transparent)]
    Problem(E),
}

/// Why a branch ended.
#[derive(Debug, Clone, PartialEq)]
pub enum EndReason<E: std::error::Error> {
    /// The parameter reached a bound (the last point sits on it, or just past it where the
    /// corrector could not solve on the bound).
    ParameterBound,
    /// The maximum number of points was reached.
    MaxPoints,
    /// A branch point was passed with `stop_at_branch_point` set (the last point is the located
    /// branch point, or the first point past it if it could not be located).
    BranchPoint,
    /// A terminal monitor reached zero (the last point is the located zero).
    Terminal {
        /// Index of the monitor.
        monitor: usize,
    },
    /// The branch came back through its first point along its first tangent: a closed curve
    /// (an isola, or a period-2 bubble with its copy shifted by one period), traced once round;
    /// the last point is the first point again.
    Closed,
    /// No converged point: the step would fall below `min_step`, the corrector met a noise
    /// floor, or the problem could not describe the point; the points before are kept.
    Failure {
        /// The parameter of the last converged point.
        p: f64,
        /// The step that last failed (tried).
        step: f64,
        /// Why the last attempt failed.
        cause: StepFailure<E>,
    },
}

/// A traced branch: its points in order, the events on it and how it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch<I, E: std::error::Error> {
    /// Points in arclength order.
    pub points: Vec<Point<I>>,
    /// Events in arclength order.
    pub events: Vec<Event<I, E>>,
    /// How the branch ended.
    pub end: EndReason<E>,
}

/// Errors that stop continuation before it has a branch.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ContinuationError<E: std::error::Error> {
    /// An option is out of its allowed range.
    #[error("continuation option `{field}` = {} is outside the allowed range {allowed}", crate::numeric::Num(*.value))]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// No solution could be found at the starting point.
    #[error("no solution at the start {name} = {}: {cause}", crate::numeric::Num(*.p))]
    Start {
        /// The parameter's name ([`Problem::parameter_name`]).
        name: &'static str,
        /// The parameter.
        p: f64,
        /// Why.
        cause: StepFailure<E>,
    },
}

impl<E: std::error::Error> ContinuationError<E> {
    /// The same error for another problem error type (options only carry no problem error).
    pub fn map_problem<F: std::error::Error>(self, f: impl FnOnce(E) -> F) -> ContinuationError<F> {
        match self {
            ContinuationError::InvalidOption {
                field,
                value,
                allowed,
            } => ContinuationError::InvalidOption {
                field,
                value,
                allowed,
            },
            ContinuationError::Start { name, p, cause } => ContinuationError::Start {
                name,
                p,
                cause: cause.map_problem(f),
            },
        }
    }
}

impl<E: std::error::Error> StepFailure<E> {
    /// The same failure for another problem error type.
    pub fn map_problem<F: std::error::Error>(self, f: impl FnOnce(E) -> F) -> StepFailure<F> {
        match self {
            StepFailure::Diverged {
                residual,
                iterations,
            } => StepFailure::Diverged {
                residual,
                iterations,
            },
            StepFailure::NoiseFloor { residual, step } => {
                StepFailure::NoiseFloor { residual, step }
            }
            StepFailure::NotFinite => StepFailure::NotFinite,
            StepFailure::Singular => StepFailure::Singular,
            StepFailure::NoTangent => StepFailure::NoTangent,
            StepFailure::TurnedTooSharply => StepFailure::TurnedTooSharply,
            StepFailure::Problem(e) => StepFailure::Problem(f(e)),
        }
    }
}

/// Preallocated work arrays of the corrector.
struct Work {
    n: usize,
    r: Vec<f64>,
    jx: Mat<f64>,
    jp: Vec<f64>,
    lu: DenseLu,
    rhs: Vec<f64>,
    u: Vec<f64>,
    /// True when jx, jp were evaluated at u (and factored with `factored_row`).
    fresh: bool,
    /// The last row of the bordered matrix last factored.
    factored_row: Option<Vec<f64>>,
}

impl Work {
    fn new(n: usize) -> Self {
        Self {
            n,
            r: vec![0.0; n],
            jx: Mat::zeros(n, n),
            jp: vec![0.0; n],
            lu: DenseLu::new(n + 1),
            rhs: vec![0.0; n + 1],
            u: vec![0.0; n + 1],
            fresh: false,
            factored_row: None,
        }
    }

    /// Fills the bordered matrix [[jx, jp], [row]] and factors it.
    fn factor_bordered(&mut self, row: &[f64]) -> bool {
        let n = self.n;
        match &mut self.factored_row {
            Some(r) => r.copy_from_slice(row),
            None => self.factored_row = Some(row.to_vec()),
        }
        let m = self.lu.matrix_mut();
        m.as_mut().submatrix_mut(0, 0, n, n).copy_from(&self.jx);
        for j in 0..n {
            m[(n, j)] = row[j];
        }
        for i in 0..n {
            m[(i, n)] = self.jp[i];
        }
        m[(n, n)] = row[n];
        self.lu.factor()
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Newton at fixed p: corrects x in place. Returns the iterations and residual norm.
pub fn newton<P: Problem>(
    problem: &mut P,
    x: &mut [f64],
    p: f64,
    opts: &ContinuationOptions,
) -> Result<(usize, f64), ContinuationError<P::Error>> {
    let name = problem.parameter_name();
    let start = |cause| ContinuationError::Start { name, p, cause };
    let n = problem.dim();
    let mut w = Work::new(n);
    let mut e = vec![0.0; n + 1];
    e[n] = 1.0;
    let mut res = f64::INFINITY;
    // A starting guess may be rough: allow four times the corrector's iterations.
    let max_iterations = 4 * opts.max_iterations;
    for it in 0..=max_iterations {
        problem
            .jacobian(x, p, &mut w.r, &mut w.jx, &mut w.jp)
            .map_err(|err| start(StepFailure::Problem(err)))?;
        let previous = res;
        res = norm(&w.r);
        if !res.is_finite() {
            return Err(start(StepFailure::NotFinite));
        }
        // The bordered system with the row e_p keeps p fixed.
        if !w.factor_bordered(&e) {
            return Err(start(StepFailure::Singular));
        }
        for i in 0..n {
            w.rhs[i] = -w.r[i];
        }
        w.rhs[n] = 0.0;
        w.lu.solve_in_place(&mut w.rhs);
        let step = norm(&w.rhs[..n]);
        if opts.converged(res, previous, step, true) {
            for i in 0..n {
                x[i] += w.rhs[i];
            }
            return Ok((it, res));
        }
        if opts.stalled(res, previous, step, true) {
            return Err(start(StepFailure::NoiseFloor {
                residual: res,
                step,
            }));
        }
        backtrack(problem, x, p, &w.rhs[..n], res, &mut w.r);
    }
    Err(start(StepFailure::Diverged {
        residual: res,
        iterations: max_iterations,
    }))
}

/// Backtracking: halves the Newton step `dx` while the trial fails or the residual grows, so
/// that a rough first guess does not throw Newton out of the model's domain; applies the step.
fn backtrack<P: Problem>(
    problem: &mut P,
    x: &mut [f64],
    p: f64,
    dx: &[f64],
    res: f64,
    r: &mut [f64],
) {
    let mut lambda = 1.0;
    let mut trial = x.to_vec();
    for _ in 0..30 {
        for i in 0..x.len() {
            trial[i] = x[i] + lambda * dx[i];
        }
        let ok = problem.residual(&trial, p, r).is_ok()
            && norm(r) < res.max(1e-300) * (1.0 - 1e-4 * lambda);
        if ok {
            break;
        }
        lambda *= 0.5;
    }
    x.copy_from_slice(&trial);
}

/// Outcome of one corrector run.
struct Corrected {
    iterations: usize,
    residual: f64,
}

/// An iterate of the branch point's search: its arclength, determinant and (x, p).
#[derive(Clone)]
struct Bracketed {
    s: f64,
    f: f64,
    u: Vec<f64>,
}

/// The Illinois variant of regula falsi on the arclength: a bracket [s0, s1] of a sign change
/// with a weight at each end (the test function's value there, halved on the side that stays
/// when the same end moves twice running).
struct Illinois {
    s0: f64,
    w0: f64,
    s1: f64,
    w1: f64,
    side: i32,
}

impl Illinois {
    fn new((s0, f0): (f64, f64), (s1, f1): (f64, f64)) -> Self {
        Self {
            s0,
            w0: f0,
            s1,
            w1: f1,
            side: 0,
        }
    }

    /// The next iterate: the weighted secant's zero (the midpoint if the weights are equal).
    fn next(&self) -> f64 {
        if (self.w1 - self.w0).abs() > 0.0 {
            self.s1 - self.w1 * (self.s1 - self.s0) / (self.w1 - self.w0)
        } else {
            0.5 * (self.s0 + self.s1)
        }
    }

    /// Narrows the bracket with the value `fs` at `s`; true if it replaced the s1 end.
    fn update(&mut self, s: f64, fs: f64) -> bool {
        if (fs > 0.0) == (self.w1 > 0.0) {
            (self.s1, self.w1) = (s, fs);
            if self.side == 1 {
                self.w0 *= 0.5;
            }
            self.side = 1;
            true
        } else {
            (self.s0, self.w0) = (s, fs);
            if self.side == -1 {
                self.w1 *= 0.5;
            }
            self.side = -1;
            false
        }
    }

    fn width(&self) -> f64 {
        (self.s1 - self.s0).abs()
    }
}

/// The point at arclength `s` on the quadratic through the three `iterates` nearest it (a
/// predictor on the branch traced, closer to it than the tangent's near a branch point, where
/// the other branch is near too); None with fewer than three.
fn quadratic_guess(iterates: &[Bracketed], s: f64) -> Option<Vec<f64>> {
    let mut near: Vec<&Bracketed> = iterates.iter().collect();
    near.sort_by(|a, b| (a.s - s).abs().total_cmp(&(b.s - s).abs()));
    near.dedup_by(|a, b| a.s == b.s);
    near.truncate(3);
    (near.len() == 3).then(|| {
        (0..near[0].u.len())
            .map(|i| lagrange(&near, s, |b| b.u[i]).0)
            .collect()
    })
}

/// The polynomial through `nodes` (their arclengths and `value`s) at s, and its derivative.
fn lagrange(nodes: &[&Bracketed], s: f64, value: impl Fn(&Bracketed) -> f64) -> (f64, f64) {
    let (mut f, mut df) = (0.0, 0.0);
    for (j, nj) in nodes.iter().enumerate() {
        let (mut l, mut dl) = (1.0, 0.0);
        for (m, nm) in nodes.iter().enumerate() {
            if m != j {
                let d = nj.s - nm.s;
                dl = (dl * (s - nm.s) + l) / d;
                l *= (s - nm.s) / d;
            }
        }
        f += value(nj) * l;
        df += value(nj) * dl;
    }
    (f, df)
}

/// The result of one continuation step: the corrected point, its tangent and the sign of the
/// bordered determinant there.
struct Step<I> {
    point: Point<I>,
    tangent: Vec<f64>,
    det_sign: f64,
}

/// What [`Tracer::step`] gave: the step, a shorter step to try instead, or the branch's end.
enum Stepped<P: Problem> {
    Done(Step<P::Info>),
    Retry(f64),
    End(EndReason<P::Error>),
}

/// The tracer: problem, options and work arrays.
struct Tracer<'a, P: Problem> {
    problem: &'a mut P,
    opts: &'a ContinuationOptions,
    w: Work,
}

type StepResult<T, P> = Result<T, StepFailure<<P as Problem>::Error>>;

/// A converged start: its point, unit tangent and bordered determinant's sign.
type Started<P> =
    Result<(Point<<P as Problem>::Info>, Vec<f64>, f64), ContinuationError<<P as Problem>::Error>>;

impl<P: Problem> Tracer<'_, P> {
    /// Evaluates r (and, with `jacobian`, jx and jp) at w.u.
    fn evaluate(&mut self, jacobian: bool) -> StepResult<(), P> {
        let n = self.w.n;
        let (x, p) = self.w.u.split_at(n);
        let outcome = if jacobian {
            self.problem
                .jacobian(x, p[0], &mut self.w.r, &mut self.w.jx, &mut self.w.jp)
        } else {
            self.problem.residual(x, p[0], &mut self.w.r)
        };
        outcome.map_err(StepFailure::Problem)
    }

    /// Converges the start (x0, p0) and describes it: the first point, its unit tangent in
    /// the direction of p given by the sign of `direction`, and the bordered determinant's sign.
    fn start(&mut self, x0: &[f64], p0: f64, direction: f64) -> Started<P> {
        let n = self.w.n;
        let mut x = x0.to_vec();
        let name = self.problem.parameter_name();
        let (iterations, residual) = newton(self.problem, &mut x, p0, self.opts)?;
        self.w.u[..n].copy_from_slice(&x);
        self.w.u[n] = p0;
        let mut e = vec![0.0; n + 1];
        e[n] = direction.signum();
        let start = |cause| ContinuationError::Start { name, p: p0, cause };
        let (t, det_sign) = self.tangent(&e).map_err(start)?;
        let first = Corrected {
            iterations,
            residual,
        };
        let first = self.point(&first, t[n]).map_err(start)?;
        Ok((first, t, det_sign))
    }

    /// The first point a step `step` from `u` along `along` (see [`Begin::Along`]): its point,
    /// unit tangent oriented along `along`, and the bordered determinant's sign.
    fn start_along(&mut self, u: &[f64], along: &[f64], step: f64) -> Started<P> {
        let n = self.w.n;
        let name = self.problem.parameter_name();
        let p0 = u.get(n).copied().unwrap_or(f64::NAN);
        let start = |cause| ContinuationError::Start { name, p: p0, cause };
        if u.len() != n + 1 || along.len() != n + 1 {
            let length = if u.len() != n + 1 {
                u.len()
            } else {
                along.len()
            };
            return Err(ContinuationError::InvalidOption {
                field: "along (length of the branch point and direction)",
                value: length as f64,
                allowed: "the problem's unknowns and its parameter",
            });
        }
        if !(step > 0.0 && step.is_finite()) {
            return Err(ContinuationError::InvalidOption {
                field: "step",
                value: step,
                allowed: "(0, inf)",
            });
        }
        let pred: Vec<f64> = (0..=n).map(|i| u[i] + step * along[i]).collect();
        let c = self.correct(&pred, along).map_err(start)?;
        let (t, det_sign) = self.tangent(along).map_err(start)?;
        let first = self.point(&c, t[n]).map_err(start)?;
        Ok((first, t, det_sign))
    }

    /// Newton on the bordered system from u_pred along `t`; u (in w.u) ends on the hyperplane
    /// t . (u - u_pred) = 0.
    fn correct(&mut self, u_pred: &[f64], t: &[f64]) -> StepResult<Corrected, P> {
        // Newton-chord: the bordered Jacobian is factored at the predictor and reused while the
        // residual falls at least fourfold per iteration; otherwise it is refreshed.
        let n = self.w.n;
        self.w.u.copy_from_slice(u_pred);
        self.w.fresh = false;
        let mut res = f64::INFINITY;
        let mut refresh = true;
        for it in 0..=self.opts.max_iterations {
            let previous = res;
            self.evaluate(refresh)?;
            res = norm(&self.w.r);
            if !res.is_finite() {
                return Err(StepFailure::NotFinite);
            }
            if !refresh && res > 0.25 * previous {
                // Slow chord convergence: refresh the Jacobian here and redo this iteration.
                self.evaluate(true)?;
                res = norm(&self.w.r);
                refresh = true;
            }
            if refresh && !self.w.factor_bordered(t) {
                // A predictor that already solves the problem needs no step (one exactly on a
                // branch point, where the bordered matrix is singular).
                if res <= self.opts.residual_tol {
                    return Ok(Corrected {
                        iterations: it,
                        residual: res,
                    });
                }
                return Err(StepFailure::Singular);
            }
            let jacobian_here = refresh;
            refresh = false;
            for i in 0..n {
                self.w.rhs[i] = -self.w.r[i];
            }
            self.w.rhs[n] = -(0..=n)
                .map(|i| t[i] * (self.w.u[i] - u_pred[i]))
                .sum::<f64>();
            self.w.lu.solve_in_place(&mut self.w.rhs);
            let step = norm(&self.w.rhs);
            // Apply the correction (the last, tiny one too: a chord iterate is only linearly
            // convergent, so its error is about this step).
            for i in 0..=n {
                self.w.u[i] += self.w.rhs[i];
            }
            if self.opts.converged(res, previous, step, jacobian_here) {
                // The Jacobian, evaluated within step_tol of the result, still serves the
                // tangent.
                self.w.fresh = jacobian_here;
                return Ok(Corrected {
                    iterations: it,
                    residual: res,
                });
            }
            if self.opts.stalled(res, previous, step, jacobian_here) {
                return Err(StepFailure::NoiseFloor {
                    residual: res,
                    step,
                });
            }
        }
        Err(StepFailure::Diverged {
            residual: res,
            iterations: self.opts.max_iterations,
        })
    }

    /// The unit tangent at w.u, oriented along `previous`; also returns the sign of the
    /// bordered determinant. A converged corrector leaves the Jacobians current at w.u (it stops
    /// before applying its last, negligible step), so they are not evaluated again.
    fn tangent(&mut self, previous: &[f64]) -> StepResult<(Vec<f64>, f64), P> {
        let n = self.w.n;
        if !self.w.fresh {
            self.evaluate(true)?;
        }
        // After a converged correction along `previous`, the factored bordered matrix is
        // already [[jx, jp], [previous]] at u: reuse it.
        let reuse = self.w.fresh && self.w.factored_row.as_deref() == Some(previous);
        if !reuse && !self.w.factor_bordered(previous) {
            return Err(StepFailure::Singular);
        }
        let sign = self.w.lu.determinant_sign();
        let mut t = vec![0.0; n + 1];
        t[n] = 1.0;
        self.w.lu.solve_in_place(&mut t);
        let s = norm(&t);
        if !s.is_finite() || s == 0.0 {
            return Err(StepFailure::NoTangent);
        }
        t.iter_mut().for_each(|v| *v /= s);
        Ok((t, sign))
    }

    /// The converged point at w.u, described by the problem.
    fn point(&mut self, c: &Corrected, tangent_p: f64) -> StepResult<Point<P::Info>, P> {
        let n = self.w.n;
        let mut monitors = vec![0.0; self.problem.monitors().len()];
        let (x, p) = self.w.u.split_at(n);
        let info = self
            .problem
            .inspect(x, p[0], &mut monitors)
            .map_err(StepFailure::Problem)?;
        Ok(Point {
            x: x.to_vec(),
            p: p[0],
            tangent_p,
            iterations: c.iterations,
            residual: c.residual,
            monitors,
            info,
        })
    }

    /// One predictor-corrector step of arclength h from `last` along `t`: the corrected point
    /// (in w.u), its tangent and the sign of the bordered determinant there.
    fn advance(
        &mut self,
        last: &Point<P::Info>,
        t: &[f64],
        h: f64,
    ) -> StepResult<(Corrected, Vec<f64>, f64), P> {
        let n = self.w.n;
        let pred: Vec<f64> = (0..=n)
            .map(|i| if i < n { last.x[i] } else { last.p } + h * t[i])
            .collect();
        let c = self.correct(&pred, t)?;
        let (tangent, det_sign) = self.tangent(t)?;
        if dot(&tangent, t).clamp(-1.0, 1.0).acos() > self.opts.max_angle {
            return Err(StepFailure::TurnedTooSharply);
        }
        Ok((c, tangent, det_sign))
    }

    /// The determinant of the bordered matrix last factored, times exp(-log_ref).
    fn scaled_determinant(&self, log_ref: f64) -> f64 {
        self.w.lu.determinant_sign() * (self.w.lu.log_abs_determinant() - log_ref).exp()
    }

    /// Locates the branch point between `a` (tangent `ta`) and arclength `s_b` along `ta`,
    /// where the bordered determinant changes sign: the zero of the determinant of
    /// [[r_x, r_p], [ta]] (smooth along the branch, with a simple zero there; relative to its
    /// size at `a`) by the Illinois variant of regula falsi on the arclength. Near the branch
    /// point every bordered corrector is nearly singular (its steps wander along the other
    /// branch while the residual is already met): each iterate past the bracket's ends is
    /// corrected from the quadratic through the three iterates nearest it (on the branch
    /// traced, where the tangent's predictor lies nearer the other branch), and one whose
    /// corrector does not converge, or takes more than the target iterations to, is not used;
    /// the next closes in on it from one of the bracket's ends, and the search goes on, for at
    /// most four such failures or until the bracket is below 1e-12 of `s_b`. The branch point is
    /// then interpolated through the three iterates nearest the bracket's secant zero
    /// ([`Self::interpolated`]). Returns it and whether the search converged: the bracket below
    /// 1e-4 of `s_b`, or the corrector's limit met with the bracket below a tenth of it; and the
    /// interpolated point's residual within ten times the noise cap.
    fn locate_branch_point(
        &mut self,
        a: &Point<P::Info>,
        ta: &[f64],
        s_b: f64,
    ) -> StepResult<(Point<P::Info>, bool), P> {
        let mut log_ref = 0.0;
        let mut ends: Vec<Bracketed> = Vec::with_capacity(2);
        for (k, s) in [0.0, s_b].into_iter().enumerate() {
            let Some(f) = self.determinant_at(a, ta, s, log_ref, None)? else {
                return Ok((a.clone(), false));
            };
            if k == 0 {
                log_ref = self.w.lu.log_abs_determinant();
                if !log_ref.is_finite() {
                    return Ok((a.clone(), false));
                }
            }
            let f = if k == 0 { f.signum() } else { f };
            ends.push(Bracketed {
                s,
                f,
                u: self.w.u.clone(),
            });
        }
        let (mut lo, mut hi) = (ends[0].clone(), ends[1].clone());
        let mut iterates = ends;
        let opposite = lo.f * hi.f < 0.0;
        if !opposite {
            // The sign change seen along the steps' own tangents is not seen along `ta`.
            return Ok((a.clone(), false));
        }
        let mut bracket = Illinois::new((lo.s, lo.f), (hi.s, hi.f));
        let mut limit = false;
        // Where an iterate fails, the next one closes in on it from one of the bracket's ends
        // (halving its distance to it, from either end in turn) and regula falsi goes on from
        // the narrower bracket, until `MAX_FAILED` have failed.
        const MAX_FAILED: usize = 4;
        let (mut failed, mut towards): (usize, Option<f64>) = (0, None);
        for _ in 0..60 {
            if (hi.s - lo.s).abs() <= 1e-12 * s_b.abs() || failed >= MAX_FAILED {
                break;
            }
            let s = match towards {
                Some(bad) if failed % 2 == 1 => lo.s + 0.5 * (bad - lo.s),
                Some(bad) => hi.s + 0.5 * (bad - hi.s),
                None => bracket.next(),
            };
            let guess = quadratic_guess(&iterates, s);
            let fs = match self.determinant_at(a, ta, s, log_ref, guess.as_deref()) {
                Ok(Some(fs)) => {
                    towards = None;
                    fs
                }
                outcome => {
                    limit |= matches!(outcome, Ok(None));
                    failed += 1;
                    towards = Some(s);
                    continue;
                }
            };
            let here = Bracketed {
                s,
                f: fs,
                u: self.w.u.clone(),
            };
            iterates.push(here.clone());
            if fs == 0.0 {
                (lo, hi) = (here.clone(), here);
                break;
            }
            if bracket.update(s, fs) {
                hi = here;
            } else {
                lo = here;
            }
        }
        let narrow = (hi.s - lo.s).abs() <= 1e-4 * s_b.abs();
        let near = limit && (hi.s - lo.s).abs() <= 0.1 * s_b.abs();
        let point = self.interpolated((&lo, &hi), &iterates, ta[self.w.n])?;
        let solves = point.residual <= 10.0 * self.opts.noise_cap();
        Ok((point, (narrow || near) && solves))
    }

    /// A branch point between `last` and the step's new point `pt`: located, with the other
    /// branch's direction; or, where the search does not converge, `pt` (the first point past
    /// it), unconverged, with no direction.
    #[allow(clippy::type_complexity)]
    fn branch_point_event(
        &mut self,
        last: &Point<P::Info>,
        t: &[f64],
        s_b: f64,
        pt: &Point<P::Info>,
    ) -> (StepResult<(Point<P::Info>, bool), P>, Option<Vec<f64>>) {
        match self.locate_branch_point(last, t, s_b) {
            Ok((located, true)) => {
                let direction = self.branch_direction(t);
                (Ok((located, true)), direction)
            }
            Ok((_, false)) => (Ok((pt.clone(), false)), None),
            Err(e) => (Err(e), None),
        }
    }

    /// The branch point from the search's iterates: the zero of the determinant interpolated
    /// through the three iterates nearest the secant zero of the bracket `lo`, `hi` (a
    /// quadratic; the secant with fewer), and (x, p) interpolated through the same iterates
    /// there (left in w.u), described with the tangent's parameter component `tangent_p`.
    fn interpolated(
        &mut self,
        (lo, hi): (&Bracketed, &Bracketed),
        iterates: &[Bracketed],
        tangent_p: f64,
    ) -> StepResult<Point<P::Info>, P> {
        let n = self.w.n;
        let secant = if hi.f != lo.f {
            lo.s - lo.f * (hi.s - lo.s) / (hi.f - lo.f)
        } else {
            lo.s
        };
        let mut near: Vec<&Bracketed> = iterates.iter().collect();
        near.sort_by(|a, b| (a.s - secant).abs().total_cmp(&(b.s - secant).abs()));
        near.dedup_by(|a, b| a.s == b.s);
        near.truncate(3);
        let (s_min, s_max) = (lo.s.min(hi.s), lo.s.max(hi.s));
        let mut root = secant;
        if near.len() == 3 {
            // Newton on the interpolating quadratic, from the secant zero, kept in the bracket.
            for _ in 0..8 {
                let (f, df) = lagrange(&near, root, |b| b.f);
                if df == 0.0 {
                    break;
                }
                root = (root - f / df).clamp(s_min, s_max);
            }
        } else if lo.s != hi.s {
            near = vec![lo, hi];
        } else {
            near = vec![lo];
        }
        for i in 0..=n {
            self.w.u[i] = lagrange(&near, root, |b| b.u[i]).0;
        }
        self.w.fresh = false;
        self.evaluate(false)?;
        let residual = norm(&self.w.r);
        let c = Corrected {
            iterations: 0,
            residual,
        };
        self.point(&c, tangent_p)
    }

    /// The bordered determinant relative to exp(log_ref) at the corrected point at arclength
    /// `s` from `a` along `ta` (left in w.u; zero if the matrix is exactly singular), corrected
    /// from `guess` (a point on that hyperplane) or else from the tangent's predictor; None
    /// where the corrector gives up with its residual below the noise cap (the larger of
    /// `residual_tol` and `noise_residual_tol`) but its step above `step_tol` (a branch point's
    /// near-singular neighbourhood), or, from a guess, needs more than the target iterations.
    fn determinant_at(
        &mut self,
        a: &Point<P::Info>,
        ta: &[f64],
        s: f64,
        log_ref: f64,
        guess: Option<&[f64]>,
    ) -> StepResult<Option<f64>, P> {
        let n = self.w.n;
        let pred: Vec<f64> = match guess {
            Some(g) => g.to_vec(),
            None => (0..=n)
                .map(|i| if i < n { a.x[i] } else { a.p } + s * ta[i])
                .collect(),
        };
        match self.correct(&pred, ta) {
            // From the quadratic's guess a corrector on the branch converges at once; one that
            // takes longer is wandering towards the other branch.
            Ok(c) if guess.is_some() && c.iterations > self.opts.target_iterations => {
                return Ok(None)
            }
            Ok(_) => {}
            Err(StepFailure::Diverged { residual, .. }) if residual < self.opts.noise_cap() => {
                return Ok(None)
            }
            Err(e) => return Err(e),
        };
        match self.tangent(ta) {
            Ok(_) => Ok(Some(self.scaled_determinant(log_ref))),
            Err(StepFailure::Singular | StepFailure::NoTangent) => Ok(Some(0.0)),
            Err(e) => Err(e),
        }
    }

    /// At a branch point just located (at w.u), the other branch's
    /// direction: the right singular vector of the smallest singular value of the bordered
    /// matrix [[r_x, r_p], [ta]] (ta the branch's tangent before it), a unit null vector of
    /// [r_x r_p] orthogonal to ta. None unless that singular value is below 1e-2 of the next
    /// (a simple branch point: one direction more than the branch's; the located point is the
    /// nearest the corrector could solve, not the branch point itself, so the smallest value is
    /// small, not zero).
    fn branch_direction(&mut self, ta: &[f64]) -> Option<Vec<f64>> {
        let n = self.w.n;
        self.evaluate(true).ok()?;
        self.w.fresh = false;
        let b = Mat::from_fn(n + 1, n + 1, |i, j| match (i < n, j < n) {
            (true, true) => self.w.jx[(i, j)],
            (true, false) => self.w.jp[i],
            (false, _) => ta[j],
        });
        let svd = b.svd().ok()?;
        let s = svd.S().column_vector();
        let (largest, smallest) = (s[0], s[n]);
        let next = if n > 0 { s[n - 1] } else { largest };
        let simple = smallest <= 1e-2 * next;
        if !simple {
            return None;
        }
        let v = svd.V();
        Some((0..=n).map(|i| v[(i, n)]).collect())
    }

    /// Locates a zero of `f` between the branch point `a` (tangent `ta`) and a point at
    /// arclength `s_b` along `ta`, where f changes sign, by the Illinois variant of regula falsi
    /// on the arclength. Returns the located point and whether the tolerance was met.
    fn locate(
        &mut self,
        a: &Point<P::Info>,
        ta: &[f64],
        s_b: f64,
        (f_a, f_b): (f64, f64),
        test: Test,
    ) -> StepResult<(Point<P::Info>, bool), P> {
        let n = self.w.n;
        let mut ua = a.x.clone();
        ua.push(a.p);
        let mut bracket = Illinois::new((0.0, f_a), (s_b, f_b));
        // The last iterate (its corrector's outcome, state and tangent component), inspected
        // in full only once it is the answer.
        let mut best: Option<(Corrected, Vec<f64>, f64)> = None;
        let (mut last_p, mut last_s) = (f64::NAN, f64::NAN);
        let scale = f_a.abs().max(f_b.abs());
        for _ in 0..60 {
            let s = bracket.next();
            let pred: Vec<f64> = (0..=n).map(|i| ua[i] + s * ta[i]).collect();
            let c = self.correct(&pred, ta)?;
            let (t, _) = self.tangent(ta)?;
            let p = self.w.u[n];
            let fs = match test {
                Test::Fold => t[n],
                Test::Bound(bound) => p - bound,
                Test::Monitor(k) => {
                    let (x, p) = self.w.u.split_at(n);
                    self.problem
                        .monitor(x, p[0], k)
                        .map_err(StepFailure::Problem)?
                }
            };
            // Converged when the arclength has settled (not only the parameter, which is
            // insensitive to the arclength at a fold) and the parameter meets its tolerance.
            let settled =
                (s - last_s).abs() < 1e-10 && (p - last_p).abs() < 0.1 * self.opts.event_tol;
            let done = settled || bracket.width() < 1e-14 || fs.abs() <= 1e-14 * scale;
            (last_p, last_s) = (p, s);
            if done {
                return Ok((self.point(&c, t[n])?, true));
            }
            best = Some((c, self.w.u.clone(), t[n]));
            bracket.update(s, fs);
        }
        match best {
            Some((c, u, tangent_p)) => {
                self.w.u.copy_from_slice(&u);
                self.w.fresh = false;
                Ok((self.point(&c, tangent_p)?, false))
            }
            None => Ok((a.clone(), false)),
        }
    }

    /// One step of arclength `h` from `last` along `t`, described: a corrector failure asks
    /// for half the step (the branch ends below `min_step`, or at a noise floor, which a
    /// shorter step does not lower); a step that lands far beyond a parameter bound asks for
    /// one that ends just past it (the problem is never described far outside the range); the
    /// problem's failure to describe a converged point ends the branch there.
    fn step(&mut self, last: &Point<P::Info>, t: &[f64], h: f64) -> Stepped<P> {
        let n = self.w.n;
        let failure = |cause| {
            Stepped::End(EndReason::Failure {
                p: last.p,
                step: h,
                cause,
            })
        };
        let (c, tangent, det_sign) = match self.advance(last, t, h) {
            Ok(v) => v,
            Err(cause) => {
                let noise = matches!(cause, StepFailure::NoiseFloor { .. });
                if 0.5 * h < self.opts.min_step || noise {
                    return failure(cause);
                }
                return Stepped::Retry(0.5 * h);
            }
        };
        if let Some(shorter) = overshoot(self.opts, last.p, self.w.u[n], h) {
            return Stepped::Retry(shorter);
        }
        match self.point(&c, tangent[n]) {
            Ok(point) => Stepped::Done(Step {
                point,
                tangent,
                det_sign,
            }),
            Err(cause) => failure(cause),
        }
    }

    /// Every event between `last` (tangent `t`) and the step's new point at arclength `s_b`,
    /// located and in arclength order.
    fn events(
        &mut self,
        last: &Point<P::Info>,
        t: &[f64],
        det_sign: f64,
        step: &Step<P::Info>,
        s_b: f64,
        after: usize,
    ) -> Vec<Event<P::Info, P::Error>> {
        let pt = &step.point;
        let event = |kind, r| event_from(kind, after, pt, r);
        let mut found: Vec<Event<P::Info, P::Error>> = Vec::new();
        if last.tangent_p * pt.tangent_p < 0.0 {
            let r = self.locate(last, t, s_b, (last.tangent_p, pt.tangent_p), Test::Fold);
            found.push(event(EventKind::Fold, r));
        }
        if step.det_sign * det_sign < 0.0 {
            let (r, direction) = self.branch_point_event(last, t, s_b, pt);
            found.push(Event {
                direction,
                ..event(EventKind::BranchPoint, r)
            });
        }
        // Monitors that need no precise place are placed last (below).
        let mut unlocated = Vec::new();
        for k in 0..last.monitors.len() {
            let (fa, fb) = (last.monitors[k], pt.monitors[k]);
            if fa * fb < 0.0 {
                if self.problem.monitors()[k].locate {
                    let r = self.locate(last, t, s_b, (fa, fb), Test::Monitor(k));
                    found.push(event(EventKind::Monitor(k), r));
                } else {
                    unlocated.push((k, fa, fb));
                }
            }
        }
        for bound in [self.opts.p_min, self.opts.p_max] {
            if (last.p - bound) * (pt.p - bound) < 0.0 || pt.p == bound {
                let test = Test::Bound(bound);
                let r = self.locate(last, t, s_b, (last.p - bound, pt.p - bound), test);
                // The bound is met exactly enough by construction of the location.
                found.push(event(EventKind::ParameterBound, r.map(|(q, _)| (q, true))));
            }
        }
        // A monitor that needs no precise place is the step's own point, unless the step has
        // other events: then it is located, so that they fall on its right side (a segment
        // that ends there leaves to the next segment the events beyond it, and a bound or a
        // dead point before it ends the branch where it is).
        let alone = found.is_empty();
        for (k, fa, fb) in unlocated {
            let r = if alone {
                Ok((pt.clone(), true))
            } else {
                self.locate(last, t, s_b, (fa, fb), Test::Monitor(k))
            };
            found.push(event(EventKind::Monitor(k), r));
        }
        found.sort_by(|a, b| {
            let d = |e: &Event<P::Info, P::Error>| dot_point(&e.point, last, t);
            d(a).total_cmp(&d(b))
        });
        found
    }
}

/// An event of `kind` after point `after` from its location's outcome `r`. An event whose
/// location fails is kept at the step's new point `pt`, marked not converged: a fold or a
/// parameter bound is never lost because the corrector cannot refine it (single shooting near
/// strongly unstable orbits, whose residual stalls at the integration error, ran on past the
/// range's end when its bound was dropped).
fn event_from<I: Clone, E: std::error::Error>(
    kind: EventKind,
    after: usize,
    pt: &Point<I>,
    r: Result<(Point<I>, bool), StepFailure<E>>,
) -> Event<I, E> {
    let (point, converged, failure) = match r {
        Ok((point, converged)) => (point, converged, None),
        Err(cause) => (pt.clone(), false, Some(cause)),
    };
    Event {
        kind,
        after,
        point,
        converged,
        failure,
        direction: None,
    }
}

/// Adds the step's events to the branch; if one of them ends it (a terminal monitor, a
/// parameter bound), the branch ends on that event's point and the end reason is returned.
fn record_events<I: Clone, E: std::error::Error>(
    branch: &mut Branch<I, E>,
    found: Vec<Event<I, E>>,
    terminal: &[bool],
    stop_at_branch_point: bool,
) -> Option<EndReason<E>> {
    for ev in found {
        let end = match ev.kind {
            EventKind::ParameterBound => Some(EndReason::ParameterBound),
            EventKind::Monitor(k) if terminal[k] => Some(EndReason::Terminal { monitor: k }),
            EventKind::BranchPoint if stop_at_branch_point => Some(EndReason::BranchPoint),
            _ => None,
        };
        match end {
            Some(end) => {
                branch.points.push(ev.point.clone());
                if ev.kind != EventKind::ParameterBound {
                    branch.events.push(ev);
                }
                return Some(end);
            }
            None => branch.events.push(ev),
        }
    }
    None
}

/// The branch a problem's trace gives, or why it could not start.
pub type Traced<P> = Result<
    Branch<<P as Problem>::Info, <P as Problem>::Error>,
    ContinuationError<<P as Problem>::Error>,
>;

/// Traces a branch from the approximate solution `x0` at parameter `p0`, starting in the
/// direction of increasing p if `direction > 0`, decreasing otherwise.
pub fn trace<P: Problem>(
    problem: &mut P,
    x0: &[f64],
    p0: f64,
    direction: f64,
    opts: &ContinuationOptions,
) -> Traced<P> {
    trace_from(problem, Begin::At { x0, p0, direction }, opts)
}

/// Where a branch begins.
#[derive(Debug, Clone, Copy)]
pub enum Begin<'a> {
    /// Newton at the fixed parameter p0 from `x0`, then along increasing p if
    /// `direction > 0`, decreasing otherwise.
    At {
        /// The approximate solution.
        x0: &'a [f64],
        /// Its parameter.
        p0: f64,
        /// The sign of the first step in p.
        direction: f64,
    },
    /// A step of arclength `step` from the point `u` = (x, p) along the unit vector `along`,
    /// corrected on the hyperplane through the predictor orthogonal to `along`, and oriented
    /// along it: the switch to another branch at a branch point `u` (`along` the event's
    /// [`Event::direction`], or its opposite for the other half of that branch).
    Along {
        /// The branch point (x, p).
        u: &'a [f64],
        /// The unit direction in (x, p).
        along: &'a [f64],
        /// The arclength of the first step (> 0).
        step: f64,
    },
}

/// Traces a branch from `begin` (see [`Begin`]).
pub fn trace_from<P: Problem>(
    problem: &mut P,
    begin: Begin,
    opts: &ContinuationOptions,
) -> Traced<P> {
    opts.validate()?;
    let n = problem.dim();
    let mut tr = Tracer {
        problem,
        opts,
        w: Work::new(n),
    };
    let (first, mut t, mut det_sign) = match begin {
        Begin::At { x0, p0, direction } => tr.start(x0, p0, direction)?,
        Begin::Along { u, along, step } => tr.start_along(u, along, step)?,
    };
    let mut closure = Closure::new(&first, &t, opts.max_angle);
    let leaves = leaves_range(opts, first.p, t[n]);
    let mut branch = Branch {
        points: vec![first],
        events: Vec::new(),
        end: EndReason::MaxPoints,
    };
    if leaves {
        branch.end = EndReason::ParameterBound;
        return Ok(branch);
    }
    let terminal: Vec<bool> = tr.problem.monitors().iter().map(|m| m.terminal).collect();
    let mut h = opts.initial_step;
    while branch.points.len() < opts.max_points {
        let Some(last) = branch.points.last().cloned() else {
            break;
        };
        let step = match tr.step(&last, &t, h) {
            Stepped::Done(step) => step,
            Stepped::Retry(shorter) => {
                h = shorter;
                continue;
            }
            Stepped::End(end) => {
                branch.end = end;
                return Ok(branch);
            }
        };
        let mut found = tr.events(&last, &t, det_sign, &step, h, branch.points.len() - 1);
        // A step that passes the start closes the branch there: its events beyond the start
        // are the first steps' again.
        let closes_at = closure.passes(&last, &t, &step.point);
        if let Some(s) = closes_at {
            found.retain(|e| dot_point(&e.point, &last, &t) <= s);
        }
        if let Some(end) = record_events(&mut branch, found, &terminal, opts.stop_at_branch_point) {
            branch.end = end;
            return Ok(branch);
        }
        if closes_at.is_some() {
            branch.points.push(branch.points[0].clone());
            branch.end = EndReason::Closed;
            return Ok(branch);
        }
        h = next_step(h, step.point.iterations, opts);
        branch.points.push(step.point);
        (t, det_sign) = (step.tangent, step.det_sign);
    }
    branch.end = EndReason::MaxPoints;
    Ok(branch)
}

/// The next step from the corrector's effort: longer after fewer iterations than the target,
/// shorter after more.
fn next_step(h: f64, iterations: usize, opts: &ContinuationOptions) -> f64 {
    match iterations.cmp(&opts.target_iterations) {
        std::cmp::Ordering::Less => (h * 1.5).min(opts.max_step),
        std::cmp::Ordering::Greater => (h * 0.6).max(opts.min_step),
        std::cmp::Ordering::Equal => h,
    }
}

/// Watches for a branch that comes back through its first point: the start's (x, p), its
/// tangent, and how far the branch has been from it.
struct Closure {
    origin: Vec<f64>,
    tangent: Vec<f64>,
    farthest: f64,
    min_cos: f64,
}

impl Closure {
    fn new<I>(first: &Point<I>, tangent: &[f64], max_angle: f64) -> Self {
        Self {
            origin: joint(first),
            tangent: tangent.to_vec(),
            farthest: 0.0,
            min_cos: (2.0 * max_angle).cos(),
        }
    }

    /// Where the step from `a` (tangent `t`) to `b` passes the start in its direction, having
    /// been more than two such steps away from it: the start's arclength along t from a. The
    /// start must lie between a and b along the chord, within a tenth of its length of it (a
    /// chord's sagitta is below max_angle / 8 of it), and the chord within twice max_angle of
    /// the first tangent.
    fn passes<I>(&mut self, a: &Point<I>, t: &[f64], b: &Point<I>) -> Option<f64> {
        let (ua, ub) = (joint(a), joint(b));
        let chord: Vec<f64> = ub.iter().zip(&ua).map(|(b, a)| b - a).collect();
        let length = norm(&chord);
        let to_origin: Vec<f64> = self.origin.iter().zip(&ua).map(|(o, a)| o - a).collect();
        let been_away = self.farthest > 2.0 * length;
        let from_b: Vec<f64> = self.origin.iter().zip(&ub).map(|(o, b)| o - b).collect();
        self.farthest = self.farthest.max(norm(&from_b));
        if !(been_away && length > 0.0) {
            return None;
        }
        let s = dot(&to_origin, &chord) / (length * length);
        let off: Vec<f64> = to_origin
            .iter()
            .zip(&chord)
            .map(|(o, c)| o - s * c)
            .collect();
        let passes = (0.0..=1.0).contains(&s)
            && norm(&off) < 0.1 * length
            && dot(&chord, &self.tangent) > self.min_cos * length;
        passes.then(|| dot(&to_origin, t))
    }
}

/// A point's (x, p).
fn joint<I>(pt: &Point<I>) -> Vec<f64> {
    let mut u = pt.x.clone();
    u.push(pt.p);
    u
}

/// True if a branch at parameter `p` heading with parameter rate `dp` leaves the range: on a
/// bound (or past it) and heading out. A start there ends at once (the bound test of a step
/// sees only a crossing).
fn leaves_range(opts: &ContinuationOptions, p: f64, dp: f64) -> bool {
    (p >= opts.p_max && dp > 0.0) || (p <= opts.p_min && dp < 0.0)
}

/// If a step of arclength h from parameter `from` to `to` goes beyond a bound by more than half
/// the bound's size (a frequency bound of 0.001 overshot to nearly 0, where a period is
/// endless), the step that ends just past the bound.
fn overshoot(opts: &ContinuationOptions, from: f64, to: f64, h: f64) -> Option<f64> {
    [opts.p_min, opts.p_max].into_iter().find_map(|bound| {
        let (before, beyond) = ((bound - from).abs(), (to - bound).abs());
        let crosses = (from - bound) * (to - bound) < 0.0;
        let far = beyond > 0.5 * bound.abs() && beyond > 1e-12;
        (crosses && far && h > opts.min_step)
            .then(|| (h * 1.01 * before / (before + beyond)).max(opts.min_step))
    })
}

/// Arclength position of an event point along the step from `last` (for ordering events).
fn dot_point<I>(p: &Point<I>, last: &Point<I>, t: &[f64]) -> f64 {
    let n = p.x.len();
    let mut s = 0.0;
    for i in 0..n {
        s += (p.x[i] - last.x[i]) * t[i];
    }
    s + (p.p - last.p) * t[n]
}

#[cfg(test)]
mod tests;
