//! The crank isolator's design (r, l, R, m0, x_B0; nominal or the worst case over tolerance
//! scenarios) as a [`DesignSpace`]: its critical points of TR and the stroke, dead-point,
//! force and coverage limits read as the SQP's rows.

use super::design::{Design, DesignProblem, Limit, NAMES};
use super::evaluate::{CriticalKind, Evaluation, Functional};
use super::robust::Evaluator;
use super::space::{DesignSpace, LinearRow, Row};
use super::OptimiseError;

/// The groups of nonlinear limits, each with its elastic slack in the QP.
const GROUPS: [&str; 4] = ["stroke", "dead_point", "force", "coverage"];

/// The SQP's key of a row: (functional, kind, Omega).
fn key(f: Functional, k: CriticalKind, omega: f64) -> (usize, usize, f64) {
    (f as usize, k as usize, omega)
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
            gradient: g.map(|v| v * scale).to_vec(),
            key: key(c.functional, c.kind, c.omega),
        });
    }
    let (lo, hi) = problem.isolator.band_omega();
    for gap in &e.coverage {
        let end = gap.right.as_ref().or(gap.left.as_ref());
        let at = end.map_or((CriticalKind::BandEdge, lo), |c| (c.kind, c.omega));
        out.push(Row {
            group: Some(3),
            // The parts must overlap by the back-off share of the band.
            value: gap.value / (hi - lo) + backoff,
            gradient: gap
                .gradient()
                .unwrap_or([0.0; 5])
                .map(|v| v / (hi - lo))
                .to_vec(),
            key: key(Functional::Frequency, at.0, at.1),
        });
    }
    out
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
    for (i, name) in NAMES.iter().enumerate() {
        if e.z[i] < tol {
            out.push(format!("{name}_lower_bound"));
        } else if e.z[i] > 1.0 - tol {
            out.push(format!("{name}_upper_bound"));
        }
    }
    out
}

fn five(z: &[f64]) -> Result<[f64; 5], OptimiseError> {
    z.try_into().map_err(|_| OptimiseError::InvalidInput {
        field: "design".into(),
        value: z.len() as f64,
        allowed: "5 scaled variables (r, l, R, m0, x_b0)".into(),
    })
}

impl DesignSpace for Evaluator<'_> {
    type Evaluation = Evaluation;

    fn dim(&self) -> usize {
        NAMES.len()
    }
    fn groups(&self) -> Vec<String> {
        GROUPS.iter().map(|g| (*g).to_owned()).collect()
    }
    fn evaluate(&self, z: &[f64]) -> Result<Evaluation, OptimiseError> {
        Evaluator::evaluate(self, &five(z)?)
    }
    fn gradients(&self, e: &mut Evaluation) {
        Evaluator::gradients(self, e)
    }
    fn point<'e>(&self, e: &'e Evaluation) -> &'e [f64] {
        &e.z
    }
    fn objective(&self, e: &Evaluation) -> f64 {
        e.peak_tr
    }
    fn max_violation(&self, e: &Evaluation) -> f64 {
        e.max_violation
    }
    fn rows(&self, e: &Evaluation, backoff: f64) -> Vec<Row> {
        rows(self.problem(), e, backoff)
    }
    fn linear(&self) -> Vec<LinearRow> {
        self.problem()
            .scaled_linear_constraints()
            .into_iter()
            .map(|(a, b, limit)| LinearRow {
                a: a.to_vec(),
                b,
                name: limit.name().to_owned(),
            })
            .collect()
    }
    fn barrier(&self, e: &Evaluation) -> bool {
        reaches_dead_point(e)
    }
    /// Restoration: a start whose stable response runs into a dead point is moved off it by
    /// scaling the linkage (r, l, x_B0) up, which lowers F_e = f_e / (k r) and mu_in.
    fn restore(&self, z0: &[f64], current: &mut Evaluation) -> usize {
        let problem = self.problem();
        let Ok(z0) = five(z0) else { return 0 };
        let mut evaluations = 0;
        for factor in [1.05, 1.1, 1.2, 1.35, 1.5, 2.0, 3.0] {
            if !reaches_dead_point(current) {
                break;
            }
            let d = problem.design(&z0);
            let scaled = Design {
                r: d.r * factor,
                l: d.l * factor,
                x_b0: d.x_b0 * factor,
                ..d
            };
            let z = problem.scaled(&scaled).map(|v| v.clamp(0.0, 1.0));
            if problem.linear_violation(&z).0 > 0.0 {
                continue;
            }
            evaluations += 1;
            if let Ok(e) = Evaluator::evaluate(self, &z) {
                *current = e;
            }
        }
        evaluations
    }
    fn active(&self, e: &Evaluation, tol: f64) -> Vec<String> {
        active_limits(self.problem(), e, tol)
    }
}
