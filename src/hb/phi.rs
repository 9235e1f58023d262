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
//! equation R_a d'' + R_v d' + R_phi d = 0 ([`super::floquet`]).

use faer::Mat;
use realfft::num_complex::Complex;

use super::aft::{check_finite, convolution_jacobian, samples_for, Dense, Transform};
use super::{floquet, with_harmonics, BalanceProblem, HbError, HbOptions};
use crate::continuation;
use crate::model::CrankAngleIsolator;
use crate::periodic::{self, FrcRequest};
use crate::response::{FrequencyResponse, ResponseBranch, ResponsePoint};

type C = Complex<f64>;

/// Harmonic-balance workspace for the crank angle with H harmonics.
pub struct PhiBalance<'m> {
    model: &'m CrankAngleIsolator,
    turns: f64,
    cycle: usize,
    h: usize,
    n: usize,
    fft: Transform,
    /// Samples of q, dq/dtheta, d2q/dtheta2.
    q: [Vec<f64>; 3],
    /// Time samples of R, dR/dphi, dR/dphi'', dR/dphi', dR/dOmega (overwritten by the FFT).
    time: [Vec<f64>; 5],
    /// Their normalised half spectra.
    spec: [Vec<C>; 5],
    ext: [Vec<C>; 3],
}

impl<'m> PhiBalance<'m> {
    /// A workspace for `harmonics` harmonics (H in [1, 1024]) and `turns` turns per period.
    pub fn new(
        model: &'m CrankAngleIsolator,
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
            q: std::array::from_fn(|_| vec![0.0; n]),
            time: std::array::from_fn(|_| vec![0.0; n]),
            spec: std::array::from_fn(|_| vec![C::default(); n / 2 + 1]),
            ext: std::array::from_fn(|_| vec![C::default(); 4 * harmonics + 1]),
        })
    }

    /// Responses that repeat after `cycle` forcing periods (at least 1); `turns` then counts
    /// the turns per response period.
    pub fn with_cycle(mut self, cycle: usize) -> Self {
        self.cycle = cycle.max(1);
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
        for i in 0..self.n {
            let psi = i as f64 * dt;
            let (q, qt, qtt) = (self.q[0][i], self.q[1][i], self.q[2][i]);
            let p = self
                .model
                .partials(k * psi + q, w * (k + qt), w * w * qtt, cycle * psi);
            self.time[0][i] = p.r;
            if partials {
                self.time[1][i] = p.d_phi;
                self.time[2][i] = p.d_a;
                self.time[3][i] = p.d_v;
                // phi' = w (K + q_psi), phi'' = w^2 q_psipsi with w = Omega / P.
                self.time[4][i] = (p.d_v * (k + qt) + 2.0 * w * p.d_a * qtt) / cycle;
            }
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
}

/// Harmonics 0..H of a normalised half spectrum as [c0, a1, b1, ...].
fn project(s: &[C], h: usize, r: &mut [f64]) {
    r[0] = s[0].re;
    for k in 1..=h {
        r[2 * k - 1] = 2.0 * s[k].re;
        r[2 * k] = -2.0 * s[k].im;
    }
}

/// The largest value of f near theta (a grid maximum, spacing dt), by golden-section search on
/// [theta - dt, theta + dt]; keeps the grid value if the search finds nothing larger.
fn refine_max(theta: f64, dt: f64, grid_value: f64, f: impl Fn(f64) -> f64) -> f64 {
    crate::numeric::golden_max(theta - dt, theta + dt, 1e-10, |t| Some((f(t), ())))
        .map_or(grid_value, |(_, v, _)| v.max(grid_value))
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
/// them) at omega, on the grid of `dense`.
pub fn outputs(
    model: &CrankAngleIsolator,
    turns: i32,
    cycle: usize,
    x: &[f64],
    omega: f64,
    dense: &mut Dense,
    stability: bool,
) -> ResponsePoint {
    let k = turns as f64;
    let (p, w) = (cycle.max(1) as f64, omega / cycle.max(1) as f64);
    let fe = model.f_e;
    dense.eval(x);
    let m = dense.len();
    let dt = std::f64::consts::TAU / m as f64;
    let (mut phis, mut ft, mut ys) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    let (mut kk, mut cc) = (Vec::with_capacity(m), Vec::with_capacity(m));
    let (mut re, mut im, mut force_peak) = (0.0, 0.0, 0.0f64);
    for i in 0..m {
        let psi = i as f64 * dt;
        let theta = p * psi;
        let phi = k * psi + dense.y[i];
        let (v, a) = (w * (k + dense.yt[i]), w * w * dense.ytt[i]);
        let (y, yv, ya) = model.slider(phi, v, a);
        // F_T = F cos(theta) - Y'' (eq 33 with eq 32); F_I = F_T - 2 xi Y' - Y.
        let t = fe * theta.cos() - ya;
        re += t * theta.cos();
        im += t * theta.sin();
        force_peak = force_peak.max((t - 2.0 * model.xi * yv - y).abs());
        (phis[i], ft[i], ys[i]) = (phi, t, y);
        if stability {
            let d = model.partials(phi, v, a, theta);
            kk.push(d.d_phi / d.d_a);
            cc.push(d.d_v / d.d_a);
        }
    }
    let at = |t: f64| slider_at(model, k, x, w, t);
    let (i, v) = super::argmax(ft.iter().map(|f| f.abs()));
    let sg = ft[i].signum();
    let tr_peak = refine_max(i as f64 * dt, dt, v, |t| {
        sg * (fe * (p * t).cos() - at(t)[2])
    }) / fe;
    let (i, v) = super::argmax(ys.iter().copied());
    let y_max = refine_max(i as f64 * dt, dt, v, |t| at(t)[0]);
    let (i, v) = super::argmax(ys.iter().map(|y| -y));
    let y_min = -refine_max(i as f64 * dt, dt, v, |t| -at(t)[0]);
    // The monodromy over the whole response period 2 pi / w.
    let fl = if stability {
        floquet::floquet_from_coefficients(&kk, &cc, w)
    } else {
        None
    };
    let (lo, hi) = (
        model.position(0.0).y,
        model.position(std::f64::consts::PI).y,
    );
    ResponsePoint {
        omega,
        tr_peak,
        tr_h1: 2.0 * f64::hypot(re, im) / m as f64 / fe,
        y_max,
        y_min,
        upper_dead_point_distance: Some(hi - y_max),
        lower_dead_point_distance: Some(y_min - lo),
        inerter_force_peak: force_peak,
        stable: fl.as_ref().is_some_and(|f| f.stable()),
        multipliers: fl.map(|f| f.multipliers).unwrap_or_default(),
        harmonics: (x.len() - 1) / 2,
        tail_share: Some(super::tail_share(x)),
        motion: Some(CrankAngleIsolator::motion(&phis, turns)),
        state: x.to_vec(),
    }
}

impl super::Balance for PhiBalance<'_> {
    fn dim(&self) -> usize {
        PhiBalance::dim(self)
    }
    fn samples(&self) -> usize {
        self.n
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
    fn outputs(&self, x: &[f64], omega: f64, dense: &mut Dense, stability: bool) -> ResponsePoint {
        outputs(
            self.model,
            self.turns as i32,
            self.cycle,
            x,
            omega,
            dense,
            stability,
        )
    }
}

/// Crank-angle harmonic balance as a continuation problem in Omega (no dead-point limits: phi
/// goes over them).
pub type PhiHbProblem<'m> = BalanceProblem<PhiBalance<'m>>;

impl<'m> PhiHbProblem<'m> {
    /// A problem with H harmonics and `turns` turns per period; `steps` RK4 steps per period for
    /// the monodromy (0: max(2N, 1024)).
    pub fn new(
        model: &'m CrankAngleIsolator,
        turns: i32,
        harmonics: usize,
        steps: usize,
    ) -> Result<Self, HbError> {
        Ok(Self::from_balance(
            PhiBalance::new(model, turns, harmonics)?,
            None,
            steps,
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

/// Every branch over the request's range in the crank angle with `turns` turns per period, by
/// harmonic balance. Starts are (omega, amplitude = phi(0), sine = dphi/dtheta(0)), as for
/// shooting in phi; a turning crank is traced from its starts only. The request's dead-point
/// margin is not used.
pub fn frequency_response(
    model: &CrankAngleIsolator,
    req: &FrcRequest,
    opts: &HbOptions,
    turns: i32,
) -> Result<FrequencyResponse, HbError> {
    subharmonic_response(model, req, opts, turns, 1)
}

/// As [`frequency_response`] for responses that repeat after `cycle` forcing periods, with
/// `turns` whole turns per response period, traced from the request's starts (states on the
/// response, e.g. a sweep's q0, dq0, from which the first guess is integrated) when cycle > 1.
pub fn subharmonic_response(
    model: &CrankAngleIsolator,
    req: &FrcRequest,
    opts: &HbOptions,
    turns: i32,
    cycle: usize,
) -> Result<FrequencyResponse, HbError> {
    if !(1..=16).contains(&cycle) {
        return Err(HbError::InvalidOption {
            field: "cycle",
            value: cycle as f64,
            allowed: "[1, 16] forcing periods",
        });
    }
    req.validate()?;
    opts.continuation.validate()?;
    let trace = |h: usize, omega0: f64, start: Option<(f64, f64)>, dir: f64| {
        let balance = PhiBalance::new(model, turns, h)?.with_cycle(cycle);
        let mut problem = BalanceProblem::from_balance(balance, None, opts.stability_steps)
            .with_stability(opts.stability);
        let mut copts = opts.continuation.clone();
        copts.p_min = req.omega_min;
        copts.p_max = req.omega_max;
        let x0 = match start {
            Some(state) if cycle > 1 => guess_from_state(model, turns, cycle, h, omega0, state),
            _ => first_guess(model, turns, h, omega0, start),
        };
        let branch = continuation::trace(&mut problem, &x0, omega0, dir, &copts)?;
        Ok::<ResponseBranch, HbError>(periodic::convert(&branch, h, None))
    };
    let run = |omega0: f64, start: Option<(f64, f64)>, dir: f64| {
        with_harmonics(opts.harmonics, |h| trace(h, omega0, start, dir))
    };
    let branches = periodic::assemble_turning(req, turns != 0 || cycle > 1, run)?;
    Ok(FrequencyResponse {
        method: if cycle == 1 {
            format!("hb_phi_turns_{turns}")
        } else {
            format!("hb_phi_turns_{turns}_cycle_{cycle}")
        },
        omega_min: req.omega_min,
        omega_max: req.omega_max,
        dead_point_margin: 0.0,
        branches,
    })
}
