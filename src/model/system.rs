//! The one problem definition every periodic solver takes: a forced mechanical system with N
//! degrees of freedom,
//!
//!   M q'' + C q' + K q + g(q, q', q'') = f_c(Omega) cos(theta) + f_s(Omega) sin(theta),
//!
//! theta = Omega tau, with a constant linear part (M, C, K), a nonlinear force g and its exact
//! partial derivatives, and a harmonic forcing per degree of freedom. What is observed of a
//! response (a transmissibility, an element's force) and where the model's domain ends (a crank
//! inerter's dead points) are what the model declares ([`OutputSpec`], [`LimitSpec`]); the
//! solvers evaluate them without knowing what they mean.
//!
//! A single-degree-of-freedom oscillator implements the smaller [`super::ForcedOscillator`]
//! and is a `ForcedSystem` with N = 1 through a blanket implementation; a mechanical network
//! ([`super::network`]) implements it directly.

/// The constant linear part of a system: mass, damping and stiffness matrices (N x N,
/// row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearPart {
    /// N.
    pub n: usize,
    /// M (row-major).
    pub mass: Vec<f64>,
    /// C (row-major).
    pub damping: Vec<f64>,
    /// K (row-major).
    pub stiffness: Vec<f64>,
}

impl LinearPart {
    /// Zero matrices for N degrees of freedom.
    pub fn zeros(n: usize) -> Self {
        Self {
            n,
            mass: vec![0.0; n * n],
            damping: vec![0.0; n * n],
            stiffness: vec![0.0; n * n],
        }
    }
}

/// The nonlinear force g at one instant and its partial derivatives dg_i/dq_j, dg_i/dq'_j,
/// dg_i/dq''_j (N x N, row-major): a workspace the model fills.
#[derive(Debug, Clone, PartialEq)]
pub struct NonlinearTerms {
    /// g (N values).
    pub g: Vec<f64>,
    /// dg/dq.
    pub dq: Vec<f64>,
    /// dg/dq'.
    pub dv: Vec<f64>,
    /// dg/dq''.
    pub da: Vec<f64>,
}

impl NonlinearTerms {
    /// A zeroed workspace for N degrees of freedom.
    pub fn new(n: usize) -> Self {
        Self {
            g: vec![0.0; n],
            dq: vec![0.0; n * n],
            dv: vec![0.0; n * n],
            da: vec![0.0; n * n],
        }
    }

    /// Sets every entry to zero (models then add their contributions).
    pub fn clear(&mut self) {
        for v in [&mut self.g, &mut self.dq, &mut self.dv, &mut self.da] {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
    }
}

/// The forcing amplitudes at one frequency: f(theta) = cos * cos(theta) + sin * sin(theta) per
/// degree of freedom.
#[derive(Debug, Clone, PartialEq)]
pub struct Forcing {
    /// Amplitudes of cos(theta).
    pub cos: Vec<f64>,
    /// Amplitudes of sin(theta).
    pub sin: Vec<f64>,
}

impl Forcing {
    /// Zero forcing on N degrees of freedom.
    pub fn zeros(n: usize) -> Self {
        Self {
            cos: vec![0.0; n],
            sin: vec![0.0; n],
        }
    }
}

/// A quantity observed at every instant of a response: linear in the displacements,
/// velocities and accelerations and in the forcing's phase, plus multiples of the model's own
/// nonlinear signals (e.g. an element's force, [`ForcedSystem::nonlinear_signal`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Signal {
    /// (degree of freedom, coefficient) of q.
    pub q: Vec<(usize, f64)>,
    /// (degree of freedom, coefficient) of q' (d/dtau).
    pub v: Vec<(usize, f64)>,
    /// (degree of freedom, coefficient) of q''.
    pub a: Vec<(usize, f64)>,
    /// Coefficient of cos(theta).
    pub cos: f64,
    /// Coefficient of sin(theta).
    pub sin: f64,
    /// (signal index, coefficient) of the model's nonlinear signals.
    pub nonlinear: Vec<(usize, f64)>,
}

impl Signal {
    /// The displacement of one degree of freedom.
    pub fn displacement(dof: usize) -> Self {
        Self {
            q: vec![(dof, 1.0)],
            ..Self::default()
        }
    }

    /// True if the signal is linear in the motion (no nonlinear signal), so solvers may
    /// evaluate it exactly from the displacement's series.
    pub fn is_linear(&self) -> bool {
        self.nonlinear.is_empty()
    }

    /// The value at one instant (q, q', q'') and phase theta; `model` supplies the nonlinear
    /// signals.
    pub fn value<S: ForcedSystem + ?Sized>(
        &self,
        model: &S,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        theta: f64,
    ) -> f64 {
        let terms = &self.nonlinear;
        self.value_with_terms(q, v, a, theta.sin_cos(), |j| {
            model.nonlinear_signal(terms[j].0, q, v, a)
        })
    }

    /// As [`Signal::value`] with the phase given as (sin theta, cos theta) and the value of the
    /// model's nonlinear signal of this signal's j-th nonlinear term as `nonlinear(j)`: for
    /// callers that tabulate the phases over a grid and evaluate each nonlinear signal once for
    /// all the outputs that share it.
    pub fn value_with_terms(
        &self,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        (s, c): (f64, f64),
        nonlinear: impl Fn(usize) -> f64,
    ) -> f64 {
        let lin = |terms: &[(usize, f64)], x: &[f64]| -> f64 {
            terms.iter().map(|(i, c)| c * x[*i]).sum()
        };
        let mut out = lin(&self.q, q) + lin(&self.v, v) + lin(&self.a, a);
        out += self.cos * c + self.sin * s;
        for (j, (_, coef)) in self.nonlinear.iter().enumerate() {
            out += coef * nonlinear(j);
        }
        out
    }
}

/// What an output reports of its signal over a period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Statistic {
    /// The largest |signal| over the period.
    PeakAbs,
    /// The amplitude of the signal's first harmonic (at the forcing frequency).
    FirstHarmonic,
}

/// An output a model declares: `statistic` of `signal` times `scale` (e.g. the peak of the
/// force transmitted to the base over the force amplitude, a transmissibility).
#[derive(Debug, Clone, PartialEq)]
pub struct OutputSpec {
    /// Name in results and data files (e.g. "tr_peak").
    pub name: String,
    /// The observed quantity.
    pub signal: Signal,
    /// What is taken of it.
    pub statistic: Statistic,
    /// Factor applied to the statistic.
    pub scale: f64,
}

/// A limit of the model's domain: `signal` (linear in q) must stay strictly inside
/// (lower, upper), e.g. a crank inerter's slider between its dead points. A response that
/// comes within a margin of an end ends its branch there.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitSpec {
    /// Name in results (e.g. "dead_point").
    pub name: String,
    /// The limited quantity (linear in q only).
    pub signal: Signal,
    /// Lower end.
    pub lower: f64,
    /// Upper end.
    pub upper: f64,
}

impl LimitSpec {
    /// The interval kept `margin` (a share of the half-width) away from either end.
    pub fn usable(&self, margin: f64) -> (f64, f64) {
        let m = margin * 0.5 * (self.upper - self.lower);
        (self.lower + m, self.upper - m)
    }
}

/// What every periodic solver needs from a forced mechanical system (see the module
/// documentation for the equation).
pub trait ForcedSystem: Send + Sync {
    /// Number of degrees of freedom N.
    fn dofs(&self) -> usize;

    /// The linear part M, C, K (constant).
    fn linear(&self) -> LinearPart;

    /// Fills g and its partials at displacements q, velocities v and accelerations a.
    fn nonlinear(&self, q: &[f64], v: &[f64], a: &[f64], out: &mut NonlinearTerms);

    /// The pairs (i, j) for which dg_i/d(q, q', q'')_j may be non-zero (default: every pair);
    /// solvers skip the others.
    fn couplings(&self) -> Vec<(usize, usize)> {
        let n = self.dofs();
        (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).collect()
    }

    /// Fills the forcing amplitudes at frequency omega.
    fn forcing(&self, omega: f64, out: &mut Forcing);

    /// Fills d(forcing amplitudes)/d omega (default zero: a force of constant amplitude).
    fn forcing_slope(&self, _omega: f64, out: &mut Forcing) {
        out.cos.iter_mut().for_each(|x| *x = 0.0);
        out.sin.iter_mut().for_each(|x| *x = 0.0);
    }

    /// The outputs the model declares (default none: every response reports each degree of
    /// freedom's extremes anyway).
    fn outputs(&self) -> Vec<OutputSpec> {
        Vec::new()
    }

    /// The limits of the model's domain (default none).
    fn limits(&self) -> Vec<LimitSpec> {
        Vec::new()
    }

    /// The model's nonlinear signal k at one instant (default 0), for outputs.
    fn nonlinear_signal(&self, _k: usize, _q: &[f64], _v: &[f64], _a: &[f64]) -> f64 {
        0.0
    }

    /// Names of the degrees of freedom in results (default "y" for one, "q1", "q2", ...).
    fn dof_names(&self) -> Vec<String> {
        match self.dofs() {
            1 => vec!["y".into()],
            n => (1..=n).map(|i| format!("q{i}")).collect(),
        }
    }

    /// The accelerations a solving the equation of motion at (q, v), phase theta and frequency
    /// omega, for g affine in a (as every mechanical element is): (M + dg/da) a = f - C v - K q
    /// - g(q, v, 0). Returns false if the effective mass is singular there.
    fn acceleration(
        &self,
        q: &[f64],
        v: &[f64],
        theta: f64,
        omega: f64,
        work: &mut AccelerationWork,
        a: &mut [f64],
    ) -> bool {
        let n = self.dofs();
        work.ensure(self);
        a.iter_mut().for_each(|x| *x = 0.0);
        self.nonlinear(q, v, a, &mut work.terms);
        self.forcing(omega, &mut work.forcing);
        let (s, c) = theta.sin_cos();
        let lin = &work.linear;
        let m = &mut work.matrix;
        for i in 0..n {
            let mut rhs = work.forcing.cos[i] * c + work.forcing.sin[i] * s - work.terms.g[i];
            for j in 0..n {
                rhs -= lin.damping[i * n + j] * v[j] + lin.stiffness[i * n + j] * q[j];
                m[i * n + j] = lin.mass[i * n + j] + work.terms.da[i * n + j];
            }
            a[i] = rhs;
        }
        solve_dense(n, m, a)
    }
}

/// The system linearised about rest (q = q' = q'' = 0): its linear part plus the nonlinear
/// elements' partials there (for an inerter, its inertance at the rest position).
pub fn rest_linearisation<S: ForcedSystem + ?Sized>(model: &S) -> LinearPart {
    let n = model.dofs();
    let mut lin = model.linear();
    let mut t = NonlinearTerms::new(n);
    let zero = vec![0.0; n];
    model.nonlinear(&zero, &zero, &zero, &mut t);
    for e in 0..n * n {
        lin.mass[e] += t.da[e];
        lin.damping[e] += t.dv[e];
        lin.stiffness[e] += t.dq[e];
    }
    lin
}

/// The undamped natural frequencies of the system linearised about rest, ascending: the
/// square roots of the eigenvalues of K x = w^2 M x (by the Cholesky factor of M and faer's
/// symmetric eigenvalues). None if the mass matrix is not positive definite; a negative
/// eigenvalue (an unstable rest) gives NaN.
pub fn natural_frequencies<S: ForcedSystem + ?Sized>(model: &S) -> Option<Vec<f64>> {
    let lin = rest_linearisation(model);
    let n = lin.n;
    let sym = |v: &[f64]| faer::Mat::from_fn(n, n, |i, j| 0.5 * (v[i * n + j] + v[j * n + i]));
    let chol = sym(&lin.mass).llt(faer::Side::Lower).ok()?;
    let l = chol.L();
    // A = L^-1 K L^-T by forward substitution on the columns, twice (K is symmetric).
    let forward = |b: &faer::Mat<f64>| {
        let mut x = b.clone();
        for c in 0..n {
            for i in 0..n {
                let s: f64 = (0..i).map(|k| l[(i, k)] * x[(k, c)]).sum();
                x[(i, c)] = (x[(i, c)] - s) / l[(i, i)];
            }
        }
        x
    };
    let x = forward(&sym(&lin.stiffness));
    let a = forward(&x.transpose().to_owned());
    let lambda = sym_values(&a)?;
    Some(lambda.into_iter().map(f64::sqrt).collect())
}

/// The eigenvalues of a (numerically) symmetric matrix, ascending.
fn sym_values(a: &faer::Mat<f64>) -> Option<Vec<f64>> {
    let n = a.nrows();
    let s = faer::Mat::from_fn(n, n, |i, j| 0.5 * (a[(i, j)] + a[(j, i)]));
    s.self_adjoint_eigenvalues(faer::Side::Lower).ok()
}

/// The steady response of the system linearised about rest (q = q' = q'' = 0, its nonlinear
/// partials there included) at frequency omega: per degree of freedom (a, b) of
/// q = a cos(theta) + b sin(theta). A first guess for continuation at small amplitude.
pub fn linear_response<S: ForcedSystem + ?Sized>(model: &S, omega: f64) -> Vec<(f64, f64)> {
    let n = model.dofs();
    let lin = rest_linearisation(model);
    let mut f = Forcing::zeros(n);
    model.forcing(omega, &mut f);
    // (K_e - Omega^2 M_e + i Omega C_e) X = f_c - i f_s with q = Re(X e^(i theta)), X = a - i b,
    // as a real system of 2N.
    let w2 = omega * omega;
    let mut m = vec![0.0; 4 * n * n];
    let dim = 2 * n;
    for i in 0..n {
        for j in 0..n {
            let e = i * n + j;
            let re = lin.stiffness[e] - w2 * lin.mass[e];
            let im = omega * lin.damping[e];
            m[i * dim + j] = re;
            m[i * dim + n + j] = -im;
            m[(n + i) * dim + j] = im;
            m[(n + i) * dim + n + j] = re;
        }
    }
    let mut rhs: Vec<f64> = f
        .cos
        .iter()
        .copied()
        .chain(f.sin.iter().map(|s| -s))
        .collect();
    if !solve_dense(dim, &mut m, &mut rhs) {
        return vec![(0.0, 0.0); n];
    }
    (0..n).map(|j| (rhs[j], -rhs[n + j])).collect()
}

/// Scratch space for [`ForcedSystem::acceleration`].
#[derive(Debug, Clone, PartialEq)]
pub struct AccelerationWork {
    linear: LinearPart,
    terms: NonlinearTerms,
    forcing: Forcing,
    matrix: Vec<f64>,
    ready: bool,
}

impl AccelerationWork {
    /// A workspace for a system of N degrees of freedom (filled at first use).
    pub fn new(n: usize) -> Self {
        Self {
            linear: LinearPart::zeros(n),
            terms: NonlinearTerms::new(n),
            forcing: Forcing::zeros(n),
            matrix: vec![0.0; n * n],
            ready: false,
        }
    }

    fn ensure<S: ForcedSystem + ?Sized>(&mut self, model: &S) {
        if !self.ready {
            self.linear = model.linear();
            self.ready = true;
        }
    }
}

/// The 2N right-hand sides [K + g_q | C + g_v] of the variational matrix into `cols` (column j
/// of K + g_q at `cols[j N..]`, column j of C + g_v at `cols[(N + j) N..]`), for
/// [`solve_dense_columns`] against M_e; [`unpack_columns`] reads the solutions back.
pub fn pack_columns(lin: &LinearPart, t: &NonlinearTerms, cols: &mut [f64]) {
    let n = lin.n;
    for r in 0..n {
        for j in 0..n {
            cols[j * n + r] = lin.stiffness[r * n + j] + t.dq[r * n + j];
            cols[(n + j) * n + r] = lin.damping[r * n + j] + t.dv[r * n + j];
        }
    }
}

/// The solved columns of [`pack_columns`] as row-major N x N matrices k and c.
pub fn unpack_columns(n: usize, cols: &[f64], k: &mut [f64], c: &mut [f64]) {
    for r in 0..n {
        for j in 0..n {
            k[r * n + j] = cols[j * n + r];
            c[r * n + j] = cols[(n + j) * n + r];
        }
    }
}

/// Solves m x = b in place (m row-major n x n, overwritten) by Gaussian elimination with partial
/// pivoting; false if m is singular. For the small effective-mass matrices of time integration.
pub fn solve_dense(n: usize, m: &mut [f64], b: &mut [f64]) -> bool {
    solve_dense_columns(n, m, &mut b[..n])
}

/// Solves m X = B in place for the columns of B, each n consecutive numbers of `b` (m row-major
/// n x n, overwritten), with one elimination of m; false if m is singular. Each column gets
/// exactly the operations [`solve_dense`] would apply to it alone.
pub fn solve_dense_columns(n: usize, m: &mut [f64], b: &mut [f64]) -> bool {
    if n == 0 {
        return true;
    }
    let k = b.len() / n;
    if n == 1 {
        if m[0] == 0.0 || !m[0].is_finite() {
            return false;
        }
        b.iter_mut().for_each(|v| *v /= m[0]);
        return true;
    }
    for col in 0..n {
        let p = (col..n)
            .max_by(|&i, &j| m[i * n + col].abs().total_cmp(&m[j * n + col].abs()))
            .unwrap_or(col);
        if m[p * n + col] == 0.0 || !m[p * n + col].is_finite() {
            return false;
        }
        if p != col {
            for j in 0..n {
                m.swap(p * n + j, col * n + j);
            }
            (0..k).for_each(|c| b.swap(c * n + p, c * n + col));
        }
        let d = m[col * n + col];
        for r in col + 1..n {
            let f = m[r * n + col] / d;
            if f != 0.0 {
                for j in col..n {
                    m[r * n + j] -= f * m[col * n + j];
                }
                (0..k).for_each(|c| b[c * n + r] -= f * b[c * n + col]);
            }
        }
    }
    for x in b.chunks_exact_mut(n) {
        for r in (0..n).rev() {
            let s: f64 = (r + 1..n).map(|j| m[r * n + j] * x[j]).sum();
            x[r] = (x[r] - s) / m[r * n + r];
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_solved_together_equal_each_solved_alone_and_solve_the_system() {
        // A 4 x 4 matrix that needs pivoting (zero leading entry), three right-hand sides.
        let n = 4;
        let m0: Vec<f64> = (0..n * n)
            .map(|e| {
                if e == 0 {
                    0.0
                } else {
                    ((e * 7 % 11) as f64 - 5.0) / 3.0
                }
            })
            .collect();
        let b0: Vec<f64> = (0..3 * n).map(|e| (e as f64 * 0.37).sin()).collect();
        let mut together = b0.clone();
        assert!(solve_dense_columns(n, &mut m0.clone(), &mut together));
        for (c, x) in together.chunks_exact(n).enumerate() {
            let mut alone = b0[c * n..(c + 1) * n].to_vec();
            assert!(solve_dense(n, &mut m0.clone(), &mut alone));
            assert_eq!(x, &alone[..], "column {c}");
            for r in 0..n {
                let mx: f64 = (0..n).map(|j| m0[r * n + j] * x[j]).sum();
                assert!((mx - b0[c * n + r]).abs() < 1e-12, "column {c}, row {r}");
            }
        }
        let mut singular = vec![1.0, 2.0, 2.0, 4.0];
        assert!(!solve_dense_columns(
            2,
            &mut singular,
            &mut [1.0, 1.0, 0.0, 1.0]
        ));
    }
}
