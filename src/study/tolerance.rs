//! How a design holds up when it is built: the evaluation repeated at every corner of its
//! tolerances (x_B0 and r as machined, the isolated mass and the spring as installed) and at
//! levels of the device's Coulomb friction (eq 24, which the design problem leaves out, as
//! section 6 does), with the scenario of the highest peak re-evaluated by shooting.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::design::{report, shooting_check, DesignReport, ShootingCheck};
use super::StudyError;
use crate::optimise::{
    evaluate, Design, DesignProblem, EvalOptions, Evaluation, Limit, OptimiseError, Scenario,
    Tolerances,
};

/// The `[tolerance]` table of a design study: +- tolerances and friction levels, by default
/// those of a careful build (0.5 mm on x_B0, 0.2 mm on r, 10 % on the mass, 5 % on the spring,
/// friction up to 4 N).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ToleranceSpec {
    /// +- on the rest position x_B0 (m, default 0.5 mm).
    pub x_b0: f64,
    /// +- on the crank radius r (m, default 0.2 mm).
    pub r: f64,
    /// +- on the isolated mass, relative (default 0.10).
    pub m: f64,
    /// +- on the spring stiffness, relative (default 0.05).
    pub k: f64,
    /// Coulomb friction levels f_c of the device (N, default [0, 1, 2, 4]): the nominal design
    /// is evaluated at each, the corners at the lowest and the highest. The smoothing is the
    /// isolator's `friction_smoothing`.
    pub friction: Vec<f64>,
}

impl Default for ToleranceSpec {
    fn default() -> Self {
        Self {
            x_b0: 5e-4,
            r: 2e-4,
            m: 0.10,
            k: 0.05,
            friction: vec![0.0, 1.0, 2.0, 4.0],
        }
    }
}

impl ToleranceSpec {
    /// The tolerances, for the scenarios.
    pub fn tolerances(&self) -> Tolerances {
        Tolerances {
            x_b0: self.x_b0,
            r: self.r,
            m: self.m,
            k: self.k,
            friction: self.friction.clone(),
        }
    }

    /// Refuses a tolerance that cannot describe a device driven by the force amplitude `f_e`
    /// (N), naming the key.
    pub fn validate(&self, f_e: f64) -> Result<(), StudyError> {
        self.tolerances()
            .validate("tolerance", f_e)
            .map_err(|e| StudyError::solver("the tolerance study", e))
    }
}

/// A scenario's evaluation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ScenarioResult {
    /// The scenario.
    pub scenario: Scenario,
    /// The design as built, evaluated as the optimum is (None if the evaluation failed).
    pub report: Option<DesignReport>,
    /// Why the evaluation failed.
    pub failure: Option<String>,
}

/// The tolerance study of a design, in `summary.json` as `tolerance`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ToleranceReport {
    /// The tolerances.
    pub spec: ToleranceSpec,
    /// The friction's smoothing velocity (m/s).
    pub friction_smoothing: f64,
    /// Every scenario, in the order of [`Tolerances::scenarios`].
    pub scenarios: Vec<ScenarioResult>,
    /// The scenario with the highest peak TR.
    pub worst: Option<usize>,
    /// That peak TR.
    pub worst_peak_tr: f64,
    /// Scenarios that break a limit.
    pub infeasible: usize,
    /// Scenarios whose evaluation failed.
    pub failed: usize,
    /// The most violated limit of each scenario that breaks one, without repeats.
    pub broken: Vec<Limit>,
    /// The worst scenario re-evaluated by shooting (its own response and bifurcations).
    pub worst_by_shooting: Option<ShootingCheck>,
    /// The nominal design at the highest friction re-evaluated by shooting, which resolves the
    /// friction's smoothed switch exactly where HB's harmonics may not (None without friction).
    pub friction_by_shooting: Option<ShootingCheck>,
}

/// Evaluates `design` in every scenario of `spec` (in parallel; in the order of
/// [`Tolerances::scenarios`]) and re-evaluates by shooting the one of the highest peak and the
/// nominal design at the highest friction.
pub fn tolerance_study(
    problem: &DesignProblem,
    design: &Design,
    spec: &ToleranceSpec,
    (opts, feasibility_tolerance): (&EvalOptions, f64),
) -> Result<ToleranceReport, StudyError> {
    spec.validate(problem.isolator.f_e)?;
    let runs: Vec<(ScenarioResult, Option<(DesignProblem, Evaluation)>)> = spec
        .tolerances()
        .scenarios()
        .into_par_iter()
        .map(|s| run_scenario(problem, design, s, (opts, feasibility_tolerance)))
        .collect();
    let worst = runs
        .iter()
        .enumerate()
        .filter_map(|(i, (r, _))| r.report.as_ref().map(|d| (i, d.peak_tr)))
        .max_by(|a, b| a.1.total_cmp(&b.1));
    let by_shooting = |i: Option<usize>| match i.and_then(|i| runs[i].1.as_ref()) {
        Some((p, e)) => shooting_check(p, e).map(Some),
        None => Ok(None),
    };
    let worst_by_shooting = by_shooting(worst.map(|(i, _)| i))?;
    let most = spec.friction.iter().copied().fold(0.0, f64::max);
    let highest_friction = runs.iter().position(|(r, _)| {
        most > 0.0
            && r.scenario
                == Scenario {
                    friction: most,
                    ..Scenario::NOMINAL
                }
    });
    let friction_by_shooting = by_shooting(highest_friction)?;
    let reports = || runs.iter().filter_map(|(r, _)| r.report.as_ref());
    let mut broken: Vec<Limit> = reports()
        .filter(|d| !d.feasible)
        .map(|d| d.worst_limit)
        .collect();
    broken.sort_by_key(|l| l.name());
    broken.dedup();
    Ok(ToleranceReport {
        spec: spec.clone(),
        friction_smoothing: problem.isolator.friction.smoothing,
        infeasible: reports().filter(|d| !d.feasible).count(),
        failed: runs.iter().filter(|(r, _)| r.report.is_none()).count(),
        broken,
        worst: worst.map(|(i, _)| i),
        worst_peak_tr: worst.map_or(f64::NAN, |(_, t)| t),
        worst_by_shooting,
        friction_by_shooting,
        scenarios: runs.into_iter().map(|(r, _)| r).collect(),
    })
}

/// One scenario: the evaluation of the design as built, or why it failed.
fn run_scenario(
    problem: &DesignProblem,
    design: &Design,
    s: Scenario,
    (opts, feasibility_tolerance): (&EvalOptions, f64),
) -> (ScenarioResult, Option<(DesignProblem, Evaluation)>) {
    let (p, d) = s.apply(problem, design);
    let evaluated = p
        .check_design(&d)
        .map_err(|e| OptimiseError::Design {
            design: d,
            reason: Box::new(e.into()),
        })
        .and_then(|()| evaluate(&p, &p.scaled(&d), opts));
    match evaluated {
        Ok(e) => (
            ScenarioResult {
                scenario: s,
                report: Some(report(&p, &e, feasibility_tolerance)),
                failure: None,
            },
            Some((p, e)),
        ),
        Err(why) => (
            ScenarioResult {
                scenario: s,
                report: None,
                failure: Some(why.to_string()),
            },
            None,
        ),
    }
}
