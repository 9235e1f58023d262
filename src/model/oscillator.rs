//! Forced single-degree-of-freedom oscillators in non-dimensional form, the problem definition
//! that the periodic solvers (harmonic balance, shooting, sweeps) work on:
//!
//!   y'' + 2 xi y' + y + g(y, y', y'') = F cos(theta),   theta = Omega tau.
//!
//! The crank isolator of eq 32 has g = mu_in (A(y) y'' + B(y) y'^2); the canonical test models
//! are the linear oscillator (g = 0, exact response known) and the Duffing oscillator
//! (g = alpha y^3, single-harmonic folds in closed form).

use super::inerter::Inerter;
use super::isolator::NondimIsolator;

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

/// What a periodic solver needs from a forced oscillator.
pub trait ForcedOscillator: Send + Sync {
    /// Damping ratio xi of the linear part.
    fn xi(&self) -> f64;
    /// Forcing amplitude F.
    fn forcing(&self) -> f64;
    /// The nonlinear force and its partials at displacement y, velocity v, acceleration a.
    fn nonlinear(&self, y: f64, v: f64, a: f64) -> Partials;
    /// The open interval of admissible displacements (dead points), `None` if unbounded.
    fn stroke(&self) -> Option<(f64, f64)>;
    /// Force transmitted to the base, 2 xi y' + y + g (eq 33 for the isolator).
    fn transmitted_force(&self, y: f64, v: f64, a: f64) -> f64 {
        2.0 * self.xi() * v + y + self.nonlinear(y, v, a).g
    }
    /// The acceleration solving the equation of motion at (y, v), phase theta and frequency
    /// omega.
    fn acceleration(&self, y: f64, v: f64, theta: f64, omega: f64) -> f64;
    /// Forcing amplitude at frequency omega (default: [`ForcedOscillator::forcing`]; a base
    /// excitation of amplitude U forces the relative motion with U omega^2).
    fn forcing_at(&self, _omega: f64) -> f64 {
        self.forcing()
    }
    /// d forcing_at / d omega (default 0).
    fn forcing_slope(&self, _omega: f64) -> f64 {
        0.0
    }
    /// The base-motion amplitude U for a base-excited model (None: force excitation). Its
    /// transmissibility is then max |y + U cos(theta)| / U, the absolute displacement of the mass
    /// over the base's.
    fn base_amplitude(&self) -> Option<f64> {
        None
    }
    /// The quantity whose peak over a period, over its normalisation, is the transmissibility:
    /// F_T = F cos(theta) - y'' (eq 33 with eq 32) over F for force excitation, y + U cos(theta)
    /// over U for base excitation. Returns (value, normalisation).
    fn transmissibility_sample(&self, y: f64, a: f64, theta: f64, omega: f64) -> (f64, f64) {
        match self.base_amplitude() {
            Some(u) => (y + u * theta.cos(), u),
            None => {
                let f = self.forcing_at(omega);
                (f * theta.cos() - a, f)
            }
        }
    }
}

/// The inerter's force g = m(y) a + c(y) v^2 and its partials (eq 32's inertia terms).
fn inerter_partials(inerter: &crate::model::AnyInerter, y: f64, v: f64, a: f64) -> Partials {
    let t = inerter.terms(y);
    Partials {
        g: t.inertance * a + t.velocity * v * v,
        dy: t.d_inertance * a + t.d_velocity * v * v,
        dv: 2.0 * t.velocity * v,
        da: t.inertance,
    }
}

impl ForcedOscillator for NondimIsolator {
    fn xi(&self) -> f64 {
        self.xi
    }

    fn forcing(&self) -> f64 {
        self.f_e
    }

    fn nonlinear(&self, y: f64, v: f64, a: f64) -> Partials {
        inerter_partials(&self.inerter, y, v, a)
    }

    fn stroke(&self) -> Option<(f64, f64)> {
        self.inerter.stroke()
    }

    fn acceleration(&self, y: f64, v: f64, theta: f64, _omega: f64) -> f64 {
        // (1 + m(y)) y'' = F cos(theta) - c(y) y'^2 - 2 xi y' - y   (eq 32)
        let t = self.inerter.terms(y);
        (self.f_e * theta.cos() - t.velocity * v * v - 2.0 * self.xi * v - y) / (1.0 + t.inertance)
    }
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
}

impl BaseExcited {
    /// The isolator `iso` (its F_e is not used) under base motion of amplitude U > 0.
    pub fn new(iso: &NondimIsolator, amplitude: f64) -> Result<Self, crate::model::ModelError> {
        crate::model::error::positive("base_amplitude", amplitude)?;
        Ok(Self {
            xi: iso.xi,
            amplitude,
            inerter: iso.inerter,
        })
    }
}

impl ForcedOscillator for BaseExcited {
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

    fn base_amplitude(&self) -> Option<f64> {
        Some(self.amplitude)
    }

    fn nonlinear(&self, y: f64, v: f64, a: f64) -> Partials {
        inerter_partials(&self.inerter, y, v, a)
    }

    fn stroke(&self) -> Option<(f64, f64)> {
        self.inerter.stroke()
    }

    fn acceleration(&self, y: f64, v: f64, theta: f64, omega: f64) -> f64 {
        let t = self.inerter.terms(y);
        (self.forcing_at(omega) * theta.cos() - t.velocity * v * v - 2.0 * self.xi * v - y)
            / (1.0 + t.inertance)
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

    fn stroke(&self) -> Option<(f64, f64)> {
        None
    }

    fn acceleration(&self, y: f64, v: f64, theta: f64, _omega: f64) -> f64 {
        self.forcing * theta.cos() - 2.0 * self.xi * v - y - self.alpha * y * y * y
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

    fn stroke(&self) -> Option<(f64, f64)> {
        None
    }

    fn acceleration(&self, y: f64, v: f64, theta: f64, _omega: f64) -> f64 {
        self.forcing * theta.cos() - 2.0 * self.xi * v - y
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
