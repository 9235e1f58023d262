//! Sequential quadratic programming on the epigraph form with an l1 (elastic) penalty and a
//! trust region (Fletcher's Sl1QP), each subproblem a convex QP solved by clarabel.
//!
//! At z_k, with critical points i of TR (value TR_i, gradient g_i) and j of the nonlinear limits
//! (normalised c_j <= 0 with gradient a_j), the QP in (d, t, sigma) is
//!
//!   minimise   t + rho sum_l sigma_l + d^T B d / 2
//!   subject to TR_i + g_i . d <= t,  c_j + a_j . d <= sigma_l(j),  sigma >= 0,
//!              the linear limits at z_k + d,  |d|_inf <= Delta,  0 <= z_k + d <= 1,
//!
//! so it always has a solution. The step is taken if the exact penalty
//! phi = max TR + rho sum_l max(0, max_j c_j) falls by at least a tenth of what the model
//! predicts; Delta grows after good steps and shrinks after poor ones. B is a damped BFGS
//! approximation of the Lagrangian's Hessian (Powell's damping keeps it positive definite),
//! built from the QP's multipliers.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use serde::{Deserialize, Serialize};

use super::design::{DesignProblem, Limit};
use super::evaluate::{CriticalKind, EvalOptions, Evaluation, Functional};
use super::robust::Evaluator;
use super::OptimiseError;

/// Options of the SQP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SqpOptions {
    /// Largest number of iterations (default 40).
    pub max_iterations: usize,
    /// Initial trust-region radius in scaled variables (default 0.1).
    pub initial_radius: f64,
    /// Stop when the radius falls below this (default 1e-6).
    pub min_radius: f64,
    /// Stop when the predicted decrease of the penalty falls below this times the peak TR
    /// (default 1e-7).
    pub tolerance: f64,
    /// Penalty on violated limits, per unit of normalised violation (default 100).
    pub penalty: f64,
    /// A design is feasible when every normalised violation is <= this (default 1e-6).
    pub feasibility_tolerance: f64,
    /// The limits are tightened by this relative back-off, so an independent re-evaluation
    /// that agrees to about 1e-6 still finds them met (default 1e-5).
    pub backoff: f64,
}

impl Default for SqpOptions {
    fn default() -> Self {
        Self {
            max_iterations: 40,
            initial_radius: 0.1,
            min_radius: 1e-6,
            tolerance: 1e-7,
            penalty: 100.0,
            feasibility_tolerance: 1e-6,
            backoff: 1e-5,
        }
    }
}

impl SqpOptions {
    /// Checks the options once.
    pub fn validate(&self) -> Result<(), OptimiseError> {
        let bad = |field: &str, value: f64, allowed: &str| {
            Err(OptimiseError::InvalidInput {
                field: format!("optimiser.{field}"),
                value,
                allowed: allowed.into(),
            })
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, ">= 1");
        }
        if !(self.initial_radius > 0.0 && self.initial_radius <= 1.0) {
            return bad("initial_radius", self.initial_radius, "(0, 1]");
        }
        if !(self.min_radius > 0.0 && self.min_radius < self.initial_radius) {
            return bad("min_radius", self.min_radius, "(0, initial_radius)");
        }
        if !(self.tolerance > 0.0 && self.tolerance.is_finite()) {
            return bad("tolerance", self.tolerance, "> 0");
        }
        if !(self.penalty > 0.0 && self.penalty.is_finite()) {
            return bad("penalty", self.penalty, "> 0");
        }
        if !(self.feasibility_tolerance >= 0.0 && self.feasibility_tolerance < 0.1) {
            return bad(
                "feasibility_tolerance",
                self.feasibility_tolerance,
                "[0, 0.1)",
            );
        }
        if !(self.backoff >= 0.0 && self.backoff < 0.01) {
            return bad("backoff", self.backoff, "[0, 0.01)");
        }
        Ok(())
    }
}

/// One iteration of the SQP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    /// Iteration number (0 = the start).
    pub iteration: usize,
    /// Peak TR at the current design.
    pub peak_tr: f64,
    /// Largest normalised violation at the current design.
    pub max_violation: f64,
    /// Exact penalty at the current design.
    pub merit: f64,
    /// Trust-region radius after the iteration.
    pub radius: f64,
    /// Whether the trial step was taken.
    pub accepted: bool,
    /// Design evaluations so far.
    pub evaluations: usize,
}

impl Iteration {
    /// The record of iteration `iteration` at the current design `e`.
    fn at(
        iteration: usize,
        e: &Evaluation,
        merit: f64,
        radius: f64,
        accepted: bool,
        evaluations: usize,
    ) -> Self {
        Self {
            iteration,
            peak_tr: e.peak_tr,
            max_violation: e.max_violation,
            merit,
            radius,
            accepted,
            evaluations,
        }
    }
}

/// The outcome of one SQP run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SqpRun {
    /// The final design's evaluation.
    pub best: Evaluation,
    /// The history.
    pub history: Vec<Iteration>,
    /// Iterations done.
    pub iterations: usize,
    /// Design evaluations (frequency responses) done.
    pub evaluations: usize,
    /// Whether a stopping test (not the iteration limit) ended the run.
    pub converged: bool,
    /// Why it stopped.
    pub message: String,
    /// Limits active at the end (multiplier > 0 or within 1e-4 of the bound).
    pub active: Vec<String>,
}

/// The largest penalty the Sl1QP update may reach.
const MAX_PENALTY: f64 = 1e7;

/// The groups of nonlinear limits, each with its elastic slack in the QP.
const GROUPS: [&str; 4] = ["stroke", "dead_point", "force", "coverage"];

/// One linearised row: TR (group None) or a normalised limit c <= 0, with what identifies it
/// from one iterate to the next (functional, kind, Omega).
struct Row {
    group: Option<usize>,
    value: f64,
    gradient: [f64; 5],
    id: (Functional, CriticalKind, f64),
}

/// The rows of an evaluation. The limits are tightened by the relative back-off; a point whose
/// gradient failed enters with its value only.
fn rows(problem: &DesignProblem, e: &Evaluation, backoff: f64) -> Vec<Row> {
    let l = &problem.limits;
    let f = 1.0 - backoff;
    let mut out = Vec::new();
    for c in &e.candidates {
        let g = c.gradient.unwrap_or([0.0; 5]);
        let (group, value, scale) = match c.functional {
            Functional::Tr => (None, c.value, 1.0),
            Functional::Stroke => {
                let s = 1.0 / (f * l.stroke_max);
                (Some(0), c.value * s - 1.0, s)
            }
            // -dist <= -margin (1 + backoff)
            Functional::DeadPoint => {
                let s = 1.0 / (l.dead_point_margin * (1.0 + backoff));
                (Some(1), c.value * s + 1.0, s)
            }
            Functional::Force => {
                let s = 1.0 / (f * l.force_max);
                (Some(2), c.value * s - 1.0, s)
            }
            Functional::Frequency => continue,
        };
        out.push(Row {
            group,
            value,
            gradient: g.map(|v| v * scale),
            id: (c.functional, c.kind, c.omega),
        });
    }
    let (lo, hi) = problem.isolator.band_omega();
    for gap in &e.coverage {
        let end = gap.right.as_ref().or(gap.left.as_ref());
        let id = end.map_or((Functional::Frequency, CriticalKind::BandEdge, lo), |c| {
            (Functional::Frequency, c.kind, c.omega)
        });
        out.push(Row {
            group: Some(3),
            // The parts must overlap by the back-off share of the band.
            value: gap.value / (hi - lo) + backoff,
            gradient: gap.gradient().unwrap_or([0.0; 5]).map(|v| v / (hi - lo)),
            id,
        });
    }
    out
}

/// The exact penalty: peak TR plus rho times each group's largest violation.
fn merit(problem: &DesignProblem, e: &Evaluation, rho: f64, backoff: f64) -> f64 {
    let rows = rows(problem, e, backoff);
    let mut phi = e.peak_tr;
    for k in 0..GROUPS.len() {
        let worst = rows
            .iter()
            .filter(|r| r.group == Some(k))
            .map(|r| r.value)
            .fold(0.0, f64::max);
        phi += rho * worst;
    }
    phi
}

/// The solution of one QP: the step, its model value and the multipliers of the rows.
struct QpStep {
    d: [f64; 5],
    model: f64,
    /// Multipliers of the rows, in the order of [`rows`].
    multipliers: Vec<f64>,
    /// Sum of the elastic slacks (0 when the linearised limits hold).
    slack: f64,
    /// Largest multiplier sum of a limit group.
    group_multiplier: f64,
}

/// Builds and solves the QP at evaluation e.
fn solve_qp(
    problem: &DesignProblem,
    e: &Evaluation,
    b: &[[f64; 5]; 5],
    radius: f64,
    rho: f64,
    backoff: f64,
) -> Option<QpStep> {
    let ng = GROUPS.len();
    // Variables w = (d_0..d_4, t, sigma_0..sigma_{ng-1}).
    let nv = 6 + ng;
    let lin_rows = rows(problem, e, backoff);
    let mut a_rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs = Vec::new();
    for r in &lin_rows {
        let mut row = vec![0.0; nv];
        row[..5].copy_from_slice(&r.gradient);
        match r.group {
            None => row[5] = -1.0,
            Some(k) => row[6 + k] = -1.0,
        }
        a_rows.push(row);
        rhs.push(-r.value);
    }
    for k in 0..ng {
        let mut row = vec![0.0; nv];
        row[6 + k] = -1.0;
        a_rows.push(row);
        rhs.push(0.0);
    }
    for (a, bound, _) in problem.scaled_linear_constraints() {
        let mut row = vec![0.0; nv];
        row[..5].copy_from_slice(&a);
        a_rows.push(row);
        rhs.push(bound - (0..5).map(|i| a[i] * e.z[i]).sum::<f64>());
    }
    for k in 0..5 {
        let mut up = vec![0.0; nv];
        up[k] = 1.0;
        a_rows.push(up);
        rhs.push(radius.min(1.0 - e.z[k]).max(0.0));
        let mut down = vec![0.0; nv];
        down[k] = -1.0;
        a_rows.push(down);
        rhs.push(radius.min(e.z[k]).max(0.0));
    }
    let mut p = vec![vec![0.0; nv]; nv];
    for i in 0..5 {
        for j in i..5 {
            p[i][j] = b[i][j];
        }
    }
    let mut q = vec![0.0; nv];
    q[5] = 1.0;
    for k in 0..ng {
        q[6 + k] = rho;
    }
    let pm = CscMatrix::from(&p);
    let am = CscMatrix::from(&a_rows);
    let cones = [NonnegativeConeT(a_rows.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&pm, &q, &am, &rhs, &cones, settings).ok()?;
    solver.solve();
    if !matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let w = &solver.solution.x;
    let d: [f64; 5] = std::array::from_fn(|k| w[k]);
    let quad: f64 = (0..5)
        .map(|i| (0..5).map(|j| d[i] * b[i][j] * d[j]).sum::<f64>())
        .sum::<f64>();
    let model = w[5] + rho * w[6..6 + ng].iter().sum::<f64>() + 0.5 * quad;
    let multipliers = solver.solution.z[..lin_rows.len()].to_vec();
    let group_multiplier = (0..ng)
        .map(|k| {
            lin_rows
                .iter()
                .zip(&multipliers)
                .filter(|(r, _)| r.group == Some(k))
                .map(|(_, m)| m)
                .sum::<f64>()
        })
        .fold(0.0, f64::max);
    Some(QpStep {
        d,
        model,
        multipliers,
        slack: w[6..6 + ng].iter().sum(),
        group_multiplier,
    })
}

/// The Lagrangian gradient sum_i lambda_i grad_i at evaluation `at`, each multiplier's row
/// (taken from `old`) matched in `at` by group, functional and kind at the nearest frequency.
fn lagrangian_gradient(
    problem: &DesignProblem,
    old: &Evaluation,
    multipliers: &[f64],
    at: &Evaluation,
    backoff: f64,
) -> [f64; 5] {
    let old_rows = rows(problem, old, backoff);
    let new_rows = rows(problem, at, backoff);
    let mut g = [0.0; 5];
    for (r, &lam) in old_rows.iter().zip(multipliers) {
        if lam <= 1e-12 {
            continue;
        }
        let matched = new_rows
            .iter()
            .filter(|n| n.group == r.group && n.id.0 == r.id.0 && n.id.1 == r.id.1)
            .min_by(|a, b| (a.id.2 - r.id.2).abs().total_cmp(&(b.id.2 - r.id.2).abs()));
        let grad = matched.map_or(r.gradient, |n| n.gradient);
        for k in 0..5 {
            g[k] += lam * grad[k];
        }
    }
    g
}

fn mat_vec(b: &[[f64; 5]; 5], v: &[f64; 5]) -> [f64; 5] {
    std::array::from_fn(|i| (0..5).map(|j| b[i][j] * v[j]).sum())
}

fn dot5(a: &[f64; 5], b: &[f64; 5]) -> f64 {
    (0..5).map(|i| a[i] * b[i]).sum()
}

/// Powell-damped BFGS update of B with step s and gradient change y.
fn bfgs(b: &mut [[f64; 5]; 5], s: &[f64; 5], y: &[f64; 5]) {
    let bs = mat_vec(b, s);
    let sbs = dot5(s, &bs);
    if sbs.is_nan() || sbs <= 1e-16 {
        return;
    }
    let sy = dot5(s, y);
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let r: [f64; 5] = std::array::from_fn(|i| theta * y[i] + (1.0 - theta) * bs[i]);
    let sr = dot5(s, &r);
    if sr.is_nan() || sr <= 1e-16 {
        return;
    }
    for i in 0..5 {
        for j in 0..5 {
            b[i][j] += r[i] * r[j] / sr - bs[i] * bs[j] / sbs;
        }
    }
}

/// True if a stable response of the evaluation runs into the dead-point margin of the
/// continuation (the branch stops there while stable).
pub fn reaches_dead_point(e: &Evaluation) -> bool {
    e.candidates
        .iter()
        .any(|c| c.kind == CriticalKind::DeadPointEnd)
}

/// Names of the limits active at an evaluation (within `tol` of their bound).
pub fn active_limits(problem: &DesignProblem, e: &Evaluation, tol: f64) -> Vec<String> {
    let mut out = Vec::new();
    let coverage = e
        .coverage
        .iter()
        .map(|g| g.value)
        .fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = problem.isolator.band_omega();
    for (v, limit) in [
        (e.stroke.violation, Limit::Stroke),
        (e.dead_point.violation, Limit::DeadPoint),
        (e.force.violation, Limit::Force),
        (coverage / (hi - lo), Limit::Coverage),
    ] {
        if v > -tol {
            out.push(limit.name().to_owned());
        }
    }
    for (a, b, limit) in problem.scaled_linear_constraints() {
        let v: f64 = (0..5).map(|i| a[i] * e.z[i]).sum::<f64>() - b;
        if v > -tol {
            out.push(limit.name().to_owned());
        }
    }
    for (i, name) in super::design::NAMES.iter().enumerate() {
        if e.z[i] < tol {
            out.push(format!("{name}_lower_bound"));
        } else if e.z[i] > 1.0 - tol {
            out.push(format!("{name}_upper_bound"));
        }
    }
    out
}

/// The SQP's state between iterations.
struct Iterate<'p> {
    problem: &'p DesignProblem,
    evaluator: &'p Evaluator<'p>,
    current: Evaluation,
    hessian: Hessian,
    rho: f64,
    phi: f64,
    radius: f64,
    evaluations: usize,
    history: Vec<Iteration>,
}

/// What one iteration did: it went on (the step accepted or not), or the run stops converged
/// or not, and why.
enum Outcome {
    Continue,
    Stop { converged: bool, message: String },
}

impl Iterate<'_> {
    /// Records iteration `it` in the history.
    fn record(&mut self, it: usize, accepted: bool) {
        self.history.push(Iteration::at(
            it,
            &self.current,
            self.phi,
            self.radius,
            accepted,
            self.evaluations,
        ));
    }

    /// One trust-region SQP iteration.
    fn step(&mut self, it: usize, opts: &SqpOptions) -> Outcome {
        let (problem, backoff) = (self.problem, opts.backoff);
        let b = self.hessian.b;
        let Some(step) = solve_qp(problem, &self.current, &b, self.radius, self.rho, backoff)
        else {
            self.radius *= 0.25;
            return match self.radius < opts.min_radius {
                true => stop(false, "the QP subproblem could not be solved".into()),
                false => Outcome::Continue,
            };
        };
        let (rho, step) = raise_penalty(
            problem,
            &self.current,
            &b,
            self.radius,
            self.rho,
            backoff,
            step,
        );
        if rho != self.rho {
            self.rho = rho;
            self.phi = merit(problem, &self.current, rho, backoff);
        }
        let predicted = self.phi - step.model;
        if predicted < 0.0 {
            // The model rises from d = 0, which an exact QP solution cannot: the solve was
            // inaccurate. A failed step, not convergence.
            self.radius *= 0.25;
            self.record(it, false);
            return self.radius_floor(opts, || {
                format!(
                    "the QP model predicts no decrease ({predicted:.2e}) down to a trust region of {:.1e}",
                    opts.min_radius
                )
            });
        }
        if predicted < opts.tolerance * self.current.peak_tr.abs().max(1.0) {
            return stop(
                true,
                format!("predicted decrease {predicted:.2e} below tolerance"),
            );
        }
        let accepted = self.try_step(&step, predicted, backoff);
        self.record(it, accepted);
        self.radius_floor(opts, || {
            format!("trust region below {:.1e}", opts.min_radius)
        })
    }

    /// Evaluates the step and accepts it if the merit falls by at least a tenth of the
    /// prediction; grows or shrinks the trust region.
    fn try_step(&mut self, step: &QpStep, predicted: f64, backoff: f64) -> bool {
        let problem = self.problem;
        let trial_z: [f64; 5] =
            std::array::from_fn(|k| (self.current.z[k] + step.d[k]).clamp(0.0, 1.0));
        self.evaluations += 1;
        let trial = self.evaluator.evaluate(&trial_z).ok();
        // The stable response reaching a dead point is a barrier: the dead-point distance is
        // then pinned at the continuation's margin and says nothing about how far beyond.
        let usable = trial.filter(|t| !reaches_dead_point(t) || reaches_dead_point(&self.current));
        let step_norm = step.d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if let Some(mut next) = usable {
            let trial_phi = merit(problem, &next, self.rho, backoff);
            let ratio = (self.phi - trial_phi) / predicted;
            if ratio > 0.1 {
                self.evaluator.gradients(&mut next);
                let (current, multipliers) = (&self.current, &step.multipliers);
                self.hessian
                    .update(problem, current, &next, multipliers, backoff);
                self.current = next;
                self.phi = trial_phi;
                if ratio > 0.75 && step_norm > 0.5 * self.radius {
                    self.radius = (2.0 * self.radius).min(0.5);
                }
                return true;
            }
        }
        self.radius = 0.25 * step_norm.min(self.radius);
        false
    }

    /// Stops, converged, once the trust region is below its floor.
    fn radius_floor(&self, opts: &SqpOptions, message: impl FnOnce() -> String) -> Outcome {
        match self.radius < opts.min_radius {
            true => stop(true, message()),
            false => Outcome::Continue,
        }
    }
}

fn stop(converged: bool, message: String) -> Outcome {
    Outcome::Stop { converged, message }
}

/// Runs the SQP on the design itself from scaled variables z0; `tick` is called after each
/// iteration.
pub fn sqp(
    problem: &DesignProblem,
    z0: &[f64; 5],
    eval_opts: &EvalOptions,
    opts: &SqpOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<SqpRun, OptimiseError> {
    sqp_with(&Evaluator::nominal(problem, eval_opts), z0, opts, tick)
}

/// Runs the SQP on what `evaluator` evaluates (the design, or its worst case over scenarios)
/// from scaled variables z0; `tick` is called after each iteration.
pub fn sqp_with(
    evaluator: &Evaluator,
    z0: &[f64; 5],
    opts: &SqpOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<SqpRun, OptimiseError> {
    let problem = evaluator.problem();
    let mut evaluations = 1;
    let mut current = evaluator.evaluate(z0)?;
    restore(evaluator, z0, &mut current, &mut evaluations);
    evaluator.gradients(&mut current);
    let rho = opts.penalty * current.peak_tr.abs().max(1.0) / 10.0;
    let radius = opts.initial_radius;
    let phi = merit(problem, &current, rho, opts.backoff);
    let history = vec![Iteration::at(0, &current, phi, radius, true, evaluations)];
    let mut state = Iterate {
        problem,
        evaluator,
        current,
        hessian: Hessian::identity(),
        rho,
        phi,
        radius,
        evaluations,
        history,
    };
    let (mut converged, mut iterations) = (false, 0);
    let mut message = format!("iteration limit ({}) reached", opts.max_iterations);
    for it in 1..=opts.max_iterations {
        iterations = it;
        let recorded = state.history.len();
        let outcome = state.step(it, opts);
        if state.history.len() > recorded || matches!(outcome, Outcome::Stop { .. }) {
            tick();
        }
        if let Outcome::Stop {
            converged: c,
            message: m,
        } = outcome
        {
            (converged, message) = (c, m);
            break;
        }
    }
    let active = active_limits(problem, &state.current, 1e-4);
    Ok(SqpRun {
        best: state.current,
        history: state.history,
        iterations,
        evaluations: state.evaluations,
        converged,
        message,
        active,
    })
}

/// Restoration: a start whose stable response runs into a dead point is moved off it by
/// scaling the linkage (r, l, x_B0) up, which lowers F_e = f_e / (k r) and mu_in.
fn restore(
    evaluator: &Evaluator,
    z0: &[f64; 5],
    current: &mut Evaluation,
    evaluations: &mut usize,
) {
    let problem = evaluator.problem();
    for factor in [1.05, 1.1, 1.2, 1.35, 1.5, 2.0, 3.0] {
        if !reaches_dead_point(current) {
            break;
        }
        let d = problem.design(z0);
        let scaled = super::design::Design {
            r: d.r * factor,
            l: d.l * factor,
            x_b0: d.x_b0 * factor,
            ..d
        };
        let z = problem.scaled(&scaled).map(|v| v.clamp(0.0, 1.0));
        if problem.linear_violation(&z).0 > 0.0 {
            continue;
        }
        *evaluations += 1;
        if let Ok(e) = evaluator.evaluate(&z) {
            *current = e;
        }
    }
}

/// The exact penalty needs rho above the multipliers; and if the linearised limits can be met
/// in the trust region, a larger rho must meet them (Fletcher's Sl1QP update). Returns the
/// penalty and the step solved with it.
fn raise_penalty(
    problem: &DesignProblem,
    current: &Evaluation,
    b: &[[f64; 5]; 5],
    radius: f64,
    mut rho: f64,
    backoff: f64,
    mut step: QpStep,
) -> (f64, QpStep) {
    for _ in 0..6 {
        let need_multiplier = step.group_multiplier > 0.5 * rho;
        if !(need_multiplier || step.slack > 1e-9) || rho >= MAX_PENALTY {
            break;
        }
        let bigger = (10.0 * rho).min(MAX_PENALTY);
        let Some(trial) = solve_qp(problem, current, b, radius, bigger, backoff) else {
            break;
        };
        if !need_multiplier && trial.slack > 0.5 * step.slack {
            break;
        }
        rho = bigger;
        step = trial;
    }
    (rho, step)
}

/// The damped-BFGS approximation of the Lagrangian's Hessian in scaled variables.
struct Hessian {
    b: [[f64; 5]; 5],
    /// True once the identity has been scaled by y.y / s.y (before the first update).
    scaled: bool,
}

impl Hessian {
    fn identity() -> Self {
        let mut b = [[0.0; 5]; 5];
        for (i, row) in b.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        Self { b, scaled: false }
    }

    /// The update for the step from `current` to `next` with the QP's multipliers.
    fn update(
        &mut self,
        problem: &DesignProblem,
        current: &Evaluation,
        next: &Evaluation,
        multipliers: &[f64],
        backoff: f64,
    ) {
        let g_old = lagrangian_gradient(problem, current, multipliers, current, backoff);
        let g_new = lagrangian_gradient(problem, current, multipliers, next, backoff);
        let s: [f64; 5] = std::array::from_fn(|k| next.z[k] - current.z[k]);
        let y: [f64; 5] = std::array::from_fn(|k| g_new[k] - g_old[k]);
        if !self.scaled {
            self.scaled = true;
            // Scale the initial Hessian by y.y / s.y before the first update (Shanno-Phua).
            let sy = dot5(&s, &y);
            if sy > 1e-16 {
                let scale = dot5(&y, &y) / sy;
                for (i, row) in self.b.iter_mut().enumerate() {
                    *row = [0.0; 5];
                    row[i] = scale;
                }
            }
        }
        bfgs(&mut self.b, &s, &y);
    }
}
