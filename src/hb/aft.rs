//! Harmonic balance of a forced oscillator with alternating frequency-time (AFT) evaluation.
//!
//! Unknowns x = [c0, a1, b1, ..., aH, bH] of y(theta) = c0 + sum_k a_k cos(k theta) +
//! b_k sin(k theta), theta = Omega tau. The residual is the projection of
//! y'' + 2 xi y' + y + g(y, y', y'') - F cos(theta) on the same harmonics: linear terms exactly in
//! the frequency domain, g by sampling N points per period and a real FFT. The Jacobian is the
//! exact derivative of this discrete residual: the spectra of dg/dy, dg/dy', dg/dy'' convolved
//! with each basis function (circular indices), O(H^2) after three FFTs.
//!
//! Oversampling: N = 8 (H + 1), about four times the 2H + 1 samples that
//! Nyquist needs. g is rational in y, so it has harmonics of every order and aliasing never
//! vanishes; with N >= 8(H + 1) the first harmonics that fold back onto the retained ones are
//! those above 7H, whose share is far below the truncation error at H, and the Jacobian's
//! convolution (which reaches 2H) stays alias-free as well.

use std::sync::Arc;

use faer::Mat;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

use super::HbError;
use crate::model::ForcedOscillator;

type C = Complex<f64>;

/// Samples per period for H harmonics (see the module documentation).
pub fn samples_for(harmonics: usize) -> usize {
    (8 * (harmonics + 1)).max(16)
}

/// Harmonic balance workspace for one oscillator and one H: FFT plans and every buffer.
pub struct HarmonicBalance<'m, O: ForcedOscillator> {
    /// The oscillator.
    pub model: &'m O,
    h: usize,
    n: usize,
    fft: Transform,
    /// Time samples of g, dg/dy, dg/dv, dg/da, dg/dOmega (FFT inputs, overwritten by it).
    time: [Vec<f64>; 5],
    /// Samples of y, dy/dtheta, d2y/dtheta2.
    y: Vec<f64>,
    yt: Vec<f64>,
    ytt: Vec<f64>,
    /// Normalised spectra of g, dg/dy, dg/dv, dg/da and dg/dOmega.
    sg: Vec<C>,
    sgy: Vec<C>,
    sgv: Vec<C>,
    sga: Vec<C>,
    sgo: Vec<C>,
    /// Two-sided spectra of dg/dy, dg/da, dg/dv on harmonics -2H..2H, for the Jacobian.
    ext: [Vec<C>; 3],
}

impl<'m, O: ForcedOscillator> HarmonicBalance<'m, O> {
    /// A workspace for `harmonics` harmonics (H >= 1) with the default oversampling.
    pub fn new(model: &'m O, harmonics: usize) -> Result<Self, HbError> {
        Self::with_samples(model, harmonics, samples_for(harmonics))
    }

    /// A workspace with an explicit number of samples per period (even, >= 2H + 2).
    pub fn with_samples(model: &'m O, harmonics: usize, samples: usize) -> Result<Self, HbError> {
        // 1024 harmonics already mean a 2049-square dense Jacobian (34 MB).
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
        let m = samples / 2 + 1;
        Ok(Self {
            model,
            h: harmonics,
            n: samples,
            fft: Transform::new(samples),
            time: std::array::from_fn(|_| vec![0.0; samples]),
            y: vec![0.0; samples],
            yt: vec![0.0; samples],
            ytt: vec![0.0; samples],
            sg: vec![C::default(); m],
            sgy: vec![C::default(); m],
            sgv: vec![C::default(); m],
            sga: vec![C::default(); m],
            sgo: vec![C::default(); m],
            ext: std::array::from_fn(|_| vec![C::default(); 4 * harmonics + 1]),
        })
    }

    /// Number of harmonics H.
    pub fn harmonics(&self) -> usize {
        self.h
    }

    /// Number of unknowns 2H + 1.
    pub fn dim(&self) -> usize {
        2 * self.h + 1
    }

    /// Samples per period N.
    pub fn samples(&self) -> usize {
        self.n
    }

    /// Inverse real FFT of the coefficients scaled by (i k)^order into `out`.
    fn synth(&mut self, x: &[f64], order: u32, which: u8) {
        let out = match which {
            0 => &mut self.y,
            1 => &mut self.yt,
            _ => &mut self.ytt,
        };
        self.fft.synth(x, self.h, order, out);
    }

    /// Forward real FFT of time buffer `which`, normalised by 1/N, into its spectrum.
    fn analyse(&mut self, which: u8) {
        let input = &mut self.time[which as usize];
        let out = match which {
            0 => &mut self.sg,
            1 => &mut self.sgy,
            2 => &mut self.sgv,
            3 => &mut self.sga,
            _ => &mut self.sgo,
        };
        self.fft.analyse(input, out);
    }

    /// Samples y, y', y'' at the current coefficients and checks them against the stroke.
    fn sample(&mut self, x: &[f64], omega: f64) -> Result<(), HbError> {
        if x.iter().any(|v| !v.is_finite()) || !omega.is_finite() {
            return Err(HbError::NotFinite { omega });
        }
        self.synth(x, 0, 0);
        self.synth(x, 1, 1);
        self.synth(x, 2, 2);
        if let Some((lo, hi)) = self.model.stroke() {
            for &y in &self.y {
                if !(y > lo && y < hi) {
                    return Err(HbError::BeyondDeadPoint { omega, y });
                }
            }
        }
        Ok(())
    }

    /// Writes the linear part and the projection of the sampled g (in `sg`) into r.
    fn assemble_residual(&self, x: &[f64], omega: f64, r: &mut [f64]) {
        let xi = self.model.xi();
        r[0] = x[0] + self.sg[0].re;
        for k in 1..=self.h {
            let (a, b) = (x[2 * k - 1], x[2 * k]);
            let kw = k as f64 * omega;
            let d = 1.0 - kw * kw;
            r[2 * k - 1] = d * a + 2.0 * xi * kw * b + 2.0 * self.sg[k].re;
            r[2 * k] = d * b - 2.0 * xi * kw * a - 2.0 * self.sg[k].im;
        }
        r[1] -= self.model.forcing_at(omega);
    }

    /// The HB residual at coefficients x and frequency omega.
    pub fn residual(&mut self, x: &[f64], omega: f64, r: &mut [f64]) -> Result<(), HbError> {
        self.sample(x, omega)?;
        for i in 0..self.n {
            let (y, v, a) = (self.y[i], omega * self.yt[i], omega * omega * self.ytt[i]);
            self.time[0][i] = self.model.nonlinear(y, v, a).g;
        }
        self.analyse(0);
        self.assemble_residual(x, omega, r);
        check_finite(r, omega)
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
        self.sample(x, omega)?;
        let n = self.n;
        // Sample g and its partials once, then one FFT each.
        for i in 0..n {
            let (y, v, a) = (self.y[i], omega * self.yt[i], omega * omega * self.ytt[i]);
            let p = self.model.nonlinear(y, v, a);
            self.time[0][i] = p.g;
            self.time[1][i] = p.dy;
            self.time[2][i] = p.dv;
            self.time[3][i] = p.da;
            // dg/dOmega, since v = Omega y_theta and a = Omega^2 y_thetatheta.
            self.time[4][i] = p.dv * self.yt[i] + 2.0 * omega * p.da * self.ytt[i];
        }
        for pass in 0..5u8 {
            self.analyse(pass);
        }
        self.assemble_residual(x, omega, r);
        check_finite(r, omega)?;

        let xi = self.model.xi();
        let h = self.h;
        let dim = self.dim();
        let [sgy, sga, sgv] = [&self.sgy, &self.sga, &self.sgv];
        convolution_jacobian([sgy, sga, sgv], n, h, omega, &mut self.ext, jx);
        // Linear part.
        jx[(0, 0)] += 1.0;
        for k in 1..=h {
            let kw = k as f64 * omega;
            let d = 1.0 - kw * kw;
            jx[(2 * k - 1, 2 * k - 1)] += d;
            jx[(2 * k - 1, 2 * k)] += 2.0 * xi * kw;
            jx[(2 * k, 2 * k - 1)] -= 2.0 * xi * kw;
            jx[(2 * k, 2 * k)] += d;
        }
        // dr/dOmega.
        jw[0] = self.sgo[0].re;
        for k in 1..=h {
            let (a, b) = (x[2 * k - 1], x[2 * k]);
            let kf = k as f64;
            jw[2 * k - 1] = -2.0 * kf * kf * omega * a + 2.0 * xi * kf * b + 2.0 * self.sgo[k].re;
            jw[2 * k] = -2.0 * kf * kf * omega * b - 2.0 * xi * kf * a - 2.0 * self.sgo[k].im;
        }
        jw[1] -= self.model.forcing_slope(omega);
        debug_assert_eq!(jx.nrows(), dim);
        Ok(())
    }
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
