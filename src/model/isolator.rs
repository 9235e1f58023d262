//! The force-excited isolator with an inerter (eq 27) and its non-dimensional form (eqs 28-34).
//!
//! SI:        (m + I_m a(y)) y'' + I_m b(y) y'^2 + c y' + k y = f_e cos(omega t)      (eq 27)
//! Non-dim.:  (1 + mu_in A(Y)) Y'' + mu_in B(Y) Y'^2 + 2 xi Y' + Y = F_e cos(Omega tau) (eq 32)
//! with Y = y/r, tau = omega_0 t, Omega = omega/omega_0, F_e = f_e/(k r), mu_in = I_m/(m r^2)
//! (= mu gamma^2 / 2 for a disc flywheel, mu = m0/m, gamma = R/r) (eqs 28, 32).

use serde::{Deserialize, Serialize};

use super::device::CrankDevice;
use super::error::{damping_ratio, inertance_ratio, non_negative, positive, ModelError};
use super::geometry::CrankGeometry;
use super::inerter::{AnyInerter, ClassicInerter, CrankInerter, Inerter};

/// The inerter of an SI isolator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SiInerter {
    /// A crank inerter device (its friction is not read here: `NondimIsolator::friction` and
    /// the design problem's isolator carry it, zero by default as in section 6).
    Crank(CrankDevice),
    /// A classic inerter of constant inertance (kg).
    Classic(ClassicInerter),
    /// No inerter.
    None,
}

/// The isolator of eq 27 in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Isolator {
    /// Isolated mass m (kg).
    pub mass: f64,
    /// Spring stiffness k (N/m).
    pub stiffness: f64,
    /// Viscous damping c (N s/m).
    pub damping: f64,
    /// Amplitude of the harmonic force f_e (N).
    pub force_amplitude: f64,
    /// The inerter between the mass and the base.
    pub inerter: SiInerter,
}

/// The scales that make eq 27 non-dimensional (eq 28).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scales {
    /// Length scale (m): the crank radius r, or the static deflection f_e/k without a crank.
    pub length: f64,
    /// Natural frequency omega_0 = sqrt(k/m) of the isolator without inerter (rad/s).
    pub omega0: f64,
    /// Force scale k * length (N).
    pub force: f64,
}

/// The device's Coulomb friction f_c sgn(Y') (eq 24) as the smooth solvers take it,
/// f_c tanh(Y' / eps): HB, Newton and the variational equations need a differentiable law, and
/// eps, a velocity well below the motion's, says how sharp it is. Zero by default: section 6
/// ignores the friction.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Friction {
    /// f_c (N in SI; over k r in the non-dimensional model).
    pub force: f64,
    /// eps, the velocity at which the friction reaches tanh(1) = 76 % of f_c (m/s in SI; over
    /// r omega_0 in the non-dimensional model).
    pub smoothing: f64,
}

impl Friction {
    /// Friction f_c >= 0 with smoothing eps > 0 (eps is not used when f_c = 0).
    pub fn new(force: f64, smoothing: f64) -> Result<Self, ModelError> {
        non_negative("friction", force)?;
        if force > 0.0 {
            positive("friction_smoothing", smoothing)?;
        }
        Ok(Self { force, smoothing })
    }

    /// The friction force f_c tanh(v / eps) and its slope in v.
    pub fn force_and_slope(&self, v: f64) -> (f64, f64) {
        if self.force == 0.0 {
            return (0.0, 0.0);
        }
        let t = (v / self.smoothing).tanh();
        (self.force * t, self.force * (1.0 - t * t) / self.smoothing)
    }
}

/// The non-dimensional isolator of eq 32, with any inerter `I` (the built-in ones by default,
/// or one implemented outside this crate), and optionally the device's friction (eq 24) beside
/// the inerter force:
///   (1 + mu_in A(Y)) Y'' + mu_in B(Y) Y'^2 + F_c tanh(Y' / eps) + 2 xi Y' + Y = F_e cos(Omega tau).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NondimIsolator<I = AnyInerter> {
    /// Damping ratio xi = c / (2 sqrt(m k)).
    pub xi: f64,
    /// Non-dimensional force amplitude F_e = f_e / (k r).
    pub f_e: f64,
    /// The inerter in non-dimensional units (geometry in units of r, inertia mu_in).
    pub inerter: I,
    /// The device's friction in non-dimensional units (none by default).
    #[serde(default)]
    pub friction: Friction,
}

impl<I: Inerter> NondimIsolator<I> {
    /// An isolator with any non-dimensional inerter; xi in [0, 100], F_e > 0.
    pub fn with_inerter(xi: f64, f_e: f64, inerter: I) -> Result<Self, ModelError> {
        damping_ratio("xi", xi)?;
        positive("fe", f_e)?;
        Ok(Self {
            xi,
            f_e,
            inerter,
            friction: Friction::default(),
        })
    }

    /// The same isolator with the device's friction (non-dimensional: f_c / (k r), eps / (r
    /// omega_0)).
    pub fn with_friction(self, friction: Friction) -> Self {
        Self { friction, ..self }
    }

    /// The device's force, inertia and friction, F_I + F_f (eq 26, non-dimensional).
    pub fn device_force(&self, y: f64, v: f64, acc: f64) -> f64 {
        self.inerter.force(y, v, acc) + self.friction.force_and_slope(v).0
    }

    /// The residual of eq 32 at phase theta = Omega tau: zero on a solution.
    pub fn residual(&self, y: f64, v: f64, acc: f64, theta: f64) -> f64 {
        acc + self.transmitted_force(y, v, acc) - self.f_e * theta.cos()
    }

    /// Non-dimensional transmitted force F_T = mu_in (A Y'' + B Y'^2) + F_f + 2 xi Y' + Y
    /// (eq 33, with the friction when there is any).
    pub fn transmitted_force(&self, y: f64, v: f64, acc: f64) -> f64 {
        self.device_force(y, v, acc) + 2.0 * self.xi * v + y
    }

    /// The open interval of Y between the dead points (None without a stroke limit).
    pub fn stroke(&self) -> Option<(f64, f64)> {
        self.inerter.stroke()
    }
}

impl Isolator {
    /// An SI isolator; m, k positive, c and f_e not negative.
    pub fn new(
        mass: f64,
        stiffness: f64,
        damping: f64,
        force_amplitude: f64,
        inerter: SiInerter,
    ) -> Result<Self, ModelError> {
        positive("mass", mass)?;
        positive("stiffness", stiffness)?;
        non_negative("damping", damping)?;
        non_negative("force_amplitude", force_amplitude)?;
        Ok(Self {
            mass,
            stiffness,
            damping,
            force_amplitude,
            inerter,
        })
    }

    /// The inerter as an [`Inerter`] in SI units.
    pub fn si_inerter(&self) -> AnyInerter {
        match self.inerter {
            SiInerter::Crank(d) => AnyInerter::Crank(d.inerter()),
            SiInerter::Classic(c) => AnyInerter::Classic(c),
            SiInerter::None => AnyInerter::None,
        }
    }

    /// The scales of eq 28.
    pub fn scales(&self) -> Scales {
        let length = match self.inerter {
            SiInerter::Crank(d) => d.geometry.r(),
            _ if self.force_amplitude > 0.0 => self.force_amplitude / self.stiffness,
            _ => 1.0,
        };
        Scales {
            length,
            omega0: (self.stiffness / self.mass).sqrt(),
            force: self.stiffness * length,
        }
    }

    /// The non-dimensional isolator (eqs 28-32) and the scales used.
    pub fn nondimensional(&self) -> (NondimIsolator, Scales) {
        let s = self.scales();
        let xi = self.damping / (2.0 * (self.mass * self.stiffness).sqrt());
        let inerter = match self.inerter {
            SiInerter::Crank(d) => AnyInerter::Crank(CrankInerter {
                geometry: d.geometry.scaled_by_r(),
                inertia: d.rotational_inertia() / (self.mass * s.length * s.length),
            }),
            SiInerter::Classic(c) => AnyInerter::Classic(ClassicInerter {
                inertance: c.inertance / self.mass,
            }),
            SiInerter::None => AnyInerter::None,
        };
        let nd = NondimIsolator {
            xi,
            f_e: self.force_amplitude / s.force,
            inerter,
            friction: Friction::default(),
        };
        (nd, s)
    }

    /// The residual of eq 27 at time t, forcing frequency omega (rad/s): zero on a solution.
    pub fn residual(&self, y: f64, v: f64, acc: f64, t: f64, omega: f64) -> f64 {
        self.mass * acc + self.si_inerter().force(y, v, acc) + self.damping * v + self.stiffness * y
            - self.force_amplitude * (omega * t).cos()
    }

    /// Force transmitted to the base, f_T = F_I + c y' + k y (N), the SI form of eq 33.
    pub fn transmitted_force(&self, y: f64, v: f64, acc: f64) -> f64 {
        self.si_inerter().force(y, v, acc) + self.damping * v + self.stiffness * y
    }
}

impl NondimIsolator {
    /// The crank-inerter isolator of eq 32 with mu_in, xi, L = l/r, X_B0 = x_B0/r and F_e.
    pub fn crank(
        mu_in: f64,
        xi: f64,
        l_ratio: f64,
        xb0_ratio: f64,
        f_e: f64,
    ) -> Result<Self, ModelError> {
        let geometry = CrankGeometry::nondimensional(l_ratio, xb0_ratio)?;
        let inerter = CrankInerter::new(geometry, inertance_ratio("mu_in", mu_in)?)?;
        Self::with_inerter(xi, f_e, AnyInerter::Crank(inerter))
    }

    /// The isolator with a classic inerter of inertance ratio mu_in.
    pub fn classic(mu_in: f64, xi: f64, f_e: f64) -> Result<Self, ModelError> {
        let inerter = ClassicInerter::new(inertance_ratio("mu_in", mu_in)?)?;
        Self::with_inerter(xi, f_e, AnyInerter::Classic(inerter))
    }

    /// The uncontrolled isolator (mu_in = 0).
    pub fn uncontrolled(xi: f64, f_e: f64) -> Result<Self, ModelError> {
        Self::with_inerter(xi, f_e, AnyInerter::None)
    }

    /// The nominal inertance-to-mass ratio mu_in (0 without inerter).
    pub fn mu_in(&self) -> f64 {
        match self.inerter {
            AnyInerter::Crank(c) => c.inertia,
            AnyInerter::Classic(c) => c.inertance,
            AnyInerter::None => 0.0,
        }
    }

    /// The SI isolator with mass m (kg), stiffness k (N/m) and, for a crank, the crank radius r
    /// and the flywheel radius R (m); a crank's flywheel mass follows as m0 = 2 mu_in m r^2 / R^2.
    pub fn to_si(
        &self,
        mass: f64,
        stiffness: f64,
        crank_radius: f64,
        flywheel_radius: f64,
    ) -> Result<Isolator, ModelError> {
        positive("mass", mass)?;
        positive("stiffness", stiffness)?;
        positive("crank_radius", crank_radius)?;
        let damping = 2.0 * self.xi * (mass * stiffness).sqrt();
        let (inerter, length) = match self.inerter {
            AnyInerter::Crank(c) => {
                positive("flywheel_radius", flywheel_radius)?;
                let g = CrankGeometry::new(
                    crank_radius,
                    c.geometry.l() * crank_radius,
                    c.geometry.x_b0() * crank_radius,
                )?;
                let m0 = 2.0 * c.inertia * mass * crank_radius.powi(2) / flywheel_radius.powi(2);
                let device = CrankDevice::new(g, m0, flywheel_radius, 0.0, 0.0)?;
                (SiInerter::Crank(device), crank_radius)
            }
            AnyInerter::Classic(c) => (
                SiInerter::Classic(ClassicInerter::new(c.inertance * mass)?),
                crank_radius,
            ),
            AnyInerter::None => (SiInerter::None, crank_radius),
        };
        Isolator::new(
            mass,
            stiffness,
            damping,
            self.f_e * stiffness * length,
            inerter,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prototype() -> Isolator {
        let g = CrankGeometry::new(0.015, 0.1, 0.1).unwrap();
        let d = CrankDevice::new(g, 1.787, 0.13, 0.0, 0.0).unwrap();
        Isolator::new(30.0, 3.0e4, 38.0, 22.5, SiInerter::Crank(d)).unwrap()
    }

    #[test]
    fn round_trip_si_nondim_si_is_exact() {
        let iso = prototype();
        let (nd, s) = iso.nondimensional();
        let back = nd.to_si(iso.mass, iso.stiffness, s.length, 0.13).unwrap();
        let rel = |a: f64, b: f64| ((a - b) / b).abs();
        assert!(rel(back.damping, iso.damping) < 1e-12);
        assert!(rel(back.force_amplitude, iso.force_amplitude) < 1e-12);
        let (SiInerter::Crank(d0), SiInerter::Crank(d1)) = (iso.inerter, back.inerter) else {
            panic!("the crank must survive the round trip");
        };
        assert!(rel(d1.flywheel_mass, d0.flywheel_mass) < 1e-12);
        assert!(rel(d1.geometry.l(), d0.geometry.l()) < 1e-12);
        assert!(rel(d1.geometry.x_b0(), d0.geometry.x_b0()) < 1e-12);
    }

    #[test]
    fn si_and_nondim_residuals_agree() {
        let iso = prototype();
        let (nd, s) = iso.nondimensional();
        let omega = 0.8 * s.omega0;
        for &(y, v, acc, t) in &[
            (0.003, 0.1, 2.0, 0.01),
            (-0.012, -0.3, 40.0, 0.2),
            (0.0141, 0.05, -7.0, 1.3),
        ] {
            let si = iso.residual(y, v, acc, t, omega);
            let (yn, vn, an) = (
                y / s.length,
                v / (s.length * s.omega0),
                acc / (s.length * s.omega0 * s.omega0),
            );
            let theta = (omega / s.omega0) * (s.omega0 * t);
            let nd_res = nd.residual(yn, vn, an, theta) * s.force;
            let scale = iso.stiffness * y.abs() + iso.mass * acc.abs() + iso.force_amplitude;
            assert!((si - nd_res).abs() < 1e-12 * scale, "{si} vs {nd_res}");
        }
    }
}
