//! Designs as built: scenarios of manufacturing and model tolerances (x_B0 and r as machined,
//! the isolated mass and the spring as installed, the device's Coulomb friction), and the
//! worst case over a scenario set as one evaluation the SQP optimises (`robust`).
//!
//! Every scenario keeps the bounds, so its scaled variables move with the design's one for
//! one: a scenario's critical points and their gradients enter the worst case unchanged.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::design::{Design, DesignProblem};
use super::evaluate::{evaluate, gradients, Critical, EvalOptions, Evaluation, Functional, Gap};
use super::OptimiseError;

/// Most friction levels of a scenario set.
pub const MAX_FRICTION_LEVELS: usize = 16;

/// One built device: offsets of the design, factors of the isolator, the friction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Offset of x_B0 (m).
    pub x_b0: f64,
    /// Offset of r (m).
    pub r: f64,
    /// Factor on the isolated mass (its damper c kept: xi changes with m and k).
    pub m: f64,
    /// Factor on the spring stiffness.
    pub k: f64,
    /// The device's Coulomb friction f_c (N).
    pub friction: f64,
}

impl Scenario {
    /// The design as specified, without friction.
    pub const NOMINAL: Scenario = Scenario {
        x_b0: 0.0,
        r: 0.0,
        m: 1.0,
        k: 1.0,
        friction: 0.0,
    };

    /// The problem and design as built: m and k scaled (c, f_e and the band kept), the
    /// friction set (with the problem's smoothing), r and x_B0 offset (l, R and m0 kept).
    pub fn apply(&self, problem: &DesignProblem, design: &Design) -> (DesignProblem, Design) {
        let mut p = problem.clone();
        p.isolator.m *= self.m;
        p.isolator.k *= self.k;
        p.isolator.friction.force = self.friction;
        let d = Design {
            r: design.r + self.r,
            x_b0: design.x_b0 + self.x_b0,
            ..*design
        };
        (p, d)
    }
}

/// +- tolerances and friction levels, the source of a scenario set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Tolerances {
    /// +- on the rest position x_B0 (m).
    pub x_b0: f64,
    /// +- on the crank radius r (m).
    pub r: f64,
    /// +- on the isolated mass, relative.
    pub m: f64,
    /// +- on the spring stiffness, relative.
    pub k: f64,
    /// Coulomb friction levels f_c of the device (N): the nominal design at each, the corners
    /// at the lowest and the highest. Smoothed with the isolator's `friction_smoothing`.
    pub friction: Vec<f64>,
}

impl Default for Tolerances {
    /// No tolerance and no friction: the nominal design alone.
    fn default() -> Self {
        Self {
            x_b0: 0.0,
            r: 0.0,
            m: 0.0,
            k: 0.0,
            friction: vec![0.0],
        }
    }
}

fn invalid(field: String, value: f64, allowed: &str) -> OptimiseError {
    OptimiseError::InvalidInput {
        field,
        value,
        allowed: allowed.to_owned(),
    }
}

impl Tolerances {
    /// Refuses tolerances that cannot describe a device driven by the force amplitude `f_e`
    /// (N), naming the key under `table`.
    pub fn validate(&self, table: &str, f_e: f64) -> Result<(), OptimiseError> {
        for (key, v) in [("x_b0", self.x_b0), ("r", self.r)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(
                    format!("{table}.{key}"),
                    v,
                    ">= 0 m (a +- tolerance)",
                ));
            }
        }
        for (key, v) in [("m", self.m), ("k", self.k)] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                let allowed = "[0, 1) (a relative +- tolerance)";
                return Err(invalid(format!("{table}.{key}"), v, allowed));
            }
        }
        let n = self.friction.len();
        if !(1..=MAX_FRICTION_LEVELS).contains(&n) {
            let allowed = format!("1 to {MAX_FRICTION_LEVELS} levels (N)");
            return Err(invalid(format!("{table}.friction"), n as f64, &allowed));
        }
        for (i, f) in self.friction.iter().enumerate() {
            if !(0.0..=f_e).contains(f) {
                let allowed = super::design::friction_allowed(f_e);
                return Err(invalid(format!("{table}.friction[{i}]"), *f, &allowed));
            }
        }
        Ok(())
    }

    /// The scenarios: the nominal design at each friction level, then the corners of the four
    /// tolerances at the lowest and at the highest friction; each scenario once (a zero
    /// tolerance has one corner).
    pub fn scenarios(&self) -> Vec<Scenario> {
        let nominal = |friction| Scenario {
            friction,
            ..Scenario::NOMINAL
        };
        let mut out: Vec<Scenario> = self.friction.iter().map(|&f| nominal(f)).collect();
        let lo = self.friction.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self
            .friction
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let sign = |corner: usize, bit: usize| if corner >> bit & 1 == 1 { 1.0 } else { -1.0 };
        for friction in [lo, hi] {
            for c in 0..16 {
                out.push(Scenario {
                    x_b0: sign(c, 0) * self.x_b0,
                    r: sign(c, 1) * self.r,
                    m: 1.0 + sign(c, 2) * self.m,
                    k: 1.0 + sign(c, 3) * self.k,
                    friction,
                });
            }
        }
        let mut unique: Vec<Scenario> = Vec::with_capacity(out.len());
        for s in out {
            if !unique.contains(&s) {
                unique.push(s);
            }
        }
        unique
    }
}

/// What the SQP evaluates at each iterate: the design itself, or the worst case over a
/// scenario set (the nominal design first).
#[derive(Debug, Clone)]
pub struct Evaluator<'a> {
    problem: &'a DesignProblem,
    opts: &'a EvalOptions,
    scenarios: Vec<Scenario>,
}

impl<'a> Evaluator<'a> {
    /// The evaluation of the design as specified (`robust` absent).
    pub fn nominal(problem: &'a DesignProblem, opts: &'a EvalOptions) -> Self {
        Self {
            problem,
            opts,
            scenarios: Vec::new(),
        }
    }

    /// The worst case over `tolerances`' scenarios.
    pub fn robust(
        problem: &'a DesignProblem,
        opts: &'a EvalOptions,
        tolerances: &Tolerances,
    ) -> Self {
        let mut scenarios = tolerances.scenarios();
        if scenarios.first() != Some(&Scenario::NOMINAL) {
            scenarios.retain(|s| *s != Scenario::NOMINAL);
            scenarios.insert(0, Scenario::NOMINAL);
        }
        Self {
            problem,
            opts,
            scenarios,
        }
    }

    /// The problem (nominal).
    pub fn problem(&self) -> &'a DesignProblem {
        self.problem
    }

    /// The scenarios counted (empty: the nominal design alone).
    pub fn scenarios(&self) -> &[Scenario] {
        &self.scenarios
    }

    /// The evaluation at scaled variables z: the design's own, or the scenarios' worst case
    /// with its gradients (the scenarios' evaluations are not kept, so their gradients are
    /// taken at once).
    pub fn evaluate(&self, z: &[f64; 5]) -> Result<Evaluation, OptimiseError> {
        let Some((first, rest)) = self.scenarios.split_first() else {
            return evaluate(self.problem, z, self.opts);
        };
        let design = self.problem.design(z);
        let one = |s: &Scenario| {
            let (p, d) = s.apply(self.problem, &design);
            let mut e = evaluate(&p, &p.scaled(&d), self.opts)?;
            gradients(&p, &mut e, self.opts);
            Ok((p.isolator.omega0() / self.problem.isolator.omega0(), e))
        };
        let (_, nominal) = one(first)?;
        let others: Vec<(f64, Evaluation)> = rest
            .par_iter()
            .map(one)
            .collect::<Result<_, OptimiseError>>()?;
        Ok(worst_case(z, nominal, others))
    }

    /// The gradients of an evaluation's critical points (a robust evaluation has them).
    pub fn gradients(&self, e: &mut Evaluation) {
        if self.scenarios.is_empty() {
            gradients(self.problem, e, self.opts);
        }
    }
}

/// The worst case of the scenarios' evaluations (the nominal design's response and design
/// kept): every critical point and coverage gap of every scenario (gaps
/// in the nominal Omega, scaled by each scenario's omega_0 ratio), each limit at its worst, and
/// the uncovered intervals of the scenario with the widest.
fn worst_case(z: &[f64; 5], nominal: Evaluation, others: Vec<(f64, Evaluation)>) -> Evaluation {
    let mut worst = nominal;
    worst.z = *z;
    for (ratio, e) in others {
        if e.peak_tr > worst.peak_tr {
            (worst.peak_tr, worst.peak_hz) = (e.peak_tr, e.peak_hz);
        }
        for (w, c) in [
            (&mut worst.stroke, &e.stroke),
            (&mut worst.dead_point, &e.dead_point),
            (&mut worst.force, &e.force),
        ] {
            if c.violation > w.violation {
                *w = c.clone();
            }
        }
        if e.max_violation > worst.max_violation {
            (worst.max_violation, worst.worst_limit) = (e.max_violation, e.worst_limit);
        }
        if width(&e.uncovered_hz) > width(&worst.uncovered_hz) {
            worst.uncovered_hz = e.uncovered_hz;
        }
        worst.candidates.extend(
            e.candidates
                .into_iter()
                .map(|c| critical_in_nominal_omega(c, ratio)),
        );
        worst
            .coverage
            .extend(e.coverage.into_iter().map(|g| in_nominal_omega(g, ratio)));
        worst.guard_branches += e.guard_branches;
        worst.unswitched.extend(e.unswitched);
    }
    worst
}

/// The total width of frequency intervals (Hz).
fn width(intervals: &[(f64, f64)]) -> f64 {
    intervals.iter().map(|(a, b)| b - a).sum()
}

/// A scenario's coverage gap in the nominal Omega (its Omega times omega_0 / omega_0,nominal).
fn in_nominal_omega(g: Gap, ratio: f64) -> Gap {
    let end = |c: Option<Critical>| c.map(|c| critical_in_nominal_omega(c, ratio));
    Gap {
        value: g.value * ratio,
        left: end(g.left),
        right: end(g.right),
    }
}

/// A scenario's critical point located in the nominal Omega; a frequency (a stable part's end)
/// is also valued there, with its gradient. Its chart (`z`, `t`) stays the scenario's own.
fn critical_in_nominal_omega(mut c: Critical, ratio: f64) -> Critical {
    c.omega *= ratio;
    if c.functional == Functional::Frequency {
        c.value *= ratio;
        if let Some(grad) = &mut c.gradient {
            *grad = grad.map(|v| v * ratio);
        }
    }
    c
}
