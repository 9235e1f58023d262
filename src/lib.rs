//! crank-inerter: nonlinear dynamics of inerter-based vibration isolators.
//!
//! Rooms, with arrows pointing one way: [`model`] (physics) -> solvers -> continuation ->
//! optimisation -> studies; [`plot`] draws results and knows nothing of solvers.
#![warn(missing_docs)]

pub mod continuation;
pub mod hb;
pub mod linalg;
pub mod model;
pub mod plot;
pub mod response;
pub mod study;
