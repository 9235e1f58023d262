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
//! the slider reverses while the crank turns on. The device's friction F_f(Y') (eq 24, smoothed)
//! adds its generalised force Y_phi F_f(Y_phi phi') to the left-hand side.

use serde::{Deserialize, Serialize};

use super::error::{positive, ModelError};
use super::inerter::AnyInerter;
use super::isolator::{Friction, NondimIsolator};
use crate::response::CrankMotion;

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
    /// The device's friction (non-dimensional; none by default).
    #[serde(default)]
    pub friction: Friction,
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
    /// d3Y/dphi3.
    pub y_phiphiphi: f64,
}

/// The crank-angle residual and its partial derivatives at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiPartials {
    /// The residual R(phi, phi', phi'', theta).
    pub r: f64,
    /// dR/dphi.
    pub d_phi: f64,
    /// dR/dphi'.
    pub d_v: f64,
    /// dR/dphi'' (the mass Y_phi^2 + mu_in).
    pub d_a: f64,
}

impl CrankAngleIsolator {
    /// The crank-angle form of a crank isolator (mu_in > 0: the flywheel carries the crank over
    /// its dead points).
    pub fn new(iso: &NondimIsolator) -> Result<Self, ModelError> {
        let c = match iso.inerter {
            AnyInerter::Crank(c) => c,
            AnyInerter::Classic(_) => {
                return Err(ModelError::NeedsCrank {
                    what: "the crank-angle formulation",
                    has: "a classic inerter",
                })
            }
            AnyInerter::None => {
                return Err(ModelError::NeedsCrank {
                    what: "the crank-angle formulation",
                    has: "no inerter",
                })
            }
        };
        positive("mu_in", c.inertia)?;
        let g = c.geometry;
        Ok(Self {
            l_ratio: g.l() / g.r(),
            xb0_ratio: g.x_b0() / g.r(),
            mu_in: c.inertia,
            xi: iso.xi,
            f_e: iso.f_e,
            friction: iso.friction,
        })
    }

    /// Y and its phi-derivatives (the geometry above). With S^2 = L^2 - sin^2(phi):
    /// S S_1 = -sin(2 phi) / 2, S_2 = -(cos(2 phi) + S_1^2) / S, S_3 = (2 sin(2 phi) - 3 S_1 S_2) / S
    /// (S_k the k-th derivative), and Y = X_B0 - cos(phi) - S.
    pub fn position(&self, phi: f64) -> Position {
        let (s, c) = phi.sin_cos();
        let (s2, c2) = (2.0 * s * c, c * c - s * s);
        let sq = (self.l_ratio * self.l_ratio - s * s).sqrt();
        let d1 = -0.5 * s2 / sq;
        let d2 = -(c2 + d1 * d1) / sq;
        let d3 = (2.0 * s2 - 3.0 * d1 * d2) / sq;
        Position {
            y: self.xb0_ratio - c - sq,
            y_phi: s - d1,
            y_phiphi: c - d2,
            y_phiphiphi: -s - d3,
        }
    }

    /// The residual of the equation of motion and its partials in phi, phi' and phi'' (for the
    /// harmonic balance and the Floquet analysis in phi).
    pub fn partials(&self, phi: f64, phi_t: f64, phi_tt: f64, theta: f64) -> PhiPartials {
        self.partials_at(&self.position(phi), phi_t, phi_tt, self.f_e * theta.cos())
    }

    /// As [`CrankAngleIsolator::partials`], at the position `p` of phi and the phase's cosine
    /// cos(theta) given: for samplers that have the position already or tabulate the forcing.
    pub fn partials_at_position(
        &self,
        p: &Position,
        phi_t: f64,
        phi_tt: f64,
        cos_theta: f64,
    ) -> PhiPartials {
        self.partials_at(p, phi_t, phi_tt, self.f_e * cos_theta)
    }

    /// phi'' from the equation of motion at (phi, phi') and phase theta, with its exact partials
    /// in phi and phi' (the residual is linear in phi'': phi'' = -r(0) / r_a, and its partials
    /// follow by implicit differentiation). For the variational equations of shooting in phi.
    pub fn acceleration_with_partials(&self, phi: f64, phi_t: f64, theta: f64) -> (f64, f64, f64) {
        let p = self.position(phi);
        let d0 = self.partials_at(&p, phi_t, 0.0, self.f_e * theta.cos());
        let a = -d0.r / d0.d_a;
        let d_phi = d0.d_phi + 2.0 * p.y_phi * p.y_phiphi * a;
        (a, -d_phi / d0.d_a, -d0.d_v / d0.d_a)
    }

    /// The residual and its partials at the position p, with phi' = v, phi'' = a and the force
    /// f = F_e cos(theta).
    fn partials_at(&self, p: &Position, v: f64, a: f64, f: f64) -> PhiPartials {
        let (y1, y2, y3) = (p.y_phi, p.y_phiphi, p.y_phiphiphi);
        let xi2 = 2.0 * self.xi;
        let (ff, dff) = self.friction.force_and_slope(y1 * v);
        PhiPartials {
            r: (y1 * y1 + self.mu_in) * a + y1 * y2 * v * v + xi2 * y1 * y1 * v + p.y * y1 - f * y1
                + y1 * ff,
            d_phi: 2.0 * y1 * y2 * a
                + (y2 * y2 + y1 * y3) * v * v
                + 2.0 * xi2 * y1 * y2 * v
                + y1 * y1
                + p.y * y2
                - f * y2
                + y2 * ff
                + y1 * dff * y2 * v,
            d_v: 2.0 * y1 * y2 * v + xi2 * y1 * y1 + y1 * y1 * dff,
            d_a: y1 * y1 + self.mu_in,
        }
    }

    /// The crank angle at rest, Y(phi) = 0, by bisection on (0, pi) (Y increases with phi there).
    pub fn rest_angle(&self) -> f64 {
        let (mut a, mut b) = (0.0, std::f64::consts::PI);
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if self.position(m).y < 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    }

    /// The small swing about the rest angle at frequency omega, from the response linearised
    /// there (effective mass 1 + mu_in / Y_phi^2): phi = rest + a cos(theta) + b sin(theta),
    /// returned as (rest, a, b). The first guess of the crank-angle solvers.
    pub fn linear_swing(&self, omega: f64) -> (f64, f64, f64) {
        let rest = self.rest_angle();
        let slope = self.position(rest).y_phi;
        let m_eff = 1.0 + self.mu_in / (slope * slope);
        let (re, im) = (1.0 - m_eff * omega * omega, 2.0 * self.xi * omega);
        let d = re * re + im * im;
        (rest, self.f_e * re / d / slope, self.f_e * im / d / slope)
    }

    /// How the crank moves over one period, from its angle at phases covering the period and
    /// the whole turns it makes per period.
    pub fn motion(phi: &[f64], turns: i32) -> CrankMotion {
        if turns != 0 {
            return CrankMotion::Turning;
        }
        // Dead points at phi = k pi: a swing that crosses one reverses the slider there.
        let side = |p: f64| (p / std::f64::consts::PI).floor();
        match phi.first() {
            Some(&p0) if phi.iter().any(|&p| side(p) != side(p0)) => CrankMotion::OverDeadPoint,
            _ => CrankMotion::Swinging,
        }
    }

    /// phi'' from the equation of motion at (phi, phi') and phase theta.
    pub fn acceleration(&self, phi: f64, phi_t: f64, theta: f64) -> f64 {
        let p = self.position(phi);
        (self.f_e * p.y_phi * theta.cos()
            - p.y_phi * p.y_phiphi * phi_t * phi_t
            - 2.0 * self.xi * p.y_phi * p.y_phi * phi_t
            - p.y_phi * self.friction.force_and_slope(p.y_phi * phi_t).0
            - p.y * p.y_phi)
            / (p.y_phi * p.y_phi + self.mu_in)
    }

    /// Residual of the crank-angle equation at (phi, phi', phi'') and phase theta.
    pub fn residual(&self, phi: f64, phi_t: f64, phi_tt: f64, theta: f64) -> f64 {
        let p = self.position(phi);
        (p.y_phi * p.y_phi + self.mu_in) * phi_tt
            + p.y_phi * p.y_phiphi * phi_t * phi_t
            + 2.0 * self.xi * p.y_phi * p.y_phi * phi_t
            + p.y_phi * self.friction.force_and_slope(p.y_phi * phi_t).0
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
        Self::slider_at(&self.position(phi), phi_t, phi_tt)
    }

    /// As [`CrankAngleIsolator::slider`], at the position `p` of phi.
    pub fn slider_at(p: &Position, phi_t: f64, phi_tt: f64) -> (f64, f64, f64) {
        (
            p.y,
            p.y_phi * phi_t,
            p.y_phi * phi_tt + p.y_phiphi * phi_t * phi_t,
        )
    }
}
