//! The design of a mechanical network (`kind = "system_design"`): named parameters of a system
//! (a tuned inerter damper's spring, damper and inertance, say) chosen by the multi-start SQP
//! for the lowest largest value of one output on the stable responses over a band, under
//! limits on other outputs (a stroke, a force) and on every crank inerter's dead points.
//!
//! Writes `data/<name>_summary.json` (the variables as given and at the optimum, both
//! designs' peaks and limits, every start's run), `data/<name>_optimum.csv`,
//! `data/<name>_given.csv` and one CSV per comparison curve, and the figure `<name>.png` /
//! `.svg`: one panel for the objective and one per limit, the given and the optimal design
//! beside the comparison curves, each limit as a dotted line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::frc::{add_response, slug, FrcSpec, Method};
use super::output::{check_name, OutputSet};
use super::systems::value;
use super::StudyError;
use crate::numeric::Num;
use crate::optimise::system::{system_starts, SystemLimitValue};
use crate::optimise::{
    multi_start, DesignSpace, DesignVariable, OutputLimit, SqpOptions, SystemDesign,
    SystemEvaluation,
};
use crate::plot::{Axis, Figure, LegendPosition, LineStyle, Panel};
use crate::response::FrequencyResponse;

/// Most starts of the multi-start.
pub const MAX_STARTS: usize = 64;

/// The optimiser's options.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SystemOptimiser {
    /// Starts: the design as given, then the centre of the box and Halton points (default 4).
    pub starts: usize,
    /// The SQP's options.
    pub sqp: SqpOptions,
}

impl Default for SystemOptimiser {
    fn default() -> Self {
        Self {
            starts: 4,
            sqp: SqpOptions::default(),
        }
    }
}

/// The study.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemDesignSpec {
    /// The study's kind, "system_design".
    pub kind: String,
    /// Output file stem.
    pub name: String,
    /// Figure title.
    #[serde(default)]
    pub title: String,
    /// The system and band designed: a system study's curve (`system`, `add`, the range,
    /// `max_step`, the harmonics); its parameters' values are the design as given.
    pub response: FrcSpec,
    /// The output whose largest value on the stable responses is minimised.
    pub objective: String,
    /// The design variables: parameters of the system, each between bounds.
    pub variables: Vec<DesignVariable>,
    /// Limits on the largest values of outputs.
    #[serde(default)]
    pub limits: Vec<OutputLimit>,
    /// Smallest distance of every crank inerter's slider to its dead points, as a share of
    /// its half-stroke r (required where the system has crank inerters).
    #[serde(default)]
    pub dead_point_margin: Option<f64>,
    /// The optimiser.
    #[serde(default)]
    pub optimiser: SystemOptimiser,
    /// Responses drawn beside the design (other devices, none).
    #[serde(default)]
    pub compare: Vec<FrcSpec>,
}

/// One design variable's bounds and values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariableReport {
    /// The parameter.
    pub parameter: String,
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
    /// Its value as given.
    pub given: f64,
    /// Its value at the optimum.
    pub optimum: f64,
}

/// One design's peak and limits.
#[derive(Debug, Clone, Serialize)]
pub struct DesignReport {
    /// The objective's largest value on the stable responses.
    pub peak: f64,
    /// Where (Omega).
    pub peak_omega: f64,
    /// Each limit's value and violation.
    pub limits: Vec<SystemLimitValue>,
    /// Largest normalised violation (<= 0: feasible).
    pub max_violation: f64,
    /// Omega intervals of the band with no stable periodic response.
    pub uncovered: Vec<(f64, f64)>,
    /// The response's branches and events.
    pub response: crate::response::Summary,
}

impl DesignReport {
    fn of(e: &SystemEvaluation) -> Self {
        Self {
            peak: e.peak,
            peak_omega: e.peak_omega,
            limits: e.limits.clone(),
            max_violation: e.max_violation,
            uncovered: e.uncovered.clone(),
            response: e.response.summary(),
        }
    }
}

/// One start's run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SystemStartReport {
    /// The variables at the start.
    pub start: Vec<f64>,
    /// At the end (None: the start could not be evaluated).
    pub end: Option<Vec<f64>>,
    /// Peak at the end.
    pub peak: Option<f64>,
    /// Largest violation at the end.
    pub max_violation: Option<f64>,
    /// Iterations.
    pub iterations: usize,
    /// Evaluations.
    pub evaluations: usize,
    /// Why it stopped (or why it could not start).
    pub message: String,
}

/// A comparison curve's largest values on its stable responses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareReport {
    /// The curve's label.
    pub label: String,
    /// Per quantity (the objective, then each limit's output): its stable peak (None: no
    /// stable point has it).
    pub peaks: BTreeMap<String, Option<f64>>,
}

/// What the study found.
#[derive(Debug, Clone, Serialize)]
pub struct SystemDesignSummary {
    /// The objective output.
    pub objective: String,
    /// Whether some start met every limit.
    pub feasible: bool,
    /// The variables.
    pub variables: Vec<VariableReport>,
    /// The design as given.
    pub given: DesignReport,
    /// The optimum.
    pub optimum: DesignReport,
    /// Limits and bounds active at the optimum.
    pub active: Vec<String>,
    /// Every start.
    pub starts: Vec<SystemStartReport>,
    /// The comparison curves.
    pub compare: Vec<CompareReport>,
}

impl SystemDesignSpec {
    /// The design problem (checks the variables, outputs and margins).
    pub fn problem(&self) -> Result<SystemDesign, StudyError> {
        let system = self.response.system_spec()?.ok_or_else(|| {
            StudyError::invalid(
                "response.system",
                "(missing)",
                "a system file or table: the design's network",
            )
        })?;
        let hb = self.response.hb_options().map_err(|e| e.at("response"))?;
        SystemDesign::new(
            system,
            self.variables.clone(),
            self.objective.clone(),
            self.limits.clone(),
            self.dead_point_margin,
            self.response.request(),
            hb,
        )
        .map_err(|e| StudyError::solver("the design problem", e))
    }

    /// The design as given in the system (its parameters' values), scaled; each value within
    /// its bounds.
    pub fn given(&self, problem: &SystemDesign) -> Result<Vec<f64>, StudyError> {
        let values: Vec<f64> = problem
            .variables
            .iter()
            .map(|v| problem.system.parameters[&v.parameter])
            .collect();
        for (i, (v, x)) in problem.variables.iter().zip(&values).enumerate() {
            if !(v.min..=v.max).contains(x) {
                return Err(StudyError::invalid(
                    format!("variables[{i}]"),
                    format!("{} = {}", v.parameter, Num(*x)),
                    format!(
                        "bounds [{}, {}] that hold the value given in the system",
                        Num(v.min),
                        Num(v.max)
                    ),
                ));
            }
        }
        Ok(problem.scaled(&values))
    }

    /// Checks every key before any work.
    pub fn validate(&self) -> Result<(), StudyError> {
        check_name("name", &self.name)?;
        if self.kind != "system_design" {
            let kind = format!("{:?}", self.kind);
            return Err(StudyError::invalid("kind", kind, "\"system_design\""));
        }
        self.response.validate().map_err(|e| e.at("response"))?;
        if self.response.method != Method::Hb {
            let allowed = "\"hb\": a design is evaluated by harmonic balance";
            return Err(StudyError::invalid(
                "response.method",
                "\"shooting\"",
                allowed,
            ));
        }
        if self.response.switch {
            let allowed = "false: a design counts the responses of the forcing period";
            return Err(StudyError::invalid("response.switch", true, allowed));
        }
        let problem = self.problem()?;
        self.given(&problem)?;
        let starts = self.optimiser.starts;
        if !(1..=MAX_STARTS).contains(&starts) {
            let allowed = format!("1 to {MAX_STARTS}");
            return Err(StudyError::invalid("optimiser.starts", starts, allowed));
        }
        self.optimiser
            .sqp
            .validate()
            .map_err(|e| StudyError::solver("the optimiser", e))?;
        if self.compare.len() > 5 {
            let n = format!("{} curves", self.compare.len());
            return Err(StudyError::invalid("compare", n, "0 to 5 curves"));
        }
        for (i, c) in self.compare.iter().enumerate() {
            c.validate().map_err(|e| e.at(&format!("compare[{i}]")))?;
        }
        Ok(())
    }
}

/// Runs the study into `out`.
pub fn run(
    spec: &SystemDesignSpec,
    out: &Path,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<PathBuf>, StudyError> {
    spec.validate()?;
    let problem = spec.problem()?;
    let given_z = spec.given(&problem)?;
    let given = problem
        .evaluate(&given_z)
        .map_err(|e| StudyError::solver("the design as given", e))?;
    let mut starts = vec![given_z];
    starts.extend(system_starts(&problem, spec.optimiser.starts));
    starts.truncate(spec.optimiser.starts.max(1));
    let opt = multi_start(&problem, starts, &spec.optimiser.sqp, tick)
        .map_err(|e| StudyError::solver("the optimiser", e))?;
    let compared: Vec<FrequencyResponse> = spec
        .compare
        .par_iter()
        .enumerate()
        .map(|(i, c)| c.run().map_err(|e| e.at(&format!("compare[{i}]"))))
        .collect::<Result<_, _>>()?;
    let best = &opt.best.best;
    let summary = SystemDesignSummary {
        objective: spec.objective.clone(),
        feasible: opt.feasible,
        variables: variable_reports(&problem, &given, best),
        given: DesignReport::of(&given),
        optimum: DesignReport::of(best),
        active: opt.best.active.clone(),
        starts: start_reports(&problem, &opt),
        compare: spec
            .compare
            .iter()
            .zip(&compared)
            .map(|(c, r)| compare_report(spec, c, r))
            .collect(),
    };
    let mut set = OutputSet::new(out);
    set.json(format!("data/{}_summary.json", spec.name), &summary)?;
    add_response(
        &mut set,
        "data",
        &format!("{}_given", spec.name),
        &given.response,
    )?;
    add_response(
        &mut set,
        "data",
        &format!("{}_optimum", spec.name),
        &best.response,
    )?;
    for (c, r) in spec.compare.iter().zip(&compared) {
        let stem = format!("{}_{}", spec.name, slug(&c.label));
        add_response(&mut set, "data", &stem, r)?;
    }
    set.figure(&spec.name, &figure(spec, &compared, &given, best))?;
    set.commit()
}

fn variable_reports(
    problem: &SystemDesign,
    given: &SystemEvaluation,
    best: &SystemEvaluation,
) -> Vec<VariableReport> {
    problem
        .variables
        .iter()
        .enumerate()
        .map(|(i, v)| VariableReport {
            parameter: v.parameter.clone(),
            min: v.min,
            max: v.max,
            given: given.values[i],
            optimum: best.values[i],
        })
        .collect()
}

fn start_reports(
    problem: &SystemDesign,
    opt: &crate::optimise::Optimum<SystemEvaluation>,
) -> Vec<SystemStartReport> {
    opt.outcomes
        .iter()
        .map(|o| {
            let run = o.run.as_ref().ok();
            SystemStartReport {
                start: problem.values(&o.start),
                end: run.map(|r| r.best.values.clone()),
                peak: run.map(|r| r.best.peak),
                max_violation: run.map(|r| r.best.max_violation),
                iterations: run.map_or(0, |r| r.iterations),
                evaluations: run.map_or(0, |r| r.evaluations),
                message: match &o.run {
                    Ok(r) => r.message.clone(),
                    Err(e) => super::error_chain(e),
                },
            }
        })
        .collect()
}

/// The quantities drawn and reported: the objective, then each limit's output.
fn quantities(spec: &SystemDesignSpec) -> Vec<String> {
    let limits = spec.limits.iter().map(|l| l.output.clone());
    std::iter::once(spec.objective.clone())
        .chain(limits)
        .collect()
}

fn compare_report(spec: &SystemDesignSpec, c: &FrcSpec, r: &FrequencyResponse) -> CompareReport {
    let peaks = quantities(spec)
        .into_iter()
        .map(|q| {
            let stable = r
                .branches
                .iter()
                .flat_map(|b| &b.points)
                .filter(|p| p.stable);
            let best = stable
                .filter_map(|p| value(r, p, &q))
                .filter(|v| v.is_finite())
                .fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.max(v))));
            (q, best)
        })
        .collect();
    CompareReport {
        label: c.label.clone(),
        peaks,
    }
}

/// One panel per quantity: the comparison curves, the design as given and the optimum, each
/// in its own colour (solid stable, dashed unstable); each limit dotted in grey.
fn figure(
    spec: &SystemDesignSpec,
    compared: &[FrequencyResponse],
    given: &SystemEvaluation,
    best: &SystemEvaluation,
) -> Figure {
    let (lo, hi) = (spec.response.omega_min, spec.response.omega_max);
    let curves: Vec<(&str, &FrequencyResponse)> = spec
        .compare
        .iter()
        .map(|c| c.label.as_str())
        .zip(compared)
        .chain([("as given", &given.response), ("optimum", &best.response)])
        .collect();
    let panels: Vec<Panel> = quantities(spec)
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let values = curves.iter().flat_map(|(_, r)| {
                r.branches
                    .iter()
                    .flat_map(|b| b.points.iter().filter_map(|p| value(r, p, q)))
            });
            let bound = k.checked_sub(1).map(|i| spec.limits[i].max);
            let y = y_axis(q, values.chain(bound).collect());
            let letter = (b'a' + k as u8) as char;
            let what = if k == 0 { "objective" } else { "limit" };
            let x = Axis::linear("frequency ratio Omega", lo, hi);
            let mut panel = Panel::new(format!("({letter}) {q}, the {what}"), x, y);
            panel.legend = LegendPosition::Clear;
            for (ci, (label, r)) in curves.iter().enumerate() {
                super::draw::branches(&mut panel, r, ci, label, &|p| value(r, p, q));
            }
            if let Some(m) = bound {
                let line = vec![(lo, m), (hi, m)];
                panel.add_line(Some("limit"), 7, LineStyle::Dotted, line);
            }
            panel
        })
        .collect();
    let rows = panels.len();
    Figure {
        title: spec.title.clone(),
        panels,
        grid: (rows, 1),
        size: (1100, 80 + 420 * rows as u32),
    }
}

/// A linear axis from 0 over the values, or a logarithmic one where they span more than a
/// decade and a half (a device against none).
fn y_axis(label: &str, values: Vec<f64>) -> Axis {
    let pos = values.iter().copied().filter(|v| v.is_finite() && *v > 0.0);
    let (mn, mx) = pos.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    if mn.is_finite() && mx > 30.0 * mn {
        let lo = 10f64.powf(mn.log10().floor());
        return Axis::log(label, lo, 2.0 * mx);
    }
    Axis::fit(label, values.into_iter().chain([0.0]))
}
