//! One evaluation of a design: the harmonic-balance frequency response over the band, the
//! critical points of the objective and of each limit, and their gradients.
//!
//! **What counts.** Every functional (TR, |y|, distance to a dead point, inerter force) is taken
//! over all *stable* periodic responses in the band: stable points, and the bifurcations
//! (fold, period doubling, Neimark-Sacker) where a stable part ends, since the response exists
//! right up to them. Where branches coexist the worst one counts.
//!
//! **Missed branches and isolas.** Continuation runs from both ends of the band; then, as a
//! guard, the forced response is solved (Newton, no continuation) at the backbone frequency of
//! several large amplitudes (30, 60 and 90 % of the stroke, from the energy quadrature). A
//! solution found there that lies on no traced branch is an isola or a missed branch: it is
//! traced both ways and added. Each evaluation reports how many branches the guard added.
//! A band in which some frequency has no stable periodic response at all is reported as
//! uncovered (the design is then infeasible: a sweep there does not settle).
//!
//! **Critical points** are refined, not read off the continuation points: interior maxima by
//! Brent's method along the branch (a local chart: the HB residual bordered by
//! t . (z - z*) = s), end points at the located bifurcations.
//!
//! **Gradients** (implicit function theorem). In the chart, R(z, p) = 0 gives
//! dz/dp = -K^{-1} [R_p; 0] and dz/ds = K^{-1} [0; 1] with K = [R_z; t^T] (R_p by central
//! differences of the residual at fixed z). An interior maximum moves with the branch at fixed s
//! (envelope theorem). An end point is where a test function tau(z, p) vanishes (tangent's
//! Omega component for a fold, multiplier + 1 for period doubling, |multiplier| - 1 for
//! Neimark-Sacker, Omega - edge at the band edge), so ds*/dp = -tau_p / tau_s with both
//! derivatives taken along the solution manifold. The functional's derivative follows along
//! dz*/dp = dz/dp + dz/ds ds*/dp. The test `gradient_agrees_with_finite_differences` checks the
//! result against central differences of the whole evaluation.

use faer::Mat;
use serde::{Deserialize, Serialize};

use super::design::{Design, DesignProblem, Limit};
use super::OptimiseError;
use crate::continuation::{self, ContinuationOptions};
use crate::hb::phi::PhiBalance;
use crate::hb::{self, aft, Harmonics, HbOptions, HbProblem, StabilityMethod};
use crate::linalg::DenseLu;
use crate::model::backbone::backbone_frequency;
use crate::model::{CrankAngleIsolator, NondimIsolator};
use crate::periodic::{FrcRequest, StartPoint};
use crate::response::{EndReason, EventKind, FrequencyResponse, ResponseBranch, ResponseEvent};

pub use super::phi_families::{trace_over_dead_point, trace_turning};

/// Options of a design evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalOptions {
    /// Harmonics of the HB (default: auto, tolerance 1e-7 on the top half, H from 8 to 64).
    pub harmonics: Harmonics,
    /// Continuation options (default: the library's, with max_step 0.1).
    pub continuation: ContinuationOptions,
    /// Guard amplitudes as shares of the one-sided stroke (default 0.3, 0.6, 0.9).
    pub guard_amplitudes: Vec<f64>,
    /// The HB branches continue to this share of the design's dead-point margin, so the
    /// dead-point limit is a smooth function near its bound (default 0.5).
    pub request_margin_share: f64,
    /// Critical points within this share of the worst value (of the limit for limits) are
    /// linearised by the optimiser, so a switch between coexisting peaks is seen (default 0.2).
    pub candidate_share: f64,
    /// Which steady motions count (default the period-one ones).
    pub motions: Motions,
}

/// The steady motions a design evaluation counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Motions {
    /// The period-one swinging responses only (the default; docs/design.md sets its optimum
    /// beside the one with every swing counted).
    #[default]
    PeriodOne,
    /// Every swinging response of period 1, 2 and 4: the branches of twice the period are
    /// switched by HB at every located period doubling (to period 4) and count as the period-one
    /// ones do, critical points, limits and gradients alike. Motions over a dead point and a
    /// turning crank are outside a Y evaluation (the design study's families and rig test
    /// report them).
    Swinging,
    /// Every swing as with `swinging`, the turning crank (one turn per forcing period) and the
    /// motions over a dead point and back (of one and two forcing periods), each traced over
    /// the band by HB in the crank angle from seeds ([`trace_turning`],
    /// [`trace_over_dead_point`]). Their stable parts count in the peak TR, the stroke and the
    /// force, refined and differentiated as the swings' are; not in the dead-point clearance
    /// (they go over a dead point by design) nor in the coverage (the band is to be covered by
    /// swings). What the seeds miss is not counted: docs/design.md says what is known to be.
    All,
}

impl Motions {
    /// The setting as a study file spells it.
    pub fn name(self) -> &'static str {
        match self {
            Motions::PeriodOne => "period_one",
            Motions::Swinging => "swinging",
            Motions::All => "all",
        }
    }
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            harmonics: Harmonics::Auto {
                tol: 1e-7,
                start: 8,
                max: 64,
            },
            continuation: ContinuationOptions {
                max_step: 0.1,
                ..ContinuationOptions::default()
            },
            guard_amplitudes: vec![0.3, 0.6, 0.9],
            request_margin_share: 0.5,
            candidate_share: 0.2,
            motions: Motions::default(),
        }
    }
}

impl EvalOptions {
    /// Checks the options once.
    pub fn validate(&self) -> Result<(), OptimiseError> {
        let bad = |field: &str, value: f64, allowed: &str| {
            Err(OptimiseError::InvalidInput {
                field: format!("evaluation.{field}"),
                value,
                allowed: allowed.into(),
            })
        };
        if !(self.request_margin_share > 0.0 && self.request_margin_share < 1.0) {
            return bad("request_margin_share", self.request_margin_share, "(0, 1)");
        }
        if !(self.candidate_share >= 0.0 && self.candidate_share <= 1.0) {
            return bad("candidate_share", self.candidate_share, "[0, 1]");
        }
        if let Some(a) = self
            .guard_amplitudes
            .iter()
            .find(|a| !(**a > 0.0 && **a < 1.0))
        {
            return bad("guard_amplitudes", *a, "each in (0, 1)");
        }
        self.continuation
            .check()
            .map_err(|o| OptimiseError::InvalidInput {
                field: format!("evaluation.continuation.{}", o.field),
                value: o.value,
                allowed: o.allowed.into(),
            })
    }
}

/// A quantity taken over all stable responses in the band (its maximum counts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Functional {
    /// Peak force transmissibility (eqs 33-34).
    Tr,
    /// Largest |y| (m).
    Stroke,
    /// Minus the smallest distance to a dead point (m), so that its maximum counts.
    DeadPoint,
    /// Peak inerter force |F_I| (N).
    Force,
    /// The frequency Omega of an end of a stable part (for the coverage of the band).
    Frequency,
}

/// Where on a branch a critical point sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticalKind {
    /// A smooth maximum along a stable part.
    Interior,
    /// An end of the band.
    BandEdge,
    /// A fold bounding a stable part.
    Fold,
    /// A period doubling bounding a stable part.
    PeriodDoubling,
    /// A Neimark-Sacker point bounding a stable part.
    NeimarkSacker,
    /// The branch stopped at the dead-point margin while stable.
    DeadPointEnd,
    /// A stable end with no located cause (a solver failure): value only, envelope gradient.
    Unlocated,
    /// An end of a doubled branch beside the period doubling where it meets the branch it
    /// doubled (its start, or where it rejoins): the parent's period-doubling point stands for
    /// it (the doubled chart is singular there).
    Junction,
}

/// A critical point of one functional: its value, where it is, and its gradient.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Critical {
    /// Which functional.
    pub functional: Functional,
    /// What kind of point.
    pub kind: CriticalKind,
    /// Frequency Omega (non-dimensional).
    pub omega: f64,
    /// Value (SI: TR dimensionless, lengths in m, forces in N).
    pub value: f64,
    /// Index of the branch in the response.
    pub branch: usize,
    /// Forcing periods per period of the branch's motion (1, 2 or 4).
    #[serde(default = "one")]
    pub cycle: usize,
    /// Crank turns per period of the motion: 0 for a swing or a motion over a dead point, 1 for
    /// the turning crank.
    #[serde(default)]
    pub turns: i32,
    /// The family of motion, which says the balance that solves it and what `branch` indexes.
    #[serde(default)]
    pub family: Family,
    /// Gradient with respect to the scaled variables z (None until computed or if it failed).
    pub gradient: Option<[f64; 5]>,
    /// (HB coefficients, Omega) of the point.
    #[serde(skip)]
    pub z: Vec<f64>,
    /// Chart direction (unit vector in (coefficients, Omega)).
    #[serde(skip)]
    pub t: Vec<f64>,
}

fn one() -> usize {
    1
}

/// The family of motion a critical point lies on, and so the balance that solves it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// A swing on one side of the dead points: the HB in Y (`branch` indexes
    /// [`Evaluation::response`]).
    #[default]
    Swing,
    /// A motion over a dead point and back: the HB in the crank angle with no turn (`branch`
    /// indexes [`Evaluation::over_dead_point`]).
    OverDeadPoint,
    /// The turning crank: the HB in the crank angle, one turn a period (`branch` indexes
    /// [`Evaluation::turning`]).
    Turning,
}

impl Family {
    /// Crank turns per period of the family's motion.
    pub fn turns(self) -> i32 {
        match self {
            Family::Turning => 1,
            _ => 0,
        }
    }
}

/// Which balance a branch solves: its forcing periods per period and its family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Shape {
    cycle: usize,
    family: Family,
}

impl Shape {
    fn of(c: &Critical) -> Self {
        Shape {
            cycle: c.cycle,
            family: c.family,
        }
    }
}

/// A limit's value at a design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConstraintValue {
    /// The value (SI).
    pub value: f64,
    /// The limit (SI).
    pub limit: f64,
    /// Normalised violation: <= 0 when the limit holds.
    pub violation: f64,
}

/// The measures of one periodic response (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measures {
    /// Peak transmissibility.
    pub tr: f64,
    /// Largest |y| (m).
    pub stroke: f64,
    /// Smallest distance to either dead point (m).
    pub dead: f64,
    /// Peak inerter force (N).
    pub force: f64,
}

impl Measures {
    /// The value of a functional; None for [`Functional::Frequency`], which is where a response
    /// is, not a measure of it.
    pub fn get(&self, f: Functional) -> Option<f64> {
        match f {
            Functional::Tr => Some(self.tr),
            Functional::Stroke => Some(self.stroke),
            Functional::DeadPoint => Some(-self.dead),
            Functional::Force => Some(self.force),
            Functional::Frequency => None,
        }
    }
}

/// A stretch of the band between two stable parts: `value` > 0 is a gap with no stable periodic
/// response, < 0 an overlap (coexistence). Ends are the stable parts' end points (None: the band
/// edge itself).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gap {
    /// Omega(right) - Omega(left), non-dimensional.
    pub value: f64,
    /// Where the stable responses so far reach up to.
    pub left: Option<Critical>,
    /// Where the next stable part starts.
    pub right: Option<Critical>,
}

impl Gap {
    /// Gradient of the gap with respect to the scaled variables (None if an end's failed).
    pub fn gradient(&self) -> Option<[f64; 5]> {
        let g = |c: &Option<Critical>| match c {
            Some(c) => c.gradient,
            None => Some([0.0; 5]),
        };
        let (l, r) = (g(&self.left)?, g(&self.right)?);
        Some(std::array::from_fn(|i| r[i] - l[i]))
    }
}

/// Everything known about one design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The design (SI).
    pub design: Design,
    /// Its scaled variables.
    pub z: [f64; 5],
    /// Highest TR over all stable responses in the band.
    pub peak_tr: f64,
    /// Frequency of that peak (Hz).
    pub peak_hz: f64,
    /// Largest |y| over stable responses (m) against `stroke_max`.
    pub stroke: ConstraintValue,
    /// Smallest dead-point distance over stable responses (m) against `dead_point_margin`.
    pub dead_point: ConstraintValue,
    /// Largest peak inerter force over stable responses (N) against `force_max`.
    pub force: ConstraintValue,
    /// Frequency intervals of the band (Hz) with no stable periodic response.
    pub uncovered_hz: Vec<(f64, f64)>,
    /// Gaps and overlaps between consecutive stable parts (those within the candidate share).
    pub coverage: Vec<Gap>,
    /// The largest violation of any limit (normalised; <= 0 when feasible).
    pub max_violation: f64,
    /// The limit with that violation.
    pub worst_limit: Limit,
    /// Critical points of every functional.
    pub candidates: Vec<Critical>,
    /// Branches the guard added (isolas or missed branches).
    pub guard_branches: usize,
    /// The motions counted.
    #[serde(default)]
    pub motions: Motions,
    /// The period doublings (Omega) whose doubled branch could not be traced (with
    /// `motions = "swinging"`; the design study's families say why).
    #[serde(default)]
    pub unswitched: Vec<f64>,
    /// The frequency response (non-dimensional).
    pub response: FrequencyResponse,
    /// The turning crank's response, HB in the crank angle (with `motions = "all"`; None also
    /// when no seed of [`trace_turning`] converged).
    #[serde(default)]
    pub turning: Option<FrequencyResponse>,
    /// The families of motion over a dead point and back, HB in the crank angle (with
    /// `motions = "all"`; see [`trace_over_dead_point`]).
    #[serde(default)]
    pub over_dead_point: Vec<ResponseBranch>,
}

impl Evaluation {
    /// The critical point that sets functional `f`'s worst value (the peak TR, the stroke,
    /// the closest approach to a dead point, the force): where in the band, on which branch and
    /// motion it lies. None if no stable response was counted.
    pub fn worst(&self, f: Functional) -> Option<&Critical> {
        worst_of(&self.candidates, f)
    }
}

/// Finite-difference step in the scaled variables and along the solution manifold.
const FD_STEP: f64 = 1e-6;

/// The view of the isolator's outputs the measures take: TR and the limits. The inerter force
/// comes from the series itself (eq 32 read for it is band-limited), so the view leaves the
/// model's nonlinear inerter-force output out.
fn measure_view(model: &NondimIsolator) -> hb::ModelView {
    let mut view = hb::ModelView::of(model);
    view.outputs
        .truncate(crate::model::isolator_outputs::TR_PEAK + 1);
    view
}

/// The measures of the HB solution x at omega for the model of design `d` (`hb` the model's
/// HB of x's harmonics and cycle, `view` its [`measure_view`]).
fn measures(
    problem: &DesignProblem,
    d: &Design,
    (hb, view): (
        &mut aft::HarmonicBalance<'_, NondimIsolator>,
        &hb::ModelView,
    ),
    (x, omega): (&[f64], f64),
    samples: &mut hb::Samples,
) -> Measures {
    let (model, cycle) = (hb.model, hb.cycle());
    let none = StabilityMethod::None;
    let pt = hb::outputs::outputs(hb, view, x, omega, samples, none);
    let grid = samples.grid(0);
    // F_I = F cos(theta) - Omega^2 y'' - 2 xi Omega y' - y (eq 32 read for the inerter force):
    // band-limited, so its peak is refined by Newton on the series like TR's. The series is in
    // psi = theta / P: derivatives carry w = Omega / P, the forcing is cos(P psi).
    let fe = model.f_e;
    let (p, xi) = (cycle.max(1) as f64, model.xi);
    let w = omega / p;
    let fi = |t: f64| {
        let s = hb::series(x, t);
        let (sn, cs) = (p * t).sin_cos();
        (
            fe * cs - w * w * s[2] - 2.0 * xi * w * s[1] - s[0],
            -p * fe * sn - w * w * s[3] - 2.0 * xi * w * s[2] - s[1],
            -p * p * fe * cs - w * w * s[4] - 2.0 * xi * w * s[3] - s[2],
        )
    };
    let m = grid.len();
    let dt = 2.0 * std::f64::consts::PI / m as f64;
    let vals: Vec<f64> = (0..m)
        .map(|i| {
            let t = i as f64 * dt;
            fe * (p * t).cos() - w * w * grid.ytt[i] - 2.0 * xi * w * grid.yt[i] - grid.y[i]
        })
        .collect();
    let force_nd = hb::peak_abs(&vals, fi);
    let r = d.r;
    let dead = pt
        .limits
        .first()
        .map(|l| l.0)
        .unwrap_or(f64::INFINITY)
        .min(pt.limits.first().map(|l| l.1).unwrap_or(f64::INFINITY));
    Measures {
        tr: pt.output(crate::model::isolator_outputs::TR_PEAK),
        stroke: r * pt.y_max().abs().max(pt.y_min().abs()),
        dead: r * dead,
        force: problem.isolator.k * r * force_nd,
    }
}

/// The balance a chart solves: the isolator's HB in Y, or its HB in the crank angle for a
/// turning crank.
enum Balance<'m> {
    Y {
        hb: Box<aft::HarmonicBalance<'m, NondimIsolator>>,
        /// The outputs [`Local::measures`] takes.
        view: hb::ModelView,
    },
    Phi(Box<PhiBalance<'static>>),
}

/// HB workspace at one design for local (chart) solves.
struct Local<'m> {
    balance: Balance<'m>,
    n: usize,
    r: Vec<f64>,
    jx: Mat<f64>,
    jp: Vec<f64>,
    lu: DenseLu,
}

impl<'m> Local<'m> {
    /// A workspace for `harmonics` harmonics and the balance of `shape` (a swing: the HB in Y;
    /// else the HB in the crank angle).
    fn new(
        model: &'m NondimIsolator,
        harmonics: usize,
        Shape { cycle, family }: Shape,
    ) -> Result<Self, crate::hb::HbError> {
        let turns = family.turns();
        let balance = if family == Family::Swing {
            Balance::Y {
                hb: Box::new(aft::HarmonicBalance::new(model, harmonics)?.with_cycle(cycle)?),
                view: measure_view(model),
            }
        } else {
            let phi = CrankAngleIsolator::new(model)?;
            Balance::Phi(Box::new(
                PhiBalance::owned(phi, turns, harmonics)?.with_cycle(cycle),
            ))
        };
        let n = match &balance {
            Balance::Y { hb, .. } => hb.dim(),
            Balance::Phi(hb) => hb.dim(),
        };
        Ok(Self {
            balance,
            n,
            r: vec![0.0; n],
            jx: Mat::zeros(n, n),
            jp: vec![0.0; n],
            lu: DenseLu::new(n + 1),
        })
    }

    /// The measures of the solution z = (x, Omega) for the model of design `d`. A motion in
    /// the crank angle goes over a dead point by design: its clearance is not a measure of it
    /// (`dead` is infinite).
    fn measures(
        &mut self,
        problem: &DesignProblem,
        d: &Design,
        z: &[f64],
        dense: &mut hb::Samples,
    ) -> Measures {
        let n = self.n;
        match &mut self.balance {
            Balance::Y { hb, view } => measures(problem, d, (hb, view), (&z[..n], z[n]), dense),
            Balance::Phi(hb) => {
                use crate::model::isolator_outputs::{INERTER_FORCE, TR_PEAK};
                let pt = hb::Balance::outputs(hb.as_mut(), &z[..n], z[n], StabilityMethod::None);
                Measures {
                    tr: pt.output(TR_PEAK),
                    stroke: d.r * pt.y_max().abs().max(pt.y_min().abs()),
                    dead: f64::INFINITY,
                    force: problem.isolator.k * d.r * pt.output(INERTER_FORCE),
                }
            }
        }
    }

    /// The Floquet multipliers of the solution z (monodromy of the variational equation).
    fn multipliers(&mut self, z: &[f64], dense: &mut hb::Samples) -> Option<Vec<(f64, f64)>> {
        let n = self.n;
        let mono = StabilityMethod::Monodromy;
        let pt = match &mut self.balance {
            Balance::Y { hb, .. } => {
                hb::cycle_point_outputs(hb.model, &z[..n], z[n], hb.cycle(), dense, mono).ok()?
            }
            Balance::Phi(hb) => hb::Balance::outputs(hb.as_mut(), &z[..n], z[n], mono),
        };
        Some(pt.multipliers)
    }

    /// Residual, Jacobian dR/dx and dR/dOmega at (x, Omega).
    fn jacobian(&mut self, x: &[f64], omega: f64) -> Result<(), crate::hb::HbError> {
        let (r, jx, jp) = (&mut self.r, &mut self.jx, &mut self.jp);
        match &mut self.balance {
            Balance::Y { hb, .. } => hb.jacobian(x, omega, r, jx, jp),
            Balance::Phi(hb) => hb.jacobian(x, omega, r, jx, jp),
        }
    }

    /// Residual R(z) at z = (x, Omega).
    fn residual(&mut self, z: &[f64]) -> Option<Vec<f64>> {
        let n = self.n;
        let r = &mut self.r;
        match &mut self.balance {
            Balance::Y { hb, .. } => hb.residual(&z[..n], z[n], r).ok()?,
            Balance::Phi(hb) => hb.residual(&z[..n], z[n], r).ok()?,
        }
        Some(self.r.clone())
    }

    /// Factors K = [R_x R_Omega; t^T] at z (the residual is left in self.r).
    fn factor(&mut self, z: &[f64], t: &[f64]) -> bool {
        let n = self.n;
        if self.jacobian(&z[..n], z[n]).is_err() {
            return false;
        }
        let k = self.lu.matrix_mut();
        for i in 0..n {
            for j in 0..n {
                k[(i, j)] = self.jx[(i, j)];
            }
            k[(i, n)] = self.jp[i];
        }
        for j in 0..=n {
            k[(n, j)] = t[j];
        }
        self.lu.factor()
    }

    /// Solves R(z) = 0, t . (z - center) = s by Newton from z (in place).
    fn chart_solve(&mut self, center: &[f64], t: &[f64], s: f64, z: &mut [f64]) -> bool {
        let n = self.n;
        for _ in 0..30 {
            if !self.factor(z, t) {
                return false;
            }
            let mut rhs: Vec<f64> = self.r.iter().map(|v| -v).collect();
            let dot: f64 = (0..=n).map(|j| t[j] * (z[j] - center[j])).sum();
            rhs.push(s - dot);
            let res = rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
            self.lu.solve_in_place(&mut rhs);
            let step = rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
            for j in 0..=n {
                z[j] += rhs[j];
            }
            if !step.is_finite() {
                return false;
            }
            if step < 1e-13 * (1.0 + z.iter().map(|v| v.abs()).fold(0.0, f64::max)) && res < 1e-11 {
                return true;
            }
        }
        false
    }

    /// The Omega component of the unit tangent at z (zero at a fold), with border row t; None
    /// if the bordered matrix cannot be factored there.
    fn tangent_omega(&mut self, z: &[f64], t: &[f64]) -> Option<f64> {
        if !self.factor(z, t) {
            return None;
        }
        let mut v = vec![0.0; self.n + 1];
        v[self.n] = 1.0;
        self.lu.solve_in_place(&mut v);
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        Some(v[self.n] / norm).filter(|w| w.is_finite())
    }
}

/// The output and monodromy grids of the measures and monodromies at H harmonics (as [`HbProblem`]'s).
fn dense_for(harmonics: usize) -> hb::Samples {
    hb::samples_for(1, harmonics)
}

/// The test function that vanishes at an end point of the given kind; None where it cannot be
/// evaluated (the chart's matrix singular, the monodromy not computed).
#[allow(clippy::too_many_arguments)]
fn tau(
    kind: CriticalKind,
    problem: &DesignProblem,
    d: &Design,
    local: &mut Local,
    z: &[f64],
    t: &[f64],
    dense: &mut hb::Samples,
    edge: f64,
    margin_si: f64,
) -> Option<f64> {
    let n = z.len() - 1;
    let value = match kind {
        CriticalKind::BandEdge => z[n] - edge,
        CriticalKind::Fold => local.tangent_omega(z, t)?,
        // Smooth functions of the monodromy M (eigenvalues are not, where two real multipliers
        // meet): det(M + I) = (1 + mu_1)(1 + mu_2) for period doubling, det M - 1 for
        // Neimark-Sacker (a complex pair has |mu|^2 = det M).
        CriticalKind::PeriodDoubling | CriticalKind::NeimarkSacker => {
            let mu = local.multipliers(z, dense)?;
            if mu.len() != 2 {
                return None;
            }
            let (a, b) = (mu[0], mu[1]);
            let prod = |p: (f64, f64), q: (f64, f64)| p.0 * q.0 - p.1 * q.1;
            if kind == CriticalKind::NeimarkSacker {
                prod(a, b) - 1.0
            } else {
                prod((a.0 + 1.0, a.1), (b.0 + 1.0, b.1))
            }
        }
        CriticalKind::DeadPointEnd => local.measures(problem, d, z, dense).dead - margin_si,
        CriticalKind::Interior | CriticalKind::Unlocated | CriticalKind::Junction => 0.0,
    };
    Some(value)
}

/// A node of a stable part: a point or an end of it.
struct Node {
    z: Vec<f64>,
    m: Measures,
    kind: Option<CriticalKind>,
}

/// Evaluates a design at scaled variables z: the response, its critical points (values only;
/// see [`gradients`]) and the limits.
pub fn evaluate(
    problem: &DesignProblem,
    z: &[f64; 5],
    opts: &EvalOptions,
) -> Result<Evaluation, OptimiseError> {
    let design = problem.design(z);
    let failed = |reason: super::DesignFailure| OptimiseError::Design {
        design,
        reason: Box::new(reason),
    };
    let model = problem.nondim(&design).map_err(|e| failed(e.into()))?;
    let (w_lo, w_hi) = problem.isolator.band_omega();
    let margin_si = opts.request_margin_share * problem.limits.dead_point_margin;
    let Traced {
        response,
        turning,
        over_dead_point,
        guard_branches,
        unswitched,
    } = trace_band(&model, (w_lo, w_hi), margin_si / design.r, opts)
        .map_err(|e| failed(e.into()))?;
    let traced = Families {
        swings: &response,
        turning: turning.as_ref(),
        over_dead_point: &over_dead_point,
    };
    let parts = Parts::of(problem, &design, &model, traced, (w_lo, w_hi), margin_si)
        .map_err(|e| failed(e.into()))?;
    let hz = problem.isolator.omega0() / (2.0 * std::f64::consts::PI);
    let uncovered_hz: Vec<(f64, f64)> = uncovered(&parts.stable_ranges, w_lo, w_hi)
        .into_iter()
        .map(|(a, b)| (a * hz, b * hz))
        .collect();
    let Some(peak) = worst_of(&parts.candidates, Functional::Tr) else {
        return Err(failed(super::DesignFailure::NoStableResponse));
    };
    let (peak_tr, peak_hz) = (peak.value, peak.omega * hz);
    let (stroke, dead_point, force) = limit_values(&parts.candidates, &problem.limits);
    let coverage_gaps = gaps(parts.ends, w_lo, w_hi, opts.candidate_share);
    let coverage = coverage_gaps
        .iter()
        .map(|g| g.value)
        .fold(f64::NEG_INFINITY, f64::max)
        / (w_hi - w_lo);
    let (lin, lin_name) = problem.linear_violation(z);
    let mut all = vec![
        (stroke.violation, Limit::Stroke),
        (dead_point.violation, Limit::DeadPoint),
        (force.violation, Limit::Force),
        (lin, lin_name),
    ];
    if coverage > 0.0 {
        all.push((coverage, Limit::Coverage));
    }
    let (max_violation, worst_limit) =
        all.into_iter()
            .fold((f64::NEG_INFINITY, Limit::Stroke), |a, v| {
                if v.0 > a.0 {
                    v
                } else {
                    a
                }
            });
    let candidates = near_worst(&parts.candidates, &problem.limits, opts.candidate_share);
    Ok(Evaluation {
        design,
        z: *z,
        peak_tr,
        peak_hz,
        stroke,
        dead_point,
        force,
        uncovered_hz,
        coverage: coverage_gaps,
        max_violation,
        worst_limit,
        candidates,
        guard_branches,
        motions: opts.motions,
        unswitched,
        response,
        turning,
        over_dead_point,
    })
}

/// The HB frequency response over the band (monodromy stability, whose test functions are
/// smooth for the IFT), re-traced with the guard's seeds when it finds solutions on no traced
/// branch; with the number of branches the guard added.
fn trace_band(
    model: &crate::model::NondimIsolator,
    (w_lo, w_hi): (f64, f64),
    margin: f64,
    opts: &EvalOptions,
) -> Result<Traced, hb::HbError> {
    let mut req = FrcRequest {
        omega_min: w_lo,
        omega_max: w_hi,
        limit_margin: margin,
        starts: Vec::new(),
    };
    let hb_opts = HbOptions {
        harmonics: opts.harmonics,
        stability_steps: 0,
        // The IFT test functions det(M + I), det M - 1 are smooth functions of the monodromy.
        stability: StabilityMethod::Monodromy,
        continuation: opts.continuation.clone(),
        ..HbOptions::default()
    };
    let mut response = crate::periodic::harmonic_balance(model, &req, &hb_opts)?;
    let seeds = guard(model, &req, &response, opts);
    let mut added = 0;
    if !seeds.is_empty() {
        let before = response.branches.len();
        req.starts = seeds;
        response = crate::periodic::harmonic_balance(model, &req, &hb_opts)?;
        added = response.branches.len().saturating_sub(before);
    }
    let mut unswitched = Vec::new();
    if matches!(opts.motions, Motions::Swinging | Motions::All) {
        let (found, failed) = hb::switch::switch_period_doublings(
            model,
            &req.branch_request(),
            &hb_opts,
            &response.branches,
            2,
        );
        response.branches.extend(found);
        unswitched = failed.iter().map(|u| u.omega).collect();
    }
    let (turning, over_dead_point) = match opts.motions {
        // Independent of each other: traced side by side (the same result as one after the
        // other).
        Motions::All => {
            let (turning, over) = rayon::join(
                || trace_turning(model, &req, &hb_opts),
                || trace_over_dead_point(model, &req, &hb_opts, &response),
            );
            (turning?, over?)
        }
        _ => (None, Vec::new()),
    };
    Ok(Traced {
        response,
        turning,
        over_dead_point,
        guard_branches: added,
        unswitched,
    })
}

/// The band's response (with the doubled branches if they count), the turning crank's and the
/// motions over a dead point (if they count), the branches the guard added and the period
/// doublings that could not be switched.
struct Traced {
    response: FrequencyResponse,
    turning: Option<FrequencyResponse>,
    over_dead_point: Vec<ResponseBranch>,
    guard_branches: usize,
    unswitched: Vec<f64>,
}

/// The responses an evaluation traced, by family.
#[derive(Clone, Copy)]
struct Families<'a> {
    swings: &'a FrequencyResponse,
    turning: Option<&'a FrequencyResponse>,
    over_dead_point: &'a [ResponseBranch],
}

impl<'a> Families<'a> {
    /// Every branch with its family and its index in that family's list.
    fn indexed(self) -> impl Iterator<Item = (usize, (&'a ResponseBranch, Family))> {
        let swings = self.swings.branches.iter().map(|b| (b, Family::Swing));
        let turning = self
            .turning
            .into_iter()
            .flat_map(|t| &t.branches)
            .map(|b| (b, Family::Turning));
        let over = self
            .over_dead_point
            .iter()
            .map(|b| (b, Family::OverDeadPoint));
        swings
            .enumerate()
            .chain(turning.enumerate())
            .chain(over.enumerate())
    }
}

/// What the stable parts of a response give: every refined critical point, the parts' Omega
/// ranges and their end points.
struct Parts {
    candidates: Vec<Critical>,
    stable_ranges: Vec<(f64, f64)>,
    ends: Vec<(Critical, Critical)>,
}

impl Parts {
    fn of(
        problem: &DesignProblem,
        design: &Design,
        model: &crate::model::NondimIsolator,
        traced: Families,
        band: (f64, f64),
        margin_si: f64,
    ) -> Result<Self, crate::hb::HbError> {
        let mut parts = Parts {
            candidates: Vec::new(),
            stable_ranges: Vec::new(),
            ends: Vec::new(),
        };
        for (bi, (branch, family)) in traced.indexed() {
            let shape = Shape {
                cycle: branch.cycle.max(1),
                family,
            };
            let at = (bi, shape);
            for nodes in stable_parts(problem, design, model, (branch, shape), band, margin_si)? {
                parts.add_part(problem, (design, model), &nodes, at);
            }
        }
        parts.join_junctions();
        Ok(parts)
    }

    /// The critical points of one stable part; a swing's ends also bound the coverage (the
    /// band is covered by swinging responses: a motion in the crank angle is one to keep out
    /// of it).
    fn add_part(
        &mut self,
        problem: &DesignProblem,
        (design, model): (&Design, &NondimIsolator),
        nodes: &[Node],
        at: (usize, Shape),
    ) {
        let phi = at.1.family != Family::Swing;
        if let (Some((a, b)), false) = (part_end_points(nodes, at), phi) {
            self.stable_ranges.push((a.omega, b.omega));
            self.ends.push((a, b));
        }
        for f in [
            Functional::Tr,
            Functional::Stroke,
            Functional::DeadPoint,
            Functional::Force,
        ] {
            if phi && f == Functional::DeadPoint {
                continue;
            }
            let found = part_candidates(problem, design, model, nodes, f, at);
            self.candidates.extend(found);
        }
    }

    /// A stable part of a doubled branch that ends at a junction ends where its parent's stable
    /// part ends, at the period doubling: that end (and its gradient) stands for the junction,
    /// so the two parts meet with no gap. A junction with no such parent end stays.
    fn join_junctions(&mut self) {
        let parents: Vec<Critical> = self
            .ends
            .iter()
            .flat_map(|(a, b)| [a, b])
            .filter(|c| c.kind == CriticalKind::PeriodDoubling)
            .cloned()
            .collect();
        let parent_of = |c: &Critical| {
            parents
                .iter()
                .filter(|p| 2 * p.cycle == c.cycle)
                .min_by(|p, q| {
                    (p.omega - c.omega)
                        .abs()
                        .total_cmp(&(q.omega - c.omega).abs())
                })
                .filter(|p| (p.omega - c.omega).abs() < 1e-2 * (1.0 + c.omega))
                .cloned()
        };
        for (a, b) in self.ends.iter_mut() {
            for end in [a, b] {
                if end.kind == CriticalKind::Junction {
                    if let Some(p) = parent_of(end) {
                        *end = p;
                    }
                }
            }
        }
        for (range, (a, b)) in self.stable_ranges.iter_mut().zip(&self.ends) {
            *range = (a.omega.min(b.omega), a.omega.max(b.omega));
        }
    }
}

/// The critical point of functional `f` with the largest value.
fn worst_of(candidates: &[Critical], f: Functional) -> Option<&Critical> {
    candidates
        .iter()
        .filter(|c| c.functional == f)
        .max_by(|a, b| a.value.total_cmp(&b.value))
}

/// The stroke, dead-point and force limits at their worst critical points.
fn limit_values(
    candidates: &[Critical],
    lim: &super::Limits,
) -> (ConstraintValue, ConstraintValue, ConstraintValue) {
    let value = |f| worst_of(candidates, f).map_or(0.0, |c| c.value);
    let stroke = ConstraintValue {
        value: value(Functional::Stroke),
        limit: lim.stroke_max,
        violation: value(Functional::Stroke) / lim.stroke_max - 1.0,
    };
    let dead_value = -value(Functional::DeadPoint);
    let dead_point = ConstraintValue {
        value: dead_value,
        limit: lim.dead_point_margin,
        violation: 1.0 - dead_value / lim.dead_point_margin,
    };
    let force = ConstraintValue {
        value: value(Functional::Force),
        limit: lim.force_max,
        violation: value(Functional::Force) / lim.force_max - 1.0,
    };
    (stroke, dead_point, force)
}

/// The critical points within `share` of their functional's worst (in the limit's units, or
/// relative for TR): the ones the optimiser's epigraph form keeps.
fn near_worst(candidates: &[Critical], lim: &super::Limits, share: f64) -> Vec<Critical> {
    let keep = |c: &Critical| {
        let best = worst_of(candidates, c.functional).map_or(c.value, |b| b.value);
        let scale = match c.functional {
            Functional::Tr => best.abs(),
            Functional::Stroke => lim.stroke_max,
            Functional::DeadPoint => lim.dead_point_margin,
            Functional::Force => lim.force_max,
            Functional::Frequency => 1.0,
        };
        c.value >= best - share * scale
    };
    candidates.iter().filter(|c| keep(c)).cloned().collect()
}

/// The two end points (lower Omega first) of a stable part, as frequency critical points.
fn part_end_points(
    nodes: &[Node],
    (branch, Shape { cycle, family }): (usize, Shape),
) -> Option<(Critical, Critical)> {
    if nodes.len() < 2 {
        return None;
    }
    let end = |m: usize, other: usize| {
        let t = unit(
            nodes[m]
                .z
                .iter()
                .zip(&nodes[other].z)
                .map(|(p, q)| p - q)
                .collect(),
        );
        let omega = *nodes[m].z.last().unwrap_or(&f64::NAN);
        Critical {
            functional: Functional::Frequency,
            kind: nodes[m].kind.unwrap_or(CriticalKind::Unlocated),
            omega,
            value: omega,
            branch,
            cycle,
            turns: family.turns(),
            family,
            gradient: None,
            z: nodes[m].z.clone(),
            t,
        }
    };
    let last = nodes.len() - 1;
    let (a, b) = (end(0, 1), end(last, last - 1));
    Some(if a.omega <= b.omega { (a, b) } else { (b, a) })
}

/// Gaps (and overlaps) between consecutive stable parts over [lo, hi], sweeping up in Omega;
/// those more than `share` of the band into overlap are dropped.
fn gaps(mut parts: Vec<(Critical, Critical)>, lo: f64, hi: f64, share: f64) -> Vec<Gap> {
    parts.sort_by(|a, b| a.0.omega.total_cmp(&b.0.omega));
    let width = hi - lo;
    let mut out = Vec::new();
    let mut reach: Option<Critical> = None;
    let reach_omega = |r: &Option<Critical>| r.as_ref().map_or(lo, |c| c.omega);
    let is_edge =
        |c: &Option<Critical>| c.as_ref().is_none_or(|c| c.kind == CriticalKind::BandEdge);
    for (a, b) in parts {
        let value = a.omega - reach_omega(&reach);
        let right = Some(a);
        if value > -share * width && !(is_edge(&reach) && is_edge(&right) && value.abs() < 1e-9) {
            out.push(Gap {
                value,
                left: reach.clone(),
                right,
            });
        }
        if b.omega > reach_omega(&reach) {
            reach = Some(b);
        }
    }
    let value = hi - reach_omega(&reach);
    if !(is_edge(&reach) && value.abs() < 1e-9) {
        out.push(Gap {
            value,
            left: reach,
            right: None,
        });
    }
    out
}

/// Parts of the band [lo, hi] covered by none of the ranges.
fn uncovered(ranges: &[(f64, f64)], lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let mut r = ranges.to_vec();
    r.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut gaps = Vec::new();
    let mut reach = lo;
    for (a, b) in r {
        if a > reach + 1e-9 {
            gaps.push((reach, a.min(hi)));
        }
        reach = reach.max(b);
    }
    if reach < hi - 1e-9 {
        gaps.push((reach, hi));
    }
    gaps.into_iter().filter(|(a, b)| b > a).collect()
}

/// Solutions at the backbone frequencies of large amplitudes that lie on no traced branch.
fn guard(
    model: &NondimIsolator,
    req: &FrcRequest,
    response: &FrequencyResponse,
    opts: &EvalOptions,
) -> Vec<StartPoint> {
    let Some((lo, hi)) = model.stroke() else {
        return Vec::new();
    };
    let half = hi.min(-lo);
    let harmonics = 16;
    let Ok(mut problem) = HbProblem::new(model, harmonics, req.limit_margin, StabilityMethod::None)
    else {
        return Vec::new();
    };
    let mut seeds = Vec::new();
    for share in &opts.guard_amplitudes {
        let amp = share * half;
        let Some(omega) = backbone_frequency(model, amp) else {
            continue;
        };
        if !(omega > req.omega_min && omega < req.omega_max) {
            continue;
        }
        let mut x = vec![0.0; 2 * harmonics + 1];
        x[2] = amp;
        if continuation::newton(&mut problem, &mut x, omega, &opts.continuation).is_err() {
            continue;
        }
        let pt = problem.outputs(&x, omega);
        let known = response.branches.iter().any(|b| {
            b.points.windows(2).any(|w| {
                let (a, c) = (&w[0], &w[1]);
                if (a.omega - omega) * (c.omega - omega) > 0.0 {
                    return false;
                }
                let f = if c.omega == a.omega {
                    0.0
                } else {
                    (omega - a.omega) / (c.omega - a.omega)
                };
                let y = a.y_max() + f * (c.y_max() - a.y_max());
                (y - pt.y_max()).abs() < 1e-3 + 0.02 * pt.y_max().abs()
            })
        });
        let inside = req
            .limits(model)
            .is_none_or(|(l, h)| pt.y_max() < h && pt.y_min() > l);
        if !known && inside {
            seeds.push(StartPoint {
                omega,
                amplitude: x[1],
                sine: x[2],
            });
        }
    }
    seeds
}

/// The stable parts of a branch as node lists, each starting and ending at a classified end.
fn stable_parts(
    problem: &DesignProblem,
    d: &Design,
    model: &NondimIsolator,
    (branch, shape): (&ResponseBranch, Shape),
    band: (f64, f64),
    margin_si: f64,
) -> Result<Vec<Vec<Node>>, crate::hb::HbError> {
    let pts = &branch.points;
    // Every node at the branch's largest H (segments with fewer harmonics padded with zeros,
    // which the tolerance allows), so that charts between nodes are of one size.
    let h = branch.harmonics.unwrap_or(1).max(1);
    let mut dense = dense_for(h);
    let mut local = Local::new(model, h, shape)?;
    let mut node = |state: &[f64], omega: f64, kind| {
        let mut z = hb::resize(state, 1, h);
        z.push(omega);
        let m = local.measures(problem, d, &z, &mut dense);
        Node { z, m, kind }
    };
    let ends = OpenEnds {
        problem,
        branch,
        band,
        margin_si,
    };
    let mut parts = Vec::new();
    for (i, j) in counted_runs(branch, shape.family) {
        let mut nodes = Vec::new();
        let start_event = if i > 0 {
            bounding_event(branch, i - 1)
        } else {
            None
        };
        if let Some(e) = start_event {
            nodes.push(node(&e.point.state, e.omega, Some(event_kind(e.kind))));
        }
        for p in &pts[i..=j] {
            nodes.push(node(&p.state, p.omega, None));
        }
        let end_event = if j + 1 < pts.len() {
            bounding_event(branch, j)
        } else {
            None
        };
        if let Some(e) = end_event {
            nodes.push(node(&e.point.state, e.omega, Some(event_kind(e.kind))));
        }
        if start_event.is_none() {
            nodes[0].kind = Some(ends.kind(i, &nodes[0].m, true));
        }
        if end_event.is_none() {
            let last = nodes.len() - 1;
            nodes[last].kind = Some(ends.kind(j, &nodes[last].m, false));
        }
        parts.push(nodes);
    }
    Ok(parts)
}

/// The runs of a branch's points that count: its stable points, and of a family over a dead
/// point only those that go over one (where the crank angle's branch swings on one side, it
/// is a swing, counted by the HB in Y with its clearance).
pub fn counted_runs(branch: &ResponseBranch, family: Family) -> Vec<(usize, usize)> {
    match family {
        Family::OverDeadPoint => branch.runs_where(|p| {
            p.stable && p.motion == Some(crate::response::CrankMotion::OverDeadPoint)
        }),
        _ => branch.stable_runs(),
    }
}

/// The located bifurcation (fold, period doubling, Neimark-Sacker) right after point `after`.
fn bounding_event(branch: &ResponseBranch, after: usize) -> Option<&ResponseEvent> {
    branch.events.iter().find(|e| {
        e.after == after
            && !e.point.state.is_empty()
            && matches!(
                e.kind,
                EventKind::Fold | EventKind::PeriodDoubling | EventKind::NeimarkSacker
            )
    })
}

/// The critical kind of a bounding event.
fn event_kind(k: EventKind) -> CriticalKind {
    match k {
        EventKind::Fold => CriticalKind::Fold,
        EventKind::PeriodDoubling => CriticalKind::PeriodDoubling,
        _ => CriticalKind::NeimarkSacker,
    }
}

/// What classifies the ends of a branch's stable parts that no event bounds.
struct OpenEnds<'a> {
    problem: &'a DesignProblem,
    branch: &'a ResponseBranch,
    band: (f64, f64),
    margin_si: f64,
}

impl OpenEnds<'_> {
    /// The kind of the end at point i (the part's first if `first`): the band's edge, the
    /// dead-point margin, a doubled branch's junction with its parent (its start, or where it
    /// rejoins), or unlocated (also any end inside the branch).
    fn kind(&self, i: usize, m: &Measures, first: bool) -> CriticalKind {
        let b = self.branch;
        let branch_end = if first {
            i == 0
        } else {
            i + 1 == b.points.len()
        };
        if !branch_end {
            return CriticalKind::Unlocated;
        }
        let w = b.points[i].omega;
        let (lo, hi) = self.band;
        let margin = self.problem.limits.dead_point_margin;
        if (w - lo).abs() < 1e-9 * (1.0 + w) || (w - hi).abs() < 1e-9 * (1.0 + w) {
            CriticalKind::BandEdge
        } else if b.end_reason != EndReason::Failure
            && (m.dead - self.margin_si).abs() < 1e-6 * margin
        {
            CriticalKind::DeadPointEnd
        } else if b.cycle > 1 && (first || b.end_reason == EndReason::Rejoins) {
            CriticalKind::Junction
        } else {
            CriticalKind::Unlocated
        }
    }
}

fn unit(v: Vec<f64>) -> Vec<f64> {
    let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
    v.into_iter().map(|a| a / n).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Critical points of functional f on one stable part: its local maxima, refined.
fn part_candidates(
    problem: &DesignProblem,
    d: &Design,
    model: &NondimIsolator,
    nodes: &[Node],
    f: Functional,
    (branch, shape): (usize, Shape),
) -> Vec<Critical> {
    let Some(v) = nodes
        .iter()
        .map(|n| n.m.get(f))
        .collect::<Option<Vec<f64>>>()
    else {
        return Vec::new();
    };
    let len = nodes.len();
    // One chart workspace for every refinement on this part (all its nodes have one size).
    let h = (nodes[0].z.len() - 2) / 2;
    let mut chart = Local::new(model, h, shape)
        .ok()
        .map(|local| (local, dense_for(h)));
    let chord = |a: usize, b: usize| -> Vec<f64> {
        unit(
            nodes[b]
                .z
                .iter()
                .zip(&nodes[a].z)
                .map(|(p, q)| p - q)
                .collect(),
        )
    };
    let critical = |kind, value, z: Vec<f64>, t| Critical {
        functional: f,
        kind,
        omega: *z.last().unwrap_or(&f64::NAN),
        value,
        branch,
        cycle: shape.cycle,
        turns: shape.family.turns(),
        family: shape.family,
        gradient: None,
        z,
        t,
    };
    let mut out = Vec::new();
    for m in 0..len {
        // Strict on the left for a node inside the part: a plateau (the turning crank's stroke,
        // fixed by the geometry) gives one critical point, its first node, besides the ends.
        let end = nodes[m].kind.is_some();
        let left = m == 0 || v[m] > v[m - 1] || (end && v[m] >= v[m - 1]);
        let right = m + 1 == len || v[m] >= v[m + 1];
        if !(left && right) {
            continue;
        }
        let node = &nodes[m];
        if let Some(kind) = node.kind {
            // A junction's values are its parent's at the period doubling, counted there.
            if len == 1 || kind == CriticalKind::Junction {
                continue;
            }
            // An end point (fold, period doubling, ...): its chord towards the part's inside.
            let neighbour = if m + 1 < len { m + 1 } else { m - 1 };
            let (a, b) = (m.min(neighbour), m.max(neighbour));
            out.push(critical(kind, v[m], node.z.clone(), chord(a, b)));
            let side = (&nodes[m], &nodes[neighbour], chord(m, neighbour));
            let found = chart
                .as_mut()
                .and_then(|(local, dense)| end_side_maximum((problem, d), (local, dense), f, side));
            if let Some((value, z)) = found {
                out.push(critical(CriticalKind::Interior, value, z, chord(a, b)));
            }
            continue;
        }
        let t = chord(m - 1, m + 1);
        let part_chart = (
            &node.z[..],
            &t[..],
            &nodes[m - 1].z[..],
            &nodes[m + 1].z[..],
        );
        let refined = chart.as_mut().and_then(|(local, dense)| {
            refine_interior((problem, d), (local, dense), f, part_chart)
        });
        let (value, z) = match refined {
            Some((val, z)) if val >= v[m] => (val, z),
            _ => (v[m], node.z.clone()),
        };
        out.push(critical(CriticalKind::Interior, value, z, t));
    }
    out
}

/// A maximum of functional `f` between an end of a stable part and its neighbour node, above
/// the end's value: where the functional still rises from the neighbour, turns over and falls
/// into the end (the turning crank's TR just below its fold). Looked for only if the value a
/// thousandth of the way in from the end is above the end's (one chart solve).
fn end_side_maximum(
    (problem, d): (&DesignProblem, &Design),
    (local, dense): (&mut Local, &mut hb::Samples),
    f: Functional,
    (end, neighbour, t): (&Node, &Node, Vec<f64>),
) -> Option<(f64, Vec<f64>)> {
    let at_end = end.m.get(f)?;
    let sb = dot(&t, &neighbour.z) - dot(&t, &end.z);
    let s = 1e-3 * sb;
    let mut z: Vec<f64> = end.z.iter().zip(&t).map(|(c, t)| c + s * t).collect();
    local.chart_solve(&end.z, &t, s, &mut z).then_some(())?;
    if local.measures(problem, d, &z, dense).get(f)? <= at_end {
        return None;
    }
    let chart = (&end.z[..], &t[..], &end.z[..], &neighbour.z[..]);
    let (value, z) = refine_interior((problem, d), (local, dense), f, chart)?;
    let s = dot(&t, &z) - dot(&t, &end.z);
    (value > at_end && s > 0.0 && s < sb).then_some((value, z))
}

/// An interior maximum of functional `f`: Brent's method along the chart through the node c
/// in the direction t, between the neighbours' projections (prev, next), each trial point solved
/// on the chart from the chord's point c + s t. The refined value and its solution.
fn refine_interior(
    (problem, d): (&DesignProblem, &Design),
    (local, dense): (&mut Local, &mut hb::Samples),
    f: Functional,
    (c, t, prev, next): (&[f64], &[f64], &[f64], &[f64]),
) -> Option<(f64, Vec<f64>)> {
    let sa = dot(t, prev) - dot(t, c);
    let sb = dot(t, next) - dot(t, c);
    let mut z = c.to_vec();
    let mut g = |s: f64, z: &mut Vec<f64>| -> Option<f64> {
        let ok = local.chart_solve(c, t, s, z);
        if !ok {
            return None;
        }
        local.measures(problem, d, z, dense).get(f)
    };
    // To 1e-8 of the bracket: the value is then exact to rounding unless the peak is far
    // narrower than the continuation step (a finer tolerance only walks in the noise).
    crate::numeric::brent_max(sa, sb, 1e-8 * (sb - sa).abs(), |s| {
        z = c.iter().zip(t).map(|(c, t)| c + s * t).collect();
        g(s, &mut z).map(|v| (v, z.clone()))
    })
    .map(|(_, v, z)| (v, z))
}

/// Fills the gradients (with respect to the scaled variables) of the candidates.
pub fn gradients(problem: &DesignProblem, eval: &mut Evaluation, opts: &EvalOptions) {
    let margin_si = opts.request_margin_share * problem.limits.dead_point_margin;
    let (w_lo, w_hi) = problem.isolator.band_omega();
    let z0 = eval.z;
    let design0 = eval.design;
    let Ok(model0) = problem.nondim(&design0) else {
        return;
    };
    // Designs and models at z0 +- h e_i.
    let shifted: Vec<Option<[(Design, NondimIsolator); 2]>> = (0..5)
        .map(|i| {
            let at = |sign: f64| {
                let mut z = z0;
                z[i] += sign * FD_STEP;
                let d = problem.design(&z);
                problem.nondim(&d).ok().map(|m| (d, m))
            };
            Some([at(1.0)?, at(-1.0)?])
        })
        .collect();
    let ends = eval
        .coverage
        .iter_mut()
        .flat_map(|g| [g.left.as_mut(), g.right.as_mut()])
        .flatten();
    for c in eval.candidates.iter_mut().chain(ends) {
        c.gradient = candidate_gradient(
            problem,
            &design0,
            &model0,
            &shifted,
            c,
            (w_lo, w_hi),
            margin_si,
        );
    }
}

#[allow(clippy::type_complexity)]
fn candidate_gradient(
    problem: &DesignProblem,
    design0: &Design,
    model0: &NondimIsolator,
    shifted: &[Option<[(Design, NondimIsolator); 2]>],
    c: &Critical,
    band: (f64, f64),
    margin_si: f64,
) -> Option<[f64; 5]> {
    let n = c.z.len() - 1;
    let h = (n - 1) / 2;
    let mut local0 = Local::new(model0, h, Shape::of(c)).ok()?;
    let edge = if (c.omega - band.0).abs() < (c.omega - band.1).abs() {
        band.0
    } else {
        band.1
    };
    let ctx = GradientContext {
        problem,
        c,
        edge,
        margin_si,
        h,
    };
    if !local0.factor(&c.z, &c.t) {
        return None;
    }
    // Factor once; the solves below reuse it. zs: the solution's derivative along the chart.
    let mut zs = vec![0.0; n + 1];
    zs[n] = 1.0;
    local0.lu.solve_in_place(&mut zs);
    let needs_tau = !matches!(
        c.kind,
        CriticalKind::Interior | CriticalKind::Unlocated | CriticalKind::Junction
    );
    let mut dense = dense_for(h);
    let tau_s = if needs_tau {
        let mut local = Local::new(model0, h, Shape::of(c)).ok()?;
        let mut at = |a: f64| ctx.tau_at(design0, &mut local, &shift(&c.z, &zs, a), &mut dense);
        (at(FD_STEP)? - at(-FD_STEP)?) / (2.0 * FD_STEP)
    } else {
        0.0
    };
    let mut grad = [0.0; 5];
    for (g, pair) in grad.iter_mut().zip(shifted) {
        let [plus, minus] = pair.as_ref()?;
        let tau_s = needs_tau.then_some(tau_s);
        *g = ctx.partial(&mut local0, &mut dense, (plus, minus), &zs, tau_s)?;
    }
    grad.iter().all(|g| g.is_finite()).then_some(grad)
}

/// z + a v.
fn shift(z: &[f64], v: &[f64], a: f64) -> Vec<f64> {
    z.iter().zip(v).map(|(p, q)| p + a * q).collect()
}

/// What every partial derivative of one critical point's value needs.
struct GradientContext<'a> {
    problem: &'a DesignProblem,
    c: &'a Critical,
    /// The band edge nearest the point (for end points at the band's ends).
    edge: f64,
    margin_si: f64,
    h: usize,
}

impl GradientContext<'_> {
    /// The end point's test function at solution z for one design.
    fn tau_at(
        &self,
        design: &Design,
        local: &mut Local,
        z: &[f64],
        dense: &mut hb::Samples,
    ) -> Option<f64> {
        let c = self.c;
        let (edge, margin) = (self.edge, self.margin_si);
        tau(
            c.kind,
            self.problem,
            design,
            local,
            z,
            &c.t,
            dense,
            edge,
            margin,
        )
    }

    /// The derivative of the point's value in one scaled variable, from the designs shifted
    /// by -+ FD_STEP in it: the solution's derivative dz by the IFT on the chart (local0 at the
    /// unshifted design), moved along the chart (zs) to keep an end point's test function at
    /// zero (its slope tau_s along the chart given), then the value's central difference.
    fn partial(
        &self,
        local0: &mut Local,
        dense: &mut hb::Samples,
        ((dp, mp), (dm, mm)): (&(Design, NondimIsolator), &(Design, NondimIsolator)),
        zs: &[f64],
        tau_s: Option<f64>,
    ) -> Option<f64> {
        let c = self.c;
        let n = c.z.len() - 1;
        let mut lp = Local::new(mp, self.h, Shape::of(c)).ok()?;
        let mut lm = Local::new(mm, self.h, Shape::of(c)).ok()?;
        let rp = lp.residual(&c.z)?;
        let rm = lm.residual(&c.z)?;
        let mut zp: Vec<f64> = rp
            .iter()
            .zip(&rm)
            .map(|(a, b)| -(a - b) / (2.0 * FD_STEP))
            .collect();
        zp.push(0.0);
        local0.factor(&c.z, &c.t).then_some(())?;
        local0.lu.solve_in_place(&mut zp);
        let dz = match tau_s {
            Some(tau_s) => {
                let tp = self.tau_at(dp, &mut lp, &shift(&c.z, &zp, FD_STEP), dense)?;
                let tm = self.tau_at(dm, &mut lm, &shift(&c.z, &zp, -FD_STEP), dense)?;
                let ds = -((tp - tm) / (2.0 * FD_STEP)) / tau_s;
                if !ds.is_finite() {
                    return None;
                }
                shift(&zp, zs, ds)
            }
            None => zp,
        };
        if c.functional == Functional::Frequency {
            return Some(dz[n]);
        }
        let zplus = shift(&c.z, &dz, FD_STEP);
        let zminus = shift(&c.z, &dz, -FD_STEP);
        let problem = self.problem;
        let gp = lp.measures(problem, dp, &zplus, dense).get(c.functional)?;
        let gm = lm.measures(problem, dm, &zminus, dense).get(c.functional)?;
        Some((gp - gm) / (2.0 * FD_STEP))
    }
}
