//! Generic pseudo-arclength continuation: it knows only a residual r(x, p), its Jacobians and one
//! parameter p. Harmonic balance, shooting and later two-parameter problems all use it.
//!
//! Predictor: the unit tangent. Corrector: Newton on the bordered (Keller) system
//! [r(x, p); t . (u - u_pred)] = 0, solved with faer's LU. Step control: corrector iterations
//! and the angle between successive tangents. Events: folds (the tangent's p component changes
//! sign), simple branch points (the bordered determinant changes sign), and the problem's own
//! monitors (period doubling, dead points, ...), each located by a bracketing secant search.

mod options;

pub use options::ContinuationOptions;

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
}

/// What continuation needs from a problem: a residual in n unknowns and one parameter.
pub trait Problem {
    /// The problem's own failure (e.g. the state left the model's domain).
    type Error: std::error::Error;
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
    /// What the problem reports at each converged point (its outputs), kept with the point.
    type Info: Clone + std::fmt::Debug;
    /// Describes a converged point: fills the monitor values and returns the point's info.
    fn inspect(
        &mut self,
        x: &[f64],
        p: f64,
        monitors: &mut [f64],
    ) -> Result<Self::Info, Self::Error>;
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
}

/// A located event.
#[derive(Debug, Clone, PartialEq)]
pub struct Event<I> {
    /// The kind.
    pub kind: EventKind,
    /// Index of the branch point just before the event.
    pub after: usize,
    /// The located point.
    pub point: Point<I>,
    /// False if the location search did not meet its tolerance (the point is the best found).
    pub converged: bool,
}

/// Why a branch ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum EndReason {
    /// The parameter reached a bound (the last point sits on it).
    ParameterBound,
    /// The maximum number of points was reached.
    MaxPoints,
    /// A terminal monitor reached zero (the last point is the located zero).
    Terminal {
        /// Index of the monitor.
        monitor: usize,
    },
    /// The continuation failed; the points before the failure are kept.
    Failure {
        /// What happened, with where.
        message: String,
    },
}

/// A traced branch: its points in order, the events on it and how it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch<I> {
    /// Points in arclength order.
    pub points: Vec<Point<I>>,
    /// Events in arclength order.
    pub events: Vec<Event<I>>,
    /// How the branch ended.
    pub end: EndReason,
}

/// Errors that stop continuation before it has a branch.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ContinuationError {
    /// An option is out of its allowed range.
    #[error("continuation option `{field}` = {value} is outside the allowed range {allowed}")]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// Newton did not converge at the starting point.
    #[error(
        "the corrector diverged at p = {p}: residual {residual:.3e} after {iterations} iterations"
    )]
    CorrectorDiverged {
        /// The parameter.
        p: f64,
        /// The last residual norm.
        residual: f64,
        /// Iterations taken.
        iterations: usize,
    },
    /// The Jacobian is singular at the starting point.
    #[error("singular Jacobian at p = {p}")]
    Singular {
        /// The parameter.
        p: f64,
    },
    /// The problem failed at the starting point.
    #[error("the problem failed at p = {p}: {message}")]
    Problem {
        /// The parameter.
        p: f64,
        /// The problem's message.
        message: String,
    },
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
) -> Result<(usize, f64), ContinuationError> {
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
            .map_err(|err| ContinuationError::Problem {
                p,
                message: err.to_string(),
            })?;
        res = norm(&w.r);
        if !res.is_finite() {
            break;
        }
        // The bordered system with the row e_p keeps p fixed.
        if !w.factor_bordered(&e) {
            return Err(ContinuationError::Singular { p });
        }
        for i in 0..n {
            w.rhs[i] = -w.r[i];
        }
        w.rhs[n] = 0.0;
        w.lu.solve_in_place(&mut w.rhs);
        let step = norm(&w.rhs[..n]);
        if res < opts.residual_tol && step < opts.step_tol {
            for i in 0..n {
                x[i] += w.rhs[i];
            }
            return Ok((it, res));
        }
        // Backtracking: halve the step while the trial fails or the residual grows, so that a
        // rough first guess does not throw Newton out of the model's domain.
        let mut lambda = 1.0;
        let mut trial = x.to_vec();
        for _ in 0..30 {
            for i in 0..n {
                trial[i] = x[i] + lambda * w.rhs[i];
            }
            let ok = problem.residual(&trial, p, &mut w.r).is_ok()
                && norm(&w.r) < res.max(1e-300) * (1.0 - 1e-4 * lambda);
            if ok {
                break;
            }
            lambda *= 0.5;
        }
        x.copy_from_slice(&trial);
    }
    Err(ContinuationError::CorrectorDiverged {
        p,
        residual: res,
        iterations: max_iterations,
    })
}

/// Outcome of one corrector run.
struct Corrected {
    iterations: usize,
    residual: f64,
}

/// The tracer: problem, options and work arrays.
struct Tracer<'a, P: Problem> {
    problem: &'a mut P,
    opts: &'a ContinuationOptions,
    w: Work,
}

impl<P: Problem> Tracer<'_, P> {
    /// Newton on the bordered system from u_pred along `t`; u (in w.u) ends on the hyperplane
    /// t . (u - u_pred) = 0.
    fn correct(&mut self, u_pred: &[f64], t: &[f64]) -> Result<Corrected, String> {
        // Newton-chord: the bordered Jacobian is factored at the predictor and reused while the
        // residual falls at least fourfold per iteration; otherwise it is refreshed.
        let n = self.w.n;
        self.w.u.copy_from_slice(u_pred);
        self.w.fresh = false;
        let mut res = f64::INFINITY;
        let mut refresh = true;
        for it in 0..=self.opts.max_iterations {
            let (x, p) = self.w.u.split_at(n);
            let p = p[0];
            let previous = res;
            if refresh {
                self.problem
                    .jacobian(x, p, &mut self.w.r, &mut self.w.jx, &mut self.w.jp)
                    .map_err(|e| e.to_string())?;
            } else {
                self.problem
                    .residual(x, p, &mut self.w.r)
                    .map_err(|e| e.to_string())?;
            }
            res = norm(&self.w.r);
            if !res.is_finite() {
                return Err(format!("non-finite residual at p = {p}"));
            }
            if !refresh && res > 0.25 * previous {
                // Slow chord convergence: refresh the Jacobian here and redo this iteration.
                self.problem
                    .jacobian(x, p, &mut self.w.r, &mut self.w.jx, &mut self.w.jp)
                    .map_err(|e| e.to_string())?;
                refresh = true;
            }
            if refresh && !self.w.factor_bordered(t) {
                return Err(format!("singular bordered Jacobian at p = {p}"));
            }
            let jacobian_here = refresh;
            refresh = false;
            for i in 0..n {
                self.w.rhs[i] = -self.w.r[i];
            }
            let mut c = 0.0;
            for i in 0..=n {
                c += t[i] * (self.w.u[i] - u_pred[i]);
            }
            self.w.rhs[n] = -c;
            self.w.lu.solve_in_place(&mut self.w.rhs);
            let step = norm(&self.w.rhs);
            if res < self.opts.residual_tol && step < self.opts.step_tol {
                // Apply the last (tiny) correction too: a chord iterate is only linearly
                // convergent, so its error is about this step. The Jacobian, evaluated within
                // step_tol of the result, still serves the tangent.
                for i in 0..=n {
                    self.w.u[i] += self.w.rhs[i];
                }
                self.w.fresh = jacobian_here;
                return Ok(Corrected {
                    iterations: it,
                    residual: res,
                });
            }
            for i in 0..=n {
                self.w.u[i] += self.w.rhs[i];
            }
        }
        Err(format!(
            "corrector diverged at p = {}: residual {res:.3e} after {} iterations",
            self.w.u[n], self.opts.max_iterations
        ))
    }

    /// The unit tangent at w.u, oriented along `previous`; also returns the sign of the
    /// bordered determinant. A converged corrector leaves the Jacobians current at w.u (it stops
    /// before applying its last, negligible step), so they are not evaluated again.
    fn tangent(&mut self, previous: &[f64]) -> Result<(Vec<f64>, f64), String> {
        let n = self.w.n;
        if !self.w.fresh {
            let (x, p) = self.w.u.split_at(n);
            self.problem
                .jacobian(x, p[0], &mut self.w.r, &mut self.w.jx, &mut self.w.jp)
                .map_err(|e| e.to_string())?;
        }
        // After a converged correction along `previous`, the factored bordered matrix is
        // already [[jx, jp], [previous]] at u: reuse it.
        let reuse = self.w.fresh && self.w.factored_row.as_deref() == Some(previous);
        if !reuse && !self.w.factor_bordered(previous) {
            return Err(format!("singular bordered Jacobian at p = {}", self.w.u[n]));
        }
        let sign = self.w.lu.determinant_sign();
        let mut t = vec![0.0; n + 1];
        t[n] = 1.0;
        self.w.lu.solve_in_place(&mut t);
        let s = norm(&t);
        if !s.is_finite() || s == 0.0 {
            return Err(format!("no tangent at p = {}", self.w.u[n]));
        }
        t.iter_mut().for_each(|v| *v /= s);
        Ok((t, sign))
    }

    fn point(&mut self, c: &Corrected, tangent_p: f64) -> Result<Point<P::Info>, String> {
        let n = self.w.n;
        let mut monitors = vec![0.0; self.problem.monitors().len()];
        let (x, p) = self.w.u.split_at(n);
        let info = self
            .problem
            .inspect(x, p[0], &mut monitors)
            .map_err(|e| e.to_string())?;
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

    /// Locates a zero of `f` between the branch point `a` (tangent `ta`) and a point at
    /// arclength `s_b` along `ta`, where f changes sign, by the Illinois variant of regula falsi
    /// on the arclength. Returns the located point and whether the tolerance was met.
    fn locate(
        &mut self,
        a: &Point<P::Info>,
        ta: &[f64],
        s_b: f64,
        f_a: f64,
        f_b: f64,
        f: &dyn Fn(&Point<P::Info>) -> f64,
    ) -> Result<(Point<P::Info>, bool), String> {
        let n = self.w.n;
        let mut ua = a.x.clone();
        ua.push(a.p);
        let (mut s0, mut f0, mut s1, mut f1) = (0.0, f_a, s_b, f_b);
        let mut side = 0i32;
        let mut best: Option<Point<P::Info>> = None;
        let mut last_p = f64::NAN;
        let mut last_s = f64::NAN;
        let scale = f_a.abs().max(f_b.abs());
        for _ in 0..60 {
            let s = if (f1 - f0).abs() > 0.0 {
                s1 - f1 * (s1 - s0) / (f1 - f0)
            } else {
                0.5 * (s0 + s1)
            };
            let pred: Vec<f64> = (0..=n).map(|i| ua[i] + s * ta[i]).collect();
            let c = self.correct(&pred, ta)?;
            let (t, _) = self.tangent(ta)?;
            let pt = self.point(&c, t[n])?;
            let fs = f(&pt);
            // Converged when the arclength has settled (not only the parameter, which is
            // insensitive to the arclength at a fold) and the parameter meets its tolerance.
            let settled =
                (s - last_s).abs() < 1e-10 && (pt.p - last_p).abs() < 0.1 * self.opts.event_tol;
            let done = settled || (s1 - s0).abs() < 1e-14 || fs.abs() <= 1e-14 * scale;
            last_p = pt.p;
            last_s = s;
            best = Some(pt);
            if done {
                return Ok((best.unwrap_or_else(|| a.clone()), true));
            }
            if (fs > 0.0) == (f1 > 0.0) {
                s1 = s;
                f1 = fs;
                if side == 1 {
                    f0 *= 0.5;
                }
                side = 1;
            } else {
                s0 = s;
                f0 = fs;
                if side == -1 {
                    f1 *= 0.5;
                }
                side = -1;
            }
        }
        Ok((best.unwrap_or_else(|| a.clone()), false))
    }
}

/// Traces a branch from the approximate solution `x0` at parameter `p0`, starting in the
/// direction of increasing p if `direction > 0`, decreasing otherwise.
pub fn trace<P: Problem>(
    problem: &mut P,
    x0: &[f64],
    p0: f64,
    direction: f64,
    opts: &ContinuationOptions,
) -> Result<Branch<P::Info>, ContinuationError> {
    opts.validate()?;
    let n = problem.dim();
    let mut x = x0.to_vec();
    let (iterations, residual) = newton(problem, &mut x, p0, opts)?;
    let mut tr = Tracer {
        problem,
        opts,
        w: Work::new(n),
    };
    tr.w.u[..n].copy_from_slice(&x);
    tr.w.u[n] = p0;
    let mut e = vec![0.0; n + 1];
    e[n] = direction.signum();
    let (mut t, mut det_sign) = tr
        .tangent(&e)
        .map_err(|message| ContinuationError::Problem { p: p0, message })?;
    let start = Corrected {
        iterations,
        residual,
    };
    let first = tr
        .point(&start, t[n])
        .map_err(|message| ContinuationError::Problem { p: p0, message })?;
    let mut branch = Branch {
        points: vec![first],
        events: Vec::new(),
        end: EndReason::MaxPoints,
    };
    let mut h = opts.initial_step;
    let terminal: Vec<bool> = tr.problem.monitors().iter().map(|m| m.terminal).collect();

    while branch.points.len() < opts.max_points {
        let last = branch
            .points
            .last()
            .cloned()
            .unwrap_or_else(|| unreachable!());
        let mut u0 = last.x.clone();
        u0.push(last.p);
        let pred: Vec<f64> = (0..=n).map(|i| u0[i] + h * t[i]).collect();
        let step = tr.correct(&pred, &t).and_then(|c| {
            let (tn, sign) = tr.tangent(&t)?;
            Ok((c, tn, sign))
        });
        let (c, tn, sign) = match step {
            Ok(v) if dot(&v.1, &t).clamp(-1.0, 1.0).acos() <= opts.max_angle => v,
            outcome => {
                h *= 0.5;
                if h < opts.min_step {
                    let why = match outcome {
                        Err(m) => m,
                        Ok(_) => "the tangent turned too sharply".into(),
                    };
                    branch.end = EndReason::Failure {
                        message: format!("step too small ({h:.2e}) at p = {}: {why}", last.p),
                    };
                    return Ok(branch);
                }
                continue;
            }
        };
        let pt = match tr.point(&c, tn[n]) {
            Ok(pt) => pt,
            Err(m) => {
                branch.end = EndReason::Failure { message: m };
                return Ok(branch);
            }
        };
        let s_b = h;
        let idx = branch.points.len() - 1;

        // Events between `last` and `pt`, located along the old tangent.
        let mut stop: Option<EndReason> = None;
        let mut found: Vec<Event<P::Info>> = Vec::new();
        if last.tangent_p * pt.tangent_p < 0.0 {
            let r = tr.locate(&last, &t, s_b, last.tangent_p, pt.tangent_p, &|q| {
                q.tangent_p
            });
            if let Ok((q, ok)) = r {
                found.push(Event {
                    kind: EventKind::Fold,
                    after: idx,
                    point: q,
                    converged: ok,
                });
            }
        }
        if sign * det_sign < 0.0 {
            found.push(Event {
                kind: EventKind::BranchPoint,
                after: idx,
                point: pt.clone(),
                converged: false,
            });
        }
        for k in 0..last.monitors.len() {
            let (fa, fb) = (last.monitors[k], pt.monitors[k]);
            if fa * fb < 0.0 {
                let r = tr.locate(&last, &t, s_b, fa, fb, &|q| q.monitors[k]);
                if let Ok((q, ok)) = r {
                    if terminal[k] {
                        stop = Some(EndReason::Terminal { monitor: k });
                    }
                    found.push(Event {
                        kind: EventKind::Monitor(k),
                        after: idx,
                        point: q,
                        converged: ok,
                    });
                }
            }
        }
        // Parameter bounds.
        for bound in [opts.p_min, opts.p_max] {
            if (last.p - bound) * (pt.p - bound) < 0.0 || pt.p == bound {
                let r = tr.locate(&last, &t, s_b, last.p - bound, pt.p - bound, &|q| {
                    q.p - bound
                });
                if let Ok((q, _)) = r {
                    found.push(Event {
                        kind: EventKind::Monitor(usize::MAX),
                        after: idx,
                        point: q,
                        converged: true,
                    });
                    stop = Some(EndReason::ParameterBound);
                }
            }
        }
        found.sort_by(|a, b| {
            let d = |e: &Event<P::Info>| dot_point(&e.point, &last, &t);
            d(a).total_cmp(&d(b))
        });
        if stop.is_some() {
            // The first stopping event in arclength order ends the branch on its point.
            for ev in found.drain(..) {
                let end = match ev.kind {
                    EventKind::Monitor(usize::MAX) => Some(EndReason::ParameterBound),
                    EventKind::Monitor(k) if terminal[k] => {
                        Some(EndReason::Terminal { monitor: k })
                    }
                    _ => None,
                };
                if let Some(end) = end {
                    if !matches!(ev.kind, EventKind::Monitor(usize::MAX)) {
                        branch.events.push(ev.clone());
                    }
                    branch.points.push(ev.point);
                    branch.end = end;
                    return Ok(branch);
                }
                branch.events.push(ev);
            }
        }
        branch.events.extend(found);
        branch.points.push(pt);
        t = tn;
        det_sign = sign;
        // Step control from the corrector's effort.
        if c.iterations <= opts.target_iterations.saturating_sub(1) {
            h = (h * 1.5).min(opts.max_step);
        } else if c.iterations > opts.target_iterations {
            h = (h * 0.6).max(opts.min_step);
        }
    }
    branch.end = EndReason::MaxPoints;
    Ok(branch)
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
