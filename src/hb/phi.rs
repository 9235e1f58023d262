//! Harmonic balance in the crank angle ([`CrankAngleIsolator`]), regular at the dead points.
//!
//! The unknowns are the Fourier coefficients x = [c0, a1, b1, ..., aH, bH] of the periodic part
//! q of phi(theta) = K theta + q(theta), K the whole crank turns per forcing period (0 for a
//! swinging crank, 1 for a crank turning once per period). A subharmonic response that repeats
//! after P forcing periods (`with_cycle(P)`) is expanded in the phase psi = theta / P of its own
//! period: phi = K psi + q(psi) with K turns per response period, and the forcing is cos(P psi). The forcing multiplies Y_phi(phi),
//! so nothing is linear here: the whole residual R(phi, phi', phi'', theta) of the crank-angle
//! equation is sampled at N phases and projected on the harmonics by a real FFT, and the
//! Jacobian is the exact derivative of that discrete residual (the same convolution as the
//! Y-formulation's, [`super::aft`]). Stability comes from the monodromy of the linearised
//! equation R_a d'' + R_v d' + R_phi d = 0 ([`crate::floquet`]).

use std::borrow::Cow;

use faer::Mat;
use realfft::num_complex::Complex;

use super::aft::{check_finite, convolution_jacobian, samples_for, Dense, Transform};
use super::{hill, trace_segments, Balance, HbError, HbOptions, StabilityMethod};
use crate::branch::{BranchRequest, BranchSolver, Names, Start};
use crate::floquet;
use crate::model::{isolator_outputs, CrankAngleIsolator, LimitSpec};
use crate::response::{ResponseBranch, ResponsePoint};

type C = Complex<f64>;

/// Harmonic-balance workspace for the crank angle with H harmonics.
pub struct PhiBalance<'m> {
    model: Cow<'m, CrankAngleIsolator>,
    turns: f64,
    cycle: usize,
    h: usize,
    n: usize,
    fft: Transform,
    /// cos(theta) at the n samples of the response period (theta = cycle psi).
    forcing: Vec<f64>,
    /// Samples of q, dq/dtheta, d2q/dtheta2.
    q: [Vec<f64>; 3],
    /// Time samples of R, dR/dphi, dR/dphi'', dR/dphi', dR/dOmega (overwritten by the FFT).
    time: [Vec<f64>; 5],
    /// Their normalised half spectra.
    spec: [Vec<C>; 5],
    ext: [Vec<C>; 3],
    /// The output grid (and the monodromy's).
    dense: Dense,
    /// The mean of R_v / R_a over the last sampling with partials (Liouville's formula).
    damping_trace: Option<f64>,
    /// The start of the next Hill search: the last solution's eigenvectors.
    hill_start: Vec<f64>,
}

impl<'m> PhiBalance<'m> {
    /// A workspace for `harmonics` harmonics (H in [1, 1024]) and `turns` turns per period.
    pub fn new(
        model: &'m CrankAngleIsolator,
        turns: i32,
        harmonics: usize,
    ) -> Result<Self, HbError> {
        Self::of(Cow::Borrowed(model), turns, harmonics)
    }

    /// As [`PhiBalance::new`], owning its model (for a workspace that outlives the caller's).
    pub fn owned(
        model: CrankAngleIsolator,
        turns: i32,
        harmonics: usize,
    ) -> Result<PhiBalance<'static>, HbError> {
        PhiBalance::of(Cow::Owned(model), turns, harmonics)
    }

    fn of(
        model: Cow<'m, CrankAngleIsolator>,
        turns: i32,
        harmonics: usize,
    ) -> Result<Self, HbError> {
        if harmonics == 0 || harmonics > 1024 {
            return Err(HbError::InvalidOption {
                field: "harmonics",
                value: harmonics as f64,
                allowed: "[1, 1024]",
            });
        }
        let n = samples_for(harmonics);
        Ok(Self {
            model,
            turns: turns as f64,
            cycle: 1,
            h: harmonics,
            n,
            fft: Transform::new(n),
            forcing: forcing_cosines(n, 1),
            q: std::array::from_fn(|_| vec![0.0; n]),
            time: std::array::from_fn(|_| vec![0.0; n]),
            spec: std::array::from_fn(|_| vec![C::default(); n / 2 + 1]),
            ext: std::array::from_fn(|_| vec![C::default(); 4 * harmonics + 1]),
            dense: Dense::new(2 * (2 * n).max(1024)),
            damping_trace: None,
            hill_start: Vec::new(),
        })
    }

    /// Responses that repeat after `cycle` forcing periods (at least 1); `turns` then counts
    /// the turns per response period.
    pub fn with_cycle(mut self, cycle: usize) -> Self {
        self.cycle = cycle.max(1);
        self.forcing = forcing_cosines(self.n, self.cycle);
        self
    }

    /// Number of unknowns 2H + 1.
    pub fn dim(&self) -> usize {
        2 * self.h + 1
    }

    /// Samples the residual (and with `partials` its derivatives) at coefficients x.
    fn sample(&mut self, x: &[f64], omega: f64, partials: bool) -> Result<(), HbError> {
        if x.iter().any(|v| !v.is_finite()) || !omega.is_finite() {
            return Err(HbError::NotFinite { omega });
        }
        for (order, out) in self.q.iter_mut().enumerate() {
            self.fft.synth(x, self.h, order as u32, out);
        }
        let dt = std::f64::consts::TAU / self.n as f64;
        let k = self.turns;
        let (cycle, w) = (self.cycle as f64, omega / self.cycle as f64);
        let mut trace = 0.0;
        for i in 0..self.n {
            let psi = i as f64 * dt;
            let (q, qt, qtt) = (self.q[0][i], self.q[1][i], self.q[2][i]);
            let at = self.model.position(k * psi + q);
            let p =
                self.model
                    .partials_at_position(&at, w * (k + qt), w * w * qtt, self.forcing[i]);
            self.time[0][i] = p.r;
            if partials {
                trace += p.d_v / p.d_a;
                self.time[1][i] = p.d_phi;
                self.time[2][i] = p.d_a;
                self.time[3][i] = p.d_v;
                // phi' = w (K + q_psi), phi'' = w^2 q_psipsi with w = Omega / P.
                self.time[4][i] = (p.d_v * (k + qt) + 2.0 * w * p.d_a * qtt) / cycle;
            }
        }
        if partials {
            let mean = trace / self.n as f64;
            self.damping_trace = mean.is_finite().then_some(mean);
        }
        let passes = if partials { 5 } else { 1 };
        for j in 0..passes {
            self.fft.analyse(&mut self.time[j], &mut self.spec[j]);
        }
        Ok(())
    }

    /// The residual: the harmonics 0..H of R.
    pub fn residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) -> Result<(), HbError> {
        self.sample(x, omega, false)?;
        project(&self.spec[0], self.h, r);
        check_finite(r, omega)
    }

    /// Residual, Jacobian dr/dx and dr/dOmega, exact for the discrete AFT.
    pub fn jacobian(
        &mut self,
        x: &[f64],
        omega: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jw: &mut [f64],
    ) -> Result<(), HbError> {
        self.sample(x, omega, true)?;
        project(&self.spec[0], self.h, r);
        check_finite(r, omega)?;
        let [_, sp, sa, sv, _] = &self.spec;
        let w = omega / self.cycle as f64;
        convolution_jacobian([sp, sa, sv], self.n, self.h, w, &mut self.ext, jx);
        project(&self.spec[4], self.h, jw);
        Ok(())
    }

    /// Hill's matrices at the solution x (see [`super::hill`]): J0 = dR/dx, J2 = P(R_a),
    /// J1 = 2 P(R_a) D + P(R_v), over the response's own period.
    pub fn hill(&mut self, x: &[f64], omega: f64) -> Result<hill::HillMatrices, HbError> {
        let dim = self.dim();
        let mut j0 = Mat::zeros(dim, dim);
        let (mut r, mut jw) = (vec![0.0; dim], vec![0.0; dim]);
        self.jacobian(x, omega, &mut r, &mut j0, &mut jw)?;
        let w = omega / self.cycle as f64;
        let zero = vec![C::default(); self.n / 2 + 1];
        let (mut j1, mut j2) = (Mat::zeros(dim, dim), Mat::zeros(dim, dim));
        convolution_jacobian(
            [&self.spec[2], &zero, &zero],
            self.n,
            self.h,
            w,
            &mut self.ext,
            &mut j2,
        );
        convolution_jacobian(
            [&self.spec[3], &zero, &zero],
            self.n,
            self.h,
            w,
            &mut self.ext,
            &mut j1,
        );
        hill::add_inertia_derivative(&mut j1, &j2, 1, self.h, w);
        Ok(hill::HillMatrices {
            j0,
            j1,
            j2,
            dofs: 1,
            harmonics: self.h,
            omega: w,
            damping_trace: self.damping_trace,
        })
    }
}

/// Harmonics 0..H of a normalised half spectrum as [c0, a1, b1, ...].
fn project(s: &[C], h: usize, r: &mut [f64]) {
    r[0] = s[0].re;
    for k in 1..=h {
        r[2 * k - 1] = 2.0 * s[k].re;
        r[2 * k] = -2.0 * s[k].im;
    }
}

/// The largest value of f near theta (a grid maximum, spacing dt), by Brent's method on
/// [theta - dt, theta + dt]; keeps the grid value if the search finds nothing larger.
fn refine_max(theta: f64, dt: f64, grid_value: f64, f: impl Fn(f64) -> f64) -> f64 {
    crate::numeric::brent_max(theta - dt, theta + dt, 1e-10, |t| Some((f(t), ())))
        .map_or(grid_value, |(_, v, _)| v.max(grid_value))
}

/// The maximum of sign times f over the period from its grid samples `vals`: every candidate
/// maximum of the samples refined by Brent's method.
fn signed_max(vals: &[f64], sign: f64, f: impl Fn(f64) -> f64) -> f64 {
    let dt = std::f64::consts::TAU / vals.len() as f64;
    super::outputs::refined_max(vals, sign, |theta, sample| {
        refine_max(theta, dt, sample, |t| sign * f(t))
    })
}

/// max |f| over the period from its grid samples `vals`, each side's candidates refined.
fn peak_abs(vals: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    super::outputs::largest_abs(vals, |sign| signed_max(vals, sign, &f))
}

/// The slider's (Y, Y', Y'') at phase theta of the response x with `turns` turns per period.
fn slider_at(
    model: &CrankAngleIsolator,
    turns: f64,
    x: &[f64],
    omega: f64,
    theta: f64,
) -> [f64; 3] {
    let d = super::series(x, theta);
    let (y, v, a) = model.slider(
        turns * theta + d[0],
        omega * (turns + d[1]),
        omega * omega * d[2],
    );
    [y, v, a]
}

/// TR, the slider's extremes, the inerter force peak, stability and the crank's motion of the
/// crank-angle HB solution x (periodic part of phi over `cycle` forcing periods, `turns` turns in
/// them) at omega, on the grid of `dense`; the multipliers by the monodromy of the variational
/// equation (Hill's come from [`PhiBalance::hill`]).
pub fn outputs(
    model: &CrankAngleIsolator,
    turns: i32,
    cycle: usize,
    x: &[f64],
    omega: f64,
    dense: &mut Dense,
    monodromy: bool,
) -> ResponsePoint {
    let k = turns as f64;
    let (p, w) = (cycle.max(1) as f64, omega / cycle.max(1) as f64);
    let fe = model.f_e;
    dense.eval(x);
    let m = dense.len();
    let dt = std::f64::consts::TAU / m as f64;
    let (mut phis, mut ft, mut ys) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    let mut fi = vec![0.0; m];
    let (mut kk, mut cc) = (Vec::with_capacity(m), Vec::with_capacity(m));
    let (mut re, mut im) = (0.0, 0.0);
    for i in 0..m {
        let psi = i as f64 * dt;
        let theta = p * psi;
        let phi = k * psi + dense.y[i];
        let (v, a) = (w * (k + dense.yt[i]), w * w * dense.ytt[i]);
        let at = model.position(phi);
        let (y, yv, ya) = CrankAngleIsolator::slider_at(&at, v, a);
        let (sin_theta, cos_theta) = theta.sin_cos();
        // F_T = F cos(theta) - Y'' (eq 33 with eq 32); F_I = F_T - 2 xi Y' - Y.
        let t = fe * cos_theta - ya;
        re += t * cos_theta;
        im += t * sin_theta;
        (phis[i], ft[i], ys[i], fi[i]) = (phi, t, y, t - 2.0 * model.xi * yv - y);
        if monodromy {
            let d = model.partials_at_position(&at, v, a, cos_theta);
            kk.push(d.d_phi / d.d_a);
            cc.push(d.d_v / d.d_a);
        }
    }
    let at = |t: f64| slider_at(model, k, x, w, t);
    let transmitted = |t: f64| fe * (p * t).cos() - at(t)[2];
    let tr_peak = peak_abs(&ft, transmitted) / fe;
    let force_peak = peak_abs(&fi, |t| {
        let [y, v, a] = at(t);
        fe * (p * t).cos() - a - 2.0 * model.xi * v - y
    });
    let y_max = signed_max(&ys, 1.0, |t| at(t)[0]);
    let y_min = -signed_max(&ys, -1.0, |t| at(t)[0]);
    // The monodromy over the whole response period 2 pi / w.
    let multipliers = if monodromy {
        floquet::monodromy(1, &kk, &cc, w).map(|f| f.multipliers)
    } else {
        None
    };
    let (lo, hi) = dead_points(model);
    let mut pt = ResponsePoint {
        omega,
        q_max: vec![y_max],
        q_min: vec![y_min],
        outputs: vec![
            tr_peak,
            2.0 * f64::hypot(re, im) / m as f64 / fe,
            force_peak,
        ],
        limits: vec![(hi - y_max, y_min - lo)],
        stable: false,
        multipliers: multipliers.unwrap_or_default(),
        harmonics: Some((x.len() - 1) / 2),
        tail_share: Some(super::tail_share_blocks(x, 1)),
        motion: Some(CrankAngleIsolator::motion(&phis, turns)),
        state: x.to_vec(),
    };
    pt.stable = floquet::stable(&pt.multipliers);
    pt
}

/// cos(cycle psi) at the n phases psi = 2 pi i / n of a response period of `cycle` forcing
/// periods: the forcing's phase, tabulated once per workspace.
fn forcing_cosines(n: usize, cycle: usize) -> Vec<f64> {
    let dt = std::f64::consts::TAU / n as f64;
    let cycle = cycle as f64;
    (0..n).map(|i| (cycle * (i as f64 * dt)).cos()).collect()
}

/// Y at the inner and outer dead points (phi = 0 and pi).
fn dead_points(model: &CrankAngleIsolator) -> (f64, f64) {
    (
        model.position(0.0).y,
        model.position(std::f64::consts::PI).y,
    )
}

impl Balance for PhiBalance<'_> {
    fn dim(&self) -> usize {
        PhiBalance::dim(self)
    }
    fn harmonics(&self) -> usize {
        self.h
    }
    fn residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) -> Result<(), HbError> {
        PhiBalance::residual(self, x, omega, r)
    }
    fn jacobian(
        &mut self,
        x: &[f64],
        omega: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jw: &mut [f64],
    ) -> Result<(), HbError> {
        PhiBalance::jacobian(self, x, omega, r, jx, jw)
    }
    fn outputs(&mut self, x: &[f64], omega: f64, stability: StabilityMethod) -> ResponsePoint {
        // Hill's exponents (those that meet Liouville's formula best) unless Hill fails; the
        // monodromy along the orbit then.
        let hill = match stability {
            StabilityMethod::Hill => {
                let search = self
                    .hill(x, omega)
                    .ok()
                    .and_then(|h| hill::stability_from(&h, Some(&self.hill_start)));
                search.map(|s| {
                    self.hill_start = s.start;
                    s.stability
                })
            }
            _ => None,
        };
        let monodromy = stability == StabilityMethod::Monodromy
            || (stability == StabilityMethod::Hill && hill.is_none());
        let mut pt = outputs(
            &self.model,
            self.turns as i32,
            self.cycle,
            x,
            omega,
            &mut self.dense,
            monodromy,
        );
        if let Some(s) = hill {
            pt.multipliers = s.multipliers;
            pt.stable = floquet::stable(&pt.multipliers);
        }
        pt
    }
    fn limits(&self) -> Vec<LimitSpec> {
        // The crank angle goes over the dead points: no limit stops it.
        Vec::new()
    }
}

/// Crank-angle harmonic balance as a continuation problem in Omega (no dead-point limits: phi
/// goes over them), with Hill's stability.
pub type PhiHbProblem<'m> = super::BalanceProblem<PhiBalance<'m>>;

impl<'m> PhiHbProblem<'m> {
    /// A problem with H harmonics and `turns` turns per forcing period.
    pub fn new(
        model: &'m CrankAngleIsolator,
        turns: i32,
        harmonics: usize,
    ) -> Result<Self, HbError> {
        Ok(super::BalanceProblem::from_balance(
            PhiBalance::new(model, turns, harmonics)?,
            0.0,
            StabilityMethod::Hill,
        ))
    }
}

/// The state (phi(0), dphi/dtheta(0)) at phase 0 of a crank-angle HB solution x with `turns`
/// turns per response period of `cycle` forcing periods: the start shooting in phi takes
/// ([`crate::shooting::crank_angle::PhiShooting`]).
pub fn phase_zero_state(x: &[f64], turns: i32, cycle: usize) -> [f64; 2] {
    let d = super::series(x, 0.0);
    [d[0], (turns as f64 + d[1]) / cycle.max(1) as f64]
}

/// The first guess with H harmonics: the linear swing about the rest angle, or from a start
/// (phi(0), dphi/dtheta(0)) the one-harmonic motion q = c0 + a1 cos + b1 sin through it, about
/// the rest angle for a swinging crank and about phi(0) for a turning one.
fn first_guess(
    model: &CrankAngleIsolator,
    turns: i32,
    harmonics: usize,
    omega0: f64,
    start: Option<(f64, f64)>,
) -> Vec<f64> {
    let mut x = vec![0.0; 2 * harmonics + 1];
    let (c0, a1, b1) = match (start, turns) {
        (None, 0) => model.linear_swing(omega0),
        (None, _) => (0.0, 0.0, 0.0),
        (Some((phi0, dphi0)), 0) => {
            let rest = model.rest_angle();
            (rest, phi0 - rest, dphi0)
        }
        (Some((phi0, dphi0)), k) => (phi0, 0.0, dphi0 - k as f64),
    };
    (x[0], x[1], x[2]) = (c0, a1, b1);
    x
}

/// The first guess of a subharmonic response from a state on it: the motion integrated from
/// (phi(0), dphi/dtheta(0)) over `cycle` forcing periods (RK4, 1024 steps a period), less its
/// K psi, projected on H harmonics of psi = theta / cycle.
fn guess_from_state(
    model: &CrankAngleIsolator,
    turns: i32,
    cycle: usize,
    harmonics: usize,
    omega: f64,
    (phi0, dphi0): (f64, f64),
) -> Vec<f64> {
    let steps = 1024 * cycle;
    let h = std::f64::consts::TAU * cycle as f64 / steps as f64;
    let f = |t: f64, z: [f64; 2]| {
        [
            z[1],
            model.acceleration(z[0], omega * z[1], t) / (omega * omega),
        ]
    };
    let mut z = [phi0, dphi0];
    let mut x = vec![0.0; 2 * harmonics + 1];
    let k = turns as f64;
    for i in 0..steps {
        let t = i as f64 * h;
        // psi = theta / cycle over one response period.
        let psi = t / cycle as f64;
        let q = z[0] - k * psi;
        x[0] += q / steps as f64;
        for j in 1..=harmonics {
            let (sn, cs) = (j as f64 * psi).sin_cos();
            x[2 * j - 1] += 2.0 * q * cs / steps as f64;
            x[2 * j] += 2.0 * q * sn / steps as f64;
        }
        let k1 = f(t, z);
        let k2 = f(
            t + 0.5 * h,
            [z[0] + 0.5 * h * k1[0], z[1] + 0.5 * h * k1[1]],
        );
        let k3 = f(
            t + 0.5 * h,
            [z[0] + 0.5 * h * k2[0], z[1] + 0.5 * h * k2[1]],
        );
        let k4 = f(t + h, [z[0] + h * k3[0], z[1] + h * k3[1]]);
        for d in 0..2 {
            z[d] += h / 6.0 * (k1[d] + 2.0 * k2[d] + 2.0 * k3[d] + k4[d]);
        }
    }
    x
}

/// Crank-angle harmonic balance as the driver calls it: `turns` whole turns per response
/// period of `cycle` forcing periods.
pub struct PhiSolver<'m> {
    model: &'m CrankAngleIsolator,
    turns: i32,
    cycle: usize,
    opts: HbOptions,
}

impl<'m> PhiSolver<'m> {
    /// The solver (cycle in [1, 16]).
    pub fn new(
        model: &'m CrankAngleIsolator,
        turns: i32,
        cycle: usize,
        opts: HbOptions,
    ) -> Result<Self, HbError> {
        if !(1..=16).contains(&cycle) {
            return Err(HbError::InvalidOption {
                field: "cycle",
                value: cycle as f64,
                allowed: "[1, 16] forcing periods",
            });
        }
        opts.validate()?;
        Ok(Self {
            model,
            turns,
            cycle,
            opts,
        })
    }
}

impl BranchSolver for PhiSolver<'_> {
    type Error = HbError;

    fn method(&self) -> String {
        let turns = self.turns;
        if self.cycle == 1 {
            format!("hb_phi_turns_{turns}")
        } else {
            format!("hb_phi_turns_{turns}_cycle_{}", self.cycle)
        }
    }

    fn names(&self) -> Names {
        Names {
            dofs: vec!["y".into()],
            outputs: isolator_outputs::NAMES
                .iter()
                .map(|s| s.to_string())
                .collect(),
            limits: vec!["dead_point".into()],
        }
    }

    fn starts_at_range_ends(&self) -> bool {
        self.turns == 0 && self.cycle == 1
    }

    fn branch(
        &self,
        start: &Start,
        direction: f64,
        request: &BranchRequest,
    ) -> Result<ResponseBranch, HbError> {
        request.validate()?;
        let (model, turns, cycle) = (self.model, self.turns, self.cycle);
        let omega0 = start.omega();
        let guess = |h: usize| match start {
            Start::Guess {
                amplitude, sine, ..
            } if cycle > 1 => guess_from_state(model, turns, cycle, h, omega0, (*amplitude, *sine)),
            Start::Guess {
                amplitude, sine, ..
            } => first_guess(model, turns, h, omega0, Some((*amplitude, *sine))),
            Start::State { state, .. } | Start::Switch { state, .. } => super::resize(state, 1, h),
            Start::Linear { .. } => first_guess(model, turns, h, omega0, None),
        };
        let mut b = trace_segments(
            &|h| Ok(PhiBalance::new(model, turns, h)?.with_cycle(cycle)),
            &guess,
            start,
            direction,
            request,
            &self.opts,
        )?;
        b.cycle = cycle;
        Ok(b)
    }
}
