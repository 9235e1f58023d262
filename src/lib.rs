//! crank-inerter: nonlinear dynamics of inerter-based vibration isolators.
//!
//! Rooms, with arrows pointing one way: [`model`] (physics) -> solvers -> continuation ->
//! optimisation -> studies; [`plot`] draws results and knows nothing of solvers.
#![warn(missing_docs)]
// Index loops mirror the equations (harmonic k, sample i) and are kept as written.
#![allow(clippy::needless_range_loop)]

pub mod branch;
pub mod continuation;
pub mod floquet;
pub mod hb;
pub mod identify;
pub mod linalg;
pub mod model;
pub mod numeric;
pub mod optimise;
pub mod periodic;
pub mod plot;
pub mod response;
pub mod shooting;
pub mod study;
pub mod sweep;

/// The types most programs need: models and their traits, the frequency-response request and
/// options, the solvers' entry points and the results.
pub mod prelude {
    pub use crate::hb::{Harmonics, HbOptions, StabilityMethod};
    pub use crate::model::{ForcedOscillator, ForcedSystem, Inerter, NondimIsolator, Partials};
    pub use crate::periodic::{harmonic_balance, shooting, FrcRequest, StartPoint};
    pub use crate::response::{EventKind, FrequencyResponse, ResponseBranch, ResponsePoint};
    pub use crate::shooting::ShootingOptions;
}
