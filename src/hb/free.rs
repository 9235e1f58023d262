//! Backbone of the free undamped isolator by harmonic balance and continuation.
//!
//! With xi = 0 and F_e = 0, eq 32 is conservative and reversible (only Y'' and Y'^2 appear), so a
//! free periodic motion can be taken even in theta: y = c0 + sum a_k cos(k theta), which also
//! fixes the phase. The frequency Omega is an unknown; the first-harmonic amplitude a_1 is the
//! continuation parameter. Unknowns x = [c0, a_2, ..., a_H, Omega]; equations: the constant and
//! cosine projections of (1 + m) y'' + c y'^2 + y (the sine projections vanish by symmetry).

use faer::Mat;

use super::aft::HarmonicBalance;
use super::HbError;
use crate::continuation::{self, ContinuationOptions, Problem};
use crate::model::{AnyInerter, NondimIsolator};

/// One point of an HB backbone.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BackbonePoint {
    /// Free-oscillation frequency.
    pub omega: f64,
    /// Turning-point amplitude y(0) (= -y(pi) for this symmetric potential).
    pub amplitude: f64,
    /// First-harmonic coefficient a_1 (the continuation parameter).
    pub a1: f64,
}

/// The free problem: an isolator with xi = 0 and a unit forcing that is added back.
pub struct FreeProblem<'m> {
    hb: HarmonicBalance<'m, NondimIsolator>,
    full: Vec<f64>,
    r: Vec<f64>,
    jx: Mat<f64>,
    jw: Vec<f64>,
}

impl<'m> FreeProblem<'m> {
    /// The free problem of `iso` (its own xi and F_e must be 0 and 1: see [`free_model`]).
    pub fn new(iso: &'m NondimIsolator, harmonics: usize) -> Result<Self, HbError> {
        let hb = HarmonicBalance::new(iso, harmonics)?;
        let n = hb.dim();
        Ok(Self {
            hb,
            full: vec![0.0; n],
            r: vec![0.0; n],
            jx: Mat::zeros(n, n),
            jw: vec![0.0; n],
        })
    }

    fn h(&self) -> usize {
        self.hb.harmonics()
    }

    /// Full HB coefficients from the unknowns and a_1.
    fn expand(&mut self, x: &[f64], a1: f64) {
        let h = self.h();
        self.full.iter_mut().for_each(|v| *v = 0.0);
        self.full[0] = x[0];
        self.full[1] = a1;
        for k in 2..=h {
            self.full[2 * k - 1] = x[k - 1];
        }
    }

    /// Rows kept: the constant and cosine projections (0, 1, 3, 5, ...).
    fn row(k: usize) -> usize {
        if k == 0 {
            0
        } else {
            2 * k - 1
        }
    }
}

/// The isolator of `iso` without damping and with a unit force, which [`FreeProblem`] removes.
pub fn free_model(iso: &NondimIsolator) -> Result<NondimIsolator, crate::model::ModelError> {
    NondimIsolator::with_inerter(0.0, 1.0, iso.inerter)
}

impl Problem for FreeProblem<'_> {
    type Error = HbError;
    type Info = BackbonePoint;

    fn dim(&self) -> usize {
        self.h() + 1
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), HbError> {
        let h = self.h();
        let omega = x[h];
        self.expand(x, p);
        // Borrow the expanded coefficients out of self while the HB workspace is used.
        let full = std::mem::take(&mut self.full);
        let res = self.hb.residual(&full, omega, &mut self.r);
        self.full = full;
        res?;
        self.r[1] += 1.0; // remove the unit forcing
        for k in 0..=h {
            r[k] = self.r[Self::row(k)];
        }
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), HbError> {
        let h = self.h();
        let omega = x[h];
        self.expand(x, p);
        let full = std::mem::take(&mut self.full);
        let res = self
            .hb
            .jacobian(&full, omega, &mut self.r, &mut self.jx, &mut self.jw);
        self.full = full;
        res?;
        self.r[1] += 1.0;
        for k in 0..=h {
            let i = Self::row(k);
            r[k] = self.r[i];
            jx[(k, 0)] = self.jx[(i, 0)];
            for j in 2..=h {
                jx[(k, j - 1)] = self.jx[(i, 2 * j - 1)];
            }
            jx[(k, h)] = self.jw[i];
            jp[k] = self.jx[(i, 1)];
        }
        Ok(())
    }

    fn inspect(
        &mut self,
        x: &[f64],
        p: f64,
        _monitors: &mut [f64],
    ) -> Result<BackbonePoint, HbError> {
        let h = self.h();
        let mut amp = x[0] + p;
        for k in 2..=h {
            amp += x[k - 1];
        }
        Ok(BackbonePoint {
            omega: x[h],
            amplitude: amp,
            a1: p,
        })
    }
}

/// The HB backbone of `iso` (its xi and F_e are ignored) from a_1 = a1_min up to a1_max, or
/// until the motion reaches a dead point; H harmonics.
pub fn backbone(
    iso: &NondimIsolator,
    harmonics: usize,
    a1_min: f64,
    a1_max: f64,
) -> Result<Vec<BackbonePoint>, HbError> {
    let free = free_model(iso).map_err(|_| HbError::NotFinite { omega: 0.0 })?;
    let mut problem = FreeProblem::new(&free, harmonics)?;
    // Small-amplitude guess: the linearised frequency about y = 0.
    let m0 = match iso.inerter {
        AnyInerter::None => 0.0,
        _ => crate::model::Inerter::terms(&iso.inerter, 0.0).inertance,
    };
    let mut x0 = vec![0.0; harmonics + 1];
    x0[harmonics] = 1.0 / (1.0 + m0).sqrt();
    let opts = ContinuationOptions {
        p_min: 0.0,
        p_max: a1_max,
        max_step: 0.02,
        ..ContinuationOptions::default()
    };
    let b = continuation::trace(&mut problem, &x0, a1_min, 1.0, &opts)?;
    Ok(b.points.into_iter().map(|p| p.info).collect())
}
