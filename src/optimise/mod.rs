//! Design optimisation: the crank inerter of an isolator (minimise the peak force
//! transmissibility over a band, under stroke, dead-point, force and size limits), and any
//! named parameters of a mechanical network ([`system`]: minimise an output's peak under limits
//! on others), both solved by the same SQP over [`space::DesignSpace`].
//!
//! [`design`] states the problem (no solver code), [`evaluate`](mod@evaluate) turns a design into its
//! frequency response, critical points and gradients (harmonic balance), [`sqp`](mod@sqp) is the local
//! optimiser, and [`optimise`] runs it from a space-filling set of starts in parallel.
//!
//! ```
//! use crank_inerter::optimise::{evaluate, EvalOptions};
//! use crank_inerter::study::StudyFile;
//!
//! // The committed design study's problem, one design (the centre of its box) evaluated: peak
//! // transmissibility over the band and the margin of every limit. `crank optimise` runs the
//! // whole search.
//! let spec = StudyFile::read_design("studies/design.toml".as_ref()).unwrap();
//! let problem = spec.problem().unwrap();
//! let e = evaluate(&problem, &[0.5; 5], &EvalOptions::default()).unwrap();
//! assert!(e.peak_tr > 1.0 && e.max_violation.is_finite());
//! ```

pub mod design;
pub mod evaluate;
pub mod isolator;
pub mod phi_families;
pub mod robust;
pub mod space;
pub mod sqp;
pub mod system;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use design::{Bounds, Design, DesignIsolator, DesignProblem, IsolatorSpec, Limit, Limits};
pub use evaluate::{evaluate, gradients, EvalOptions, Evaluation, Motions};
pub use robust::{Evaluator, Scenario, Tolerances};
pub use space::{DesignSpace, LinearRow, Row};
pub use sqp::{sqp, sqp_with, SqpOptions, SqpRun};
pub use system::{DesignVariable, OutputLimit, SystemDesign, SystemEvaluation};

/// Errors of the optimisation layer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum OptimiseError {
    /// An input is out of range.
    #[error("`{field}` = {} is outside the allowed range: {allowed}", crate::numeric::Num(*.value))]
    InvalidInput {
        /// The field.
        field: String,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: String,
    },
    /// A design could not be evaluated (impossible geometry or a solver that could not start).
    #[error("design r = {:.6} m, l = {:.6} m, R = {:.6} m, m0 = {:.6} kg, x_B0 = {:.6} m: {reason}", design.r, design.l, design.flywheel_radius, design.m0, design.x_b0)]
    Design {
        /// The design.
        design: Design,
        /// What went wrong.
        reason: Box<DesignFailure>,
    },
    /// A name in the input (a parameter, an output) is not one the problem offers.
    #[error("`{field}` = {given:?} is not allowed: {allowed}")]
    InvalidName {
        /// The field.
        field: String,
        /// The name given.
        given: String,
        /// What is allowed.
        allowed: String,
    },
    /// A system design could not be evaluated (the network cannot be built with its values,
    /// or harmonic balance could not trace it).
    #[error("the system with {}: {reason}", show_parameters(.parameters))]
    System {
        /// The design variables' values.
        parameters: Vec<(String, f64)>,
        /// What went wrong.
        reason: Box<system::SystemFailure>,
    },
    /// No start could run at all: each one's design failed to evaluate.
    #[error("none of the {starts} starts could be evaluated; the first: {first}")]
    NoStartRan {
        /// Starts tried.
        starts: usize,
        /// The first start's failure.
        first: Box<OptimiseError>,
    },
    /// The linear limits (budgets, rod-to-crank ratio, x_B0 range) cannot all hold within the
    /// bounds.
    #[error("no design within the bounds meets the limit `{limit}` together with the others (short by {shortfall:.3e} in scaled units): relax it or widen the bounds")]
    LinearInfeasible {
        /// The tightest limit.
        limit: Limit,
        /// How far from feasible the best design is.
        shortfall: f64,
    },
    /// The linear program that centres the starts within the linear limits failed (clarabel).
    #[error("the linear program for the starts within the linear limits failed at its {stage}")]
    LinearProgram {
        /// Which stage: settings, setup or solution.
        stage: &'static str,
    },
}

/// "k = 1, c = 0.1" (or "its parameters as given" for none).
fn show_parameters(p: &[(String, f64)]) -> String {
    if p.is_empty() {
        return "its parameters as given".into();
    }
    let parts: Vec<String> = p
        .iter()
        .map(|(k, v)| format!("{k} = {}", crate::numeric::Num(*v)))
        .collect();
    parts.join(", ")
}

/// Why one design could not be evaluated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DesignFailure {
    /// The geometry or the isolator built from it is impossible.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// Harmonic balance could not trace the design's response.
    #[error(transparent)]
    Solver(#[from] crate::hb::HbError),
    /// The design has no stable periodic response anywhere in the band.
    #[error("no stable periodic response anywhere in the band")]
    NoStableResponse,
}

/// Options of the multi-start optimisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimiseOptions {
    /// Number of starts (space-filling Halton points within the linear limits; default 8).
    pub starts: usize,
    /// Designs to start from before the space-filling ones (default none).
    pub initial: Vec<Design>,
    /// Options of each design evaluation.
    pub evaluation: EvalOptions,
    /// Options of each SQP run.
    pub sqp: SqpOptions,
    /// Optimise the worst case over the scenarios of these tolerances (the nominal design
    /// among them) instead of the design as specified (default absent). Each evaluation then
    /// costs one per scenario.
    pub robust: Option<Tolerances>,
}

impl Default for OptimiseOptions {
    fn default() -> Self {
        Self {
            starts: 8,
            initial: Vec::new(),
            evaluation: EvalOptions::default(),
            sqp: SqpOptions::default(),
            robust: None,
        }
    }
}

/// One start's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct StartOutcome<E = Evaluation> {
    /// Scaled start point.
    pub start: Vec<f64>,
    /// The run, or why it could not start.
    pub run: Result<SqpRun<E>, OptimiseError>,
}

/// The result of the multi-start optimisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimum<E = Evaluation> {
    /// Whether some start reached a design meeting every limit. If none did, `best` is the
    /// least violating run (an outcome, not an error: the caller decides).
    pub feasible: bool,
    /// Index of the best start.
    pub best_start: usize,
    /// The best run.
    pub best: SqpRun<E>,
    /// Every start, in order.
    pub outcomes: Vec<StartOutcome<E>>,
}

impl<E> Optimum<E> {
    /// Iterations summed over all starts.
    pub fn iterations(&self) -> usize {
        self.runs().map(|r| r.iterations).sum()
    }

    /// Design evaluations summed over all starts.
    pub fn evaluations(&self) -> usize {
        self.runs().map(|r| r.evaluations).sum()
    }

    fn runs(&self) -> impl Iterator<Item = &SqpRun<E>> {
        self.outcomes.iter().filter_map(|o| o.run.as_ref().ok())
    }
}

/// The first primes, the Halton sequence's bases: at most this many variables.
pub const HALTON_BASES: [usize; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];

/// The k-th point (k >= 1) of the Halton sequence in bases 2, 3, 5, 7, 11.
fn halton(k: usize) -> [f64; 5] {
    let h = halton_n(k, 5);
    std::array::from_fn(|i| h[i])
}

/// The k-th point (k >= 1) of the Halton sequence in the first n (<= 16) prime bases.
pub fn halton_n(k: usize, n: usize) -> Vec<f64> {
    HALTON_BASES[..n.min(HALTON_BASES.len())]
        .iter()
        .map(|&b| {
            let (mut f, mut r, mut i) = (1.0, 0.0, k);
            while i > 0 {
                f /= b as f64;
                r += f * (i % b) as f64;
                i /= b;
            }
            r
        })
        .collect()
}

/// The most interior point of the linear limits within [0, 1]^5 (largest equal slack), by LP.
pub fn interior_point(problem: &DesignProblem) -> Result<[f64; 5], OptimiseError> {
    let lin = problem.scaled_linear_constraints();
    // Variables (z_0..z_4, s): maximise s with a . z + s <= b, s <= z_i <= 1 - s.
    let mut rows = Vec::new();
    let mut rhs = Vec::new();
    for (a, b, _) in &lin {
        let mut row = a.to_vec();
        row.push(1.0);
        rows.push(row);
        rhs.push(*b);
    }
    for i in 0..5 {
        let mut up = vec![0.0; 6];
        up[i] = 1.0;
        up[5] = 1.0;
        rows.push(up);
        rhs.push(1.0);
        let mut down = vec![0.0; 6];
        down[i] = -1.0;
        down[5] = 1.0;
        rows.push(down);
        rhs.push(0.0);
    }
    // Keep s bounded above so the LP is bounded.
    let mut cap = vec![0.0; 6];
    cap[5] = 1.0;
    rows.push(cap);
    rhs.push(1.0);
    let p = CscMatrix::from(&vec![vec![0.0; 6]; 6]);
    let a = CscMatrix::from(&rows);
    let q = [0.0, 0.0, 0.0, 0.0, 0.0, -1.0];
    let cones = [NonnegativeConeT(rows.len())];
    let fail = |stage| OptimiseError::LinearProgram { stage };
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|_| fail("settings"))?;
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &rhs, &cones, settings).map_err(|_| fail("setup"))?;
    solver.solve();
    if !matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return Err(fail("solution"));
    }
    let x = &solver.solution.x;
    let z: [f64; 5] = std::array::from_fn(|i| x[i]);
    let s = x[5];
    if s <= 1e-9 {
        // The tightest rows carry the largest multipliers.
        let zd = &solver.solution.z;
        let (k, _) =
            zd[..lin.len()]
                .iter()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |a, (i, v)| if *v > a.1 { (i, *v) } else { a },
                );
        return Err(OptimiseError::LinearInfeasible {
            limit: lin[k].2,
            shortfall: -s,
        });
    }
    Ok(z)
}

/// Start points spread over the designs that meet the linear limits: the Halton sequence
/// mapped variable by variable into the part of the box the limits allow (r; then l >= ratio r;
/// then R and m0 within their budgets; then x_B0 inside (l - r, l + r) by the dead-point
/// margin). Deterministic; the first start is the most interior design (by LP).
pub fn start_points(problem: &DesignProblem, n: usize) -> Result<Vec<[f64; 5]>, OptimiseError> {
    let centre = interior_point(problem)?;
    let b = problem.bounds.to_array();
    let lim = &problem.limits;
    let lerp = |lo: f64, hi: f64, t: f64| lo + t * (hi - lo);
    let mut out = vec![centre];
    let mut k = 1;
    while out.len() < n && k < 100 * n + 100 {
        let h = halton(k);
        k += 1;
        let r = lerp(b[0][0], b[0][1], h[0]);
        let l_lo = b[1][0].max(lim.rod_crank_ratio_min * r);
        if l_lo > b[1][1] {
            continue;
        }
        let l = lerp(l_lo, b[1][1], h[1]);
        let big_r = lerp(b[2][0], b[2][1].min(lim.flywheel_radius_max), h[2]);
        let m0 = lerp(b[3][0], b[3][1].min(lim.flywheel_mass_max), h[3]);
        let x_lo = b[4][0].max(l - r + lim.dead_point_margin);
        let x_hi = b[4][1].min(l + r - lim.dead_point_margin);
        if !(x_lo < x_hi && big_r >= b[2][0] && m0 >= b[3][0]) {
            continue;
        }
        // Keep x_B0 off the ends of its interval: 10 % .. 90 %.
        let x_b0 = lerp(x_lo, x_hi, 0.1 + 0.8 * h[4]);
        let z = problem.scaled(&Design {
            r,
            l,
            flywheel_radius: big_r,
            m0,
            x_b0,
        });
        if problem.linear_violation(&z).0 <= 0.0 {
            out.push(z);
        }
    }
    Ok(out)
}

/// Multi-start SQP: every start runs in parallel (rayon), each sequentially, so the result is
/// the same for any number of threads. The best feasible run wins (ties: the first start); if
/// no run is feasible, the least violating one is returned with `feasible = false`.
pub fn optimise(
    problem: &DesignProblem,
    opts: &OptimiseOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<Optimum, OptimiseError> {
    opts.evaluation.validate()?;
    opts.sqp.validate()?;
    if let Some(t) = &opts.robust {
        t.validate("optimiser.robust", problem.isolator.f_e)?;
    }
    if opts.starts == 0 {
        return Err(OptimiseError::InvalidInput {
            field: "optimiser.starts".into(),
            value: 0.0,
            allowed: ">= 1".into(),
        });
    }
    let mut starts = Vec::new();
    for (i, d) in opts.initial.iter().enumerate() {
        let z = problem.scaled(d);
        let (v, name) = problem.linear_violation(&z);
        if v > 0.0 || z.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(OptimiseError::InvalidInput {
                field: format!("optimiser.initial[{i}]"),
                value: v,
                allowed: format!("a design within the bounds that meets the linear limits (violates `{name}` or a bound)"),
            });
        }
        starts.push(z.to_vec());
    }
    starts.extend(
        start_points(problem, opts.starts)?
            .iter()
            .map(|z| z.to_vec()),
    );
    let evaluator = match &opts.robust {
        Some(t) => Evaluator::robust(problem, &opts.evaluation, t),
        None => Evaluator::nominal(problem, &opts.evaluation),
    };
    multi_start(&evaluator, starts, &opts.sqp, tick)
}

/// Runs the SQP from every start in parallel (rayon), each sequentially, so the result is the
/// same for any number of threads. The best feasible run wins (ties: the first start); if no
/// run is feasible, the least violating one is returned with `feasible = false`.
pub fn multi_start<P: DesignSpace>(
    problem: &P,
    starts: Vec<Vec<f64>>,
    opts: &SqpOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<Optimum<P::Evaluation>, OptimiseError> {
    let outcomes: Vec<StartOutcome<P::Evaluation>> = starts
        .into_par_iter()
        .map(|z0| StartOutcome {
            run: sqp_with(problem, &z0, opts, tick),
            start: z0,
        })
        .collect();
    let tol = opts.feasibility_tolerance;
    let runs = || {
        outcomes
            .iter()
            .enumerate()
            .filter_map(|(i, o)| o.run.as_ref().ok().map(|r| (i, r)))
    };
    let best = runs()
        .filter(|(_, r)| problem.max_violation(&r.best) <= tol)
        .min_by(|a, b| {
            let (fa, fb) = (problem.objective(&a.1.best), problem.objective(&b.1.best));
            fa.total_cmp(&fb).then(a.0.cmp(&b.0))
        });
    let least = || {
        runs().min_by(|a, b| {
            let (va, vb) = (
                problem.max_violation(&a.1.best),
                problem.max_violation(&b.1.best),
            );
            va.total_cmp(&vb)
        })
    };
    let (feasible, chosen) = match best {
        Some(b) => (true, Some(b)),
        None => (false, least()),
    };
    match chosen {
        Some((i, r)) => Ok(Optimum {
            feasible,
            best_start: i,
            best: r.clone(),
            outcomes: outcomes.clone(),
        }),
        None => Err(match outcomes.first().map(|o| &o.run) {
            Some(Err(first)) => OptimiseError::NoStartRan {
                starts: outcomes.len(),
                first: Box::new(first.clone()),
            },
            // No outcome at all: there were no starts.
            _ => OptimiseError::InvalidInput {
                field: "optimiser.starts".into(),
                value: 0.0,
                allowed: ">= 1".into(),
            },
        }),
    }
}
