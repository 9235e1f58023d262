//! Harmonic balance: periodic responses of a [`ForcedSystem`] as Fourier coefficients,
//! continued in Omega by the generic [`crate::continuation`] code, with stability by Hill's
//! method ([`hill`], the default) or by the monodromy along the orbit, and the harmonics chosen
//! per segment of a branch.
//!
//! ```
//! use crank_inerter::hb::{HbOptions, Harmonics};
//! use crank_inerter::model::Duffing;
//! use crank_inerter::periodic::{harmonic_balance, FrcRequest};
//! use crank_inerter::response::EventKind;
//!
//! let duffing = Duffing { xi: 0.025, alpha: 0.1, forcing: 0.18 };
//! let req = FrcRequest { omega_min: 0.5, omega_max: 1.6, ..FrcRequest::default() };
//! let opts = HbOptions { harmonics: Harmonics::Fixed(1), ..HbOptions::default() };
//! let resp = harmonic_balance(&duffing, &req, &opts).unwrap();
//! let folds: Vec<f64> = resp.branches.iter()
//!     .flat_map(|b| &b.events)
//!     .filter(|e| e.kind == EventKind::Fold)
//!     .map(|e| e.omega)
//!     .collect();
//! assert_eq!(folds.len(), 2); // 1.2675370 and 1.1155859 (the one-harmonic closed form)
//! ```

pub mod aft;
pub mod augmented;
pub mod fold;
pub mod free;
pub mod hill;
pub mod outputs;
pub mod phi;
pub mod switch;

use faer::Mat;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::branch::{self, BranchRequest, BranchSolver, Names, RequestError, Start};
pub use crate::branch::{FrcRequest, StartPoint};
use crate::continuation::{self, ContinuationError, ContinuationOptions, MonitorSpec, Problem};
use crate::model::{ForcedSystem, LimitSpec};
use crate::response::{ResponseBranch, ResponsePoint};
use aft::HarmonicBalance;
pub use outputs::{
    argmax, output_grid_len, peak_abs, refine_max, series, tail_share_blocks, ModelView, Samples,
};

/// Errors of the harmonic-balance layer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HbError {
    /// An option is out of range.
    #[error("harmonic-balance option `{field}` = {} is outside the allowed range {allowed}", crate::numeric::Num(*.value))]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// The trial response crossed a model limit (a dead point: outside the model's domain).
    #[error("at Omega = {} the trial response reaches {}, beyond a dead point", crate::numeric::Num(*.omega), crate::numeric::Num(*.y))]
    BeyondDeadPoint {
        /// Frequency.
        omega: f64,
        /// The offending value of the limited signal.
        y: f64,
    },
    /// A non-finite number appeared.
    #[error("a non-finite value in the harmonic balance at Omega = {}", crate::numeric::Num(*.omega))]
    NotFinite {
        /// Frequency.
        omega: f64,
    },
    /// Continuation could not start.
    #[error(transparent)]
    Continuation(Box<ContinuationError<HbError>>),
    /// The request is invalid.
    #[error(transparent)]
    Request(#[from] RequestError),
    /// A model built for the computation is invalid.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// Branch switching at a period doubling failed.
    #[error("branch switching at the period doubling at Omega = {}: {reason}", crate::numeric::Num(*.omega))]
    Switch {
        /// The period doubling's frequency.
        omega: f64,
        /// What failed.
        reason: crate::branch::SwitchFailure,
    },
}

impl From<ContinuationError<HbError>> for HbError {
    fn from(e: ContinuationError<HbError>) -> Self {
        HbError::Continuation(Box::new(e))
    }
}

/// How many harmonics to use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Harmonics {
    /// Exactly this many.
    Fixed(usize),
    /// Per segment of a branch: H doubles (up to `max`) where the upper half of the harmonics
    /// comes to carry more than `tol` of the response's (root-sum-square) amplitude, and halves
    /// (down to `start`) where half the harmonics would carry less than tol / 16.
    Auto {
        /// Tolerance on the share of the top half of the harmonics.
        tol: f64,
        /// First and smallest H.
        start: usize,
        /// Largest H allowed.
        max: usize,
    },
}

/// How the stability of an HB solution is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StabilityMethod {
    /// Hill's method: the Floquet exponents of the HB approximation itself (the default: its
    /// verdict is the approximation's at any H).
    #[default]
    Hill,
    /// The monodromy of the variational equation integrated along the HB orbit (RK4). Its test
    /// functions det(M + I), det(M) - 1 are smooth through the meeting of two real
    /// multipliers, which the design optimiser's gradients rely on.
    Monodromy,
    /// None: no point is reported stable and no period doubling is detected.
    None,
}

/// The default tolerance of the automatic harmonics: the share of the response's amplitude the
/// upper half of the harmonics may carry ([`Harmonics::Auto`]). The harmonics decay about
/// geometrically, so those beyond H carry about the square of the top half's share, and a peak
/// of the acceleration (the transmitted force) weighs harmonic k by k^2: its error is about
/// (H share)^2, 1e-9 at H = 32. Fig. 15's events then agree with H = 64 to 1e-10 and their TR to
/// 1e-8 (`tests/hb.rs`); HB in the crank angle agrees with shooting to 1e-7 in TR
/// (`tests/crank_angle_hb.rs`). A turning crank's harmonics decay more slowly: at the first
/// points of the design optimum's turning family its TR moved by about 3e-7 between this and
/// 1e-7 (not measured along the whole family).
pub const DEFAULT_TAIL_TOL: f64 = 1e-6;

/// Options of the harmonic-balance frequency response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HbOptions {
    /// Harmonics (default: automatic per segment, tol [`DEFAULT_TAIL_TOL`], from 8 up to 256).
    pub harmonics: Harmonics,
    /// RK4 steps per period for the monodromy (default 0: max(2 N_s, 1024), N_s the AFT samples).
    pub stability_steps: usize,
    /// How stability is computed (default Hill's method).
    pub stability: StabilityMethod,
    /// Continuation options (bounds are set from the Omega range).
    pub continuation: ContinuationOptions,
    /// Forcing periods per response period P, 1 to 8 (default 1): the series is in
    /// psi = Omega tau / P and the forcing its harmonic P, so every H is at least P.
    #[serde(default = "one")]
    pub cycle: usize,
}

fn one() -> usize {
    1
}

impl Default for HbOptions {
    fn default() -> Self {
        Self {
            harmonics: Harmonics::Auto {
                tol: DEFAULT_TAIL_TOL,
                start: 8,
                max: 256,
            },
            stability_steps: 0,
            stability: StabilityMethod::Hill,
            continuation: ContinuationOptions::default(),
            cycle: 1,
        }
    }
}

impl HbOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<(), HbError> {
        self.continuation.validate()?;
        let smallest = match self.harmonics {
            Harmonics::Fixed(h) => h,
            Harmonics::Auto { start, .. } => start,
        };
        if !(1..=8).contains(&self.cycle) || self.cycle > smallest {
            return Err(HbError::InvalidOption {
                field: "cycle",
                value: self.cycle as f64,
                allowed: "[1, 8] and at most the (starting) harmonics H",
            });
        }
        match self.harmonics {
            Harmonics::Fixed(h) if !(1..=1024).contains(&h) => Err(HbError::InvalidOption {
                field: "harmonics",
                value: h as f64,
                allowed: "[1, 1024]",
            }),
            Harmonics::Auto { tol, .. } if !(tol > 0.0 && tol < 1.0) => {
                Err(HbError::InvalidOption {
                    field: "harmonics.tol",
                    value: tol,
                    allowed: "(0, 1)",
                })
            }
            Harmonics::Auto { start, max, .. } if !(1 <= start && start <= max && max <= 1024) => {
                Err(HbError::InvalidOption {
                    field: "harmonics.max",
                    value: max as f64,
                    allowed: "[start, 1024] with start >= 1",
                })
            }
            _ => Ok(()),
        }
    }
}

/// What the harmonic-balance continuation problem needs of a discretised periodic problem: its
/// residual on the Fourier coefficients, the exact Jacobian, and the outputs at a solution.
pub trait Balance {
    /// Number of unknowns.
    fn dim(&self) -> usize;
    /// Degrees of freedom (blocks of 2H + 1 unknowns).
    fn dofs(&self) -> usize {
        1
    }
    /// Harmonics H.
    fn harmonics(&self) -> usize;
    /// The residual at coefficients x and frequency omega.
    fn residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) -> Result<(), HbError>;
    /// Residual, Jacobian dr/dx and dr/dOmega.
    fn jacobian(
        &mut self,
        x: &[f64],
        omega: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jw: &mut [f64],
    ) -> Result<(), HbError>;
    /// Every output at a solution.
    fn outputs(&mut self, x: &[f64], omega: f64, stability: StabilityMethod) -> ResponsePoint;
    /// Each limit's distances (upper - highest, lowest - lower) at a solution, as
    /// [`Balance::outputs`] gives them in [`ResponsePoint::limits`]; a balance that can compute
    /// them alone (for the margin monitor's location) overrides this.
    fn limit_distances(&mut self, x: &[f64], omega: f64) -> Vec<(f64, f64)> {
        self.outputs(x, omega, StabilityMethod::None).limits
    }
    /// The model's limits (for the margin monitor).
    fn limits(&self) -> Vec<LimitSpec> {
        Vec::new()
    }
}

/// The HB of a [`ForcedSystem`] with its output and monodromy grids ([`Samples`]).
pub struct SystemBalance<'m, S: ForcedSystem + ?Sized> {
    hb: HarmonicBalance<'m, S>,
    view: ModelView,
    samples: Samples,
}

impl<'m, S: ForcedSystem + ?Sized> SystemBalance<'m, S> {
    /// H harmonics; `steps` RK4 steps per period for a monodromy (0: max(2 N_s, 1024)).
    pub fn new(model: &'m S, harmonics: usize, steps: usize) -> Result<Self, HbError> {
        Self::with_cycle(model, harmonics, steps, 1)
    }

    /// As [`SystemBalance::new`] for responses of `cycle` forcing periods (1 to H).
    pub fn with_cycle(
        model: &'m S,
        harmonics: usize,
        steps: usize,
        cycle: usize,
    ) -> Result<Self, HbError> {
        let hb = HarmonicBalance::new(model, harmonics)?.with_cycle(cycle)?;
        let steps = if steps == 0 {
            (2 * hb.samples()).max(1024)
        } else {
            steps
        };
        Ok(Self {
            view: ModelView::of(model),
            samples: Samples::new(model.dofs(), 2 * steps),
            hb,
        })
    }

    /// The AFT workspace.
    pub fn hb(&mut self) -> &mut HarmonicBalance<'m, S> {
        &mut self.hb
    }
}

impl<S: ForcedSystem + ?Sized> Balance for SystemBalance<'_, S> {
    fn dim(&self) -> usize {
        self.hb.dim()
    }
    fn dofs(&self) -> usize {
        self.hb.dofs()
    }
    fn harmonics(&self) -> usize {
        self.hb.harmonics()
    }
    fn residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) -> Result<(), HbError> {
        self.hb.residual(x, omega, r)
    }
    fn jacobian(
        &mut self,
        x: &[f64],
        omega: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jw: &mut [f64],
    ) -> Result<(), HbError> {
        self.hb.jacobian(x, omega, r, jx, jw)
    }
    fn outputs(&mut self, x: &[f64], omega: f64, stability: StabilityMethod) -> ResponsePoint {
        outputs::outputs(
            &mut self.hb,
            &self.view,
            x,
            omega,
            &mut self.samples,
            stability,
        )
    }
    fn limit_distances(&mut self, x: &[f64], omega: f64) -> Vec<(f64, f64)> {
        outputs::limit_distances(&self.hb, &self.view, x, omega, &mut self.samples)
    }
    fn limits(&self) -> Vec<LimitSpec> {
        self.view.limits.clone()
    }
}

/// Index of the monitor that ends a segment where the tail share exceeds the tolerance.
const TAIL_UP: usize = 3;
/// Index of the monitor that ends a segment where half the harmonics would do.
const TAIL_DOWN: usize = 4;

/// The standard monitors and the two of the automatic harmonics.
const MONITORS: [MonitorSpec; 5] = [
    branch::MONITORS[0],
    branch::MONITORS[1],
    branch::MONITORS[2],
    MonitorSpec {
        name: "tail_above_tolerance",
        terminal: true,
        locate: false,
    },
    MonitorSpec {
        name: "half_the_harmonics_would_do",
        terminal: true,
        locate: false,
    },
];

/// The automatic harmonics' thresholds for one segment.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tail {
    tol: f64,
    refine: bool,
    coarsen: bool,
}

/// A harmonic balance as a continuation problem in Omega, with the limit and bifurcation
/// monitors (and those of the automatic harmonics); each converged point is described by a
/// [`ResponsePoint`].
pub struct BalanceProblem<B: Balance> {
    hb: B,
    margins: Vec<f64>,
    stability: StabilityMethod,
    tail: Option<Tail>,
}

/// Harmonic balance of a [`ForcedSystem`] as a continuation problem.
pub type HbProblem<'m, S> = BalanceProblem<SystemBalance<'m, S>>;

impl<B: Balance> BalanceProblem<B> {
    /// The problem of a balance; `margin` is the request's share of each limit's half-width.
    pub fn from_balance(hb: B, margin: f64, stability: StabilityMethod) -> Self {
        let req = BranchRequest {
            omega_min: 1.0,
            omega_max: 2.0,
            margin,
            max_points: None,
        };
        Self {
            margins: req.margins(&hb.limits()),
            hb,
            stability,
            tail: None,
        }
    }

    /// The balance.
    pub fn hb(&mut self) -> &mut B {
        &mut self.hb
    }

    /// All outputs at a solution.
    pub fn outputs(&mut self, x: &[f64], omega: f64) -> ResponsePoint {
        self.hb.outputs(x, omega, self.stability)
    }
}

impl<'m, S: ForcedSystem + ?Sized> HbProblem<'m, S> {
    /// A problem with H harmonics, the limit margin (share of each limit's half-width) and a
    /// stability method.
    pub fn new(
        model: &'m S,
        harmonics: usize,
        margin: f64,
        stability: StabilityMethod,
    ) -> Result<Self, HbError> {
        Ok(Self::from_balance(
            SystemBalance::new(model, harmonics, 0)?,
            margin,
            stability,
        ))
    }
}

impl<B: Balance> Problem for BalanceProblem<B> {
    fn parameter_name(&self) -> &'static str {
        "Omega"
    }
    type Error = HbError;
    type Info = ResponsePoint;

    fn dim(&self) -> usize {
        self.hb.dim()
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), HbError> {
        self.hb.residual(x, p, r)
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), HbError> {
        self.hb.jacobian(x, p, r, jx, jp)
    }

    fn monitors(&self) -> &[MonitorSpec] {
        if self.tail.is_some() {
            &MONITORS
        } else {
            &MONITORS[..3]
        }
    }

    fn inspect(&mut self, x: &[f64], p: f64, out: &mut [f64]) -> Result<ResponsePoint, HbError> {
        self.describe(x, p, self.stability, out)
    }

    /// A limit or a tail monitor without the stability, which only the bifurcation monitors
    /// need.
    fn monitor(&mut self, x: &[f64], p: f64, k: usize) -> Result<f64, HbError> {
        if k == branch::LIMIT {
            let limits = self.hb.limit_distances(x, p);
            return Ok(branch::limit_monitor(&limits, &self.margins));
        }
        let stability = match k {
            branch::PERIOD_DOUBLING | branch::NEIMARK_SACKER => self.stability,
            _ => StabilityMethod::None,
        };
        let mut out = vec![0.0; self.monitors().len()];
        self.describe(x, p, stability, &mut out)?;
        Ok(out[k])
    }
}

impl<B: Balance> BalanceProblem<B> {
    /// The point's outputs with the stability by `method`, and every monitor.
    fn describe(
        &mut self,
        x: &[f64],
        p: f64,
        method: StabilityMethod,
        out: &mut [f64],
    ) -> Result<ResponsePoint, HbError> {
        let pt = self.hb.outputs(x, p, method);
        let stability = method != StabilityMethod::None;
        if stability && pt.multipliers.is_empty() {
            return Err(HbError::NotFinite { omega: p });
        }
        branch::fill_monitors(&pt, &self.margins, stability, out);
        if let Some(t) = self.tail {
            let dofs = self.hb.dofs();
            out[TAIL_UP] = if t.refine {
                t.tol - tail_share_blocks(x, dofs)
            } else {
                1.0
            };
            out[TAIL_DOWN] = if t.coarsen {
                tail_share_blocks(&resize(x, dofs, self.hb.harmonics() / 2), dofs) - t.tol / 16.0
            } else {
                1.0
            };
        }
        Ok(pt)
    }
}

/// Every output of the HB solution x of `model` (its H from x's length) at omega, on the
/// grid `samples`.
pub fn point_outputs<S: ForcedSystem + ?Sized>(
    model: &S,
    x: &[f64],
    omega: f64,
    samples: &mut Samples,
    stability: StabilityMethod,
) -> Result<ResponsePoint, HbError> {
    cycle_point_outputs(model, x, omega, 1, samples, stability)
}

/// As [`point_outputs`] for a solution of `cycle` forcing periods ([`HbOptions::cycle`]).
pub fn cycle_point_outputs<S: ForcedSystem + ?Sized>(
    model: &S,
    x: &[f64],
    omega: f64,
    cycle: usize,
    samples: &mut Samples,
    stability: StabilityMethod,
) -> Result<ResponsePoint, HbError> {
    view_point_outputs(
        model,
        &ModelView::of(model),
        x,
        (omega, cycle),
        samples,
        stability,
    )
}

/// As [`cycle_point_outputs`] for the outputs and limits of `view` only (a caller that needs
/// some of a model's outputs leaves the others out of its view, and their cost with them).
pub fn view_point_outputs<S: ForcedSystem + ?Sized>(
    model: &S,
    view: &ModelView,
    x: &[f64],
    (omega, cycle): (f64, usize),
    samples: &mut Samples,
    stability: StabilityMethod,
) -> Result<ResponsePoint, HbError> {
    let h = (x.len() / model.dofs().max(1) - 1) / 2;
    let mut hb = HarmonicBalance::new(model, h)?.with_cycle(cycle)?;
    Ok(outputs::outputs(
        &mut hb, view, x, omega, samples, stability,
    ))
}

/// The grids [`SystemBalance`] uses for H harmonics of N degrees of freedom: the monodromy's,
/// and the output grid made for the H of the first solution sampled.
pub fn samples_for(dofs: usize, harmonics: usize) -> Samples {
    Samples::new(dofs, 2 * (2 * aft::samples_for(harmonics)).max(1024))
}

/// y, dy/dtheta and d2y/dtheta2 of one series' coefficients at m equally spaced phases (exact).
pub fn series_grid(x: &[f64], m: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut d = aft::Dense::new(m);
    d.eval(x);
    (d.y, d.yt, d.ytt)
}

/// HB coefficients (one block of 2H + 1 per degree of freedom) padded with zeros or cut to
/// `h` harmonics.
pub fn resize(x: &[f64], dofs: usize, h: usize) -> Vec<f64> {
    let m_old = x.len() / dofs.max(1);
    let m = 2 * h + 1;
    let mut out = vec![0.0; dofs * m];
    for j in 0..dofs {
        let n = m.min(m_old);
        out[j * m..j * m + n].copy_from_slice(&x[j * m_old..j * m_old + n]);
    }
    out
}

/// The harmonics of a switch's HB state (its direction is in them; `h` only sizes the balance
/// that counts the degrees of freedom), or an error naming a malformed state.
fn switch_harmonics<B: Balance>(
    make: &dyn Fn(usize) -> Result<B, HbError>,
    state: &[f64],
    h: usize,
) -> Result<usize, HbError> {
    let dofs = make(h)?.dofs().max(1);
    let block = state.len() / dofs;
    if !state.len().is_multiple_of(dofs) || block < 3 || block.is_multiple_of(2) {
        return Err(HbError::InvalidOption {
            field: "state (a switch's HB coefficients)",
            value: state.len() as f64,
            allowed: "(2 H + 1) coefficients per degree of freedom, H >= 1",
        });
    }
    Ok((block - 1) / 2)
}

/// At a start, enough harmonics for the tolerance: `x` solved at `omega` with H doubled from
/// `h` until its tail share is within `tol` or 2H would pass `max`; the solution and its H.
fn starting_harmonics<B: Balance>(
    make: &dyn Fn(usize) -> Result<B, HbError>,
    mut x: Vec<f64>,
    (mut h, tol, max): (usize, f64, usize),
    omega: f64,
    margin: f64,
    copts: &continuation::ContinuationOptions,
) -> Result<(Vec<f64>, usize), HbError> {
    loop {
        let mut p = BalanceProblem::from_balance(make(h)?, margin, StabilityMethod::None);
        continuation::newton(&mut p, &mut x, omega, copts)?;
        if tail_share_blocks(&x, p.hb.dofs()) <= tol || 2 * h > max {
            return Ok((x, h));
        }
        x = resize(&x, p.hb.dofs(), 2 * h);
        h *= 2;
    }
}

/// A segment that could not start: the error if it was the first; else a later segment could
/// not restart with the new harmonics, and the branch ends where the last one did.
fn restart_failed(
    out: Option<ResponseBranch>,
    omega: f64,
    e: ContinuationError<HbError>,
) -> Result<ResponseBranch, HbError> {
    match out {
        Some(mut b) => {
            b.end_reason = crate::response::EndReason::Failure;
            b.end_message = format!(
                "the harmonics could not be changed at Omega = {}: {e}",
                crate::numeric::Num(omega)
            );
            Ok(b)
        }
        None => Err(e.into()),
    }
}

/// One branch of a harmonic balance traced in segments: from `start` (its guess `guess(h)`
/// for h harmonics) one way, with the harmonics fixed or chosen per segment
/// (`opts.harmonics`); `make(h)` builds the balance for h harmonics. A [`Start::Switch`]
/// begins with its state's harmonics (with fixed harmonics too: its direction is in them).
pub fn trace_segments<B: Balance>(
    make: &dyn Fn(usize) -> Result<B, HbError>,
    guess: &dyn Fn(usize) -> Vec<f64>,
    start: &Start,
    direction: f64,
    req: &BranchRequest,
    opts: &HbOptions,
) -> Result<ResponseBranch, HbError> {
    opts.validate()?;
    let (mut h, auto) = match opts.harmonics {
        Harmonics::Fixed(h) => (h, None),
        Harmonics::Auto { tol, start, max } => (start, Some((tol, start, max))),
    };
    let copts = req.continuation_options(&opts.continuation);
    let mut switch = match start {
        Start::Switch { state, .. } => {
            h = switch_harmonics(make, state, h)?;
            Some(start)
        }
        _ => None,
    };
    let mut x = guess(h);
    let (mut omega, mut dir) = (start.omega(), direction);
    if let (Some((tol, _, max)), None) = (auto, switch) {
        (x, h) = starting_harmonics(make, x, (h, tol, max), omega, req.margin, &copts)?;
    }
    let mut out: Option<ResponseBranch> = None;
    // The point limit is the branch's: each segment gets what the earlier ones left.
    let mut left = copts.max_points;
    for _ in 0..64 {
        let seg_opts = continuation::ContinuationOptions {
            max_points: left.max(2),
            ..copts.clone()
        };
        let balance = make(h)?;
        let dofs = balance.dofs();
        let mut problem = BalanceProblem::from_balance(balance, req.margin, opts.stability);
        problem.tail = auto.map(|(tol, start, max)| Tail {
            tol,
            refine: 2 * h <= max,
            coarsen: h / 2 >= start,
        });
        let traced = match switch.take() {
            Some(start) => branch::trace_start(&mut problem, start, &x, dir, &seg_opts),
            None => continuation::trace(&mut problem, &x, omega, dir, &seg_opts),
        };
        let traced = match traced {
            Ok(b) => b,
            Err(e) => return restart_failed(out, omega, e),
        };
        let next_h = match traced.end {
            continuation::EndReason::Terminal { monitor: TAIL_UP } => Some(2 * h),
            continuation::EndReason::Terminal { monitor: TAIL_DOWN } => Some(h / 2),
            _ => None,
        };
        // A restarted segment's first point is the last one's end, kept once.
        let restart = usize::from(out.is_some());
        left = left.saturating_sub(traced.points.len().saturating_sub(restart));
        let segment = branch::convert(&traced, Some(h));
        let mut joined = match out {
            Some(b) => branch::append_restarted(b, segment),
            None => segment,
        };
        let (Some(nh), Some(last)) = (next_h, traced.points.last()) else {
            out = Some(joined);
            break;
        };
        if left < 2 {
            // The harmonics would change, but the branch has used its points.
            joined.end_reason = crate::response::EndReason::Failure;
            joined.end_message = "the maximum number of points was reached".to_owned();
            out = Some(joined);
            break;
        }
        out = Some(joined);
        x = resize(&last.x, dofs, nh);
        omega = last.p;
        if last.tangent_p != 0.0 {
            dir = last.tangent_p.signum();
        }
        h = nh;
    }
    out.ok_or(HbError::NotFinite { omega })
}

/// The frequency response of a [`ForcedSystem`] by harmonic balance, as the driver calls it.
pub struct HbSolver<'m, S: ForcedSystem + ?Sized> {
    model: &'m S,
    opts: HbOptions,
}

impl<'m, S: ForcedSystem + ?Sized> HbSolver<'m, S> {
    /// The solver for a model with its options (checked here).
    pub fn new(model: &'m S, opts: HbOptions) -> Result<Self, HbError> {
        opts.validate()?;
        Ok(Self { model, opts })
    }

    /// The first guess with H harmonics for a start (the forcing frequency's terms at the
    /// series' harmonic P).
    fn guess(&self, start: &Start, h: usize) -> Vec<f64> {
        let n = self.model.dofs();
        let m = 2 * h + 1;
        let p = self.opts.cycle;
        match start {
            Start::Linear { omega } => {
                let mut x = vec![0.0; n * m];
                for (j, (a, b)) in crate::model::system::linear_response(self.model, *omega)
                    .into_iter()
                    .enumerate()
                {
                    (x[j * m + 2 * p - 1], x[j * m + 2 * p]) = (a, b);
                }
                x
            }
            Start::Guess {
                amplitude, sine, ..
            } => {
                let mut x = vec![0.0; n * m];
                (x[2 * p - 1], x[2 * p]) = (*amplitude, *sine);
                x
            }
            Start::State { state, .. } | Start::Switch { state, .. } => resize(state, n, h),
        }
    }
}

impl<S: ForcedSystem + ?Sized> BranchSolver for HbSolver<'_, S> {
    type Error = HbError;

    fn method(&self) -> String {
        "hb".into()
    }

    fn names(&self) -> Names {
        Names {
            dofs: self.model.dof_names(),
            outputs: self.model.outputs().into_iter().map(|o| o.name).collect(),
            limits: self.model.limits().into_iter().map(|l| l.name).collect(),
        }
    }

    fn branch(
        &self,
        start: &Start,
        direction: f64,
        request: &BranchRequest,
    ) -> Result<ResponseBranch, HbError> {
        request.validate()?;
        let (steps, cycle) = (self.opts.stability_steps, self.opts.cycle);
        trace_segments(
            &|h| SystemBalance::with_cycle(self.model, h, steps, cycle),
            &|h| self.guess(start, h),
            start,
            direction,
            request,
            &self.opts,
        )
    }
}
