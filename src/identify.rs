//! Identification of a crank inerter from a device test (the paper's section 5.1.1): x_B0, the
//! crankshaft's own inertia I_m0 and the Coulomb friction f_c fitted to measured time,
//! displacement and force (acceleration optional) by nonlinear least squares, with standard
//! errors.
//!
//! Model (eqs 16, 24, 26): F = (m0 R^2/2 + I_m0) [a(x) x'' + b(x) x'^2] + f_c sgn(x'), with the
//! geometry (r, l, x_B0) of eqs 4-9. F is linear in I_m0 and f_c and nonlinear in x_B0; the fit
//! is Levenberg-Marquardt on all three (the x_B0 column of the Jacobian by central differences).
//! Without an acceleration column, velocity and acceleration come from a local cubic
//! least-squares fit (quintic) of the displacement (Savitzky-Golay) over a window of samples. Standard
//! errors are sqrt(diag(s^2 (J^T J)^-1)) with s^2 = SSR / (n - 3): they assume independent force
//! noise and exact kinematics.
//!
//! ```
//! use crank_inerter::identify::{identify, IdentifyOptions, TestData};
//! use crank_inerter::model::{device::simulate_test, CrankDevice, CrankGeometry, FrictionLaw,
//!                            HarmonicMotion};
//!
//! // A noise-free 12 mm, 2 Hz test of a device with known x_B0, I_m0 and f_c, fitted back.
//! let geometry = CrankGeometry::new(0.015, 0.1, 0.0995).unwrap();
//! let device = CrankDevice::new(geometry, 1.787, 0.13, 2.1e-3, 6.0).unwrap();
//! let motion = HarmonicMotion::new(0.012, 2.0, &device).unwrap();
//! let rec = simulate_test(&device, &motion, 3, 400, FrictionLaw::Coulomb);
//! let data = TestData { t: rec.t.clone(), x: rec.x.clone(),
//!                       f: rec.force.iter().map(|p| p.total).collect(), a: Some(rec.acc.clone()) };
//! let opts = IdentifyOptions { r: 0.015, l: 0.1, flywheel_mass: 1.787, flywheel_radius: 0.13,
//!                              x_b0_guess: None, half_window: None };
//! let fit = identify(&data, &opts).unwrap();
//! // x_B0 to 1e-6 m (it comes out within 1e-8); f_c within 0.1 N of 6 (5.94 from this record).
//! assert!((fit.x_b0 - 0.0995).abs() < 1e-6 && (fit.friction - 6.0).abs() < 0.1);
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::model::{CrankDevice, CrankGeometry, FrictionLaw, ModelError};

/// Errors of identification: the data file, the options, the fit.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum IdentifyError {
    /// The CSV is malformed: which line and column, and what is wrong.
    #[error("{source_name}: line {line}, column `{column}`: {message}")]
    Csv {
        /// The data's name (file path).
        source_name: String,
        /// 1-based line number (the header is line 1).
        line: usize,
        /// The column.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// A required column is missing.
    #[error("{source_name}: no column `{column}` in the header (found: {found}); need t, x, f and optionally a")]
    MissingColumn {
        /// The data's name.
        source_name: String,
        /// The missing column.
        column: String,
        /// The header as read.
        found: String,
    },
    /// Too few samples to fit three parameters.
    #[error("{source_name}: {rows} data rows; at least {needed} are needed")]
    TooFewRows {
        /// The data's name.
        source_name: String,
        /// Rows read.
        rows: usize,
        /// Rows needed.
        needed: usize,
    },
    /// An option or a model parameter is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Two columns share a name.
    #[error("{source_name}: two columns are named `{column}`")]
    DuplicateColumn {
        /// The data's name.
        source_name: String,
        /// The repeated name.
        column: String,
    },
    /// The differentiation window cannot work for this record.
    #[error("`half_window` = {half_window} is outside the allowed range [{min}, {max}]: {why}")]
    Window {
        /// The half-window (samples).
        half_window: usize,
        /// Smallest allowed.
        min: usize,
        /// Largest allowed.
        max: usize,
        /// Why.
        why: &'static str,
    },
    /// The window cannot be chosen from the signal.
    #[error("the displacement does not complete one cycle in the record, so the differentiation window cannot be chosen from it: give `half_window` (samples)")]
    NoCycle,
    /// The fit converged to a parameter no device can have.
    #[error("the fit gives {parameter} = {} (standard error {}), which no device can have: check the flywheel mass and radius, the force's sign and units, the differentiation window, or give an acceleration column", crate::numeric::Num(*.value), crate::numeric::Num(*.se))]
    Unphysical {
        /// The parameter ("I_m0" or "f_c").
        parameter: &'static str,
        /// Its fitted value (SI).
        value: f64,
        /// Its standard error.
        se: f64,
    },
    /// The fit did not converge.
    #[error("the fit did not converge after {iterations} iterations (x_B0 = {x_b0}, residual rms {rms} N)")]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// Last x_B0 (m).
        x_b0: f64,
        /// Last residual rms (N).
        rms: f64,
    },
}

/// Measured device-test data (SI units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestData {
    /// Time (s), increasing.
    pub t: Vec<f64>,
    /// Displacement (m).
    pub x: Vec<f64>,
    /// Force (N).
    pub f: Vec<f64>,
    /// Acceleration (m/s^2), if measured.
    pub a: Option<Vec<f64>>,
}

/// Smallest number of rows accepted.
pub const MIN_ROWS: usize = 20;

impl TestData {
    /// Reads CSV text with a header naming the columns `t`, `x`, `f` and optionally `a` (any
    /// order, other columns ignored). `name` is used in messages.
    pub fn from_csv(text: &str, name: &str) -> Result<Self, IdentifyError> {
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .flexible(false)
            .from_reader(text.as_bytes());
        let header: Vec<String> = rdr
            .headers()
            .map_err(|e| IdentifyError::Csv {
                source_name: name.into(),
                line: 1,
                column: "(header)".into(),
                message: e.to_string(),
            })?
            .iter()
            .map(str::to_owned)
            .collect();
        if let Some((i, h)) = header
            .iter()
            .enumerate()
            .find(|(i, h)| header[..*i].contains(h))
        {
            let _ = i;
            return Err(IdentifyError::DuplicateColumn {
                source_name: name.into(),
                column: h.clone(),
            });
        }
        let col = |c: &str| -> Result<usize, IdentifyError> {
            header
                .iter()
                .position(|h| h == c)
                .ok_or_else(|| IdentifyError::MissingColumn {
                    source_name: name.into(),
                    column: c.into(),
                    found: header.join(","),
                })
        };
        let (it, ix, iff) = (col("t")?, col("x")?, col("f")?);
        let ia = header.iter().position(|h| h == "a");
        let mut d = TestData {
            t: Vec::new(),
            x: Vec::new(),
            f: Vec::new(),
            a: ia.map(|_| Vec::new()),
        };
        for (k, rec) in rdr.records().enumerate() {
            let line = k + 2;
            let rec = rec.map_err(|e| IdentifyError::Csv {
                source_name: name.into(),
                line: e.position().map_or(line, |p| p.line() as usize),
                column: "(row)".into(),
                message: e.to_string(),
            })?;
            let get = |i: usize| -> Result<f64, IdentifyError> {
                let s = rec.get(i).unwrap_or("");
                let bad = |message: String| IdentifyError::Csv {
                    source_name: name.into(),
                    line,
                    column: header[i].clone(),
                    message,
                };
                let v: f64 = s
                    .parse()
                    .map_err(|_| bad(format!("`{s}` is not a number")))?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(bad(format!("`{s}` is not a finite number")))
                }
            };
            let t = get(it)?;
            if let Some(&prev) = d.t.last() {
                if t <= prev {
                    return Err(IdentifyError::Csv {
                        source_name: name.into(),
                        line,
                        column: "t".into(),
                        message: format!("time {t} does not increase (previous {prev})"),
                    });
                }
            }
            d.t.push(t);
            d.x.push(get(ix)?);
            d.f.push(get(iff)?);
            if let (Some(i), Some(a)) = (ia, d.a.as_mut()) {
                a.push(get(i)?);
            }
        }
        if d.t.len() < MIN_ROWS {
            return Err(IdentifyError::TooFewRows {
                source_name: name.into(),
                rows: d.t.len(),
                needed: MIN_ROWS,
            });
        }
        Ok(d)
    }
}

/// What is known of the device, and the fit's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IdentifyOptions {
    /// Crank radius r (m).
    pub r: f64,
    /// Rod length l (m).
    pub l: f64,
    /// Flywheel mass m0 (kg).
    pub flywheel_mass: f64,
    /// Flywheel radius R (m).
    pub flywheel_radius: f64,
    /// Starting guess for x_B0 (m); default l.
    pub x_b0_guess: Option<f64>,
    /// Half-width (samples) of the Savitzky-Golay window that differentiates the displacement
    /// (default: a sixteenth of the points per cycle, found from the signal; at least 3, the
    /// quintic's need, and at most 512 and a quarter of the record).
    pub half_window: Option<usize>,
}

/// The identified parameters with their standard errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identified {
    /// x_B0 (m).
    pub x_b0: f64,
    /// Its standard error (m).
    pub x_b0_se: f64,
    /// Crankshaft inertia I_m0 (kg m^2).
    pub crankshaft_inertia: f64,
    /// Its standard error (kg m^2).
    pub crankshaft_inertia_se: f64,
    /// Coulomb friction f_c (N).
    pub friction: f64,
    /// Its standard error (N).
    pub friction_se: f64,
    /// Root-mean-square force residual (N).
    pub rms: f64,
    /// Samples used.
    pub samples: usize,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
    /// True if acceleration (and velocity) came from differentiating the displacement.
    pub differentiated: bool,
    /// Half-width of the differentiation window used (samples).
    pub half_window: usize,
    /// Samples per cycle of the displacement, as found in the record (None if it holds less
    /// than one cycle).
    pub points_per_cycle: Option<f64>,
}

/// Degree of the local polynomial used to differentiate the displacement.
const DEGREE: usize = 5;

/// Velocity and acceleration of samples x(t) by a local quintic least-squares fit over
/// 2 w + 1 samples (shrinking at the ends); the second derivative's bias is O(h^4). On a uniform
/// time grid the interior fits are one fixed convolution (cost N (2w + 1)); elsewhere each
/// sample has its own fit.
pub fn derivatives(t: &[f64], x: &[f64], w: usize) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    let mut v = vec![0.0; n];
    let mut a = vec![0.0; n];
    let uniform = n > 2 * w + 1 && {
        let h = (t[n - 1] - t[0]) / (n - 1) as f64;
        t.windows(2).all(|p| ((p[1] - p[0]) - h).abs() <= 1e-9 * h)
    };
    let interior = if uniform { w..n - w } else { 0..0 };
    if uniform {
        let h = (t[n - 1] - t[0]) / (n - 1) as f64;
        let (cv, ca) = convolution_weights(w, h);
        for i in interior.clone() {
            let win = &x[i - w..=i + w];
            v[i] = cv.iter().zip(win).map(|(c, x)| c * x).sum();
            a[i] = ca.iter().zip(win).map(|(c, x)| c * x).sum();
        }
    }
    for i in (0..n).filter(|i| !interior.contains(i)) {
        (v[i], a[i]) = local_fit(t, x, w, i);
    }
    (v, a)
}

/// The weights that give x'(t_i) and x''(t_i) from the 2w + 1 samples around t_i on a uniform
/// grid of step h: the local quintic fit's derivatives at its centre, as linear functionals of
/// the samples (unit impulses through the same normal equations).
fn convolution_weights(w: usize, h: f64) -> (Vec<f64>, Vec<f64>) {
    let m = 2 * w + 1;
    let ts: Vec<f64> = (0..m).map(|k| (k as f64 - w as f64) * h).collect();
    let mut cv = vec![0.0; m];
    let mut ca = vec![0.0; m];
    let mut e = vec![0.0; m];
    for k in 0..m {
        e[k] = 1.0;
        (cv[k], ca[k]) = local_fit(&ts, &e, w, w);
        e[k] = 0.0;
    }
    (cv, ca)
}

/// x'(t_i) and x''(t_i) by the local quintic fit over samples i - w ..= i + w (shrinking at the
/// ends of the record).
fn local_fit(t: &[f64], x: &[f64], w: usize, i: usize) -> (f64, f64) {
    const K: usize = DEGREE + 1;
    let n = t.len();
    {
        let lo = i.saturating_sub(w);
        let hi = (i + w).min(n - 1);
        // Normal equations of x ~ sum c_j s^j, s = (t - t_i) / scale.
        let scale = 0.5 * (t[hi] - t[lo]).max(f64::MIN_POSITIVE);
        let mut m = [[0.0f64; K]; K];
        let mut rhs = [0.0f64; K];
        for k in lo..=hi {
            let s = (t[k] - t[i]) / scale;
            let mut p = [1.0; K];
            for j in 1..K {
                p[j] = p[j - 1] * s;
            }
            for r in 0..K {
                rhs[r] += p[r] * x[k];
                for c in 0..K {
                    m[r][c] += p[r] * p[c];
                }
            }
        }
        let c = solve_small(m, rhs);
        (c[1] / scale, 2.0 * c[2] / (scale * scale))
    }
}

/// Samples per cycle of x: the mean spacing of its upward crossings of the mid-level, with a
/// hysteresis of a tenth of the range so that noise does not count as crossings. None if the
/// record holds less than one whole cycle.
pub fn points_per_cycle(x: &[f64]) -> Option<f64> {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let (mid, band) = (0.5 * (lo + hi), 0.05 * (hi - lo));
    if band.is_nan() || band <= 0.0 {
        return None;
    }
    let mut below = x.first().is_some_and(|v| *v < mid);
    let mut ups = Vec::new();
    for (i, &v) in x.iter().enumerate() {
        if below && v > mid + band {
            ups.push(i);
            below = false;
        } else if !below && v < mid - band {
            below = true;
        }
    }
    match ups.as_slice() {
        [first, .., last] => Some((last - first) as f64 / (ups.len() - 1) as f64),
        _ => None,
    }
}

/// Largest half-window accepted (the cost is N (2w + 1) on a uniform grid).
pub const MAX_HALF_WINDOW: usize = 512;

/// The differentiation window: given, or a sixteenth of a cycle; checked against what a quintic
/// fit over the record can do.
fn choose_window(
    data: &TestData,
    given: Option<usize>,
) -> Result<(usize, Option<f64>), IdentifyError> {
    let n = data.t.len();
    let ppc = points_per_cycle(&data.x);
    let max = (n / 4).clamp(3, MAX_HALF_WINDOW);
    let w = match (given, ppc) {
        (Some(w), _) => w,
        (None, Some(p)) => ((p / 16.0).round() as usize).clamp(3, max),
        (None, None) if data.a.is_some() => 3.min(max),
        (None, None) => return Err(IdentifyError::NoCycle),
    };
    let bad = |why| {
        Err(IdentifyError::Window {
            half_window: w,
            min: 3,
            max,
            why,
        })
    };
    if w < 3 {
        return bad("a quintic fit needs at least 6 samples, 2 w + 1 >= 7");
    }
    if w > max {
        return bad("at most a quarter of the record and 512 samples");
    }
    if let Some(p) = ppc {
        if 2.0 * w as f64 > 0.5 * p {
            return bad("a window wider than half a cycle smooths the motion away");
        }
    }
    Ok((w, ppc))
}

/// Gaussian elimination with partial pivoting of a small system (a singular pivot gives 0).
fn solve_small<const K: usize>(mut m: [[f64; K]; K], mut b: [f64; K]) -> [f64; K] {
    for col in 0..K {
        let p = (col..K)
            .max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))
            .unwrap_or(col);
        m.swap(col, p);
        b.swap(col, p);
        let d = m[col][col];
        if d == 0.0 {
            continue;
        }
        for r in col + 1..K {
            let f = m[r][col] / d;
            for c in col..K {
                m[r][c] -= f * m[col][c];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = [0.0; K];
    for r in (0..K).rev() {
        let s: f64 = (r + 1..K).map(|c| m[r][c] * x[c]).sum();
        x[r] = if m[r][r] != 0.0 {
            (b[r] - s) / m[r][r]
        } else {
            0.0
        };
    }
    x
}

/// Solves a 3 x 3 symmetric positive system; None if singular.
fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let inv = invert3(m)?;
    Some(std::array::from_fn(|i| {
        (0..3).map(|j| inv[i][j] * b[j]).sum()
    }))
}

fn invert3(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c = |i: usize, j: usize| {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
        m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]
    };
    let det: f64 = (0..3).map(|j| m[0][j] * c(0, j)).sum();
    if !(det.abs() > 0.0 && det.is_finite()) {
        return None;
    }
    Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| c(j, i) / det)
    }))
}

/// The force model of a test record for parameters p = (x_B0, I_m0, f_c): its residuals and
/// Jacobian, with the kinematics (v, a) fixed.
struct Fit<'a> {
    data: &'a TestData,
    opts: &'a IdentifyOptions,
    v: Vec<f64>,
    acc: Vec<f64>,
}

const LAW: FrictionLaw = FrictionLaw::Coulomb;

fn ssr(r: &[f64]) -> f64 {
    r.iter().map(|e| e * e).sum()
}

impl Fit<'_> {
    fn n(&self) -> usize {
        self.data.t.len()
    }

    fn flywheel(&self) -> f64 {
        0.5 * self.opts.flywheel_mass * self.opts.flywheel_radius.powi(2)
    }

    /// Residuals F_model - F; None if the data leave the stroke of this x_B0.
    fn residuals(&self, p: &[f64; 3]) -> Option<Vec<f64>> {
        let (o, d) = (self.opts, self.data);
        let g = CrankGeometry::new(o.r, o.l, p[0]).ok()?;
        let dev = CrankDevice {
            geometry: g,
            flywheel_mass: o.flywheel_mass,
            flywheel_radius: o.flywheel_radius,
            crankshaft_inertia: p[1],
            friction: p[2],
        };
        (0..self.n())
            .map(|i| {
                g.contains(d.x[i])
                    .then(|| dev.force(d.x[i], self.v[i], self.acc[i], LAW).total - d.f[i])
            })
            .collect()
    }

    /// a(x) x'' + b(x) x'^2 at every sample, the column of the inertia.
    fn inertia_term(&self, x_b0: f64) -> Option<Vec<f64>> {
        let g = CrankGeometry::new(self.opts.r, self.opts.l, x_b0).ok()?;
        (0..self.n())
            .map(|i| {
                let x = self.data.x[i];
                g.contains(x).then(|| {
                    let c = g.coefficients(x);
                    c.a * self.acc[i] + c.b * self.v[i] * self.v[i]
                })
            })
            .collect()
    }

    /// Rows of the Jacobian (x_B0 by central differences; I_m0 and f_c enter linearly).
    fn jacobian(&self, p: &[f64; 3]) -> Option<Vec<[f64; 3]>> {
        let h = 1e-7 * self.opts.r;
        let rp = self.residuals(&[p[0] + h, p[1], p[2]])?;
        let rm = self.residuals(&[p[0] - h, p[1], p[2]])?;
        let it = self.inertia_term(p[0])?;
        Some(
            (0..self.n())
                .map(|i| [(rp[i] - rm[i]) / (2.0 * h), it[i], LAW.sign(self.v[i])])
                .collect(),
        )
    }

    /// The start: the x_B0 guess, then I_m0 and f_c by linear least squares at that x_B0.
    fn start(&self) -> Result<[f64; 3], IdentifyError> {
        let x0 = self.opts.x_b0_guess.unwrap_or(self.opts.l);
        let mut p = [x0, 0.0, 0.0];
        let Some(j0) = self.jacobian(&p) else {
            return Err(ModelError::OutOfRange {
                field: "x_b0_guess",
                value: x0,
                allowed: "a value that keeps every measured x inside the stroke".into(),
            }
            .into());
        };
        let mut m = [[0.0; 2]; 2];
        let mut b = [0.0; 2];
        for (row, f) in j0.iter().zip(&self.data.f) {
            let rhs = f - self.flywheel() * row[1];
            for a in 0..2 {
                b[a] += row[a + 1] * rhs;
                for c in 0..2 {
                    m[a][c] += row[a + 1] * row[c + 1];
                }
            }
        }
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        if det.abs() > 0.0 {
            p[1] = (b[0] * m[1][1] - b[1] * m[0][1]) / det;
            p[2] = (m[0][0] * b[1] - m[1][0] * b[0]) / det;
        }
        Ok(p)
    }

    /// Levenberg-Marquardt from p: (parameters, residuals, iterations, converged).
    fn levenberg_marquardt(&self, mut p: [f64; 3]) -> ([f64; 3], Vec<f64>, usize, bool) {
        let mut r = self.residuals(&p).unwrap_or_default();
        let mut lambda = 1e-3;
        let mut iterations = 0;
        let mut converged = false;
        for it in 1..=200 {
            iterations = it;
            let Some(j) = self.jacobian(&p) else { break };
            let (jtj, jtr) = normal_equations(&j, &r);
            let s0 = ssr(&r);
            let mut improved = false;
            for _ in 0..30 {
                let mut m = jtj;
                for (a, row) in m.iter_mut().enumerate() {
                    row[a] *= 1.0 + lambda;
                }
                let Some(d) = solve3(m, jtr.map(|v| -v)) else {
                    lambda *= 10.0;
                    continue;
                };
                let q = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
                match self.residuals(&q) {
                    Some(rq) if ssr(&rq) <= s0 => {
                        let small = (d[0] / self.opts.r).abs() < 1e-12
                            && d[1].abs() < 1e-12 * (self.flywheel() + p[1].abs())
                            && d[2].abs() < 1e-10 * (1.0 + p[2].abs());
                        p = q;
                        r = rq;
                        lambda = (lambda / 3.0).max(1e-12);
                        improved = true;
                        converged = small || (s0 - ssr(&r)) <= 1e-15 * s0;
                        break;
                    }
                    _ => lambda *= 10.0,
                }
            }
            if converged || !improved {
                converged = converged || lambda > 1e8;
                break;
            }
        }
        (p, r, iterations, converged)
    }
}

/// J^T J and J^T r.
fn normal_equations(j: &[[f64; 3]], r: &[f64]) -> ([[f64; 3]; 3], [f64; 3]) {
    let mut jtj = [[0.0; 3]; 3];
    let mut jtr = [0.0; 3];
    for (row, e) in j.iter().zip(r) {
        for a in 0..3 {
            jtr[a] += row[a] * e;
            for c in 0..3 {
                jtj[a][c] += row[a] * row[c];
            }
        }
    }
    (jtj, jtr)
}

/// Fits x_B0, I_m0 and f_c to the data.
pub fn identify(data: &TestData, opts: &IdentifyOptions) -> Result<Identified, IdentifyError> {
    let n = data.t.len();
    if n < MIN_ROWS {
        return Err(IdentifyError::TooFewRows {
            source_name: "data".into(),
            rows: n,
            needed: MIN_ROWS,
        });
    }
    // Checks r, l and the masses once (x_B0 = l is always inside the stroke).
    let base = CrankGeometry::new(opts.r, opts.l, opts.l)?;
    CrankDevice::new(base, opts.flywheel_mass, opts.flywheel_radius, 0.0, 0.0)?;
    let (w, ppc) = choose_window(data, opts.half_window)?;
    let (v, a) = derivatives(&data.t, &data.x, w);
    let differentiated = data.a.is_none();
    let fit = Fit {
        data,
        opts,
        v,
        acc: data.a.clone().unwrap_or(a),
    };
    let (p, r, iterations, converged) = fit.levenberg_marquardt(fit.start()?);
    let rms = (ssr(&r) / n as f64).sqrt();
    let not_converged = IdentifyError::NotConverged {
        iterations,
        x_b0: p[0],
        rms,
    };
    if !converged {
        return Err(not_converged);
    }
    // Standard errors from s^2 (J^T J)^-1 at the optimum.
    let j = fit.jacobian(&p).ok_or(not_converged.clone())?;
    let cov = invert3(normal_equations(&j, &r).0).ok_or(not_converged)?;
    let s2 = ssr(&r) / (n - 3) as f64;
    let se = |k: usize| (s2 * cov[k][k]).max(0.0).sqrt();
    for (k, parameter, bad) in [(1, "I_m0", p[1] <= 0.0), (2, "f_c", p[2] < 0.0)] {
        if bad {
            return Err(IdentifyError::Unphysical {
                parameter,
                value: p[k],
                se: se(k),
            });
        }
    }
    Ok(Identified {
        x_b0: p[0],
        x_b0_se: se(0),
        crankshaft_inertia: p[1],
        crankshaft_inertia_se: se(1),
        friction: p[2],
        friction_se: se(2),
        rms,
        samples: n,
        iterations,
        differentiated,
        half_window: w,
        points_per_cycle: ppc,
    })
}
