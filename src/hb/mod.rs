//! Harmonic balance: periodic responses of a [`ForcedOscillator`] as Fourier coefficients,
//! continued in Omega by the generic [`crate::continuation`] code, with stability from the
//! monodromy of the linearised equation ([`floquet`]).

pub mod aft;
pub mod augmented;
pub mod floquet;
pub mod fold;
pub mod free;
pub mod phi;

use faer::Mat;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::continuation::{self, ContinuationError, ContinuationOptions, MonitorSpec, Problem};
use crate::model::ForcedOscillator;
use crate::periodic;
pub use crate::periodic::{FrcRequest, StartPoint};
use crate::response::{FrequencyResponse, ResponseBranch, ResponsePoint};
use aft::HarmonicBalance;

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
    /// The trial response crossed a dead point (outside the model's domain).
    #[error("at Omega = {} the trial response reaches y = {}, beyond a dead point", crate::numeric::Num(*.omega), crate::numeric::Num(*.y))]
    BeyondDeadPoint {
        /// Frequency.
        omega: f64,
        /// The offending displacement.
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
    Request(#[from] periodic::PeriodicError),
    /// A model built for the computation is invalid.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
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
    /// Double H from `start` (up to `max`) until, at every point of a branch, the upper half of
    /// the harmonics carries less than `tol` of the response's (root-sum-square) amplitude.
    Auto {
        /// Tolerance on the share of the top half of the harmonics.
        tol: f64,
        /// First H tried.
        start: usize,
        /// Largest H allowed.
        max: usize,
    },
}

/// Options of the harmonic-balance frequency response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HbOptions {
    /// Harmonics (default: auto, tol 1e-7, from 8 up to 256).
    pub harmonics: Harmonics,
    /// RK4 steps per period for the monodromy (default 0: max(2N, 512), N the AFT samples).
    pub stability_steps: usize,
    /// Compute Floquet stability at every point (default true). Without it no point is
    /// reported stable and period doublings are not detected.
    pub stability: bool,
    /// Continuation options (bounds are set from the Omega range).
    pub continuation: ContinuationOptions,
}

impl Default for HbOptions {
    fn default() -> Self {
        Self {
            harmonics: Harmonics::Auto {
                tol: 1e-7,
                start: 8,
                max: 256,
            },
            stability_steps: 0,
            stability: true,
            continuation: ContinuationOptions::default(),
        }
    }
}

/// What the harmonic-balance continuation problem needs of a discretised periodic problem: its
/// residual on the Fourier coefficients, the exact Jacobian, and the outputs at a solution.
pub trait Balance {
    /// Number of unknowns 2H + 1.
    fn dim(&self) -> usize;
    /// AFT samples per period N.
    fn samples(&self) -> usize;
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
    /// TR, extremes, forces and (with `stability`) Floquet multipliers at a solution, on the
    /// grid of `dense`.
    fn outputs(
        &self,
        x: &[f64],
        omega: f64,
        dense: &mut aft::Dense,
        stability: bool,
    ) -> ResponsePoint;
}

impl<O: ForcedOscillator> Balance for HarmonicBalance<'_, O> {
    fn dim(&self) -> usize {
        HarmonicBalance::dim(self)
    }
    fn samples(&self) -> usize {
        HarmonicBalance::samples(self)
    }
    fn residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) -> Result<(), HbError> {
        HarmonicBalance::residual(self, x, omega, r)
    }
    fn jacobian(
        &mut self,
        x: &[f64],
        omega: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jw: &mut [f64],
    ) -> Result<(), HbError> {
        HarmonicBalance::jacobian(self, x, omega, r, jx, jw)
    }
    fn outputs(
        &self,
        x: &[f64],
        omega: f64,
        dense: &mut aft::Dense,
        stability: bool,
    ) -> ResponsePoint {
        outputs(self.model, x, omega, dense, stability)
    }
}

/// A harmonic balance as a continuation problem in Omega, with dead-point and bifurcation
/// monitors; each converged point is described by a [`ResponsePoint`].
pub struct BalanceProblem<B: Balance> {
    hb: B,
    limits: Option<(f64, f64)>,
    dense: aft::Dense,
    stability: bool,
}

/// Harmonic balance of a [`ForcedOscillator`] as a continuation problem.
pub type HbProblem<'m, O> = BalanceProblem<HarmonicBalance<'m, O>>;

impl<B: Balance> BalanceProblem<B> {
    /// The problem of a balance; `limits` is the usable stroke for the dead-point monitors;
    /// `steps` RK4 steps per period for the monodromy (0: the default, max(2N, 1024)).
    pub fn from_balance(hb: B, limits: Option<(f64, f64)>, steps: usize) -> Self {
        let steps = if steps == 0 {
            (2 * hb.samples()).max(1024)
        } else {
            steps
        };
        Self {
            dense: aft::Dense::new(2 * steps),
            hb,
            limits,
            stability: true,
        }
    }

    /// Switches the Floquet analysis at each point on or off.
    pub fn with_stability(mut self, on: bool) -> Self {
        self.stability = on;
        self
    }

    /// The HB workspace.
    pub fn hb(&mut self) -> &mut B {
        &mut self.hb
    }

    /// All outputs at a solution.
    pub fn outputs(&mut self, x: &[f64], omega: f64) -> ResponsePoint {
        self.hb.outputs(x, omega, &mut self.dense, self.stability)
    }
}

impl<'m, O: ForcedOscillator> HbProblem<'m, O> {
    /// A problem with H harmonics; `limits` is the usable stroke for the dead-point monitors;
    /// `steps` RK4 steps per period for the monodromy (0: the default, max(2N, 1024)).
    pub fn new(
        model: &'m O,
        harmonics: usize,
        limits: Option<(f64, f64)>,
        steps: usize,
    ) -> Result<Self, HbError> {
        Ok(Self::from_balance(
            HarmonicBalance::new(model, harmonics)?,
            limits,
            steps,
        ))
    }
}

impl<B: Balance> Problem for BalanceProblem<B> {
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
        &periodic::MONITORS
    }

    fn inspect(&mut self, x: &[f64], p: f64, out: &mut [f64]) -> Result<ResponsePoint, HbError> {
        let pt = self.outputs(x, p);
        if self.stability && pt.multipliers.is_empty() {
            return Err(HbError::NotFinite { omega: p });
        }
        periodic::fill_monitors(&pt, self.limits, self.stability, out);
        Ok(pt)
    }
}

/// Value and the first four theta-derivatives of the Fourier series x at phase theta.
pub(crate) fn series(x: &[f64], theta: f64) -> [f64; 5] {
    let mut d = [x[0], 0.0, 0.0, 0.0, 0.0];
    // cos(k theta), sin(k theta) by the angle-addition recurrence (one sin_cos in all).
    let (s1, c1) = theta.sin_cos();
    let (mut s, mut c) = (0.0, 1.0);
    for k in 1..=(x.len() - 1) / 2 {
        (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        let (a, b) = (x[2 * k - 1], x[2 * k]);
        let kf = k as f64;
        let (p, q) = (a * c + b * s, -a * s + b * c);
        d[0] += p;
        d[1] += kf * q;
        d[2] -= kf * kf * p;
        d[3] -= kf * kf * kf * q;
        d[4] += kf.powi(4) * p;
    }
    d
}

/// Refines a maximum of f(theta) (with f', f'') by Newton from a grid maximum at `theta`
/// (grid spacing `dt`); keeps the grid value if Newton leaves the neighbouring cells.
pub(crate) fn refine_max(
    theta: f64,
    dt: f64,
    grid_value: f64,
    f: impl Fn(f64) -> (f64, f64, f64),
) -> f64 {
    let mut t = theta;
    for _ in 0..10 {
        let (_, d1, d2) = f(t);
        if d2.is_nan() || d2 >= 0.0 {
            return grid_value;
        }
        let next = t - d1 / d2;
        if (next - theta).abs() > dt {
            return grid_value;
        }
        let done = (next - t).abs() < 1e-14;
        t = next;
        if done {
            break;
        }
    }
    f(t).0.max(grid_value)
}

pub(crate) fn argmax(v: impl Iterator<Item = f64>) -> (usize, f64) {
    v.enumerate()
        .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, x)| {
            if x > bv {
                (i, x)
            } else {
                (bi, bv)
            }
        })
}

/// TR, displacement extremes, inerter force peak and stability of the HB solution x at omega.
/// `dense` is the grid used for the extrema (refined by Newton on the series) and the monodromy.
pub fn outputs<O: ForcedOscillator>(
    model: &O,
    x: &[f64],
    omega: f64,
    dense: &mut aft::Dense,
    stability: bool,
) -> ResponsePoint {
    let h = (x.len() - 1) / 2;
    let fe = model.forcing_at(omega);
    let w2 = omega * omega;
    dense.eval(x);
    let m = dense.len();
    let dt = 2.0 * std::f64::consts::PI / m as f64;
    let phase = |i: usize| i as f64 * dt;
    let (tr_h1, tr_peak) = match model.base_amplitude() {
        // Base excitation: the absolute displacement y + U cos(theta) over U.
        Some(u) => {
            let q = |t: f64, d: &[f64; 5], sg: f64| {
                let (s, c) = t.sin_cos();
                (
                    sg * (d[0] + u * c),
                    sg * (d[1] - u * s),
                    sg * (d[2] - u * c),
                )
            };
            let (imax, vmax) = argmax((0..m).map(|i| (dense.y[i] + u * phase(i).cos()).abs()));
            let sg = (dense.y[imax] + u * phase(imax).cos()).signum();
            let peak = refine_max(phase(imax), dt, vmax, |t| q(t, &series(x, t), sg));
            ((x[1] + u).hypot(x[2]) / u, peak / u)
        }
        None => {
            // First harmonic of F_T = F cos(theta) - y'' (eq 33 with eq 32), exact in the HB
            // sense; its peak with F_T = F cos(theta) - Omega^2 y_thetatheta.
            let ft = |t: f64, d: &[f64; 5], sg: f64| {
                let (s, c) = t.sin_cos();
                (
                    sg * (fe * c - w2 * d[2]),
                    sg * (-fe * s - w2 * d[3]),
                    sg * (-fe * c - w2 * d[4]),
                )
            };
            let (imax, vmax) =
                argmax((0..m).map(|i| (fe * phase(i).cos() - w2 * dense.ytt[i]).abs()));
            let sg = (fe * phase(imax).cos() - w2 * dense.ytt[imax]).signum();
            let peak = refine_max(phase(imax), dt, vmax, |t| ft(t, &series(x, t), sg));
            ((fe + w2 * x[1]).hypot(w2 * x[2]) / fe, peak / fe)
        }
    };
    let (iy, vy) = argmax(dense.y.iter().copied());
    let y_max = refine_max(phase(iy), dt, vy, |t| {
        let d = series(x, t);
        (d[0], d[1], d[2])
    });
    let (iy, vy) = argmax(dense.y.iter().map(|v| -v));
    let y_min = -refine_max(phase(iy), dt, vy, |t| {
        let d = series(x, t);
        (-d[0], -d[1], -d[2])
    });
    // One pass over the grid: the inerter force and the variational coefficients.
    let xi = model.xi();
    let mut force_peak = 0.0f64;
    let (mut kk, mut cc) = (Vec::with_capacity(m), Vec::with_capacity(m));
    for i in 0..m {
        let p = model.nonlinear(dense.y[i], omega * dense.yt[i], w2 * dense.ytt[i]);
        force_peak = force_peak.max(p.g.abs());
        if stability {
            let (k, c) = floquet::linear_coefficients(xi, &p);
            kk.push(k);
            cc.push(c);
        }
    }
    let fl = if stability {
        monodromy(model, x, omega, kk, cc)
    } else {
        None
    };
    let stroke = model.stroke();
    ResponsePoint {
        omega,
        tr_peak,
        tr_h1,
        y_max,
        y_min,
        upper_dead_point_distance: stroke.map(|(_, hi)| hi - y_max),
        lower_dead_point_distance: stroke.map(|(lo, _)| y_min - lo),
        inerter_force_peak: force_peak,
        stable: fl.as_ref().is_some_and(|f| f.stable()),
        multipliers: fl.map(|f| f.multipliers).unwrap_or_default(),
        harmonics: h,
        tail_share: Some(tail_share(x)),
        motion: None,
        state: x.to_vec(),
    }
}

/// Floquet multipliers of the HB solution x from the variational coefficients (k, c) on the
/// output grid; where that grid's RK4 step would exceed 0.5 over the fastest local rate
/// |c| + sqrt|k| (a long period at low Omega), on a grid fine enough.
fn monodromy<O: ForcedOscillator>(
    model: &O,
    x: &[f64],
    omega: f64,
    kk: Vec<f64>,
    cc: Vec<f64>,
) -> Option<floquet::Floquet> {
    let rate = kk
        .iter()
        .zip(&cc)
        .map(|(k, c)| c.abs() + k.abs().sqrt())
        .fold(0.0, f64::max);
    let period = 2.0 * std::f64::consts::PI / omega;
    let steps = kk.len() / 2;
    let needed = (period * rate / 0.5).ceil() as usize;
    if needed <= steps {
        return floquet::floquet_from_coefficients(&kk, &cc, omega);
    }
    // The coefficients from the series itself (no FFT plan for an odd size of grid).
    let m = 2 * needed;
    let (w2, xi) = (omega * omega, model.xi());
    let (k2, c2): (Vec<f64>, Vec<f64>) = (0..m)
        .map(|i| {
            let d = series(x, 2.0 * std::f64::consts::PI * i as f64 / m as f64);
            let p = model.nonlinear(d[0], omega * d[1], w2 * d[2]);
            floquet::linear_coefficients(xi, &p)
        })
        .unzip();
    floquet::floquet_from_coefficients(&k2, &c2, omega)
}

/// Share of the response's amplitude carried by the upper half of the harmonics.
pub fn tail_share(x: &[f64]) -> f64 {
    let h = (x.len() - 1) / 2;
    let amp = |k: usize| x[2 * k - 1].hypot(x[2 * k]);
    let total: f64 = (1..=h).map(|k| amp(k).powi(2)).sum::<f64>().sqrt();
    let tail: f64 = (h / 2 + 1..=h).map(|k| amp(k).powi(2)).sum::<f64>().sqrt();
    if total > 0.0 {
        tail / total
    } else {
        0.0
    }
}

/// Traces one branch with H harmonics from the linear guess at `omega0`.
fn trace_branch<O: ForcedOscillator>(
    model: &O,
    req: &FrcRequest,
    opts: &HbOptions,
    harmonics: usize,
    omega0: f64,
    amplitude: Option<(f64, f64)>,
    direction: f64,
) -> Result<ResponseBranch, HbError> {
    let limits = req.limits(model);
    let mut problem = HbProblem::new(model, harmonics, limits, opts.stability_steps)?
        .with_stability(opts.stability);
    let mut copts = opts.continuation.clone();
    copts.p_min = req.omega_min;
    copts.p_max = req.omega_max;
    let x0 = match amplitude {
        Some((a, b)) => {
            let mut x = vec![0.0; 2 * harmonics + 1];
            x[1] = a;
            x[2] = b;
            x
        }
        None => {
            let (a, b) = periodic::linear_guess(model, omega0);
            let mut x = vec![0.0; 2 * harmonics + 1];
            x[1] = a;
            x[2] = b;
            x
        }
    };
    let branch = continuation::trace(&mut problem, &x0, omega0, direction, &copts)?;
    Ok(periodic::convert(&branch, harmonics, limits))
}

/// One branch traced by `trace(H)` with the harmonics chosen by `harmonics`: the given H, or H
/// doubled (from `start` up to `max`) until the top half of the harmonics carries less than
/// `tol` of the amplitude at every point.
pub(crate) fn with_harmonics(
    harmonics: Harmonics,
    trace: impl Fn(usize) -> Result<ResponseBranch, HbError>,
) -> Result<ResponseBranch, HbError> {
    match harmonics {
        Harmonics::Fixed(h) => trace(h),
        Harmonics::Auto { tol, start, max } => {
            if !(tol > 0.0 && tol < 1.0) {
                return Err(HbError::InvalidOption {
                    field: "harmonics.tol",
                    value: tol,
                    allowed: "(0, 1)",
                });
            }
            let mut h = start.max(2);
            loop {
                let b = trace(h)?;
                let worst = b
                    .points
                    .iter()
                    .filter_map(|p| p.tail_share)
                    .fold(0.0, f64::max);
                if worst < tol || 2 * h > max {
                    return Ok(b);
                }
                h *= 2;
            }
        }
    }
}

/// Every branch over [omega_min, omega_max]: continuation from both ends, merged where they
/// are one branch, with H chosen per branch when `opts.harmonics` is automatic.
pub fn frequency_response<O: ForcedOscillator>(
    model: &O,
    req: &FrcRequest,
    opts: &HbOptions,
) -> Result<FrequencyResponse, HbError> {
    req.validate()?;
    opts.continuation.validate()?;
    let run = |omega0: f64, amp: Option<(f64, f64)>, dir: f64| {
        with_harmonics(opts.harmonics, |h| {
            trace_branch(model, req, opts, h, omega0, amp, dir)
        })
    };
    let branches = periodic::assemble(req, run)?;
    Ok(FrequencyResponse {
        method: "hb".into(),
        omega_min: req.omega_min,
        omega_max: req.omega_max,
        dead_point_margin: req.dead_point_margin,
        branches,
    })
}

/// y, dy/dtheta and d2y/dtheta2 of HB coefficients at m equally spaced phases (exact).
pub fn series_grid(x: &[f64], m: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut d = aft::Dense::new(m);
    d.eval(x);
    (d.y, d.yt, d.ytt)
}
