//! The design of a mechanical network: any of its named parameters (an element's stiffness,
//! damping, inertance, a crank's r or x_B0) as design variables, the largest value of one of
//! its outputs over the band on stable responses as the objective, and limits on the largest
//! values of other outputs (a stroke, a force) and on every crank inerter's distance to its
//! dead points.
//!
//! An evaluation traces the band by harmonic balance ([`crate::periodic::harmonic_balance`])
//! and takes, per quantity, its critical points on the stable parts of every branch: the
//! smooth maxima (refined by Brent's method at fixed Omega), the band edges and the ends of the
//! stable parts. A smooth maximum and a band edge are regular solutions at a fixed Omega, so
//! their gradients follow from the implicit function theorem: dx/dp = -R_x^-1 dR/dp, with
//! dR/dp by central differences of the residual of the network built at p +- h (no re-tracing),
//! and the envelope theorem in Omega and in time. An end where stability is lost (a fold, a
//! period doubling, a Neimark-Sacker point) moves with the parameters along its branch: it
//! enters the SQP with its value only. Every Omega of the band must have a stable periodic
//! response (`coverage`).
//!
//! ```
//! use crank_inerter::optimise::DesignSpace;
//! use crank_inerter::study::StudyFile;
//!
//! // The crank TID of studies/tid_design.toml at its design as given (Den Hartog's tuning of
//! // the classic TID): its peak primary displacement over the band, and its stroke, which
//! // breaks the limit of 0.5 that `crank study` then designs for.
//! let Ok(StudyFile::SystemDesign(spec)) = StudyFile::read("studies/tid_design.toml".as_ref())
//! else {
//!     panic!("a system design study");
//! };
//! let problem = spec.problem().unwrap();
//! let z = problem.scaled(&[0.0826446, 0.0305191, 0.10308204914618908]);
//! let e = problem.evaluate(&z).unwrap();
//! assert!((e.peak - 0.24948).abs() < 1e-4);
//! assert!(e.limits[0].value > 0.5 && e.max_violation > 0.0);
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::space::{DesignSpace, Row};
use super::OptimiseError;
use crate::branch::FrcRequest;
use crate::hb::{Balance, HbOptions, StabilityMethod, SystemBalance};
use crate::linalg::DenseLu;
use crate::model::network::{Network, SystemSpec};
use crate::model::ForcedSystem;
use crate::response::{EventKind, FrequencyResponse, ResponseBranch, ResponsePoint};

/// Most design variables of a system (the Halton starts' bases).
pub const MAX_VARIABLES: usize = super::HALTON_BASES.len();

/// Step of the central differences in the scaled variables.
const FD_STEP: f64 = 1e-6;

/// One design variable: a named parameter of the system, between bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignVariable {
    /// The parameter's name under the system's `[parameters]`.
    pub parameter: String,
    /// Lower bound.
    pub min: f64,
    /// Upper bound (> min).
    pub max: f64,
}

/// A limit on the largest value of an output over the stable responses in the band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputLimit {
    /// The output's name (one the system declares).
    pub output: String,
    /// Its largest allowed value (> 0), in the units the response reports.
    pub max: f64,
}

/// Why one system design could not be evaluated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SystemFailure {
    /// The network cannot be built with these values (a singular mass, a crank inerter
    /// outside its stroke).
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// Harmonic balance could not trace the response.
    #[error(transparent)]
    Solver(#[from] crate::hb::HbError),
    /// No stable periodic response anywhere in the band.
    #[error("no stable periodic response anywhere in the band")]
    NoStableResponse,
    /// A quantity came out NaN or infinite on a stable response.
    #[error("{quantity:?} is not finite on the stable response at Omega = {omega}")]
    NotFinite {
        /// Which quantity.
        quantity: Quantity,
        /// Where.
        omega: f64,
    },
}

/// What a critical point measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// The objective output.
    Objective,
    /// The output of limit k.
    Limit(usize),
    /// Minus the smallest distance of any declared model limit (a crank's dead points) as a
    /// share of its half-width, so that its maximum counts.
    DeadPoint,
}

/// Where on a stable part a critical point sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointKind {
    /// A smooth maximum (IFT gradient).
    Interior,
    /// An end of the band (IFT gradient at the fixed Omega).
    BandEdge,
    /// An end where the stable part loses stability or stops (value only).
    End,
}

/// A critical point of one quantity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SystemCritical {
    /// What it measures.
    pub quantity: Quantity,
    /// Where on the branch.
    pub kind: PointKind,
    /// Frequency Omega.
    pub omega: f64,
    /// The value.
    pub value: f64,
    /// Gradient in the scaled variables (None for an end, or where it failed).
    pub gradient: Option<Vec<f64>>,
    /// The HB coefficients there.
    #[serde(skip)]
    pub state: Vec<f64>,
}

/// A limit's value at a design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SystemLimitValue {
    /// The limit: an output's name, or "dead_point".
    pub name: String,
    /// Its largest value on the stable responses (for the dead point: the smallest distance
    /// as a share of the half-width).
    pub value: f64,
    /// The bound.
    pub limit: f64,
    /// Normalised violation (<= 0 holds).
    pub violation: f64,
}

/// Everything known about one system design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SystemEvaluation {
    /// The scaled variables.
    pub z: Vec<f64>,
    /// The variables' values, in the order of the problem's variables.
    pub values: Vec<f64>,
    /// The objective: the largest value of the objective output on the stable responses.
    pub peak: f64,
    /// Where (Omega).
    pub peak_omega: f64,
    /// Each limit's value.
    pub limits: Vec<SystemLimitValue>,
    /// The largest normalised violation (<= 0 when feasible).
    pub max_violation: f64,
    /// True if a stable branch stopped at the dead-point margin of the continuation.
    pub reaches_dead_point: bool,
    /// Omega intervals of the band with no stable periodic response (a limit: none may be).
    pub uncovered: Vec<(f64, f64)>,
    /// The critical points.
    pub candidates: Vec<SystemCritical>,
    /// The frequency response.
    pub response: FrequencyResponse,
}

/// A network's design problem.
#[derive(Debug, Clone)]
pub struct SystemDesign {
    /// The system (its parameters the variables' defaults).
    pub system: SystemSpec,
    /// The design variables.
    pub variables: Vec<DesignVariable>,
    /// The output whose largest value is minimised.
    pub objective: String,
    /// Limits on outputs.
    pub limits: Vec<OutputLimit>,
    /// Smallest allowed distance of every model limit (a crank's dead points) as a share of
    /// its half-width (None: only the continuation's margin).
    pub dead_point_margin: Option<f64>,
    /// The band and the continuation's margin.
    pub request: FrcRequest,
    /// Harmonic balance's options (one forcing period a response period).
    pub hb: HbOptions,
}

fn invalid(field: String, value: f64, allowed: impl Into<String>) -> OptimiseError {
    OptimiseError::InvalidInput {
        field,
        value,
        allowed: allowed.into(),
    }
}

fn invalid_name(field: String, given: &str, allowed: impl Into<String>) -> OptimiseError {
    OptimiseError::InvalidName {
        field,
        given: given.to_owned(),
        allowed: allowed.into(),
    }
}

impl SystemDesign {
    /// The problem, checked: variables name parameters with finite bounds min < max, the
    /// outputs exist, and the network builds at the centre of the box.
    pub fn new(
        system: SystemSpec,
        variables: Vec<DesignVariable>,
        objective: String,
        limits: Vec<OutputLimit>,
        dead_point_margin: Option<f64>,
        request: FrcRequest,
        hb: HbOptions,
    ) -> Result<Self, OptimiseError> {
        check_variables(&system, &variables)?;
        for (i, l) in limits.iter().enumerate() {
            if !(l.max.is_finite() && l.max > 0.0) {
                return Err(invalid(format!("limits[{i}].max"), l.max, "> 0 and finite"));
            }
        }
        if let Some(m) = dead_point_margin {
            if !(m > request.limit_margin && m < 1.0) {
                let allowed = format!(
                    "({}, 1): above the continuation's margin, a share of the half-width",
                    request.limit_margin
                );
                return Err(invalid("dead_point_margin".into(), m, allowed));
            }
        }
        hb.validate().map_err(|e| system_error(&[], e.into()))?;
        if hb.cycle != 1 {
            let allowed = "1: a design counts responses of the forcing period";
            return Err(invalid("cycle".into(), hb.cycle as f64, allowed));
        }
        if hb.stability == StabilityMethod::None {
            let allowed = "hill or monodromy: a design counts the stable responses";
            return Err(invalid_name("stability".into(), "none", allowed));
        }
        let problem = Self {
            system,
            variables,
            objective,
            limits,
            dead_point_margin,
            request,
            hb,
        };
        let centre = vec![0.5; problem.variables.len()];
        let net = problem.network(&centre)?;
        problem.output_indices(&net)?;
        problem.check_bounds(&net)?;
        match (problem.dead_point_margin, net.limits().is_empty()) {
            (None, false) => {
                let allowed = format!(
                    "a share of the half-stroke in ({}, 1): required where the system has crank inerters",
                    problem.request.limit_margin
                );
                Err(invalid_name(
                    "dead_point_margin".into(),
                    "(missing)",
                    allowed,
                ))
            }
            (Some(m), true) => {
                let allowed = "none: the system has no crank inerter (no dead points)";
                Err(invalid("dead_point_margin".into(), m, allowed))
            }
            _ => Ok(problem),
        }
    }

    /// Each variable at each of its bounds (the others at the centre) must give a network,
    /// and a different one from its other bound (a parameter no element uses is no variable).
    fn check_bounds(&self, centre_net: &Network) -> Result<(), OptimiseError> {
        for (i, v) in self.variables.iter().enumerate() {
            let mut ends = Vec::new();
            for (t, key) in [(0.0, "min"), (1.0, "max")] {
                let mut z = vec![0.5; self.variables.len()];
                z[i] = t;
                let net = self.network(&z).map_err(|e| {
                    let value = if t == 0.0 { v.min } else { v.max };
                    let allowed = format!("a bound at which the network can be built: {e}");
                    invalid(format!("variables[{i}].{key}"), value, allowed)
                })?;
                ends.push(net);
            }
            if ends[0] == ends[1] && ends[0] == *centre_net {
                let allowed = "a parameter that an element, a force or a mass of the system uses";
                return Err(invalid_name(
                    format!("variables[{i}].parameter"),
                    &v.parameter,
                    allowed,
                ));
            }
        }
        Ok(())
    }

    /// The variables' values at scaled z.
    pub fn values(&self, z: &[f64]) -> Vec<f64> {
        self.variables
            .iter()
            .zip(z)
            .map(|(v, t)| v.min + t * (v.max - v.min))
            .collect()
    }

    /// The scaled variables of values.
    pub fn scaled(&self, values: &[f64]) -> Vec<f64> {
        self.variables
            .iter()
            .zip(values)
            .map(|(v, x)| (x - v.min) / (v.max - v.min))
            .collect()
    }

    /// The network at scaled z.
    pub fn network(&self, z: &[f64]) -> Result<Network, OptimiseError> {
        let values = self.values(z);
        let mut spec = self.system.clone();
        for (v, x) in self.variables.iter().zip(&values) {
            spec.parameters.insert(v.parameter.clone(), *x);
        }
        spec.build()
            .map_err(|e| system_error(&self.named(&values), e.into()))
    }

    fn named(&self, values: &[f64]) -> Vec<(String, f64)> {
        let names = self.variables.iter().map(|v| v.parameter.clone());
        names.zip(values.iter().copied()).collect()
    }

    /// Where the objective's and each limit's output sit among the network's outputs.
    fn output_indices(&self, net: &Network) -> Result<Vec<usize>, OptimiseError> {
        let names: Vec<String> = net.outputs().into_iter().map(|o| o.name).collect();
        let keys = std::iter::once(("objective".to_owned(), &self.objective)).chain(
            self.limits
                .iter()
                .enumerate()
                .map(|(i, l)| (format!("limits[{i}].output"), &l.output)),
        );
        keys.map(|(key, name)| {
            names.iter().position(|n| n == name).ok_or_else(|| {
                invalid_name(key, name, format!("one of the system's outputs {names:?}"))
            })
        })
        .collect()
    }

    /// The quantities tracked: the objective, each limit, and the dead point if limited.
    fn quantities(&self) -> Vec<Quantity> {
        let mut q = vec![Quantity::Objective];
        q.extend((0..self.limits.len()).map(Quantity::Limit));
        if self.dead_point_margin.is_some() {
            q.push(Quantity::DeadPoint);
        }
        q
    }

    /// A quantity's value at a point of a response of this problem's network (NaN if the
    /// network does not declare the output).
    fn value_of(&self, q: Quantity, p: &ResponsePoint, net: &Network) -> f64 {
        let output = |name: &str| {
            let at = net.outputs().iter().position(|o| o.name == name);
            at.map_or(f64::NAN, |i| p.output(i))
        };
        match q {
            Quantity::Objective => output(&self.objective),
            Quantity::Limit(k) => output(&self.limits[k].output),
            Quantity::DeadPoint => {
                let limits = net.limits();
                p.limits
                    .iter()
                    .zip(&limits)
                    .map(|((u, l), spec)| -u.min(*l) / (0.5 * (spec.upper - spec.lower)))
                    .fold(f64::NEG_INFINITY, f64::max)
            }
        }
    }
}

fn check_variables(system: &SystemSpec, variables: &[DesignVariable]) -> Result<(), OptimiseError> {
    if !(1..=MAX_VARIABLES).contains(&variables.len()) {
        let allowed = format!("1 to {MAX_VARIABLES} design variables");
        return Err(invalid("variables".into(), variables.len() as f64, allowed));
    }
    for (i, v) in variables.iter().enumerate() {
        let key = format!("variables[{i}].parameter");
        if !system.parameters.contains_key(&v.parameter) {
            let names: Vec<&String> = system.parameters.keys().collect();
            let allowed = format!("one of the system's parameters {names:?}");
            return Err(invalid_name(key, &v.parameter, allowed));
        }
        if variables[..i].iter().any(|w| w.parameter == v.parameter) {
            return Err(invalid_name(key, &v.parameter, "each parameter once"));
        }
        if !v.min.is_finite() {
            let allowed = "a finite number";
            return Err(invalid(format!("variables[{i}].min"), v.min, allowed));
        }
        if !(v.max.is_finite() && v.min < v.max) {
            let allowed = format!("finite and above variables[{i}].min = {}", v.min);
            return Err(invalid(format!("variables[{i}].max"), v.max, allowed));
        }
    }
    Ok(())
}

fn system_error(parameters: &[(String, f64)], reason: SystemFailure) -> OptimiseError {
    OptimiseError::System {
        parameters: parameters.to_vec(),
        reason: Box::new(reason),
    }
}

/// The index ranges [first, last] of a branch's stable parts.
fn stable_parts(b: &ResponseBranch) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, p) in b.points.iter().enumerate() {
        match (p.stable, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i - 1));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, b.points.len() - 1));
    }
    out
}

/// Newton's method for R(x, Omega) = 0 at fixed Omega from x (in place); false if it does not
/// converge to a residual of 1e-11 within 30 steps.
fn solve_at<B: Balance>(balance: &mut B, omega: f64, x: &mut [f64], lu: &mut DenseLu) -> bool {
    let n = balance.dim();
    let (mut r, mut jw) = (vec![0.0; n], vec![0.0; n]);
    let mut jx = faer::Mat::zeros(n, n);
    for _ in 0..30 {
        if balance
            .jacobian(x, omega, &mut r, &mut jx, &mut jw)
            .is_err()
        {
            return false;
        }
        let res = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        let scale = 1.0 + x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if res < 1e-11 * scale {
            return true;
        }
        let k = lu.matrix_mut();
        for i in 0..n {
            for j in 0..n {
                k[(i, j)] = jx[(i, j)];
            }
        }
        if !lu.factor() {
            return false;
        }
        lu.solve_in_place(&mut r);
        for (xi, d) in x.iter_mut().zip(&r) {
            *xi -= d;
        }
        if !r.iter().all(|v| v.is_finite()) {
            return false;
        }
    }
    false
}

/// The tracing of one design: its network, response and candidates.
struct Traced {
    net: Network,
    response: FrequencyResponse,
}

impl SystemDesign {
    /// Traces the band at z.
    fn trace(&self, z: &[f64]) -> Result<Traced, OptimiseError> {
        let net = self.network(z)?;
        let named = self.named(&self.values(z));
        let response = crate::periodic::harmonic_balance(&net, &self.request, &self.hb)
            .map_err(|e| system_error(&named, e.into()))?;
        Ok(Traced { net, response })
    }

    /// Every quantity's critical points on the stable parts of the response.
    fn candidates(&self, t: &Traced) -> Vec<SystemCritical> {
        let mut out = Vec::new();
        let (lo, hi) = (self.request.omega_min, self.request.omega_max);
        for b in &t.response.branches {
            for (first, last) in stable_parts(b) {
                for q in self.quantities() {
                    let pts = &b.points[first..=last];
                    let vals: Vec<f64> = pts.iter().map(|p| self.value_of(q, p, &t.net)).collect();
                    for i in 1..pts.len().saturating_sub(1) {
                        if vals[i] >= vals[i - 1] && vals[i] > vals[i + 1] {
                            let at = &pts[i - 1..=i + 1];
                            out.push(self.refine(q, &t.net, at, vals[i]));
                        }
                    }
                    let ends = if pts.len() == 1 {
                        vec![0]
                    } else {
                        vec![0, pts.len() - 1]
                    };
                    for j in ends {
                        let p = &pts[j];
                        let edge = (p.omega - lo).abs() < 1e-12 || (p.omega - hi).abs() < 1e-12;
                        out.push(SystemCritical {
                            quantity: q,
                            kind: if edge {
                                PointKind::BandEdge
                            } else {
                                PointKind::End
                            },
                            omega: p.omega,
                            value: vals[j],
                            gradient: None,
                            state: p.state.clone(),
                        });
                    }
                }
            }
        }
        out
    }

    /// A smooth maximum of q between the outer two of three points, refined by Brent's
    /// method at fixed Omega (Newton from the middle point's coefficients); the middle point
    /// itself if the refinement fails.
    fn refine(
        &self,
        q: Quantity,
        net: &Network,
        at: &[ResponsePoint],
        grid_value: f64,
    ) -> SystemCritical {
        let mid = &at[1];
        let fallback = SystemCritical {
            quantity: q,
            kind: PointKind::Interior,
            omega: mid.omega,
            value: grid_value,
            gradient: None,
            state: mid.state.clone(),
        };
        let Some(h) = mid.harmonics else {
            return fallback;
        };
        let Ok(mut balance) = SystemBalance::new(net, h, 0) else {
            return fallback;
        };
        // The refined solution must lie on this stretch of the branch, not on a coexisting
        // one: no farther from the middle point than half again the farther neighbour.
        let reach = at
            .iter()
            .filter(|p| p.state.len() == mid.state.len())
            .map(|p| distance(&p.state, &mid.state))
            .fold(0.0, f64::max);
        let mut lu = DenseLu::new(balance.dim());
        let mut x = mid.state.clone();
        let f = |omega: f64| {
            if !solve_at(&mut balance, omega, &mut x, &mut lu) {
                return None;
            }
            if distance(&x, &mid.state) > 1.5 * reach {
                return None;
            }
            let p = balance.outputs(&x, omega, StabilityMethod::None);
            Some((self.value_of(q, &p, net), x.clone()))
        };
        let found = crate::numeric::brent_max(at[0].omega, at[2].omega, 1e-10, f);
        match found {
            Some((omega, value, state)) if value >= grid_value => SystemCritical {
                omega,
                value,
                state,
                ..fallback
            },
            _ => fallback,
        }
    }
}

/// The Euclidean distance between two coefficient vectors.
fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The Omega intervals of [lo, hi] that no stable part covers.
fn uncovered(response: &FrequencyResponse, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let mut parts: Vec<(f64, f64)> = response
        .branches
        .iter()
        .flat_map(|b| {
            stable_parts(b).into_iter().map(move |(i, j)| {
                let (a, c) = (b.points[i].omega, b.points[j].omega);
                (a.min(c), a.max(c))
            })
        })
        .collect();
    parts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::new();
    let mut reach = lo;
    for (a, b) in parts {
        if a > reach + 1e-9 {
            out.push((reach, a.min(hi)));
        }
        reach = reach.max(b);
    }
    if reach < hi - 1e-9 {
        out.push((reach, hi));
    }
    out
}

/// True if a branch stopped at the continuation's dead-point margin while stable.
fn stopped_stable_at_limit(response: &FrequencyResponse) -> bool {
    response.branches.iter().any(|b| {
        let stopped = b.end_reason == crate::response::EndReason::DeadPoint
            && b.points.last().is_some_and(|p| p.stable);
        let event = (b.events.iter()).any(|e| e.kind == EventKind::DeadPoint && e.point.stable);
        stopped || event
    })
}

/// The largest of the candidates of q: (value, Omega); None if there is none.
fn worst(candidates: &[SystemCritical], q: Quantity) -> Option<(f64, f64)> {
    candidates
        .iter()
        .filter(|c| c.quantity == q)
        .map(|c| (c.value, c.omega))
        .max_by(|a, b| a.0.total_cmp(&b.0))
}

impl SystemDesign {
    /// The evaluation at scaled z: the response, its critical points (no gradients yet), the
    /// peak and every limit's value.
    pub fn evaluate_at(&self, z: &[f64]) -> Result<SystemEvaluation, OptimiseError> {
        let t = self.trace(z)?;
        let values = self.values(z);
        let candidates = self.candidates(&t);
        let named = || self.named(&values);
        if let Some(c) = candidates.iter().find(|c| !c.value.is_finite()) {
            let (quantity, omega) = (c.quantity, c.omega);
            let failure = SystemFailure::NotFinite { quantity, omega };
            return Err(system_error(&named(), failure));
        }
        let Some((peak, peak_omega)) = worst(&candidates, Quantity::Objective) else {
            return Err(system_error(&named(), SystemFailure::NoStableResponse));
        };
        let mut limits = Vec::new();
        for (k, l) in self.limits.iter().enumerate() {
            let (v, _) = worst(&candidates, Quantity::Limit(k)).unwrap_or((0.0, 0.0));
            limits.push(SystemLimitValue {
                name: l.output.clone(),
                value: v,
                limit: l.max,
                violation: v / l.max - 1.0,
            });
        }
        if let Some(m) = self.dead_point_margin {
            let (v, _) = worst(&candidates, Quantity::DeadPoint).unwrap_or((-1.0, 0.0));
            limits.push(SystemLimitValue {
                name: "dead_point".into(),
                value: -v,
                limit: m,
                violation: 1.0 + v / m,
            });
        }
        let (lo, hi) = (self.request.omega_min, self.request.omega_max);
        let gaps = uncovered(&t.response, lo, hi);
        // A gap counts once it is there (a covered band adds nothing to the other limits).
        let coverage = self.coverage(&gaps);
        let floor = match limits.is_empty() || coverage > 0.0 {
            true => coverage,
            false => f64::NEG_INFINITY,
        };
        let max_violation = limits.iter().map(|l| l.violation).fold(floor, f64::max);
        Ok(SystemEvaluation {
            z: z.to_vec(),
            values,
            peak,
            peak_omega,
            limits,
            max_violation,
            reaches_dead_point: stopped_stable_at_limit(&t.response),
            uncovered: gaps,
            candidates,
            response: t.response,
        })
    }

    /// The share of the band with no stable periodic response: a limit (<= 0 holds, so any
    /// gap violates it).
    pub fn coverage(&self, uncovered: &[(f64, f64)]) -> f64 {
        let width: f64 = uncovered.iter().map(|(a, b)| b - a).sum();
        width / (self.request.omega_max - self.request.omega_min)
    }

    /// The gradients of the regular critical points (smooth maxima and band edges) by the
    /// implicit function theorem at their fixed Omega.
    pub fn take_gradients(&self, e: &mut SystemEvaluation) {
        let Ok(net) = self.network(&e.z) else { return };
        let harmonics = e.response.branches.iter().find_map(|b| b.harmonics);
        let mut candidates = std::mem::take(&mut e.candidates);
        for c in &mut candidates {
            if c.kind == PointKind::End {
                continue;
            }
            let h = harmonics_of(&c.state, net.dofs()).or(harmonics);
            c.gradient = h.and_then(|h| self.gradient(c, &e.z, &net, h));
        }
        e.candidates = candidates;
    }

    /// The IFT gradient of one regular critical point at H harmonics.
    fn gradient(&self, c: &SystemCritical, z: &[f64], net: &Network, h: usize) -> Option<Vec<f64>> {
        let mut balance = SystemBalance::new(net, h, 0).ok()?;
        let n = balance.dim();
        let (mut r, mut jw) = (vec![0.0; n], vec![0.0; n]);
        let mut jx = faer::Mat::zeros(n, n);
        balance
            .jacobian(&c.state, c.omega, &mut r, &mut jx, &mut jw)
            .ok()?;
        let mut lu = DenseLu::new(n);
        let k = lu.matrix_mut();
        for i in 0..n {
            for j in 0..n {
                k[(i, j)] = jx[(i, j)];
            }
        }
        if !lu.factor() {
            return None;
        }
        (0..z.len())
            .map(|j| self.partial(c, z, j, h, &mut lu))
            .collect()
    }

    /// d(value)/dz_j: dx/dz_j = -R_x^-1 dR/dz_j by central differences of the residual, then
    /// the value at (x +- s dx, z +- s e_j) differenced (one-sided at a bound).
    fn partial(
        &self,
        c: &SystemCritical,
        z: &[f64],
        j: usize,
        h: usize,
        lu: &mut DenseLu,
    ) -> Option<f64> {
        let (up, down) = ((z[j] + FD_STEP).min(1.0), (z[j] - FD_STEP).max(0.0));
        let at = |t: f64| {
            let mut zz = z.to_vec();
            zz[j] = t;
            self.network(&zz).ok()
        };
        let (net_up, net_down) = (at(up)?, at(down)?);
        let mut b_up = SystemBalance::new(&net_up, h, 0).ok()?;
        let mut b_down = SystemBalance::new(&net_down, h, 0).ok()?;
        let n = b_up.dim();
        let (mut r_up, mut r_down) = (vec![0.0; n], vec![0.0; n]);
        b_up.residual(&c.state, c.omega, &mut r_up).ok()?;
        b_down.residual(&c.state, c.omega, &mut r_down).ok()?;
        let step = up - down;
        // dx per unit of z_j, times the step: x moves by dx (up - z_j) and dx (down - z_j).
        let mut dx: Vec<f64> = r_up
            .iter()
            .zip(&r_down)
            .map(|(a, b)| -(a - b) / step)
            .collect();
        lu.solve_in_place(&mut dx);
        let moved = |t: f64| -> Vec<f64> {
            let d = t - z[j];
            c.state.iter().zip(&dx).map(|(x, v)| x + d * v).collect()
        };
        let p_up = b_up.outputs(&moved(up), c.omega, StabilityMethod::None);
        let p_down = b_down.outputs(&moved(down), c.omega, StabilityMethod::None);
        let (v_up, v_down) = (
            self.value_of(c.quantity, &p_up, &net_up),
            self.value_of(c.quantity, &p_down, &net_down),
        );
        Some((v_up - v_down) / step).filter(|g| g.is_finite())
    }
}

/// H of a block of HB coefficients of `dofs` degrees of freedom.
fn harmonics_of(state: &[f64], dofs: usize) -> Option<usize> {
    let per = state.len().checked_div(dofs)?;
    let whole = per * dofs == state.len();
    (whole && per % 2 == 1 && per >= 3).then_some((per - 1) / 2)
}

impl DesignSpace for SystemDesign {
    type Evaluation = SystemEvaluation;

    fn dim(&self) -> usize {
        self.variables.len()
    }
    fn groups(&self) -> Vec<String> {
        let mut g: Vec<String> = self.limits.iter().map(|l| l.output.clone()).collect();
        if self.dead_point_margin.is_some() {
            g.push("dead_point".into());
        }
        g.push("coverage".into());
        g
    }
    fn evaluate(&self, z: &[f64]) -> Result<SystemEvaluation, OptimiseError> {
        self.evaluate_at(z)
    }
    fn gradients(&self, e: &mut SystemEvaluation) {
        self.take_gradients(e)
    }
    fn point<'e>(&self, e: &'e SystemEvaluation) -> &'e [f64] {
        &e.z
    }
    fn objective(&self, e: &SystemEvaluation) -> f64 {
        e.peak
    }
    fn max_violation(&self, e: &SystemEvaluation) -> f64 {
        e.max_violation
    }
    fn rows(&self, e: &SystemEvaluation, backoff: f64) -> Vec<Row> {
        let nl = self.limits.len();
        let n = self.dim();
        let mut rows: Vec<Row> = e
            .candidates
            .iter()
            .map(|c| {
                let (group, index, scale, shift) = match c.quantity {
                    Quantity::Objective => (None, 0, 1.0, 0.0),
                    Quantity::Limit(k) => {
                        let s = 1.0 / ((1.0 - backoff) * self.limits[k].max);
                        (Some(k), 1 + k, s, -1.0)
                    }
                    // -dist <= -margin (1 + backoff)
                    Quantity::DeadPoint => {
                        let m = self.dead_point_margin.unwrap_or(1.0);
                        (Some(nl), 1 + nl, 1.0 / (m * (1.0 + backoff)), 1.0)
                    }
                };
                let gradient = match &c.gradient {
                    Some(g) => g.iter().map(|v| v * scale).collect(),
                    None => vec![0.0; n],
                };
                Row {
                    group,
                    value: c.value * scale + shift,
                    gradient,
                    key: (index, c.kind as usize, c.omega),
                }
            })
            .collect();
        // The share of the band with no stable response, value only: it bars a step into a gap
        // (the merit rises by rho times it); the ends that bound a gap move along branches.
        // Only a gap enters: a row 0 <= sigma that always holds would be degenerate, its
        // multiplier anywhere in [0, rho], and the penalty rule would read it as too small.
        let coverage = self.coverage(&e.uncovered);
        if coverage > 0.0 {
            let group = nl + usize::from(self.dead_point_margin.is_some());
            rows.push(Row {
                group: Some(group),
                value: coverage,
                gradient: vec![0.0; n],
                key: (2 + nl, PointKind::End as usize, self.request.omega_min),
            });
        }
        rows
    }
    fn barrier(&self, e: &SystemEvaluation) -> bool {
        e.reaches_dead_point
    }
    fn active(&self, e: &SystemEvaluation, tol: f64) -> Vec<String> {
        let mut out: Vec<String> = e
            .limits
            .iter()
            .filter(|l| l.violation > -tol)
            .map(|l| l.name.clone())
            .collect();
        if self.coverage(&e.uncovered) > 0.0 {
            out.push("coverage".into());
        }
        for (v, z) in self.variables.iter().zip(&e.z) {
            if *z < tol {
                out.push(format!("{}_lower_bound", v.parameter));
            } else if *z > 1.0 - tol {
                out.push(format!("{}_upper_bound", v.parameter));
            }
        }
        out
    }
}

/// Start points for a system design: the centre of the box, then the Halton sequence.
pub fn system_starts(problem: &SystemDesign, n: usize) -> Vec<Vec<f64>> {
    let d = problem.dim();
    let mut out = vec![vec![0.5; d]];
    out.extend((1..n).map(|k| super::halton_n(k, d)));
    out
}
