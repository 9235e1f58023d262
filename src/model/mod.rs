//! Physics only: slider-crank geometry, inerters, the device with friction, the isolator and its
//! non-dimensional form. No solver code lives here.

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
