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
    /// Half-width (samples) of the Savitzky-Golay window when there is no acceleration column
    /// (default 0: 1 % of the samples, at least 3).
    pub half_window: usize,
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
}

/// Degree of the local polynomial used to differentiate the displacement.
const DEGREE: usize = 5;

/// Velocity and acceleration of samples x(t) by a local quintic least-squares fit over
/// 2 w + 1 samples (shrinking at the ends); the second derivative's bias is O(h^4).
pub fn derivatives(t: &[f64], x: &[f64], w: usize) -> (Vec<f64>, Vec<f64>) {
    const K: usize = DEGREE + 1;
    let n = t.len();
    let mut v = vec![0.0; n];
    let mut a = vec![0.0; n];
    for i in 0..n {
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
        v[i] = c[1] / scale;
        a[i] = 2.0 * c[2] / (scale * scale);
    }
    (v, a)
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
    let w = if opts.half_window == 0 {
        (n / 100).max(3)
    } else {
        opts.half_window
    };
    let (v, acc, differentiated) = match &data.a {
        Some(a) => (derivatives(&data.t, &data.x, w).0, a.clone(), false),
        None => {
            let (v, a) = derivatives(&data.t, &data.x, w);
            (v, a, true)
        }
    };
    let flywheel = 0.5 * opts.flywheel_mass * opts.flywheel_radius.powi(2);
    let law = FrictionLaw::Coulomb;
    // Residuals F_model - F for p = (x_B0, I_m0, f_c); None if the data leave the stroke.
    let residuals = |p: &[f64; 3]| -> Option<Vec<f64>> {
        let g = CrankGeometry::new(opts.r, opts.l, p[0]).ok()?;
        let dev = CrankDevice {
            geometry: g,
            flywheel_mass: opts.flywheel_mass,
            flywheel_radius: opts.flywheel_radius,
            crankshaft_inertia: p[1],
            friction: p[2],
        };
        (0..n)
            .map(|i| {
                g.contains(data.x[i])
                    .then(|| dev.force(data.x[i], v[i], acc[i], law).total - data.f[i])
            })
            .collect()
    };
    let inertia_term = |x_b0: f64| -> Option<Vec<f64>> {
        let g = CrankGeometry::new(opts.r, opts.l, x_b0).ok()?;
        (0..n)
            .map(|i| {
                g.contains(data.x[i]).then(|| {
                    let c = g.coefficients(data.x[i]);
                    c.a * acc[i] + c.b * v[i] * v[i]
                })
            })
            .collect()
    };
    let jacobian = |p: &[f64; 3]| -> Option<Vec<[f64; 3]>> {
        let h = 1e-7 * opts.r;
        let (rp, rm) = (
            residuals(&[p[0] + h, p[1], p[2]])?,
            residuals(&[p[0] - h, p[1], p[2]])?,
        );
        let it = inertia_term(p[0])?;
        Some(
            (0..n)
                .map(|i| [(rp[i] - rm[i]) / (2.0 * h), it[i], law.sign(v[i])])
                .collect(),
        )
    };
    let ssr = |r: &[f64]| r.iter().map(|e| e * e).sum::<f64>();
    // Start: x_B0 guess, then I_m0 and f_c by linear least squares at that x_B0.
    let x0 = opts.x_b0_guess.unwrap_or(opts.l);
    let mut p = [x0, 0.0, 0.0];
    if let Some(j0) = jacobian(&p) {
        let mut m = [[0.0; 2]; 2];
        let mut b = [0.0; 2];
        for i in 0..n {
            let rhs = data.f[i] - flywheel * j0[i][1];
            for a in 0..2 {
                b[a] += j0[i][a + 1] * rhs;
                for c in 0..2 {
                    m[a][c] += j0[i][a + 1] * j0[i][c + 1];
                }
            }
        }
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        if det.abs() > 0.0 {
            p[1] = (b[0] * m[1][1] - b[1] * m[0][1]) / det;
            p[2] = (m[0][0] * b[1] - m[1][0] * b[0]) / det;
        }
    } else {
        return Err(ModelError::OutOfRange {
            field: "x_b0_guess",
            value: x0,
            allowed: "a value that keeps every measured x inside the stroke".into(),
        }
        .into());
    }
    let mut r = residuals(&p).unwrap_or_default();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut converged = false;
    for it in 1..=200 {
        iterations = it;
        let Some(j) = jacobian(&p) else { break };
        let mut jtj = [[0.0; 3]; 3];
        let mut jtr = [0.0; 3];
        for i in 0..n {
            for a in 0..3 {
                jtr[a] += j[i][a] * r[i];
                for c in 0..3 {
                    jtj[a][c] += j[i][a] * j[i][c];
                }
            }
        }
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
            match residuals(&q) {
                Some(rq) if ssr(&rq) <= s0 => {
                    let small = (d[0] / opts.r).abs() < 1e-12
                        && d[1].abs() < 1e-12 * (flywheel + p[1].abs())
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
    let rms = (ssr(&r) / n as f64).sqrt();
    if !converged {
        return Err(IdentifyError::NotConverged {
            iterations,
            x_b0: p[0],
            rms,
        });
    }
    let j = jacobian(&p).ok_or(IdentifyError::NotConverged {
        iterations,
        x_b0: p[0],
        rms,
    })?;
    let mut jtj = [[0.0; 3]; 3];
    for row in &j {
        for a in 0..3 {
            for c in 0..3 {
                jtj[a][c] += row[a] * row[c];
            }
        }
    }
    let s2 = ssr(&r) / (n - 3) as f64;
    let cov = invert3(jtj).ok_or(IdentifyError::NotConverged {
        iterations,
        x_b0: p[0],
        rms,
    })?;
    let se = |k: usize| (s2 * cov[k][k]).max(0.0).sqrt();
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
    })
}
