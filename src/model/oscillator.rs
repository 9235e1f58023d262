//! Forced single-degree-of-freedom oscillators in non-dimensional form,
//!
//!   y'' + 2 xi y' + y + g(y, y', y'') = F cos(theta),   theta = Omega tau,
//!
//! each a [`ForcedSystem`] with one degree of freedom. The crank isolator of eq 32 has
//! g = mu_in (A(y) y'' + B(y) y'^2) and declares its transmissibilities, inerter force and dead
//! points; the canonical test models are the linear oscillator (g = 0, exact response known)
//! and the Duffing oscillator (g = alpha y^3, single-harmonic folds in closed form).

use super::inerter::Inerter;
use super::isolator::{Friction, NondimIsolator};
use super::system::{
    ForcedSystem, Forcing, LimitSpec, LinearPart, NonlinearTerms, OutputSpec, Signal, Statistic,
};

/// The nonlinear force g and its partial derivatives at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Partials {
    /// g(y, v, a).
    pub g: f64,
    /// dg/dy.
    pub dy: f64,
    /// dg/dv.
    pub dv: f64,
    /// dg/da.
    pub da: f64,
}

/// A forced single-degree-of-freedom oscillator, the small problem definition a user writes
/// for one coordinate: y'' + 2 xi y' + y + g(y, y', y'') = F(Omega) cos(theta). Every such
/// oscillator is a [`ForcedSystem`] with N = 1 (M = 1, C = 2 xi, K = 1), so every solver takes
/// it.
///
/// ```
/// use crank_inerter::model::{ForcedOscillator, Partials};
/// /// y'' + 2 xi y' + y + y^3 = F cos(theta).
/// struct Hardening { xi: f64, f: f64 }
/// impl ForcedOscillator for Hardening {
///     fn xi(&self) -> f64 { self.xi }
///     fn forcing(&self) -> f64 { self.f }
///     fn nonlinear(&self, y: f64, _v: f64, _a: f64) -> Partials {
///         Partials { g: y * y * y, dy: 3.0 * y * y, dv: 0.0, da: 0.0 }
///     }
/// }
/// # let _ = Hardening { xi: 0.05, f: 0.1 };
/// ```
pub trait ForcedOscillator: Send + Sync {
    /// Damping ratio xi of the linear part.
    fn xi(&self) -> f64;
    /// Forcing amplitude F (for base excitation, the base amplitude U).
    fn forcing(&self) -> f64;
    /// The nonlinear force and its partials at displacement y, velocity v, acceleration a
    /// (g must be affine in a, as an inertia force is).
    fn nonlinear(&self, y: f64, v: f64, a: f64) -> Partials;
    /// The amplitude of the force on the mass at frequency omega (default
    /// [`ForcedOscillator::forcing`]; a base excitation of amplitude U forces the relative
    /// motion with U omega^2).
    fn forcing_at(&self, _omega: f64) -> f64 {
        self.forcing()
    }
    /// d forcing_at / d omega (default 0).
    fn forcing_slope(&self, _omega: f64) -> f64 {
        0.0
    }
    /// Outputs beyond the displacement's extremes (default: the force transmissibility, the
    /// peak and first harmonic of F_T = 2 xi y' + y + g = F cos(theta) - y'' over F; the
    /// isolators add their inerter force).
    fn outputs(&self) -> Vec<OutputSpec> {
        force_transmissibility(self.forcing())
    }
    /// Limits of the domain (default none; a crank inerter's dead points).
    fn limits(&self) -> Vec<LimitSpec> {
        Vec::new()
    }
    /// A nonlinear signal for outputs (default 0; signal 0 of the isolators is g, the
    /// inerter force).
    fn nonlinear_signal(&self, _k: usize, _y: f64, _v: f64, _a: f64) -> f64 {
        0.0
    }
}

impl<O: ForcedOscillator> ForcedSystem for O {
    fn dofs(&self) -> usize {
        1
    }

    fn linear(&self) -> LinearPart {
        LinearPart {
            n: 1,
            mass: vec![1.0],
            damping: vec![2.0 * self.xi()],
            stiffness: vec![1.0],
        }
    }

    fn nonlinear(&self, q: &[f64], v: &[f64], a: &[f64], out: &mut NonlinearTerms) {
        let p = ForcedOscillator::nonlinear(self, q[0], v[0], a[0]);
        (out.g[0], out.dq[0], out.dv[0], out.da[0]) = (p.g, p.dy, p.dv, p.da);
    }

    fn couplings(&self) -> Vec<(usize, usize)> {
        vec![(0, 0)]
    }

    fn forcing(&self, omega: f64, out: &mut Forcing) {
        out.cos[0] = self.forcing_at(omega);
        out.sin[0] = 0.0;
    }

    fn forcing_slope(&self, omega: f64, out: &mut Forcing) {
        out.cos[0] = ForcedOscillator::forcing_slope(self, omega);
        out.sin[0] = 0.0;
    }

    fn outputs(&self) -> Vec<OutputSpec> {
        ForcedOscillator::outputs(self)
    }

    fn limits(&self) -> Vec<LimitSpec> {
        ForcedOscillator::limits(self)
    }

    fn nonlinear_signal(&self, k: usize, q: &[f64], v: &[f64], a: &[f64]) -> f64 {
        ForcedOscillator::nonlinear_signal(self, k, q[0], v[0], a[0])
    }
}

/// Names of the outputs the isolators declare, in their order.
pub mod isolator_outputs {
    /// Peak transmissibility max |F_T| / F_e (eqs 33-34), or max |y + x_g| / U under base
    /// excitation.
    pub const TR_PEAK: usize = 0;
    /// First-harmonic transmissibility.
    pub const TR_H1: usize = 1;
    /// Peak of |F_I|, the inerter force (non-dimensional).
    pub const INERTER_FORCE: usize = 2;
    /// The names, in order.
    pub const NAMES: [&str; 3] = ["tr_peak", "tr_h1", "inerter_force_peak"];
}

/// The peak and first harmonic of the transmissibility signal `tr` over `norm`.
fn transmissibility(tr: Signal, norm: f64) -> Vec<OutputSpec> {
    let [peak, h1, _] = isolator_outputs::NAMES;
    vec![
        OutputSpec {
            name: peak.into(),
            signal: tr.clone(),
            statistic: Statistic::PeakAbs,
            scale: 1.0 / norm,
        },
        OutputSpec {
            name: h1.into(),
            signal: tr,
            statistic: Statistic::FirstHarmonic,
            scale: 1.0 / norm,
        },
    ]
}

/// The force transmissibility of a unit-mass oscillator under a force of amplitude F:
/// F_T = F cos(theta) - y'' (the equation of motion read for the force into the base), over F.
pub fn force_transmissibility(f: f64) -> Vec<OutputSpec> {
    transmissibility(
        Signal {
            a: vec![(0, -1.0)],
            cos: f,
            ..Signal::default()
        },
        f,
    )
}

/// The isolators' outputs: the transmissibility of `tr` (its peak and first harmonic, over
/// `norm`) and the peak of the inerter force (nonlinear signal 0).
fn isolator_outputs(tr: Signal, norm: f64) -> Vec<OutputSpec> {
    let [.., force] = isolator_outputs::NAMES;
    let mut out = transmissibility(tr, norm);
    out.push(OutputSpec {
        name: force.into(),
        signal: Signal {
            nonlinear: vec![(0, 1.0)],
            ..Signal::default()
        },
        statistic: Statistic::PeakAbs,
        scale: 1.0,
    });
    out
}

/// The dead points of an inerter as the limit of y.
fn stroke_limit<I: Inerter>(inerter: &I) -> Vec<LimitSpec> {
    inerter
        .stroke()
        .map(|(lower, upper)| LimitSpec {
            name: "dead_point".into(),
            signal: Signal::displacement(0),
            lower,
            upper,
        })
        .into_iter()
        .collect()
}

/// The inerter's force g = m(y) a + c(y) v^2 and its partials (eq 32's inertia terms).
fn inerter_partials<I: Inerter>(inerter: &I, y: f64, v: f64, a: f64) -> Partials {
    let t = inerter.terms(y);
    Partials {
        g: t.inertance * a + t.velocity * v * v,
        dy: t.d_inertance * a + t.d_velocity * v * v,
        dv: 2.0 * t.velocity * v,
        da: t.inertance,
    }
}

impl<I: Inerter + Clone> ForcedOscillator for NondimIsolator<I> {
    fn xi(&self) -> f64 {
        self.xi
    }

    fn forcing(&self) -> f64 {
        self.f_e
    }

    fn nonlinear(&self, y: f64, v: f64, a: f64) -> Partials {
        with_friction(inerter_partials(&self.inerter, y, v, a), &self.friction, v)
    }

    fn outputs(&self) -> Vec<OutputSpec> {
        // F_T = F cos(theta) - y'' (eq 33 with eq 32), over F.
        let tr = Signal {
            a: vec![(0, -1.0)],
            cos: self.f_e,
            ..Signal::default()
        };
        isolator_outputs(tr, self.f_e)
    }

    fn limits(&self) -> Vec<LimitSpec> {
        stroke_limit(&self.inerter)
    }

    fn nonlinear_signal(&self, _k: usize, y: f64, v: f64, a: f64) -> f64 {
        self.device_force(y, v, a)
    }
}

/// The inerter's partials with the device's friction F_f(v) added (eq 26).
fn with_friction(mut p: Partials, friction: &Friction, v: f64) -> Partials {
    let (f, df) = friction.force_and_slope(v);
    p.g += f;
    p.dv += df;
    p
}

/// The isolator under harmonic ground motion x_g = U cos(Omega tau) (U in units of r), in the
/// relative displacement y = x - x_g, which drives the spring, the damper and the inerter:
///   (1 + mu_in A(y)) y'' + mu_in B(y) y'^2 + 2 xi y' + y = U Omega^2 cos(Omega tau)
/// (eq 32 with the base's inertia force on the mass as the forcing). Its transmissibility is the
/// absolute one, max |y + x_g| / U.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseExcited {
    /// Damping ratio xi.
    pub xi: f64,
    /// Base-motion amplitude U (units of r; > 0).
    pub amplitude: f64,
    /// The inerter (non-dimensional).
    pub inerter: crate::model::AnyInerter,
    /// The device's friction (non-dimensional).
    pub friction: Friction,
}

impl BaseExcited {
    /// The isolator `iso` (its F_e is not used) under base motion of amplitude U > 0.
    pub fn new(iso: &NondimIsolator, amplitude: f64) -> Result<Self, crate::model::ModelError> {
        crate::model::error::positive("base_amplitude", amplitude)?;
        Ok(Self {
            xi: iso.xi,
            amplitude,
            inerter: iso.inerter,
            friction: iso.friction,
        })
    }
}

impl ForcedOscillator for BaseExcited {
    fn outputs(&self) -> Vec<OutputSpec> {
        // The absolute displacement y + U cos(theta), over U.
        let tr = Signal {
            q: vec![(0, 1.0)],
            cos: self.amplitude,
            ..Signal::default()
        };
        isolator_outputs(tr, self.amplitude)
    }

    fn limits(&self) -> Vec<LimitSpec> {
        stroke_limit(&self.inerter)
    }

    fn nonlinear_signal(&self, _k: usize, y: f64, v: f64, a: f64) -> f64 {
        self.inerter.force(y, v, a) + self.friction.force_and_slope(v).0
    }

    fn xi(&self) -> f64 {
        self.xi
    }

    fn forcing(&self) -> f64 {
        self.amplitude
    }

    fn forcing_at(&self, omega: f64) -> f64 {
        self.amplitude * omega * omega
    }

    fn forcing_slope(&self, omega: f64) -> f64 {
        2.0 * self.amplitude * omega
    }

    fn nonlinear(&self, y: f64, v: f64, a: f64) -> Partials {
        with_friction(inerter_partials(&self.inerter, y, v, a), &self.friction, v)
    }
}

/// The Duffing oscillator y'' + 2 xi y' + y + alpha y^3 = F cos(theta), a canonical test model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Duffing {
    /// Damping ratio.
    pub xi: f64,
    /// Cubic stiffness coefficient.
    pub alpha: f64,
    /// Forcing amplitude.
    pub forcing: f64,
}

impl ForcedOscillator for Duffing {
    fn xi(&self) -> f64 {
        self.xi
    }

    fn forcing(&self) -> f64 {
        self.forcing
    }

    fn nonlinear(&self, y: f64, _v: f64, _a: f64) -> Partials {
        Partials {
            g: self.alpha * y * y * y,
            dy: 3.0 * self.alpha * y * y,
            dv: 0.0,
            da: 0.0,
        }
    }
}

impl Duffing {
    /// Single-harmonic (H = 1) frequency-response relation: the frequencies at which amplitude
    /// `amp` is a solution, from [(1 - W^2 + 3 alpha A^2 / 4)^2 + (2 xi W)^2] A^2 = F^2.
    pub fn single_harmonic_frequencies(&self, amp: f64) -> Vec<f64> {
        // With s = W^2 and k = 1 + 3 alpha A^2/4: (k - s)^2 + 4 xi^2 s = (F/A)^2.
        let k = 1.0 + 0.75 * self.alpha * amp * amp;
        let q = (self.forcing / amp).powi(2);
        // s^2 - (2k - 4 xi^2) s + k^2 - q = 0
        let b = 2.0 * k - 4.0 * self.xi * self.xi;
        let disc = b * b - 4.0 * (k * k - q);
        if disc < 0.0 {
            return Vec::new();
        }
        let mut out: Vec<f64> = [(b - disc.sqrt()) / 2.0, (b + disc.sqrt()) / 2.0]
            .into_iter()
            .filter(|s| *s > 0.0)
            .map(f64::sqrt)
            .collect();
        out.dedup();
        out
    }
}

/// The linear oscillator y'' + 2 xi y' + y = F cos(theta), whose response is known exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    /// Damping ratio.
    pub xi: f64,
    /// Forcing amplitude.
    pub forcing: f64,
}

impl Linear {
    /// Exact steady state y = a cos(theta) + b sin(theta) at frequency `omega`: returns (a, b).
    pub fn steady_state(&self, omega: f64) -> (f64, f64) {
        let (re, im) = (1.0 - omega * omega, 2.0 * self.xi * omega);
        let d = re * re + im * im;
        (self.forcing * re / d, self.forcing * im / d)
    }
}

impl ForcedOscillator for Linear {
    fn xi(&self) -> f64 {
        self.xi
    }

    fn forcing(&self) -> f64 {
        self.forcing
    }

    fn nonlinear(&self, _y: f64, _v: f64, _a: f64) -> Partials {
        Partials::default()
    }
}

/// Analytic force transmissibility of the isolator with a classic inerter of ratio mu_in
/// (section 6): TR = |1 - mu_in W^2 + 2 i xi W| / |1 - (1 + mu_in) W^2 + 2 i xi W|.
pub fn classic_transmissibility(mu_in: f64, xi: f64, omega: f64) -> f64 {
    let w2 = omega * omega;
    let num = (1.0 - mu_in * w2).hypot(2.0 * xi * omega);
    let den = (1.0 - (1.0 + mu_in) * w2).hypot(2.0 * xi * omega);
    num / den
}
