//! Inerters as the isolator sees them: a force m(x) x'' + c(x) x'^2 with c = m'/2 (eq 16).
//!
//! The same types serve the SI model (x in m, m(x) in kg) and the non-dimensional one (Y in units
//! of r, m(Y) as a ratio to the isolated mass): only the numbers put in differ.

use serde::{Deserialize, Serialize};

use super::error::{non_negative, ModelError};
use super::geometry::CrankGeometry;

/// The inertia terms of an inerter at one displacement, with their slopes for Jacobians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaTerms {
    /// Inertance m(x), the coefficient of x''.
    pub inertance: f64,
    /// Velocity coefficient c(x) = m'(x)/2, the coefficient of x'^2.
    pub velocity: f64,
    /// dm/dx.
    pub d_inertance: f64,
    /// dc/dx.
    pub d_velocity: f64,
}

/// What an isolator needs from an inerter. Implemented by the crank, classic and absent inerters.
pub trait Inerter: Send + Sync + std::fmt::Debug {
    /// The inertia terms at displacement x. Outside [`Inerter::stroke`] they are not finite.
    fn terms(&self, x: f64) -> InertiaTerms;

    /// The open interval of admissible displacements, or `None` when the stroke is unbounded.
    fn stroke(&self) -> Option<(f64, f64)>;

    /// The inertia force m(x) x'' + c(x) x'^2 (eq 16).
    fn force(&self, x: f64, velocity: f64, acceleration: f64) -> f64 {
        let t = self.terms(x);
        t.inertance * acceleration + t.velocity * velocity * velocity
    }
}

/// The crank inerter: m(x) = I_m a(x), c(x) = I_m b(x) (eq 16).
///
/// In the non-dimensional model of eq 32 the geometry is in units of r and `inertia` is mu_in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CrankInerter {
    /// The slider-crank geometry.
    pub geometry: CrankGeometry,
    /// Rotational inertia I_m about the crank axis (or mu_in in the non-dimensional model).
    pub inertia: f64,
}

impl CrankInerter {
    /// A crank inerter; `inertia` must be finite and not negative.
    pub fn new(geometry: CrankGeometry, inertia: f64) -> Result<Self, ModelError> {
        non_negative("inertia", inertia)?;
        Ok(Self { geometry, inertia })
    }
}

impl Inerter for CrankInerter {
    fn terms(&self, x: f64) -> InertiaTerms {
        let c = self.geometry.coefficients(x);
        InertiaTerms {
            inertance: self.inertia * c.a,
            velocity: self.inertia * c.b,
            d_inertance: self.inertia * c.da,
            d_velocity: self.inertia * c.db,
        }
    }

    fn stroke(&self) -> Option<(f64, f64)> {
        Some(self.geometry.stroke())
    }
}

/// A classic (rack-and-pinion or ball-screw) inerter of constant inertance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClassicInerter {
    /// The constant inertance (kg, or mu_in in the non-dimensional model).
    pub inertance: f64,
}

impl ClassicInerter {
    /// A classic inerter; `inertance` must be finite and not negative.
    pub fn new(inertance: f64) -> Result<Self, ModelError> {
        non_negative("inertance", inertance)?;
        Ok(Self { inertance })
    }
}

impl Inerter for ClassicInerter {
    fn terms(&self, _x: f64) -> InertiaTerms {
        InertiaTerms {
            inertance: self.inertance,
            velocity: 0.0,
            d_inertance: 0.0,
            d_velocity: 0.0,
        }
    }

    fn stroke(&self) -> Option<(f64, f64)> {
        None
    }
}

/// No inerter: the uncontrolled isolator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct NoInerter;

impl Inerter for NoInerter {
    fn terms(&self, _x: f64) -> InertiaTerms {
        InertiaTerms {
            inertance: 0.0,
            velocity: 0.0,
            d_inertance: 0.0,
            d_velocity: 0.0,
        }
    }

    fn stroke(&self) -> Option<(f64, f64)> {
        None
    }
}

/// Any of the inerters, for choices made at run time (command line, study files).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnyInerter {
    /// A crank inerter.
    Crank(CrankInerter),
    /// A classic constant-inertance inerter.
    Classic(ClassicInerter),
    /// No inerter.
    None,
}

impl AnyInerter {
    /// The kind as a lowercase word: "crank", "classic" or "none".
    pub fn kind(&self) -> &'static str {
        match self {
            AnyInerter::Crank(_) => "crank",
            AnyInerter::Classic(_) => "classic",
            AnyInerter::None => "none",
        }
    }
}

impl Inerter for AnyInerter {
    fn terms(&self, x: f64) -> InertiaTerms {
        match self {
            AnyInerter::Crank(c) => c.terms(x),
            AnyInerter::Classic(c) => c.terms(x),
            AnyInerter::None => NoInerter.terms(x),
        }
    }

    fn stroke(&self) -> Option<(f64, f64)> {
        match self {
            AnyInerter::Crank(c) => c.stroke(),
            AnyInerter::Classic(c) => c.stroke(),
            AnyInerter::None => None,
        }
    }
}
