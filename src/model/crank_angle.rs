//! The isolator of eq 32 with the crank angle phi as the coordinate, which is regular at the
//! dead points (issue 6, first step: the model; the solvers do not take it yet).
//!
//! Non-dimensional (lengths in units of r): the slider sits at X_B(phi) = cos(phi) +
//! sqrt(L^2 - sin^2(phi)) from the crank axis (law of cosines, eqs 4-5), so
//!   Y(phi) = X_B0 - X_B(phi),  Y_phi = sin(phi) (1 + cos(phi) / S),  S = sqrt(L^2 - sin^2(phi)),
//! and A(Y) = (dphi/dY)^2 = 1 / Y_phi^2. The kinetic energy (1 + mu_in A) Y'^2 / 2 becomes
//! (Y_phi^2 + mu_in) phi'^2 / 2, regular where Y_phi = 0 (the dead points phi = 0, pi) as long as
//! mu_in > 0. With the potential Y^2 / 2, the dissipation function xi Y'^2 and the generalised
//! force F cos(theta) Y_phi, Lagrange's equation is
//!   (Y_phi^2 + mu_in) phi'' + Y_phi Y_phiphi phi'^2 + 2 xi Y_phi^2 phi' + Y Y_phi
//!     = F Y_phi cos(theta),
//! which is Y_phi times eq 32 wherever Y_phi != 0 (tested), and goes on through the dead points:
//! the slider reverses while the crank turns on.

use serde::{Deserialize, Serialize};

use super::error::{positive, ModelError};
use super::inerter::AnyInerter;
use super::isolator::NondimIsolator;

/// The crank isolator in the crank angle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CrankAngleIsolator {
    /// L = l / r.
    pub l_ratio: f64,
    /// X_B0 = x_B0 / r.
    pub xb0_ratio: f64,
    /// mu_in = I_m / (m r^2) (> 0).
    pub mu_in: f64,
    /// Damping ratio.
    pub xi: f64,
    /// Forcing F_e.
    pub f_e: f64,
}

/// Y, dY/dphi and d2Y/dphi2 at one angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// Y(phi).
    pub y: f64,
    /// dY/dphi.
    pub y_phi: f64,
    /// d2Y/dphi2.
    pub y_phiphi: f64,
}

impl CrankAngleIsolator {
    /// The crank-angle form of a crank isolator (mu_in > 0: the flywheel carries the crank over
    /// its dead points).
    pub fn new(iso: &NondimIsolator) -> Result<Self, ModelError> {
        let AnyInerter::Crank(c) = iso.inerter else {
            return Err(ModelError::OutOfRange {
                field: "inerter",
                value: f64::NAN,
                allowed: "a crank inerter (the crank angle needs a crank)".into(),
            });
        };
        positive("mu_in", c.inertia)?;
        let g = c.geometry;
        Ok(Self {
            l_ratio: g.l() / g.r(),
            xb0_ratio: g.x_b0() / g.r(),
            mu_in: c.inertia,
            xi: iso.xi,
            f_e: iso.f_e,
        })
    }

    /// Y and its phi-derivatives (the geometry above).
    pub fn position(&self, phi: f64) -> Position {
        let (s, c) = phi.sin_cos();
        let sq = (self.l_ratio * self.l_ratio - s * s).sqrt();
        let y = self.xb0_ratio - c - sq;
        let y_phi = s * (1.0 + c / sq);
        let y_phiphi = c + (c * c - s * s) / sq + s * s * c * c / (sq * sq * sq);
        Position { y, y_phi, y_phiphi }
    }

    /// phi'' from the equation of motion at (phi, phi') and phase theta.
    pub fn acceleration(&self, phi: f64, phi_t: f64, theta: f64) -> f64 {
        let p = self.position(phi);
        (self.f_e * p.y_phi * theta.cos()
            - p.y_phi * p.y_phiphi * phi_t * phi_t
            - 2.0 * self.xi * p.y_phi * p.y_phi * phi_t
            - p.y * p.y_phi)
            / (p.y_phi * p.y_phi + self.mu_in)
    }

    /// Residual of the crank-angle equation at (phi, phi', phi'') and phase theta.
    pub fn residual(&self, phi: f64, phi_t: f64, phi_tt: f64, theta: f64) -> f64 {
        let p = self.position(phi);
        (p.y_phi * p.y_phi + self.mu_in) * phi_tt
            + p.y_phi * p.y_phiphi * phi_t * phi_t
            + 2.0 * self.xi * p.y_phi * p.y_phi * phi_t
            + p.y * p.y_phi
            - self.f_e * p.y_phi * theta.cos()
    }

    /// Mechanical energy (Y_phi^2 + mu_in) phi'^2 / 2 + Y^2 / 2 (conserved when xi = F_e = 0).
    pub fn energy(&self, phi: f64, phi_t: f64) -> f64 {
        let p = self.position(phi);
        0.5 * (p.y_phi * p.y_phi + self.mu_in) * phi_t * phi_t + 0.5 * p.y * p.y
    }

    /// (Y, Y', Y'') of the slider for a crank motion (phi, phi', phi'').
    pub fn slider(&self, phi: f64, phi_t: f64, phi_tt: f64) -> (f64, f64, f64) {
        let p = self.position(phi);
        (
            p.y,
            p.y_phi * phi_t,
            p.y_phi * phi_tt + p.y_phiphi * phi_t * phi_t,
        )
    }
}
