//! Physics only: slider-crank geometry, inerters, the device with friction, the isolator and its
//! non-dimensional form. No solver code lives here.
//!
//! ```
//! use crank_inerter::model::{CrankGeometry, CrankInerter, Inerter};
//!
//! // Fig. 15's geometry in units of r: l = x_B0 = 10, dead points at x_B = l -+ r.
//! let g = CrankGeometry::nondimensional(10.0, 10.0).unwrap();
//! assert_eq!(g.stroke(), (-1.0, 1.0));
//! // b = a'/2 (eq 16), checked by a central difference of a.
//! let (x, h) = (0.3, 1e-6);
//! let fd = (g.a(x + h) - g.a(x - h)) / (2.0 * h);
//! assert!((g.b(x) - fd / 2.0).abs() < 1e-7);
//! // The inerter's terms with I_m = mu_in = 0.5: m = I_m a and c = I_m b (eq 16).
//! let inerter = CrankInerter::new(g, 0.5).unwrap();
//! let t = inerter.terms(x);
//! assert!((t.inertance - 0.5 * g.a(x)).abs() < 1e-15 && (t.velocity - 0.5 * g.b(x)).abs() < 1e-15);
//! ```

pub mod backbone;
pub mod crank_angle;
pub mod device;
pub mod error;
pub mod geometry;
pub mod inerter;
pub mod isolator;
pub mod network;
pub mod oscillator;
pub mod system;

pub use crank_angle::CrankAngleIsolator;
pub use device::{CrankDevice, ForceParts, FrictionLaw, HarmonicMotion, TestRecord};
pub use error::ModelError;
pub use geometry::{Coefficients, CrankGeometry};
pub use inerter::{AnyInerter, ClassicInerter, CrankInerter, Inerter, InertiaTerms, NoInerter};
pub use isolator::{Friction, Isolator, NondimIsolator, Scales, SiInerter};
pub use oscillator::{
    classic_transmissibility, isolator_outputs, BaseExcited, Duffing, ForcedOscillator, Linear,
    Partials,
};
pub use system::{
    natural_frequencies, rest_linearisation, AccelerationWork, ForcedSystem, Forcing, LimitSpec,
    LinearPart, NonlinearTerms, OutputSpec, Signal, Statistic,
};
