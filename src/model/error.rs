//! Errors of the physics layer: invalid parameters, each naming its field.

use thiserror::Error;

/// An invalid model parameter or an evaluation outside the model's domain.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// A parameter is not a finite number.
    #[error("`{field}` must be a finite number, got {}", crate::numeric::Num(*.value))]
    NotFinite {
        /// Name of the offending field.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A parameter lies outside its allowed range.
    #[error("`{field}` = {} is outside the allowed range {allowed}", crate::numeric::Num(*.value))]
    OutOfRange {
        /// Name of the offending field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, written out (e.g. "(85, 115)" or "> 0").
        allowed: String,
    },
    /// A displacement lies on or beyond a dead point of the crank (x_B outside (l - r, l + r)).
    #[error("displacement x = {} is outside the crank's stroke ({}, {}): the dead points x_B = l -+ r are singular", crate::numeric::Num(*.x), crate::numeric::Num(*.lower), crate::numeric::Num(*.upper))]
    BeyondDeadPoint {
        /// The displacement asked for.
        x: f64,
        /// Lower end of the usable stroke (dead point x_B = l + r).
        lower: f64,
        /// Upper end of the usable stroke (dead point x_B = l - r).
        upper: f64,
    },
    /// A key of a system file is invalid.
    #[error("`{key}` = {value} is outside the allowed range: {allowed}")]
    System {
        /// The key, with its place (`elements[2].k`).
        key: String,
        /// Its value as written.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A node has no inertia (no mass and no inerter), so the mass matrix is singular.
    #[error("node `{node}` has no inertia (no mass and no inerter at it): the mass matrix is singular; give it a mass or join it to an inerter")]
    SingularMass {
        /// The node(s).
        node: String,
    },
    /// A formulation that needs a crank inerter was asked of an isolator without one.
    #[error("{what} needs a crank inerter; this isolator has {has}")]
    NeedsCrank {
        /// What needs the crank (e.g. "the crank-angle formulation").
        what: &'static str,
        /// What the isolator has instead ("a classic inerter", "no inerter").
        has: &'static str,
    },
}

/// Checks that `value` is finite.
pub(crate) fn finite(field: &'static str, value: f64) -> Result<f64, ModelError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ModelError::NotFinite { field, value })
    }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(field: &'static str, value: f64) -> Result<f64, ModelError> {
    finite(field, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ModelError::OutOfRange {
            field,
            value,
            allowed: "> 0".into(),
        })
    }
}

/// Checks that `value` is finite and not negative.
pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<f64, ModelError> {
    finite(field, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(ModelError::OutOfRange {
            field,
            value,
            allowed: ">= 0".into(),
        })
    }
}

/// Largest inertance ratio mu_in accepted: beyond it, rounding in 1 + mu_in A(Y) leaves the
/// Floquet multipliers (and so the stability) without meaning.
pub const MU_IN_MAX: f64 = 1e6;

/// Checks an inertance ratio: finite, in [0, MU_IN_MAX].
pub(crate) fn inertance_ratio(field: &'static str, value: f64) -> Result<f64, ModelError> {
    non_negative(field, value)?;
    if value <= MU_IN_MAX {
        Ok(value)
    } else {
        Err(ModelError::OutOfRange {
            field,
            value,
            allowed:
                "[0, 1e6] (beyond, rounding in 1 + mu_in A(Y) leaves the stability without meaning)"
                    .into(),
        })
    }
}

/// Largest damping ratio: far beyond critical damping (1) the response is quasi-static, and
/// the fastest decay rate (about 2 xi) would make every time step of a sweep or a monodromy
/// that many times finer.
pub const XI_MAX: f64 = 100.0;

/// Checks a damping ratio: finite, in [0, XI_MAX].
pub(crate) fn damping_ratio(field: &'static str, value: f64) -> Result<f64, ModelError> {
    non_negative(field, value)?;
    if value <= XI_MAX {
        Ok(value)
    } else {
        Err(ModelError::OutOfRange {
            field,
            value,
            allowed: "[0, 100] (beyond, the motion is quasi-static and the time steps that many times finer)".into(),
        })
    }
}

/// Checks that `value` is finite and inside the open interval (lo, hi).
pub(crate) fn open_interval(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
) -> Result<f64, ModelError> {
    finite(field, value)?;
    if value > lo && value < hi {
        Ok(value)
    } else {
        Err(ModelError::OutOfRange {
            field,
            value,
            allowed: format!("({}, {})", crate::numeric::Num(lo), crate::numeric::Num(hi)),
        })
    }
}
