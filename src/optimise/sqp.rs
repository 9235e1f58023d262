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

use serde::{Deserialize, Serialize};

use super::design::DesignProblem;
use super::evaluate::{EvalOptions, Evaluation};
use super::robust::Evaluator;
use super::space::DesignSpace;
use super::OptimiseError;
use qp::{matching_row, QpStep, Subproblem};

mod qp;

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
    /// The objective (for the isolator, the peak TR) at the current design.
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

/// The outcome of one SQP run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SqpRun<E = Evaluation> {
    /// The final design's evaluation.
    pub best: E,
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

/// The exact penalty: the objective plus rho times each group's largest violation.
fn merit<P: DesignSpace>(problem: &P, e: &P::Evaluation, rho: f64, backoff: f64) -> f64 {
    let rows = problem.rows(e, backoff);
    let mut phi = problem.objective(e);
    for k in 0..problem.groups().len() {
        let worst = rows
            .iter()
            .filter(|r| r.group == Some(k))
            .map(|r| r.value)
            .fold(0.0, f64::max);
        phi += rho * worst;
    }
    phi
}

/// The Lagrangian gradient sum_i lambda_i grad_i at evaluation `at`, each multiplier's row
/// (taken from `old`) matched in `at` by group and key at the nearest frequency.
fn lagrangian_gradient<P: DesignSpace>(
    problem: &P,
    old: &P::Evaluation,
    multipliers: &[f64],
    at: &P::Evaluation,
    backoff: f64,
) -> Vec<f64> {
    let old_rows = problem.rows(old, backoff);
    let new_rows = problem.rows(at, backoff);
    let mut g = vec![0.0; problem.dim()];
    for (r, &lam) in old_rows.iter().zip(multipliers) {
        if lam <= 1e-12 {
            continue;
        }
        let matched = matching_row(&new_rows, r);
        let grad = matched.map_or(&r.gradient, |n| &n.gradient);
        for (gk, v) in g.iter_mut().zip(grad) {
            *gk += lam * v;
        }
    }
    g
}

fn mat_vec(b: &[Vec<f64>], v: &[f64]) -> Vec<f64> {
    b.iter().map(|row| dot(row, v)).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Powell-damped BFGS update of B with step s and gradient change y; false when skipped
/// (the step too short, or the damped curvature not positive).
fn bfgs(b: &mut [Vec<f64>], s: &[f64], y: &[f64]) -> bool {
    let bs = mat_vec(b, s);
    let sbs = dot(s, &bs);
    if sbs.is_nan() || sbs <= 1e-16 {
        return false;
    }
    let sy = dot(s, y);
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let r: Vec<f64> = (0..s.len())
        .map(|i| theta * y[i] + (1.0 - theta) * bs[i])
        .collect();
    let sr = dot(s, &r);
    if sr.is_nan() || sr <= 1e-16 {
        return false;
    }
    for (i, row) in b.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v += r[i] * r[j] / sr - bs[i] * bs[j] / sbs;
        }
    }
    true
}

/// The SQP's state between iterations.
struct Iterate<'p, P: DesignSpace> {
    problem: &'p P,
    current: P::Evaluation,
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

impl<P: DesignSpace> Iterate<'_, P> {
    /// Records iteration `it` in the history.
    fn record(&mut self, it: usize, accepted: bool) {
        let p = self.problem;
        self.history.push(Iteration {
            iteration: it,
            peak_tr: p.objective(&self.current),
            max_violation: p.max_violation(&self.current),
            merit: self.phi,
            radius: self.radius,
            accepted,
            evaluations: self.evaluations,
        });
    }

    /// One trust-region SQP iteration.
    fn step(&mut self, it: usize, opts: &SqpOptions) -> Outcome {
        let (problem, backoff) = (self.problem, opts.backoff);
        let (b, z) = (
            self.hessian.b.clone(),
            problem.point(&self.current).to_vec(),
        );
        let rows = problem.rows(&self.current, backoff);
        let qp = Subproblem {
            problem,
            z: &z,
            rows: &rows,
            b: &b,
            radius: self.radius,
        };
        let Some(step) = qp.solve(self.rho) else {
            self.radius *= 0.25;
            return match self.radius < opts.min_radius {
                true => stop(false, "the QP subproblem could not be solved".into()),
                false => Outcome::Continue,
            };
        };
        let (rho, step) = raise_penalty(&qp, self.rho, step);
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
        let scale = problem.objective(&self.current).abs().max(1.0);
        if predicted < opts.tolerance * scale && self.hessian.updated {
            // A step across a kink of the limits (a branch end that changes kind, say) can
            // scale B far above the curvature along the way on, and then every step is tiny
            // and so is the predicted decrease: convergence is judged with the identity.
            self.hessian.reset();
            self.record(it, false);
            return Outcome::Continue;
        }
        if predicted < opts.tolerance * scale {
            return stop(
                true,
                format!("predicted decrease {predicted:.2e} below tolerance"),
            );
        }
        let accepted = self.try_step(&qp, &step, predicted, backoff);
        self.record(it, accepted);
        self.radius_floor(opts, || {
            format!("trust region below {:.1e}", opts.min_radius)
        })
    }

    /// Evaluates the step (with its second-order correction if the limits' curvature spoils
    /// it) and accepts it if the merit falls by at least a tenth of the prediction; grows or
    /// shrinks the trust region.
    fn try_step(
        &mut self,
        qp: &Subproblem<P>,
        step: &QpStep,
        predicted: f64,
        backoff: f64,
    ) -> bool {
        let problem = self.problem;
        let step_norm = step.d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut trial = self.trial(&step.d, backoff);
        let mut multipliers = &step.multipliers;
        let phi0 = self.phi;
        let ratio_of = |phi: f64| (phi0 - phi) / predicted;
        let correction = match &trial {
            Some((next, phi)) if ratio_of(*phi) < 0.75 => {
                let violation = (phi - problem.objective(next)) / self.rho;
                match violation > step.slack + 1e-12 {
                    true => self.second_order(qp, step, next, backoff),
                    false => None,
                }
            }
            _ => None,
        };
        if let Some((soc, soc_step)) = &correction {
            if trial.as_ref().is_none_or(|t| soc.1 < t.1) {
                trial = Some(soc.clone());
                multipliers = &soc_step.multipliers;
            }
        }
        if let Some((mut next, trial_phi)) = trial {
            let ratio = ratio_of(trial_phi);
            if ratio > 0.1 {
                problem.gradients(&mut next);
                let current = &self.current;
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

    /// The evaluation at z + d and its merit; None if it failed or crossed the barrier
    /// (for the isolator, a stable response reaching a dead point: the rows are then pinned
    /// at the continuation's margin and say nothing about how far beyond).
    fn trial(&mut self, d: &[f64], backoff: f64) -> Option<(P::Evaluation, f64)> {
        let problem = self.problem;
        let z = problem.point(&self.current);
        let trial_z: Vec<f64> = (0..z.len())
            .map(|k| (z[k] + d[k]).clamp(0.0, 1.0))
            .collect();
        self.evaluations += 1;
        let trial = problem.evaluate(&trial_z).ok()?;
        let at_barrier = problem.barrier(&self.current);
        if problem.barrier(&trial) && !at_barrier {
            return None;
        }
        let phi = merit(problem, &trial, self.rho, backoff);
        Some((trial, phi))
    }

    /// The second-order correction of a step whose trial point `next` violates the limits
    /// more than the QP's linearisation said: the QP again with the rows' values from the
    /// trial point, and the evaluation at its step.
    #[allow(clippy::type_complexity)]
    fn second_order(
        &mut self,
        qp: &Subproblem<P>,
        step: &QpStep,
        next: &P::Evaluation,
        backoff: f64,
    ) -> Option<((P::Evaluation, f64), QpStep)> {
        let rows = qp.corrected(&self.problem.rows(next, backoff), &step.d);
        let corrected = Subproblem { rows: &rows, ..*qp };
        let soc_step = corrected.solve(self.rho)?;
        let trial = self.trial(&soc_step.d, backoff)?;
        Some((trial, soc_step))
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

/// Runs the SQP on the isolator's design itself from scaled variables z0; `tick` is called
/// after each iteration.
pub fn sqp(
    problem: &DesignProblem,
    z0: &[f64; 5],
    eval_opts: &EvalOptions,
    opts: &SqpOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<SqpRun, OptimiseError> {
    sqp_with(&Evaluator::nominal(problem, eval_opts), z0, opts, tick)
}

/// Runs the SQP on any design problem (the isolator's design, its worst case over scenarios,
/// a network's parameters) from scaled variables z0; `tick` is called after each iteration.
pub fn sqp_with<P: DesignSpace>(
    problem: &P,
    z0: &[f64],
    opts: &SqpOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<SqpRun<P::Evaluation>, OptimiseError> {
    let n = problem.dim();
    if z0.len() != n || z0.iter().any(|v| !(0.0..=1.0).contains(v)) {
        return Err(OptimiseError::InvalidInput {
            field: "start".into(),
            value: z0.len() as f64,
            allowed: format!("{n} scaled variables, each in [0, 1]"),
        });
    }
    let mut current = problem.evaluate(z0)?;
    let evaluations = 1 + problem.restore(z0, &mut current);
    problem.gradients(&mut current);
    let rho = opts.penalty * problem.objective(&current).abs().max(1.0) / 10.0;
    let mut state = Iterate {
        problem,
        current,
        hessian: Hessian::identity(n),
        rho,
        phi: 0.0,
        radius: opts.initial_radius,
        evaluations,
        history: Vec::new(),
    };
    state.phi = merit(problem, &state.current, rho, opts.backoff);
    state.record(0, true);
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
    let active = problem.active(&state.current, 1e-4);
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

/// The penalty for this iteration and the QP step solved with it: steered when the QP cannot
/// meet the linearised limits in the trust region, kept above the multipliers when it can.
fn raise_penalty<P: DesignSpace>(qp: &Subproblem<P>, rho: f64, step: QpStep) -> (f64, QpStep) {
    match step.slack > STEERING_MARGIN {
        true => steer_penalty(qp, rho, step),
        false => penalty_above_multipliers(qp, rho, step),
    }
}

/// The slack (linearised violation) below which the QP's step counts as meeting the
/// linearised limits: above the interior-point solver's noise, at both ends of the steering.
const STEERING_MARGIN: f64 = 1e-9;

/// Byrd, Nocedal and Waltz's steering rule, for a QP that cannot meet the linearised limits
/// in the trust region: rho rises tenfold until the step removes at least half of the
/// linearised violation that the best step (the QP at the largest penalty) removes. Rho rises
/// only with a QP solved at it, so the step returned is always the QP's at the rho returned.
/// If the QP at the largest penalty cannot be solved, rho rises once, tenfold.
fn steer_penalty<P: DesignSpace>(
    qp: &Subproblem<P>,
    mut rho: f64,
    mut step: QpStep,
) -> (f64, QpStep) {
    let Some(best) = qp.solve(MAX_PENALTY) else {
        let bigger = (10.0 * rho).min(MAX_PENALTY);
        return match qp.solve(bigger) {
            Some(s) => (bigger, s),
            None => (rho, step),
        };
    };
    let now = qp.violation();
    let wanted = now - 0.5 * (now - best.slack).max(0.0);
    while step.slack > wanted + STEERING_MARGIN && rho < MAX_PENALTY {
        let bigger = (10.0 * rho).min(MAX_PENALTY);
        if bigger >= MAX_PENALTY {
            return (MAX_PENALTY, best);
        }
        let Some(s) = qp.solve(bigger) else {
            break;
        };
        (rho, step) = (bigger, s);
    }
    (rho, step)
}

/// For a QP that meets the linearised limits: rho stays at least twice the limit groups'
/// multipliers (the exact penalty's threshold), raised tenfold at a time.
fn penalty_above_multipliers<P: DesignSpace>(
    qp: &Subproblem<P>,
    mut rho: f64,
    mut step: QpStep,
) -> (f64, QpStep) {
    for _ in 0..6 {
        if step.group_multiplier <= 0.5 * rho || rho >= MAX_PENALTY {
            break;
        }
        let bigger = (10.0 * rho).min(MAX_PENALTY);
        let Some(trial) = qp.solve(bigger) else {
            break;
        };
        (rho, step) = (bigger, trial);
    }
    (rho, step)
}

/// The damped-BFGS approximation of the Lagrangian's Hessian in scaled variables.
struct Hessian {
    b: Vec<Vec<f64>>,
    /// True once the identity has been scaled by y.y / s.y (before the first update).
    scaled: bool,
    /// True once updated (B is no longer the identity).
    updated: bool,
}

impl Hessian {
    fn identity(n: usize) -> Self {
        Self {
            b: scaled_identity(n, 1.0),
            scaled: false,
            updated: false,
        }
    }

    /// Back to the unscaled identity, kept unscaled by the next update.
    fn reset(&mut self) {
        let n = self.b.len();
        *self = Self {
            scaled: true,
            ..Self::identity(n)
        };
    }

    /// The update for the step from `current` to `next` with the QP's multipliers.
    fn update<P: DesignSpace>(
        &mut self,
        problem: &P,
        current: &P::Evaluation,
        next: &P::Evaluation,
        multipliers: &[f64],
        backoff: f64,
    ) {
        let g_old = lagrangian_gradient(problem, current, multipliers, current, backoff);
        let g_new = lagrangian_gradient(problem, current, multipliers, next, backoff);
        let (zc, zn) = (problem.point(current), problem.point(next));
        let s: Vec<f64> = zn.iter().zip(zc).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = g_new.iter().zip(&g_old).map(|(a, b)| a - b).collect();
        if !self.scaled {
            self.scaled = true;
            // Scale the initial Hessian by y.y / s.y before the first update (Shanno-Phua).
            let sy = dot(&s, &y);
            if sy > 1e-16 {
                self.b = scaled_identity(s.len(), dot(&y, &y) / sy);
                self.updated = true;
            }
        }
        self.updated |= bfgs(&mut self.b, &s, &y);
    }
}

fn scaled_identity(n: usize, scale: f64) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..n).map(|j| if i == j { scale } else { 0.0 }).collect())
        .collect()
}

#[cfg(test)]
mod tests;
