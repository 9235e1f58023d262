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
//! // The inerter force m(x) x'' + c(x) x'^2 with I_m = mu_in = 0.5.
//! let inerter = CrankInerter::new(g, 0.5).unwrap();
//! let t = inerter.terms(x);
//! assert_eq!(inerter.force(x, 1.0, 2.0), t.inertance * 2.0 + t.velocity);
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
pub use isolator::{Isolator, NondimIsolator, Scales, SiInerter};
pub use oscillator::{
    classic_transmissibility, isolator_outputs, BaseExcited, Duffing, ForcedOscillator, Linear,
    Partials,
};
pub use system::{
    natural_frequencies, rest_linearisation, AccelerationWork, ForcedSystem, Forcing, LimitSpec,
    LinearPart, NonlinearTerms, OutputSpec, Signal, Statistic,
};
