//! Harmonic balance of a forced system of N degrees of freedom with alternating
//! frequency-time (AFT) evaluation.
//!
//! Unknowns: for each degree of freedom j (in order), the coefficients
//! [c0, a1, b1, ..., aH, bH] of q_j(theta) = c0 + sum_k a_k cos(k theta) + b_k sin(k theta),
//! theta = Omega tau, so x has N (2H + 1) entries, one block per degree of freedom. The
//! residual is the projection of M q'' + C q' + K q + g(q, q', q'') - f on the same harmonics:
//! the linear part exactly in the frequency domain, g by sampling N_s points per period and a
//! real FFT. The Jacobian is the exact derivative of this discrete residual: block (i, j) holds
//! the spectra of dg_i/dq_j, dg_i/dq'_j, dg_i/dq''_j convolved with each basis function
//! (circular indices), O(H^2) after three FFTs, computed only for the pairs the model couples.
//!
//! Oversampling: N_s = 8 (H + 1), about four times the 2H + 1 samples that Nyquist needs. g is
//! rational in q for a crank inerter, so it has harmonics of every order and aliasing never
//! vanishes; with N_s >= 8(H + 1) the first harmonics that fold back onto the retained ones are
//! those above 7H, whose share is far below the truncation error at H, and the Jacobian's
//! convolution (which reaches 2H) stays alias-free as well.

use std::sync::Arc;

use faer::Mat;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

use super::HbError;
use crate::model::{ForcedSystem, Forcing, LimitSpec, LinearPart, NonlinearTerms};

type C = Complex<f64>;

/// Samples per period for H harmonics (see the module documentation).
pub fn samples_for(harmonics: usize) -> usize {
    (8 * (harmonics + 1)).max(16)
}

/// The limits of a model as (lower, upper, (dof, coefficient) terms) of q, for the AFT's
/// domain check.
type Bounds = Vec<(f64, f64, Vec<(usize, f64)>)>;

/// Harmonic balance workspace for one system and one H: FFT plans and every buffer.
pub struct HarmonicBalance<'m, S: ForcedSystem + ?Sized> {
    /// The system.
    pub model: &'m S,
    dofs: usize,
    h: usize,
    /// Forcing periods per response period P: the series is in psi = theta / P, its
    /// fundamental Omega / P, the forcing its harmonic P.
    cycle: usize,
    n: usize,
    fft: Transform,
    linear: LinearPart,
    couplings: Vec<(usize, usize)>,
    bounds: Bounds,
    forcing: Forcing,
    slope: Forcing,
    terms: NonlinearTerms,
    /// Samples (per dof) of q, dq/dtheta, d2q/dtheta2.
    q: Vec<Vec<f64>>,
    qt: Vec<Vec<f64>>,
    qtt: Vec<Vec<f64>>,
    /// Per-instant scratch of the sampled state (dof-sized).
    at: [Vec<f64>; 3],
    /// Time samples and normalised half spectra of g_i and dg_i/dOmega (per dof).
    g_time: Vec<Vec<f64>>,
    g_spec: Vec<Vec<C>>,
    go_time: Vec<Vec<f64>>,
    go_spec: Vec<Vec<C>>,
    /// Per coupling: time samples and spectra of dg/dq, dg/da, dg/dv.
    p_time: Vec<[Vec<f64>; 3]>,
    p_spec: Vec<[Vec<C>; 3]>,
    /// Two-sided spectra on harmonics -2H..2H, for the Jacobian.
    ext: [Vec<C>; 3],
    /// A (2H + 1)-square block of the Jacobian.
    block: Mat<f64>,
    /// Whether `sample_partials` also takes the mean of tr(M_e^-1 C_e) (for Hill's method): from
    /// the first call of [`HarmonicBalance::hill`] on, so that every later Jacobian can serve
    /// Hill's method at its point.
    want_trace: bool,
    /// The (x, omega) of the last Jacobian and the Jacobian itself, for Hill's method at the
    /// same point (continuation's tangent evaluates it at the converged solution just before
    /// the point is described); None after a sampling without the trace.
    last_jacobian: Option<(Vec<f64>, f64, Mat<f64>)>,
    /// Scratch of [`damping_trace`] (2 N^2 numbers).
    trace_scratch: Vec<f64>,
    /// That mean, from the last sampling that took it.
    damping_trace: Option<f64>,
    /// The start of the next Hill search: the last solution's eigenvectors.
    pub(super) hill_start: Vec<f64>,
}

impl<'m, S: ForcedSystem + ?Sized> HarmonicBalance<'m, S> {
    /// A workspace for `harmonics` harmonics (H >= 1) with the default oversampling.
    pub fn new(model: &'m S, harmonics: usize) -> Result<Self, HbError> {
        Self::with_samples(model, harmonics, samples_for(harmonics))
    }

    /// A workspace with an explicit number of samples per period (even, >= 2H + 2).
    pub fn with_samples(model: &'m S, harmonics: usize, samples: usize) -> Result<Self, HbError> {
        let dofs = model.dofs();
        // 1024 harmonics already mean a 2049-square dense Jacobian per degree of freedom.
        if harmonics == 0 || harmonics > 1024 {
            return Err(HbError::InvalidOption {
                field: "harmonics",
                value: harmonics as f64,
                allowed: "[1, 1024]",
            });
        }
        if !samples.is_multiple_of(2) || samples < 2 * harmonics + 2 {
            return Err(HbError::InvalidOption {
                field: "samples",
                value: samples as f64,
                allowed: "even and >= 2H + 2",
            });
        }
        if dofs == 0 || dofs * (2 * harmonics + 1) > 20_000 {
            return Err(HbError::InvalidOption {
                field: "harmonics",
                value: harmonics as f64,
                allowed: "at most 20000 unknowns N (2H + 1) in all",
            });
        }
        let half = samples / 2 + 1;
        let couplings = model.couplings();
        let zeros = |m: usize| vec![0.0; m];
        let spec = || vec![C::default(); half];
        Ok(Self {
            model,
            dofs,
            h: harmonics,
            cycle: 1,
            n: samples,
            fft: Transform::new(samples),
            linear: model.linear(),
            bounds: limit_bounds(&model.limits()),
            forcing: Forcing::zeros(dofs),
            slope: Forcing::zeros(dofs),
            terms: NonlinearTerms::new(dofs),
            q: vec![zeros(samples); dofs],
            qt: vec![zeros(samples); dofs],
            qtt: vec![zeros(samples); dofs],
            at: std::array::from_fn(|_| zeros(dofs)),
            g_time: vec![zeros(samples); dofs],
            g_spec: vec![spec(); dofs],
            go_time: vec![zeros(samples); dofs],
            go_spec: vec![spec(); dofs],
            p_time: couplings
                .iter()
                .map(|_| std::array::from_fn(|_| zeros(samples)))
                .collect(),
            p_spec: couplings
                .iter()
                .map(|_| std::array::from_fn(|_| spec()))
                .collect(),
            couplings,
            ext: std::array::from_fn(|_| vec![C::default(); 4 * harmonics + 1]),
            block: Mat::zeros(2 * harmonics + 1, 2 * harmonics + 1),
            want_trace: false,
            last_jacobian: None,
            trace_scratch: Vec::new(),
            damping_trace: None,
            hill_start: Vec::new(),
        })
    }

    /// Responses that repeat after `cycle` forcing periods P (1 to H: the forcing is the
    /// series' harmonic P); every `omega` taken is still the forcing frequency.
    pub fn with_cycle(mut self, cycle: usize) -> Result<Self, HbError> {
        if cycle == 0 || cycle > self.h {
            return Err(HbError::InvalidOption {
                field: "cycle",
                value: cycle as f64,
                allowed: "[1, H]: the forcing must be one of the harmonics",
            });
        }
        self.cycle = cycle;
        // A Jacobian kept for Hill's method was of the old fundamental.
        self.last_jacobian = None;
        Ok(self)
    }

    /// Forcing periods per response period.
    pub fn cycle(&self) -> usize {
        self.cycle
    }

    /// The series' fundamental Omega / P at the forcing frequency omega.
    pub fn fundamental(&self, omega: f64) -> f64 {
        omega / self.cycle as f64
    }

    /// Number of harmonics H.
    pub fn harmonics(&self) -> usize {
        self.h
    }

    /// Number of degrees of freedom N.
    pub fn dofs(&self) -> usize {
        self.dofs
    }

    /// Number of unknowns N (2H + 1).
    pub fn dim(&self) -> usize {
        self.dofs * (2 * self.h + 1)
    }

    /// Samples per period.
    pub fn samples(&self) -> usize {
        self.n
    }

    /// Samples q, dq/dtheta, d2q/dtheta2 of every degree of freedom at the coefficients x, and
    /// checks them against the model's limits.
    fn sample(&mut self, x: &[f64], omega: f64) -> Result<(), HbError> {
        if x.iter().any(|v| !v.is_finite()) || !omega.is_finite() {
            return Err(HbError::NotFinite { omega });
        }
        let m = 2 * self.h + 1;
        for j in 0..self.dofs {
            let xj = &x[j * m..(j + 1) * m];
            self.fft.synth(xj, self.h, 0, &mut self.q[j]);
            self.fft.synth(xj, self.h, 1, &mut self.qt[j]);
            self.fft.synth(xj, self.h, 2, &mut self.qtt[j]);
        }
        for (lo, hi, terms) in &self.bounds {
            for i in 0..self.n {
                let s: f64 = terms.iter().map(|(j, c)| c * self.q[*j][i]).sum();
                if !(s > *lo && s < *hi) {
                    return Err(HbError::BeyondDeadPoint { omega, y: s });
                }
            }
        }
        Ok(())
    }

    /// Evaluates the model at sample i (q, v = w q_psi, a = w^2 q_psipsi, w = Omega / P).
    fn evaluate(&mut self, i: usize, omega: f64) {
        let w = self.fundamental(omega);
        let w2 = w * w;
        for j in 0..self.dofs {
            self.at[0][j] = self.q[j][i];
            self.at[1][j] = w * self.qt[j][i];
            self.at[2][j] = w2 * self.qtt[j][i];
        }
        let [q, v, a] = &self.at;
        self.model.nonlinear(q, v, a, &mut self.terms);
    }

    /// Writes the linear part, the projection of the sampled g (in `g_spec`) and the forcing
    /// (at harmonic P) into r.
    fn assemble_residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) {
        let (nd, h, p) = (self.dofs, self.h, self.cycle);
        let m = 2 * h + 1;
        let w = self.fundamental(omega);
        let lin = &self.linear;
        self.model.forcing(omega, &mut self.forcing);
        for i in 0..nd {
            let ri = &mut r[i * m..(i + 1) * m];
            let g = &self.g_spec[i];
            ri[0] = g[0].re;
            for k in 1..=h {
                ri[2 * k - 1] = 2.0 * g[k].re;
                ri[2 * k] = -2.0 * g[k].im;
            }
            for j in 0..nd {
                let (mm, cc, kk) = (
                    lin.mass[i * nd + j],
                    lin.damping[i * nd + j],
                    lin.stiffness[i * nd + j],
                );
                if mm == 0.0 && cc == 0.0 && kk == 0.0 {
                    continue;
                }
                let xj = &x[j * m..(j + 1) * m];
                ri[0] += kk * xj[0];
                for k in 1..=h {
                    let (a, b) = (xj[2 * k - 1], xj[2 * k]);
                    let kw = k as f64 * w;
                    let d = kk - kw * kw * mm;
                    ri[2 * k - 1] += d * a + cc * kw * b;
                    ri[2 * k] += d * b - cc * kw * a;
                }
            }
            ri[2 * p - 1] -= self.forcing.cos[i];
            ri[2 * p] -= self.forcing.sin[i];
        }
    }

    /// The HB residual at coefficients x and frequency omega.
    pub fn residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) -> Result<(), HbError> {
        self.sample(x, omega)?;
        for i in 0..self.n {
            self.evaluate(i, omega);
            for j in 0..self.dofs {
                self.g_time[j][i] = self.terms.g[j];
            }
        }
        for j in 0..self.dofs {
            self.fft.analyse(&mut self.g_time[j], &mut self.g_spec[j]);
        }
        self.assemble_residual(x, omega, r);
        check_finite(r, omega)
    }

    /// Samples g, its partials for every coupling and dg/dOmega, then one FFT each.
    fn sample_partials(&mut self, omega: f64) {
        let nd = self.dofs;
        let (w, p) = (self.fundamental(omega), self.cycle as f64);
        let mut trace = self.want_trace.then_some(0.0);
        for i in 0..self.n {
            self.evaluate(i, omega);
            let t = &self.terms;
            if let Some(sum) = trace.as_mut() {
                *sum += damping_trace(&self.linear, t, &mut self.trace_scratch);
            }
            for r in 0..nd {
                self.g_time[r][i] = t.g[r];
                // dg_r/dOmega, since v = (Omega / P) q_psi and a = (Omega / P)^2 q_psipsi.
                let mut go = 0.0;
                for j in 0..nd {
                    go += t.dv[r * nd + j] * self.qt[j][i]
                        + 2.0 * w * t.da[r * nd + j] * self.qtt[j][i];
                }
                self.go_time[r][i] = go / p;
            }
            for (c, &(r, j)) in self.couplings.iter().enumerate() {
                let p = &mut self.p_time[c];
                p[0][i] = t.dq[r * nd + j];
                p[1][i] = t.da[r * nd + j];
                p[2][i] = t.dv[r * nd + j];
            }
        }
        self.damping_trace = trace.map(|s| s / self.n as f64).filter(|m| m.is_finite());
        for r in 0..nd {
            self.fft.analyse(&mut self.g_time[r], &mut self.g_spec[r]);
            self.fft.analyse(&mut self.go_time[r], &mut self.go_spec[r]);
        }
        for c in 0..self.couplings.len() {
            for k in 0..3 {
                self.fft
                    .analyse(&mut self.p_time[c][k], &mut self.p_spec[c][k]);
            }
        }
    }

    /// Residual, Jacobian dr/dx and derivative dr/dOmega, exact for the discrete AFT.
    pub fn jacobian(
        &mut self,
        x: &[f64],
        omega: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jw: &mut [f64],
    ) -> Result<(), HbError> {
        let kept = self.last_jacobian.take();
        self.sample(x, omega)?;
        self.sample_partials(omega);
        self.assemble_residual(x, omega, r);
        check_finite(r, omega)?;
        let (_nd, h) = (self.dofs, self.h);
        let m = 2 * h + 1;
        let w = self.fundamental(omega);
        jx.fill(0.0);
        // Nonlinear blocks, only where the model couples.
        for c in 0..self.couplings.len() {
            let (i, j) = self.couplings[c];
            let [sy, sa, sv] = &self.p_spec[c];
            convolution_jacobian([sy, sa, sv], self.n, h, w, &mut self.ext, &mut self.block);
            jx.as_mut()
                .submatrix_mut(i * m, j * m, m, m)
                .copy_from(&self.block);
        }
        self.add_linear_jacobian(w, jx);
        self.omega_derivative(x, omega, jw);
        // Kept in the last one's storage where it fits.
        self.last_jacobian = self.want_trace.then(|| match kept {
            Some((mut kx, _, mut kj)) if kj.nrows() == jx.nrows() && kx.len() == x.len() => {
                kx.copy_from_slice(x);
                kj.copy_from(&*jx);
                (kx, omega, kj)
            }
            _ => (x.to_vec(), omega, jx.clone()),
        });
        Ok(())
    }

    /// Adds the linear part's blocks (K - (k w)^2 M, +-k w C) to jx, w the fundamental.
    fn add_linear_jacobian(&self, w: f64, jx: &mut Mat<f64>) {
        let (nd, h) = (self.dofs, self.h);
        let m = 2 * h + 1;
        let lin = &self.linear;
        for i in 0..nd {
            for j in 0..nd {
                let (mm, cc, kk) = (
                    lin.mass[i * nd + j],
                    lin.damping[i * nd + j],
                    lin.stiffness[i * nd + j],
                );
                let (ri, cj) = (i * m, j * m);
                jx[(ri, cj)] += kk;
                for k in 1..=h {
                    let kw = k as f64 * w;
                    let d = kk - kw * kw * mm;
                    jx[(ri + 2 * k - 1, cj + 2 * k - 1)] += d;
                    jx[(ri + 2 * k - 1, cj + 2 * k)] += cc * kw;
                    jx[(ri + 2 * k, cj + 2 * k - 1)] -= cc * kw;
                    jx[(ri + 2 * k, cj + 2 * k)] += d;
                }
            }
        }
    }

    /// dr/dOmega: the linear part's, the sampled g's (in `go_spec`) and the forcing's slope.
    fn omega_derivative(&mut self, x: &[f64], omega: f64, jw: &mut [f64]) {
        let (nd, h, p) = (self.dofs, self.h, self.cycle);
        let m = 2 * h + 1;
        let (w, pf) = (self.fundamental(omega), self.cycle as f64);
        self.model.forcing_slope(omega, &mut self.slope);
        let lin = &self.linear;
        for i in 0..nd {
            let wi = &mut jw[i * m..(i + 1) * m];
            let g = &self.go_spec[i];
            wi[0] = g[0].re;
            for k in 1..=h {
                wi[2 * k - 1] = 2.0 * g[k].re;
                wi[2 * k] = -2.0 * g[k].im;
            }
            for j in 0..nd {
                let (mm, cc) = (lin.mass[i * nd + j], lin.damping[i * nd + j]);
                let xj = &x[j * m..(j + 1) * m];
                for k in 1..=h {
                    let (a, b) = (xj[2 * k - 1], xj[2 * k]);
                    // d/dOmega = (1 / P) d/dw.
                    let kf = k as f64;
                    wi[2 * k - 1] += (-2.0 * kf * kf * w * mm * a + cc * kf * b) / pf;
                    wi[2 * k] += (-2.0 * kf * kf * w * mm * b - cc * kf * a) / pf;
                }
            }
            wi[2 * p - 1] -= self.slope.cos[i];
            wi[2 * p] -= self.slope.sin[i];
        }
    }
}

impl<S: ForcedSystem + ?Sized> HarmonicBalance<'_, S> {
    /// The matrices of Hill's quadratic eigenvalue problem at the solution x
    /// ([`super::hill`]): J0 = dR/dx, J1 = 2 P(M_e) D + P(C_e), J2 = P(M_e).
    pub fn hill(&mut self, x: &[f64], omega: f64) -> Result<super::hill::HillMatrices, HbError> {
        let (nd, h, dim) = (self.dofs, self.h, self.dim());
        let m = 2 * h + 1;
        let w = self.fundamental(omega);
        // The Jacobian at x if the last one was taken there (with the trace and the partials'
        // spectra J1 and J2 need), else a new one.
        let reuse = matches!(&self.last_jacobian, Some((lx, lw, _)) if lx == x && *lw == omega);
        let j0 = if reuse {
            self.last_jacobian.as_ref().expect("matched").2.clone()
        } else {
            let mut j0 = Mat::zeros(dim, dim);
            let (mut r, mut jw) = (vec![0.0; dim], vec![0.0; dim]);
            self.want_trace = true;
            self.jacobian(x, omega, &mut r, &mut j0, &mut jw)?;
            j0
        };
        let (mut j1, mut j2) = (Mat::zeros(dim, dim), Mat::zeros(dim, dim));
        let zero = vec![C::default(); self.n / 2 + 1];
        for c in 0..self.couplings.len() {
            let (i, j) = self.couplings[c];
            for (slot, target) in [(1, &mut j2), (2, &mut j1)] {
                let f = &self.p_spec[c][slot];
                convolution_jacobian(
                    [f, &zero, &zero],
                    self.n,
                    h,
                    w,
                    &mut self.ext,
                    &mut self.block,
                );
                let mut t = target.as_mut().submatrix_mut(i * m, j * m, m, m);
                for a in 0..m {
                    for b in 0..m {
                        t[(a, b)] += self.block[(a, b)];
                    }
                }
            }
        }
        let lin = &self.linear;
        for i in 0..nd {
            for j in 0..nd {
                for d in 0..m {
                    j2[(i * m + d, j * m + d)] += lin.mass[i * nd + j];
                    j1[(i * m + d, j * m + d)] += lin.damping[i * nd + j];
                }
            }
        }
        super::hill::add_inertia_derivative(&mut j1, &j2, nd, h, w);
        Ok(super::hill::HillMatrices {
            j0,
            j1,
            j2,
            dofs: nd,
            harmonics: h,
            omega: w,
            damping_trace: self.damping_trace,
        })
    }
}

/// tr(M_e^-1 C_e) at one instant, M_e = M + dg/dq'', C_e = C + dg/dq' (Liouville's formula
/// for Hill's exponents), from the variational coefficients the monodromy uses; NaN if M_e is
/// singular there.
fn damping_trace(lin: &LinearPart, t: &NonlinearTerms, scratch: &mut Vec<f64>) -> f64 {
    let n = lin.n;
    if n == 1 {
        return (lin.damping[0] + t.dv[0]) / (lin.mass[0] + t.da[0]);
    }
    // M_e and the columns of C_e, solved as the monodromy's variational coefficients are (each
    // column by the same operations), without the stiffness's columns.
    scratch.clear();
    scratch.resize(2 * n * n, 0.0);
    let (me, cols) = scratch.split_at_mut(n * n);
    for (e, m) in me.iter_mut().enumerate() {
        *m = lin.mass[e] + t.da[e];
    }
    for r in 0..n {
        for j in 0..n {
            cols[j * n + r] = lin.damping[r * n + j] + t.dv[r * n + j];
        }
    }
    if !crate::model::system::solve_dense_columns(n, me, cols) {
        return f64::NAN;
    }
    (0..n).map(|j| cols[j * n + j]).sum()
}

/// The limits as bounds on linear combinations of q.
fn limit_bounds(limits: &[LimitSpec]) -> Bounds {
    limits
        .iter()
        .map(|l| (l.lower, l.upper, l.signal.q.clone()))
        .collect()
}

/// Real FFT plans and buffers for N samples per period: synthesis of a Fourier series and its
/// theta-derivatives, analysis of a sampled signal.
pub(crate) struct Transform {
    n: usize,
    fwd: Arc<dyn RealToComplex<f64>>,
    inv: Arc<dyn ComplexToReal<f64>>,
    spec: Vec<C>,
    scratch_f: Vec<C>,
    scratch_i: Vec<C>,
}

impl Transform {
    /// Plans for n (even) samples.
    pub(crate) fn new(n: usize) -> Self {
        let mut planner = RealFftPlanner::<f64>::new();
        let fwd = planner.plan_fft_forward(n);
        let inv = planner.plan_fft_inverse(n);
        Self {
            n,
            scratch_f: fwd.make_scratch_vec(),
            scratch_i: inv.make_scratch_vec(),
            fwd,
            inv,
            spec: vec![C::default(); n / 2 + 1],
        }
    }

    /// The `order`-th theta-derivative of the series x (h harmonics) at the n phases, into out.
    pub(crate) fn synth(&mut self, x: &[f64], h: usize, order: u32, out: &mut [f64]) {
        fill_spectrum(x, h, order, &mut self.spec);
        // The spectrum is Hermitian by construction (real DC, zero Nyquist), so this cannot fail.
        let _ = self
            .inv
            .process_with_scratch(&mut self.spec, out, &mut self.scratch_i);
    }

    /// The half spectrum of the samples in `input` (overwritten), normalised by 1/n, into out.
    pub(crate) fn analyse(&mut self, input: &mut [f64], out: &mut [C]) {
        let _ = self
            .fwd
            .process_with_scratch(input, out, &mut self.scratch_f);
        let s = 1.0 / self.n as f64;
        out.iter_mut().for_each(|c| *c *= s);
    }
}

/// The normalised complex coefficient of harmonic m (any integer) of a signal sampled at n
/// points, from its half spectrum s.
#[inline]
fn coef(s: &[C], n: usize, m: i64) -> C {
    let n = n as i64;
    // |m| <= 2H <= N/2 with the default oversampling: no wrap-around.
    let m = if m.abs() <= n / 2 { m } else { m.rem_euclid(n) };
    let m = if m > n / 2 { m - n } else { m };
    if m >= 0 {
        s[m as usize]
    } else {
        s[(-m) as usize].conj()
    }
}

/// Writes into jx the exact Jacobian, with respect to the coefficients x, of the harmonic
/// projection of a sampled signal s(q, q', q'') (q' = Omega dq/dtheta, q'' = Omega^2
/// d2q/dtheta2), given the normalised half spectra of ds/dq, ds/dq'' and ds/dq' (in that
/// order): each basis function convolved with them (circular indices). `ext` is scratch of
/// 4H + 1 entries each.
pub(crate) fn convolution_jacobian(
    spectra: [&[C]; 3],
    n: usize,
    h: usize,
    omega: f64,
    ext: &mut [Vec<C>; 3],
    jx: &mut Mat<f64>,
) {
    // Two-sided spectra on harmonics -2H..2H (offset 2H).
    let off = 2 * h as i64;
    for m in -off..=off {
        let i = (m + off) as usize;
        for (e, s) in ext.iter_mut().zip(spectra) {
            e[i] = coef(s, n, m);
        }
    }
    let [ey, ea, ev] = &*ext;
    let o = 2 * h;
    // Column of c0: ds/dq itself.
    for j in 0..=h {
        put(jx, j, 0, ey[o + j]);
    }
    let inv_2i = C::new(0.0, -0.5);
    for k in 1..=h {
        let kw = k as f64 * omega;
        let k2w2 = kw * kw;
        for j in 0..=h {
            let (m, p) = (o + j - k, o + j + k);
            let wm = ey[m] - ea[m] * k2w2;
            let wp = ey[p] - ea[p] * k2w2;
            let (gvm, gvp) = (ev[m], ev[p]);
            // a_k: W cos(k theta) - k Omega G_v sin(k theta)
            let pa = (wm + wp) * 0.5 - (gvm - gvp) * inv_2i * kw;
            // b_k: W sin(k theta) + k Omega G_v cos(k theta)
            let pb = (wm - wp) * inv_2i + (gvm + gvp) * (0.5 * kw);
            put(jx, j, 2 * k - 1, pa);
            put(jx, j, 2 * k, pb);
        }
    }
}

/// Writes the harmonic-j projection z (complex coefficient) into rows of column `col`.
fn put(jx: &mut Mat<f64>, j: usize, col: usize, z: C) {
    if j == 0 {
        jx[(0, col)] = z.re;
    } else {
        jx[(2 * j - 1, col)] = 2.0 * z.re;
        jx[(2 * j, col)] = -2.0 * z.im;
    }
}

/// An error naming the frequency if any residual is not finite.
pub(crate) fn check_finite(r: &[f64], omega: f64) -> Result<(), HbError> {
    if r.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(HbError::NotFinite { omega })
    }
}

/// Exact evaluation of a band-limited Fourier series on a grid of m phases by an inverse real FFT
/// with a cached plan: y, dy/dtheta and d2y/dtheta2 at theta_i = 2 pi i / m.
pub struct Dense {
    fft: Transform,
    /// y at the grid phases.
    pub y: Vec<f64>,
    /// dy/dtheta at the grid phases.
    pub yt: Vec<f64>,
    /// d2y/dtheta2 at the grid phases.
    pub ytt: Vec<f64>,
}

impl Dense {
    /// A grid of m phases (rounded up to an even number).
    pub fn new(m: usize) -> Self {
        let m = m.max(4).next_multiple_of(2);
        Self {
            fft: Transform::new(m),
            y: vec![0.0; m],
            yt: vec![0.0; m],
            ytt: vec![0.0; m],
        }
    }

    /// Number of grid phases.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True if the grid is empty (never: at least 4 phases).
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Evaluates the series with coefficients x (H must be below m / 2).
    pub fn eval(&mut self, x: &[f64]) {
        let h = ((x.len() - 1) / 2).min(self.len() / 2 - 1);
        self.fft.synth(x, h, 0, &mut self.y);
        self.fft.synth(x, h, 1, &mut self.yt);
        self.fft.synth(x, h, 2, &mut self.ytt);
    }
}

/// The half spectrum of the `order`-th theta-derivative of the series x (H harmonics), scaled
/// for an unnormalised inverse real FFT: Z_0 = c0, Z_k = (i k)^order (a_k - i b_k) / 2.
fn fill_spectrum(x: &[f64], h: usize, order: u32, spec: &mut [C]) {
    spec.iter_mut().for_each(|c| *c = C::default());
    if order == 0 {
        spec[0] = C::new(x[0], 0.0);
    }
    for k in 1..=h {
        let z = C::new(x[2 * k - 1], -x[2 * k]) * 0.5;
        let ik = C::new(0.0, k as f64);
        spec[k] = match order {
            0 => z,
            1 => z * ik,
            _ => z * ik * ik,
        };
    }
}
