//! The design study (`crank optimise studies/design.toml`): the optimum crank inerter for an SI
//! isolator, compared with the paper's prototype and with a classic inerter, re-checked by
//! shooting; figures of the frequency responses and of the convergence.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::output::{check_name, OutputSet};
use super::{phi_check, StudyError};
use crate::continuation;
use crate::model::classic_transmissibility;
use crate::numeric::Num;
use crate::optimise::evaluate::{CriticalKind, Family, Functional};
use crate::optimise::{
    self, evaluate, Bounds, Design, DesignProblem, Evaluation, IsolatorSpec, Limits,
    OptimiseOptions,
};
use crate::periodic::FrcRequest;
use crate::response::EventKind;
use crate::shooting::{ShootingOptions, ShootingProblem};

/// A design study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSpec {
    /// Must be "design" when given.
    #[serde(default)]
    pub kind: Option<String>,
    /// Stem of the output files (default "design").
    #[serde(default = "default_name")]
    pub name: String,
    /// The isolator.
    pub isolator: IsolatorSpec,
    /// Bounds of the variables.
    pub bounds: Bounds,
    /// The limits.
    pub limits: Limits,
    /// The design to compare with (the paper's prototype in studies/design.toml).
    pub baseline: Design,
    /// Optimiser options.
    #[serde(default)]
    pub optimiser: OptimiseOptions,
    /// The Monte Carlo rig test of the optimum (the `[rig]` table; defaults if absent).
    #[serde(default)]
    pub rig: super::rig::RigSpec,
    /// The tolerance study of the optimum (the `[tolerance]` table; defaults if absent).
    #[serde(default)]
    pub tolerance: super::tolerance::ToleranceSpec,
    /// Which families a stated disturbance from rest reaches (the `[reachability]` table;
    /// not run if absent).
    #[serde(default)]
    pub reachability: Option<super::reachability::ReachabilitySpec>,
    /// How finely the crank-angle check sweeps and takes its census (the
    /// `[crank_angle_check]` table; defaults if absent).
    #[serde(default)]
    pub crank_angle_check: super::crank_check::CrankCheckSpec,
}

/// Refuses a listed frequency outside `(lo, hi)` Hz, naming `{table}.frequencies_hz[i]`.
fn in_band(table: &str, frequencies_hz: &[f64], (lo, hi): (f64, f64)) -> Result<(), StudyError> {
    for (i, f) in frequencies_hz.iter().enumerate() {
        if !(*f >= lo && *f <= hi) {
            return Err(StudyError::invalid(
                format!("{table}.frequencies_hz[{i}]"),
                Num(*f),
                format!("within [{}, {}] Hz", Num(lo), Num(hi)),
            ));
        }
    }
    Ok(())
}

fn default_name() -> String {
    "design".into()
}

/// Most starts of the multi-start optimiser.
pub const MAX_STARTS: usize = 256;
/// Most SQP iterations per start.
pub const MAX_SQP_ITERATIONS: usize = 10_000;

impl DesignSpec {
    /// The folder a design study writes into under `crank study --out OUT`: OUT/<name>.
    pub fn study_dir(&self, out: &Path) -> PathBuf {
        out.join(&self.name)
    }

    /// The checked design problem.
    pub fn problem(&self) -> Result<DesignProblem, StudyError> {
        let err = |e: optimise::OptimiseError| StudyError::solver("the design problem", e);
        if let Some(k) = &self.kind {
            if k != "design" {
                return Err(StudyError::invalid(
                    "kind",
                    format!("{k:?}"),
                    "\"design\" (a design study)",
                ));
            }
        }
        let iso = self.isolator.resolve().map_err(err)?;
        DesignProblem::new(iso, self.bounds, self.limits).map_err(err)
    }

    /// Checks every key before any work: the problem, the band (in the Omega range every
    /// solver accepts), the baseline and initial designs (which the model must describe), and
    /// the optimiser's counts.
    pub fn validate(&self) -> Result<(), StudyError> {
        check_name("name", &self.name)?;
        let problem = self.problem()?;
        let (lo, hi) = problem.isolator.band_omega();
        let f0 = problem.isolator.omega0() / std::f64::consts::TAU;
        let (a, b) = super::frc::OMEGA_RANGE;
        if !(lo >= a && hi <= b) {
            return Err(StudyError::invalid(
                "isolator.band_hz",
                format!(
                    "[{}, {}]",
                    Num(self.isolator.band_hz[0]),
                    Num(self.isolator.band_hz[1])
                ),
                format!(
                    "within [{}, {}] Hz: 1e-3 to 1e3 times the natural frequency {} Hz",
                    Num(a * f0),
                    Num(b * f0),
                    Num(f0)
                ),
            ));
        }
        let band = (self.isolator.band_hz[0], self.isolator.band_hz[1]);
        self.rig.validate(band)?;
        self.crank_angle_check.validate()?;
        self.tolerance.validate(problem.isolator.f_e)?;
        in_band("rig", &self.rig.frequencies_hz, (a * f0, b * f0))?;
        if let Some(r) = &self.reachability {
            r.validate(band)?;
            in_band("reachability", &r.frequencies_hz, (a * f0, b * f0))?;
        }
        problem
            .check_design(&self.baseline)
            .map_err(|source| StudyError::model("the baseline design (`baseline`)", source))?;
        for (i, d) in self.optimiser.initial.iter().enumerate() {
            problem.check_design(d).map_err(|source| {
                StudyError::model(
                    format!("the initial design `optimiser.initial[{i}]`"),
                    source,
                )
            })?;
        }
        let o = &self.optimiser;
        if !(1..=MAX_STARTS).contains(&o.starts) {
            return Err(StudyError::invalid(
                "optimiser.starts",
                o.starts,
                "[1, 256]",
            ));
        }
        if !(1..=MAX_SQP_ITERATIONS).contains(&o.sqp.max_iterations) {
            return Err(StudyError::invalid(
                "optimiser.sqp.max_iterations",
                o.sqp.max_iterations,
                "[1, 10000]",
            ));
        }
        if let Some(t) = &o.robust {
            t.validate("optimiser.robust", problem.isolator.f_e)
                .map_err(|e| StudyError::solver("the robust design's tolerances", e))?;
        }
        o.evaluation
            .validate()
            .map_err(|e| StudyError::solver("the evaluation options", e))
    }
}

/// A limit's value and bound (SI) in the summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LimitReport {
    /// Value at the design.
    pub value: f64,
    /// The limit.
    pub limit: f64,
    /// For a limit on the steady motions (stroke, force, dead point): the motion and
    /// frequency that set the value (absent for the budgets, or when no stable response
    /// counted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set_by: Option<SetBy>,
}

/// The critical point of a steady motion that sets a reported value: which motion (its period
/// in forcing periods), where in the band and what kind of point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetBy {
    /// Frequency (Hz).
    pub hz: f64,
    /// Forcing periods per period of the motion: 1 the period-one swing, 2 and 4 the swings
    /// switched at period doublings.
    pub period: usize,
    /// Crank turns per period of the motion: 0 a swing or a motion over a dead point, 1 the
    /// turning crank (counted with `motions = "all"`).
    #[serde(default)]
    pub turns: i32,
    /// Which family: a swing, a motion over a dead point and back, or the turning crank (the
    /// last two counted with `motions = "all"`).
    #[serde(default)]
    pub family: Family,
    /// Where on its branch: interior maximum, fold, period doubling, band edge, the dead-point
    /// margin, ...
    pub kind: optimise::evaluate::CriticalKind,
}

impl SetBy {
    /// The evaluation's worst critical point of `f` (frequencies scaled by `hz`, the natural
    /// frequency in Hz).
    fn of(e: &Evaluation, f: Functional, hz: f64) -> Option<SetBy> {
        e.worst(f).map(|c| SetBy {
            hz: c.omega * hz,
            period: c.cycle,
            turns: c.turns,
            family: c.family,
            kind: c.kind,
        })
    }
}

/// The limits at a design, as reported.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Constraints {
    /// Largest |y| over stable responses (m) against stroke_max.
    pub stroke: LimitReport,
    /// Peak inerter force over stable responses (N) against force_max.
    pub force: LimitReport,
    /// Smallest distance to a dead point (m) against dead_point_margin (a lower limit).
    pub dead_point: LimitReport,
    /// Flywheel mass (kg) against its budget.
    pub flywheel_mass: LimitReport,
    /// Flywheel radius (m) against its budget.
    pub flywheel_radius: LimitReport,
    /// Rod-to-crank ratio l / r against its minimum (a lower limit).
    pub rod_crank_ratio: LimitReport,
    /// Total length of the band (Hz) with no stable periodic response (limit 0).
    pub uncovered_hz: LimitReport,
}

/// The isolator as reported (SI).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IsolatorReport {
    /// Mass (kg).
    pub m: f64,
    /// Stiffness (N/m).
    pub k: f64,
    /// Damping (N s/m).
    pub c: f64,
    /// Force amplitude (N).
    pub f_e: f64,
    /// The band (Hz).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub band_hz: [f64; 2],
    /// Natural frequency sqrt(k/m) / 2 pi (Hz).
    pub f0_hz: f64,
    /// Damping ratio.
    pub xi: f64,
}

/// A design as reported: its variables, derived non-dimensional numbers and limits.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DesignReport {
    /// The variables (m, kg).
    pub design: Design,
    /// Highest TR over stable responses in the band.
    pub peak_tr: f64,
    /// Its frequency (Hz).
    pub peak_hz: f64,
    /// Where it sits (interior maximum, fold, period doubling, band edge, dead point).
    pub peak_kind: String,
    /// Forcing periods per period of the motion it sits on (1: the period-one swing; absent
    /// when no stable response was counted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_period: Option<usize>,
    /// With `motions = "all"`: whether the turning crank was traced (false: no seed of the
    /// evaluation converged, so none was counted, whether or not the design has one; the rig
    /// test and the families look for it independently). Absent for the other settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turning_traced: Option<bool>,
    /// With `motions = "all"`: how many families of motion over a dead point and back the
    /// evaluation traced and counted (0: no seed reached one). Absent for the other settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub over_dead_point_families: Option<usize>,
    /// Whether every limit holds.
    pub feasible: bool,
    /// The most violated limit (or the nearest to its bound).
    pub worst_limit: optimise::Limit,
    /// Its normalised violation (<= 0 feasible).
    pub max_violation: f64,
    /// The limits.
    pub constraints: Constraints,
    /// mu_in = I_m / (m r^2).
    pub mu_in: f64,
    /// Nominal inertance I_m / r^2 (kg).
    pub nominal_inertance: f64,
    /// L = l / r.
    pub l_ratio: f64,
    /// X_B0 = x_B0 / r.
    pub xb0_ratio: f64,
    /// F_e = f_e / (k r).
    pub f_e_nondim: f64,
    /// Branches the isola guard added.
    pub guard_branches: usize,
}

/// The shooting re-evaluation of the optimum.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShootingCheck {
    /// Peak TR by shooting.
    pub peak_tr: f64,
    /// Largest |y| (m).
    pub stroke: f64,
    /// Smallest dead-point distance (m).
    pub dead_point: f64,
    /// Peak inerter force (N).
    pub force: f64,
    /// Uncovered band (Hz).
    pub uncovered_hz: f64,
    /// The turning crank's stable ranges by shooting in the crank angle (Hz; with
    /// `motions = "all"`, else empty).
    #[serde(default)]
    pub turning_stable_hz: Vec<(f64, f64)>,
    /// The stable ranges of the motions over a dead point by shooting in the crank angle (Hz;
    /// with `motions = "all"`, else empty).
    #[serde(default)]
    pub over_dead_point_stable_hz: Vec<(f64, f64)>,
    /// Their highest stable TR by shooting (None if none was shot).
    #[serde(default)]
    pub over_dead_point_peak_tr: Option<f64>,
    /// The frequencies (Hz) of the HB branches in the crank angle (turning or over a dead point)
    /// with a stable part that shooting could not trace from any of the stable points tried:
    /// what they count is not confirmed (and not in this check's worst values).
    #[serde(default)]
    pub crank_angle_unshot_hz: Vec<f64>,
    /// Whether every limit holds by shooting.
    pub satisfies_limits: bool,
    /// Largest relative difference from the HB values.
    pub max_relative_difference: f64,
}

/// One time-domain sweep of the optimum (RK4, each frequency from the previous state).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepReport {
    /// Jumps (from, to) in Hz.
    pub jumps_hz: Vec<(f64, f64)>,
    /// Highest steady TR seen.
    pub max_tr: f64,
    /// Where the motion reached the dead-point margin (Hz), if it did: the sweep stops there.
    pub dead_point_at_hz: Option<f64>,
}

/// Sweeps up and down through the optimum's peak region: what a test rig would see, including
/// the transients after a jump, which the periodic-response evaluation does not.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepCheck {
    /// The swept range (Hz): the band within [f_peak / 2, 2 f_peak].
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub range_hz: [f64; 2],
    /// Sweeping up.
    pub up: SweepReport,
    /// Sweeping down.
    pub down: SweepReport,
}

/// One start of the multi-start in the summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StartReport {
    /// Initial design.
    pub start: Design,
    /// Final design (None if the start failed).
    pub end: Option<Design>,
    /// Final peak TR.
    pub peak_tr: Option<f64>,
    /// Final largest normalised violation.
    pub max_violation: Option<f64>,
    /// The limit with that violation.
    pub worst_limit: Option<optimise::Limit>,
    /// Iterations.
    pub iterations: usize,
    /// Evaluations.
    pub evaluations: usize,
    /// Why it stopped (or the error).
    pub message: String,
}

/// The summary written to `summary.json` (SI units throughout).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    /// A note on units.
    pub units: String,
    /// The optimum (the least-violating design when `feasible` is false).
    pub design: Design,
    /// Its peak TR (the design as specified, also under `robust`).
    pub peak_tr: f64,
    /// The baseline's peak TR.
    pub baseline_peak_tr: f64,
    /// The classic inerter's peak TR (same nominal inertance as the baseline).
    pub classic_peak_tr: f64,
    /// The classic inerter's inertance (kg).
    pub classic_inertance: f64,
    /// The limits at the optimum.
    pub constraints: Constraints,
    /// Limits active at the optimum.
    pub active: Vec<String>,
    /// Whether some start reached a design meeting every limit (under `optimiser.robust`, in
    /// every scenario). If none did, `design` is the least-violating design found, checked and
    /// drawn like an optimum, and `optimum.worst_limit` (under `robust`,
    /// `robust.worst.worst_limit`) names the limit it breaks most: an outcome to read, not an
    /// error.
    pub feasible: bool,
    /// The steady motions each design evaluation counted (`optimiser.evaluation.motions`).
    pub motions: optimise::evaluate::Motions,
    /// SQP iterations (all starts).
    pub iterations: usize,
    /// Design evaluations (all starts; each a full HB frequency response).
    pub evaluations: usize,
    /// The isolator.
    pub isolator: IsolatorReport,
    /// The optimum in detail.
    pub optimum: DesignReport,
    /// The baseline in detail.
    pub baseline: DesignReport,
    /// The shooting re-evaluation of the optimum.
    pub shooting_check: ShootingCheck,
    /// Time-domain sweeps of the optimum through its peak region.
    pub sweep_check: SweepCheck,
    /// The optimum in the crank angle over the same range: sweeps that go over the dead points
    /// and the census of the steady motions (what the Y evaluation cannot see).
    pub crank_angle_check: super::crank_check::CrankAngleCheck,
    /// The Monte Carlo rig test of the optimum: every attractor reached from random states.
    pub rig_test: super::rig::RigTest,
    /// The optimum's families of steady motions: swinging of period 1, 2 and 4 (shooting in Y
    /// with branch switching at every period doubling) and turning (HB in the crank angle).
    pub families: Vec<super::families::Family>,
    /// Period doublings that could not be switched.
    pub switch_failures: Vec<super::families::TraceFailure>,
    /// Seeds whose family could not be traced.
    pub seed_failures: Vec<super::families::TraceFailure>,
    /// Every family counted: the worst TR, stroke, clearance and force, and the limits broken.
    pub all_motions: super::families::Verdict,
    /// The rig test's attractors that no family lists (the evaluation's blind spots).
    pub rig_unlisted: Vec<super::families::Unlisted>,
    /// The optimum as built: at the corners of its tolerances and with the device's friction.
    pub tolerance: super::tolerance::ToleranceReport,
    /// Which families the `[reachability]` disturbance reaches, and the limits over those
    /// (absent without the table).
    pub reachability: Option<super::reachability::Reachability>,
    /// Under `optimiser.robust`: the worst case the optimiser minimised, over its scenarios
    /// (absent otherwise). Everything else in the summary is the design as specified.
    pub robust: Option<RobustReport>,
    /// Every start.
    pub starts: Vec<StartReport>,
    /// Index of the start that won.
    pub best_start: usize,
    /// Wall time (s).
    pub seconds: f64,
    /// Where the wall time went, stage by stage (s).
    #[serde(default)]
    pub stage_seconds: StageSeconds,
}

/// The wall time of each stage of the design study (s), for finding where the time goes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    /// The multi-start SQP.
    pub optimisation: f64,
    /// The optimum's nominal (and under `robust`, worst-case) evaluation and the baseline's.
    pub evaluations: f64,
    /// Shooting over the band and the shooting check.
    pub shooting: f64,
    /// The time-domain sweeps in Y.
    pub sweeps: f64,
    /// The crank-angle check (sweeps, census, turning families by HB in phi).
    pub crank_angle_check: f64,
    /// The Monte Carlo rig test.
    pub rig_test: f64,
    /// The swinging families (switching in Y) and the families seeded in the crank angle.
    pub families: f64,
    /// The tolerance study.
    pub tolerance: f64,
    /// The reachability test and the families it seeds.
    pub reachability: f64,
}

/// f's result, with its wall time added to `seconds`.
fn timed<T>(seconds: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    *seconds += t.elapsed().as_secs_f64();
    out
}

fn solver(context: &str, e: impl Into<super::SolverError>) -> StudyError {
    StudyError::solver(context, e)
}

/// The worst case a robust optimisation minimised.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobustReport {
    /// The scenarios of `optimiser.robust` (the nominal design first).
    pub scenarios: Vec<optimise::Scenario>,
    /// Their worst case at the optimum: the largest peak TR and, per limit, the worst value.
    pub worst: DesignReport,
}

/// The report of an evaluated design; feasible when its largest normalised violation is at
/// most `feasibility_tolerance` (the SQP's, `optimiser.sqp.feasibility_tolerance`).
pub fn report(problem: &DesignProblem, e: &Evaluation, feasibility_tolerance: f64) -> DesignReport {
    let d = e.design;
    let iso = &problem.isolator;
    let lim = &problem.limits;
    let peak = e
        .candidates
        .iter()
        .filter(|c| c.functional == Functional::Tr)
        .max_by(|a, b| a.value.total_cmp(&b.value));
    let uncovered: f64 = e.uncovered_hz.iter().map(|(a, b)| b - a).sum();
    let hz = iso.omega0() / (2.0 * std::f64::consts::PI);
    DesignReport {
        design: d,
        peak_tr: e.peak_tr,
        peak_hz: e.peak_hz,
        peak_kind: peak.map_or("none".into(), |c| {
            serde_json::to_value(c.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default()
        }),
        peak_period: peak.map(|c| c.cycle),
        turning_traced: (e.motions == optimise::evaluate::Motions::All)
            .then_some(e.turning.is_some()),
        over_dead_point_families: (e.motions == optimise::evaluate::Motions::All)
            .then_some(e.over_dead_point.len()),
        feasible: e.max_violation <= feasibility_tolerance,
        worst_limit: e.worst_limit,
        max_violation: e.max_violation,
        constraints: Constraints {
            stroke: LimitReport {
                value: e.stroke.value,
                limit: lim.stroke_max,
                set_by: SetBy::of(e, Functional::Stroke, hz),
            },
            force: LimitReport {
                value: e.force.value,
                limit: lim.force_max,
                set_by: SetBy::of(e, Functional::Force, hz),
            },
            dead_point: LimitReport {
                value: e.dead_point.value,
                limit: lim.dead_point_margin,
                set_by: SetBy::of(e, Functional::DeadPoint, hz),
            },
            flywheel_mass: LimitReport {
                value: d.m0,
                limit: lim.flywheel_mass_max,
                set_by: None,
            },
            flywheel_radius: LimitReport {
                value: d.flywheel_radius,
                limit: lim.flywheel_radius_max,
                set_by: None,
            },
            rod_crank_ratio: LimitReport {
                value: d.l / d.r,
                limit: lim.rod_crank_ratio_min,
                set_by: None,
            },
            uncovered_hz: LimitReport {
                value: uncovered,
                limit: 0.0,
                set_by: None,
            },
        },
        mu_in: problem.inertia(&d) / (iso.m * d.r * d.r),
        nominal_inertance: problem.nominal_inertance(&d),
        l_ratio: d.l / d.r,
        xb0_ratio: d.x_b0 / d.r,
        f_e_nondim: iso.f_e / (iso.k * d.r),
        guard_branches: e.guard_branches,
    }
}

/// Peak TR of a classic inerter of inertance-to-mass ratio mu over the band (exact: Brent's
/// method from the best of 2000 log-spaced samples).
pub fn classic_peak(mu: f64, xi: f64, lo: f64, hi: f64) -> (f64, f64) {
    let tr = |w: f64| classic_transmissibility(mu, xi, w);
    let n = 2000;
    let at = |i: usize| lo * (hi / lo).powf(i as f64 / n as f64);
    let best = (0..=n)
        .max_by(|a, b| tr(at(*a)).total_cmp(&tr(at(*b))))
        .unwrap_or(0);
    let (a, b) = (at(best.saturating_sub(1)), at((best + 1).min(n)));
    let (w, v, _) = crate::numeric::brent_max(a, b, 1e-14 * b, |w| Some((tr(w), ()))).unwrap_or((
        at(best),
        tr(at(best)),
        (),
    ));
    (v.max(tr(lo)).max(tr(hi)), w)
}

/// Re-evaluates a design by shooting: its own frequency response over the band, its own
/// bifurcations, and shooting solutions at the HB critical frequencies.
pub fn shooting_check(
    problem: &DesignProblem,
    e: &Evaluation,
) -> Result<ShootingCheck, StudyError> {
    shooting_check_of(problem, e, &BandShooting::run(problem, e)?)
}

/// A design's frequency response by shooting over the band, to the evaluation's dead-point
/// margin, with the period-2 and period-4 branches switched onto at every located period
/// doubling: what the shooting check and the swinging families both start from.
pub struct BandShooting {
    model: crate::model::NondimIsolator,
    req: FrcRequest,
    opts: ShootingOptions,
    /// Every branch, the doubled ones after the period-one ones.
    branches: Vec<crate::response::ResponseBranch>,
    unswitched: Vec<crate::branch::Unswitched<crate::shooting::ShootingError>>,
}

impl BandShooting {
    /// Shoots the design's response over the band.
    pub fn run(problem: &DesignProblem, e: &Evaluation) -> Result<Self, StudyError> {
        let d = e.design;
        let model = problem
            .nondim(&d)
            .map_err(|er| solver("shooting over the band", er))?;
        let (lo, hi) = problem.isolator.band_omega();
        let margin_si = optimise::EvalOptions::default().request_margin_share
            * problem.limits.dead_point_margin;
        let req = FrcRequest {
            omega_min: lo,
            omega_max: hi,
            limit_margin: margin_si / d.r,
            starts: Vec::new(),
        };
        let opts = ShootingOptions::default();
        let resp = crate::periodic::shooting(&model, &req, &opts)
            .map_err(|er| solver("shooting over the band", er))?;
        let (found, unswitched) = crate::shooting::switch::switch_period_doublings(
            &model,
            &req.branch_request(),
            &opts,
            &resp.branches,
            2,
        );
        let mut branches = resp.branches;
        branches.extend(found);
        Ok(Self {
            model,
            req,
            opts,
            branches,
            unswitched,
        })
    }
}

/// The shooting check of a design from its response by shooting.
fn shooting_check_of(
    problem: &DesignProblem,
    e: &Evaluation,
    band: &BandShooting,
) -> Result<ShootingCheck, StudyError> {
    let d = e.design;
    let (lo, hi) = problem.isolator.band_omega();
    let (model, req, opts) = (&band.model, &band.req, &band.opts);
    let mut worst = Worst::new(problem.isolator.k, d.r);
    let mut ranges = Vec::new();
    // The motions the evaluation counted.
    let swinging = e.motions != optimise::evaluate::Motions::PeriodOne;
    for b in band.branches.iter().filter(|b| swinging || b.cycle == 1) {
        let cycled = ShootingOptions {
            cycle: b.cycle.max(1),
            ..opts.clone()
        };
        let problem_s = ShootingProblem::new(model, req.limit_margin, cycled);
        for p in b.points.iter().filter(|p| p.stable) {
            worst.take(p);
        }
        for ev in &b.events {
            let bounds_stable = matches!(
                ev.kind,
                EventKind::Fold | EventKind::PeriodDoubling | EventKind::NeimarkSacker
            );
            if bounds_stable && !ev.point.state.is_empty() {
                if let Ok(p) = problem_s.outputs(&ev.point.state, ev.omega) {
                    worst.take(&p);
                }
            }
        }
        ranges.extend(b.stable_ranges());
    }
    shoot_interior_critical_points(e, model, req.limit_margin, opts, &mut worst);
    let on_band = (model, req, opts);
    let turning = e.turning.as_ref().map_or(&[][..], |t| &t.branches[..]);
    let turning_shot = phi_check::shoot_family(e, (Family::Turning, turning), on_band, &mut worst)?;
    let over = (Family::OverDeadPoint, &e.over_dead_point[..]);
    let over_shot = phi_check::shoot_family(e, over, on_band, &mut worst)?;
    let hz = problem.isolator.omega0() / (2.0 * std::f64::consts::PI);
    let gap = uncovered(ranges, lo, hi);
    let lim = &problem.limits;
    let rel = |a: f64, b: f64| ((a - b) / b.abs().max(1e-300)).abs();
    Ok(ShootingCheck {
        peak_tr: worst.tr,
        stroke: worst.stroke,
        dead_point: worst.dead,
        force: worst.force,
        uncovered_hz: gap * hz,
        turning_stable_hz: turning_shot
            .stable
            .iter()
            .map(|(a, b)| (a * hz, b * hz))
            .collect(),
        over_dead_point_stable_hz: over_shot
            .stable
            .iter()
            .map(|(a, b)| (a * hz, b * hz))
            .collect(),
        over_dead_point_peak_tr: over_shot.peak_tr,
        crank_angle_unshot_hz: [turning_shot.unconfirmed, over_shot.unconfirmed]
            .concat()
            .iter()
            .map(|w| w * hz)
            .collect(),
        satisfies_limits: worst.stroke <= lim.stroke_max
            && worst.dead >= lim.dead_point_margin
            && worst.force <= lim.force_max
            && gap * hz < 1e-9,
        max_relative_difference: [
            rel(worst.tr, e.peak_tr),
            rel(worst.stroke, e.stroke.value),
            rel(worst.dead, e.dead_point.value),
            rel(worst.force, e.force.value),
        ]
        .into_iter()
        .fold(0.0, f64::max),
    })
}

/// The worst of the stable responses seen, in SI: peak TR, stroke, smallest dead-point
/// clearance and inerter force.
pub(super) struct Worst {
    k: f64,
    r: f64,
    tr: f64,
    stroke: f64,
    dead: f64,
    force: f64,
}

impl Worst {
    fn new(k: f64, r: f64) -> Self {
        Self {
            k,
            r,
            tr: 0.0,
            stroke: 0.0,
            dead: f64::INFINITY,
            force: 0.0,
        }
    }

    fn take(&mut self, p: &crate::response::ResponsePoint) {
        use crate::model::isolator_outputs::{INERTER_FORCE, TR_PEAK};
        self.tr = self.tr.max(p.output(TR_PEAK));
        self.stroke = self
            .stroke
            .max(self.r * p.y_max().abs().max(p.y_min().abs()));
        let dead = p.limits.first().map_or(f64::INFINITY, |l| l.0.min(l.1));
        self.dead = self.dead.min(self.r * dead);
        self.force = self.force.max(self.k * self.r * p.output(INERTER_FORCE));
    }

    /// As [`Worst::take`] for a motion in the crank angle (turning, or over a dead point): it
    /// goes over a dead point by design, so its clearance is not taken.
    pub(super) fn take_in_crank_angle(&mut self, p: &crate::response::ResponsePoint) {
        let dead = self.dead;
        self.take(p);
        self.dead = dead;
    }
}

/// Shooting solutions at the HB's interior critical frequencies (between continuation points
/// the shooting branch is only sampled), each started from the HB orbit's state at phase 0.
fn shoot_interior_critical_points(
    e: &Evaluation,
    model: &crate::model::NondimIsolator,
    margin: f64,
    opts: &ShootingOptions,
    worst: &mut Worst,
) {
    let copts = continuation::ContinuationOptions {
        max_iterations: 20,
        ..Default::default()
    };
    let interior = e
        .candidates
        .iter()
        .filter(|c| c.family == Family::Swing && c.kind == CriticalKind::Interior);
    for c in interior {
        let n = c.z.len() - 1;
        let x = &c.z[..n];
        let h = (n - 1) / 2;
        // The series is in psi = theta / P: y(0) and dy/dtheta(0) = (dy/dpsi)(0) / P.
        let p = c.cycle.max(1);
        let y0 = x[0] + (1..=h).map(|q| x[2 * q - 1]).sum::<f64>();
        let v0 = (1..=h).map(|q| q as f64 * x[2 * q]).sum::<f64>() / p as f64;
        let mut s = vec![y0, v0];
        let cycled = ShootingOptions {
            cycle: p,
            ..opts.clone()
        };
        let mut ps = ShootingProblem::new(model, margin, cycled);
        if continuation::newton(&mut ps, &mut s, c.omega, &copts).is_ok() {
            if let Ok(p) = ps.outputs(&s, c.omega) {
                if p.stable {
                    worst.take(&p);
                }
            }
        }
    }
}

/// The total length of [lo, hi] that no range covers.
fn uncovered(mut ranges: Vec<(f64, f64)>, lo: f64, hi: f64) -> f64 {
    ranges.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut reach = lo;
    let mut gap = 0.0;
    for (a, b) in ranges {
        if a > reach + 1e-9 {
            gap += a - reach;
        }
        reach = reach.max(b);
    }
    if reach < hi - 1e-9 {
        gap += hi - reach;
    }
    gap
}

/// Sweeps the design up and down through [f_peak / 2, 2 f_peak] within the band.
pub fn sweep_check(problem: &DesignProblem, e: &Evaluation) -> Result<SweepCheck, StudyError> {
    use crate::sweep::{self, Direction, Integrator, Start, SweepEnd, SweepOptions};
    let model = problem
        .nondim(&e.design)
        .map_err(|er| solver("sweep check", er))?;
    let hz = problem.isolator.omega0() / (2.0 * std::f64::consts::PI);
    let (lo, hi) = problem.isolator.band_omega();
    let peak = e.peak_hz / hz;
    let (a, b) = ((0.5 * peak).max(lo), (2.0 * peak).min(hi));
    let margin = optimise::EvalOptions::default().request_margin_share
        * problem.limits.dead_point_margin
        / e.design.r;
    let run = |direction| -> Result<SweepReport, StudyError> {
        let opts = SweepOptions {
            omega_min: a,
            omega_max: b,
            omega_step: (b - a) / 300.0,
            direction,
            start: Start::Continue,
            // The paper's 200 steps per period, more where a light flywheel needs them.
            integrator: Integrator::Rk4 {
                steps_per_period: None,
            },
            dead_point_margin: margin,
            ..SweepOptions::default()
        };
        let r = sweep::sweep(&model, &opts).map_err(|er| solver("sweep check", er))?;
        Ok(SweepReport {
            jumps_hz: r
                .jumps
                .iter()
                .map(|j| (j.omega_from * hz, j.omega_to * hz))
                .collect(),
            max_tr: r.points.iter().map(|p| p.tr).fold(0.0, f64::max),
            dead_point_at_hz: match r.end {
                SweepEnd::DeadPoint { omega } => Some(omega * hz),
                _ => None,
            },
        })
    };
    Ok(SweepCheck {
        range_hz: [a * hz, b * hz],
        up: run(Direction::Up)?,
        down: run(Direction::Down)?,
    })
}

/// The crank-angle check of the design: `spec.sweep_steps` steps over the sweep check's range,
/// the census over the whole band.
pub fn crank_angle_check(
    problem: &DesignProblem,
    e: &Evaluation,
    sweeps: &SweepCheck,
    spec: &super::crank_check::CrankCheckSpec,
) -> Result<super::crank_check::CrankAngleCheck, StudyError> {
    let model = problem
        .nondim(&e.design)
        .and_then(|m| crate::model::CrankAngleIsolator::new(&m))
        .map_err(|er| solver("crank-angle check", er))?;
    let hz = problem.isolator.omega0() / (2.0 * std::f64::consts::PI);
    let [a, b] = sweeps.range_hz;
    let (lo, hi) = (a / hz, b / hz);
    let band = problem.isolator.band_omega();
    let step = (hi - lo) / spec.sweep_steps as f64;
    super::crank_check::check(&model, (lo, hi), step, (band, spec.census_frequencies), hz)
}

fn family_scale(problem: &DesignProblem, e: &Evaluation) -> super::families::Scale {
    super::families::Scale {
        r: e.design.r,
        k: problem.isolator.k,
        hz: problem.isolator.omega0() / std::f64::consts::TAU,
    }
}

/// The design's swinging families by shooting in Y over the band (to the evaluation's
/// dead-point margin), with the period-2 and period-4 branches switched onto at every located
/// period doubling; and the period doublings that could not be switched.
pub fn swinging_families(
    problem: &DesignProblem,
    e: &Evaluation,
    band: &BandShooting,
) -> super::families::Traced {
    let families = super::families::swinging(
        &band.branches,
        family_scale(problem, e),
        "shooting in Y, switched at period doublings",
    );
    let hz = problem.isolator.omega0() / std::f64::consts::TAU;
    let failures = band
        .unswitched
        .iter()
        .map(|u| super::families::TraceFailure {
            hz: Some(u.omega * hz),
            period: u.period,
            reason: u.error.to_string(),
        })
        .collect();
    super::families::Traced { families, failures }
}

/// Most families traced from seeds.
const MAX_SEEDED_FAMILIES: usize = 12;

/// The families (by shooting in the crank angle) through the steady motions the census and
/// the rig test reached that no family of `known` lists, over the band.
fn seeded_families(
    problem: &DesignProblem,
    e: &Evaluation,
    crank: &super::crank_check::CrankAngleCheck,
    rig: &super::rig::RigTest,
    known: &[super::families::Family],
) -> Result<super::families::Traced, StudyError> {
    use super::families::Seed;
    let from_census = crank.census.iter().flat_map(|c| {
        c.attractors.iter().filter_map(move |a| {
            let steady = a.period > 0;
            a.motion.filter(|_| steady).map(|motion| Seed {
                hz: c.hz,
                motion,
                period: a.period,
                turns: a.turns,
                tr: a.tr,
                state: a.state.clone(),
            })
        })
    });
    let seeds: Vec<Seed> = rig_seeds(rig).chain(from_census).collect();
    trace_seeds(problem, e, &seeds, known)
}

/// Every attractor of a rig test as a seed.
fn rig_seeds(rig: &super::rig::RigTest) -> impl Iterator<Item = super::families::Seed> + '_ {
    rig.points.iter().flat_map(|p| {
        p.attractors.iter().filter_map(move |a| {
            a.motion.map(|motion| super::families::Seed {
                hz: p.hz,
                motion,
                period: a.period,
                turns: a.turns,
                tr: a.tr,
                state: a.state.clone(),
            })
        })
    })
}

/// The families through those of `seeds` that no family of `known` lists.
fn trace_seeds(
    problem: &DesignProblem,
    e: &Evaluation,
    seeds: &[super::families::Seed],
    known: &[super::families::Family],
) -> Result<super::families::Traced, StudyError> {
    let model = problem
        .nondim(&e.design)
        .and_then(|m| crate::model::CrankAngleIsolator::new(&m))
        .map_err(|er| solver("the seeded families", er))?;
    let band = problem.isolator.band_omega();
    let scale = family_scale(problem, e);
    let (found, failed) =
        super::families::seeded(&model, seeds, known, band, scale, MAX_SEEDED_FAMILIES);
    let failures = failed
        .into_iter()
        .map(|(s, reason)| super::families::TraceFailure {
            hz: Some(s.hz),
            period: s.period,
            reason,
        })
        .collect();
    Ok(super::families::Traced {
        families: found,
        failures,
    })
}

/// The rig test of the design against its limits and its reported peak TR.
pub fn rig_test(
    problem: &DesignProblem,
    e: &Evaluation,
    spec: &super::rig::RigSpec,
) -> Result<super::rig::RigTest, StudyError> {
    rig_test_on(&crank_model(problem, e, "rig test")?, problem, e, spec)
}

/// The design's isolator in the crank angle (`what` names the check in an error).
fn crank_model(
    problem: &DesignProblem,
    e: &Evaluation,
    what: &str,
) -> Result<crate::model::CrankAngleIsolator, StudyError> {
    problem
        .nondim(&e.design)
        .and_then(|m| crate::model::CrankAngleIsolator::new(&m))
        .map_err(|er| solver(what, er))
}

/// [`rig_test`] on the design's crank-angle model, built once by the caller.
fn rig_test_on(
    model: &crate::model::CrankAngleIsolator,
    problem: &DesignProblem,
    e: &Evaluation,
    spec: &super::rig::RigSpec,
) -> Result<super::rig::RigTest, StudyError> {
    let (iso, lim) = (&problem.isolator, &problem.limits);
    let limits = super::rig::RigLimits {
        r: e.design.r,
        k: iso.k,
        f0_hz: iso.omega0() / std::f64::consts::TAU,
        stroke_max: lim.stroke_max,
        dead_point_margin: lim.dead_point_margin,
        force_max: lim.force_max,
        peak_tr: e.peak_tr,
    };
    super::rig::rig_test(model, limits, spec, (iso.band_hz[0], iso.band_hz[1]))
}

/// Which of the design's families the disturbance of `spec` reaches from rest. The attractors
/// it reaches that no family lists seed new families (added to `checks`, whose verdicts are
/// then taken again), so that the reachability is judged over families, not bare attractors.
fn reach(
    problem: &DesignProblem,
    e: &Evaluation,
    spec: &super::reachability::ReachabilitySpec,
    checks: &mut Checks,
) -> Result<super::reachability::Reachability, StudyError> {
    let model = crank_model(problem, e, "reachability")?;
    // The mass's velocity at rest (m/s) of a flywheel speed (rad/s): r Y_phi dphi/dt.
    let velocity_max = e.design.r
        * model
            .slider(model.rest_angle(), spec.speed_max, 0.0)
            .1
            .abs();
    let rig = rig_test_on(
        &model,
        problem,
        e,
        &spec.rig_for(&checks.families, problem.isolator.band_hz),
    )?;
    let seeds: Vec<super::families::Seed> = rig_seeds(&rig).collect();
    let more = trace_seeds(problem, e, &seeds, &checks.families)?;
    if !more.families.is_empty() {
        checks.families.extend(more.families);
        checks.all_motions = super::families::verdict(&checks.families, &checks.rig.limits);
        checks.rig_unlisted = super::families::unlisted(&checks.families, &checks.rig);
    }
    checks.seed_failures.extend(more.failures);
    Ok(super::reachability::reachability(
        spec,
        velocity_max,
        rig,
        &checks.families,
    ))
}

/// One row of the optimum's history CSV.
#[derive(Debug, Clone, Serialize)]
struct HistoryRow {
    start: usize,
    iteration: usize,
    peak_tr: f64,
    max_violation: f64,
    merit: f64,
    radius: f64,
    accepted: bool,
    evaluations: usize,
}

/// Where each start began and ended, and why it stopped.
fn start_reports(problem: &DesignProblem, opt: &optimise::Optimum) -> Vec<StartReport> {
    opt.outcomes
        .iter()
        .map(|o| StartReport {
            start: problem.design(&std::array::from_fn(|i| o.start[i])),
            end: o.run.as_ref().ok().map(|r| r.best.design),
            peak_tr: o.run.as_ref().ok().map(|r| r.best.peak_tr),
            max_violation: o.run.as_ref().ok().map(|r| r.best.max_violation),
            worst_limit: o.run.as_ref().ok().map(|r| r.best.worst_limit),
            iterations: o.run.as_ref().map_or(0, |r| r.iterations),
            evaluations: o.run.as_ref().map_or(0, |r| r.evaluations),
            message: match &o.run {
                Ok(r) => r.message.clone(),
                Err(e) => e.to_string(),
            },
        })
        .collect()
}

/// Every SQP iteration of every start that ran, as rows of the history CSV.
fn history_rows(opt: &optimise::Optimum) -> Vec<HistoryRow> {
    opt.outcomes
        .iter()
        .enumerate()
        .filter_map(|(i, o)| o.run.as_ref().ok().map(|r| (i, r)))
        .flat_map(|(i, r)| {
            r.history.iter().map(move |h| HistoryRow {
                start: i + 1,
                iteration: h.iteration,
                peak_tr: h.peak_tr,
                max_violation: h.max_violation,
                merit: h.merit,
                radius: h.radius,
                accepted: h.accepted,
                evaluations: h.evaluations,
            })
        })
        .collect()
}

/// The optimum as built (the tolerance study) and, under `[reachability]`, the families a
/// stated disturbance reaches (which may add families to `checks`).
fn as_built(
    problem: &DesignProblem,
    spec: &DesignSpec,
    optimum: &Evaluation,
    checks: &mut Checks,
    stages: &mut StageSeconds,
) -> Result<
    (
        super::tolerance::ToleranceReport,
        Option<super::reachability::Reachability>,
    ),
    StudyError,
> {
    let tolerance = timed(&mut stages.tolerance, || {
        super::tolerance::tolerance_study(
            problem,
            &optimum.design,
            &spec.tolerance,
            (
                &spec.optimiser.evaluation,
                spec.optimiser.sqp.feasibility_tolerance,
            ),
        )
    })?;
    let reachability = match &spec.reachability {
        Some(r) => Some(timed(&mut stages.reachability, || {
            reach(problem, optimum, r, checks)
        })?),
        None => None,
    };
    Ok((tolerance, reachability))
}

/// Runs the design study: optimum, baselines, shooting check, summary and figures in `out`.
/// `tick` is called after every SQP iteration (a progress bar).
pub fn run_design(
    spec: &DesignSpec,
    out: &Path,
    tick: &(dyn Fn() + Sync),
) -> Result<(Summary, Vec<PathBuf>), StudyError> {
    let t0 = Instant::now();
    spec.validate()?;
    check_name("name", &spec.name)?;
    let problem = spec.problem()?;
    let mut stages = StageSeconds::default();
    let opt = timed(&mut stages.optimisation, || {
        optimise::optimise(&problem, &spec.optimiser, tick)
    })
    .map_err(|e| solver("the optimisation", e))?;
    let (optimum, robust) = timed(&mut stages.evaluations, || {
        nominal_and_worst(&problem, spec, &opt.best.best)
    })?;
    let optimum = &optimum;
    let z_base = problem.scaled(&spec.baseline);
    let baseline = timed(&mut stages.evaluations, || {
        evaluate(&problem, &z_base, &spec.optimiser.evaluation)
    })
    .map_err(|e| solver("baseline", e))?;
    let iso = &problem.isolator;
    let classic_mu = problem.nominal_inertance(&spec.baseline) / iso.m;
    let (lo, hi) = iso.band_omega();
    let (classic_peak_tr, _) = classic_peak(classic_mu, iso.xi(), lo, hi);
    let specs = (&spec.rig, &spec.crank_angle_check);
    let mut checks = checks(&problem, optimum, specs, &mut stages)?;
    let (tolerance, reachability) = as_built(&problem, spec, optimum, &mut checks, &mut stages)?;
    let tol = spec.optimiser.sqp.feasibility_tolerance;
    let opt_report = report(&problem, optimum, tol);
    let summary = Summary {
        units: "SI: lengths in m, masses in kg, forces in N, frequencies in Hz; TR dimensionless"
            .into(),
        design: optimum.design,
        peak_tr: optimum.peak_tr,
        baseline_peak_tr: baseline.peak_tr,
        classic_peak_tr,
        classic_inertance: classic_mu * iso.m,
        constraints: opt_report.constraints.clone(),
        active: opt.best.active.clone(),
        feasible: opt.feasible,
        motions: spec.optimiser.evaluation.motions,
        iterations: opt.iterations(),
        evaluations: opt.evaluations(),
        isolator: IsolatorReport {
            m: iso.m,
            k: iso.k,
            c: iso.c,
            f_e: iso.f_e,
            band_hz: iso.band_hz,
            f0_hz: iso.omega0() / (2.0 * std::f64::consts::PI),
            xi: iso.xi(),
        },
        optimum: opt_report,
        baseline: report(&problem, &baseline, tol),
        shooting_check: checks.shooting,
        sweep_check: checks.sweeps,
        crank_angle_check: checks.crank,
        rig_test: checks.rig,
        families: checks.families,
        switch_failures: checks.switch_failures,
        seed_failures: checks.seed_failures,
        all_motions: checks.all_motions,
        rig_unlisted: checks.rig_unlisted,
        tolerance,
        reachability,
        robust,
        starts: start_reports(&problem, &opt),
        best_start: opt.best_start,
        seconds: t0.elapsed().as_secs_f64(),
        stage_seconds: stages,
    };
    let written = write_design(
        spec,
        out,
        (&summary, &opt),
        (&problem, optimum, &baseline, classic_mu),
    )?;
    Ok((summary, written))
}

/// The optimum as specified and, under `optimiser.robust`, the worst case the optimiser
/// minimised (the optimiser's evaluation is then the worst case, not the design's own).
fn nominal_and_worst(
    problem: &DesignProblem,
    spec: &DesignSpec,
    best: &Evaluation,
) -> Result<(Evaluation, Option<RobustReport>), StudyError> {
    let Some(tolerances) = &spec.optimiser.robust else {
        return Ok((best.clone(), None));
    };
    let nominal = evaluate(problem, &best.z, &spec.optimiser.evaluation)
        .map_err(|e| solver("the robust optimum as specified", e))?;
    let robust = RobustReport {
        scenarios: optimise::Evaluator::robust(problem, &spec.optimiser.evaluation, tolerances)
            .scenarios()
            .to_vec(),
        worst: report(problem, best, spec.optimiser.sqp.feasibility_tolerance),
    };
    Ok((nominal, Some(robust)))
}

/// The design study's files: the summary, the history and the three figures, as one set
/// (`optimum` the design as the summary reports it, not the worst case under `robust`).
fn write_design(
    spec: &DesignSpec,
    out: &Path,
    (summary, opt): (&Summary, &optimise::Optimum),
    (problem, optimum, baseline, classic_mu): (&DesignProblem, &Evaluation, &Evaluation, f64),
) -> Result<Vec<PathBuf>, StudyError> {
    let mut set = OutputSet::new(out);
    set.json("summary.json", summary)?;
    set.csv(format!("{}_history.csv", spec.name), &history_rows(opt))?;
    set.figure(
        &format!("{}_frc", spec.name),
        &super::design_figure::frc_figure(
            problem,
            optimum,
            baseline,
            classic_mu,
            &summary.crank_angle_check,
            &summary.families,
            summary.feasible,
        ),
    )?;
    set.figure(
        &format!("{}_basins", spec.name),
        &super::design_figure::basins_figure(&summary.rig_test),
    )?;
    set.figure(
        &format!("{}_convergence", spec.name),
        &super::design_figure::convergence_figure(opt),
    )?;
    set.commit()
}

/// What the study checks of the optimum beyond its evaluation.
struct Checks {
    shooting: ShootingCheck,
    sweeps: SweepCheck,
    crank: super::crank_check::CrankAngleCheck,
    rig: super::rig::RigTest,
    families: Vec<super::families::Family>,
    switch_failures: Vec<super::families::TraceFailure>,
    seed_failures: Vec<super::families::TraceFailure>,
    all_motions: super::families::Verdict,
    rig_unlisted: Vec<super::families::Unlisted>,
}

/// The optimum re-evaluated by shooting, swept in Y and in the crank angle, rig-tested, and
/// its families traced and matched against the rig's attractors.
fn checks(
    problem: &DesignProblem,
    optimum: &Evaluation,
    (rig_spec, crank_spec): (&super::rig::RigSpec, &super::crank_check::CrankCheckSpec),
    stages: &mut StageSeconds,
) -> Result<Checks, StudyError> {
    let (band, shooting) = timed(&mut stages.shooting, || {
        let band = BandShooting::run(problem, optimum)?;
        let check = shooting_check_of(problem, optimum, &band)?;
        Ok::<_, StudyError>((band, check))
    })?;
    let sweeps = timed(&mut stages.sweeps, || sweep_check(problem, optimum))?;
    let crank = timed(&mut stages.crank_angle_check, || {
        crank_angle_check(problem, optimum, &sweeps, crank_spec)
    })?;
    let rig = timed(&mut stages.rig_test, || {
        rig_test(problem, optimum, rig_spec)
    })?;
    let (swinging, seeded) = timed(&mut stages.families, || {
        let swinging = swinging_families(problem, optimum, &band);
        let seeded = seeded_families(problem, optimum, &crank, &rig, &swinging.families)?;
        Ok::<_, StudyError>((swinging, seeded))
    })?;
    let mut families = swinging.families;
    families.extend(seeded.families);
    Ok(Checks {
        rig_unlisted: super::families::unlisted(&families, &rig),
        all_motions: super::families::verdict(&families, &rig.limits),
        shooting,
        sweeps,
        crank,
        rig,
        families,
        switch_failures: swinging.failures,
        seed_failures: seeded.failures,
    })
}
