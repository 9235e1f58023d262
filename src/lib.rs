//! crank-inerter: nonlinear dynamics of inerter-based vibration isolators.
//!
//! Rooms, with arrows pointing one way: [`model`] (physics) -> solvers -> continuation ->
//! optimisation -> studies; [`plot`] draws results and knows nothing of solvers.
//!
//! ```
//! use crank_inerter::prelude::*;
//!
//! use crank_inerter::model::isolator_outputs::TR_PEAK;
//!
//! // The isolator of eq 32 with Fig. 15's crank inerter: mu_in 0.5, xi 0.02, L = X_B0 = 10 r,
//! // F_e 0.05, its response over Omega in [0.3, 0.5] by harmonic balance and by shooting.
//! let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
//! let request = FrcRequest { omega_min: 0.3, omega_max: 0.5, ..FrcRequest::default() };
//! let hb = harmonic_balance(&iso, &request, &HbOptions::default()).unwrap();
//! let sh = shooting(&iso, &request, &ShootingOptions::default()).unwrap();
//! // One stable branch; both methods give the same TR at the range's end, Omega = 0.5.
//! let end = |r: &FrequencyResponse| r.branches[0].points.iter()
//!     .find(|p| (p.omega - 0.5).abs() < 1e-12).map(|p| p.output(TR_PEAK)).unwrap();
//! assert!(hb.branches[0].points.iter().all(|p| p.stable));
//! assert!((end(&hb) - end(&sh)).abs() < 1e-6 * end(&hb));
//! ```
#![warn(missing_docs)]
// Index loops mirror the equations (harmonic k, sample i) and are kept as written.
#![allow(clippy::needless_range_loop)]

pub mod basins;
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
