//! Errors of the physics layer: invalid parameters, each naming its field.

use thiserror::Error;

/// An invalid model parameter or an evaluation outside the model's domain.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// A parameter is not a finite number.
    #[error("`{field}` must be a finite number, got {value}")]
    NotFinite {
        /// Name of the offending field.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A parameter lies outside its allowed range.
    #[error("`{field}` = {value} is outside the allowed range {allowed}")]
    OutOfRange {
        /// Name of the offending field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, written out (e.g. "(85, 115)" or "> 0").
        allowed: String,
    },
    /// A displacement lies on or beyond a dead point of the crank (x_B outside (l - r, l + r)).
    #[error("displacement x = {x} is outside the crank's stroke ({lower}, {upper}): the dead points x_B = l -+ r are singular")]
    BeyondDeadPoint {
        /// The displacement asked for.
        x: f64,
        /// Lower end of the usable stroke (dead point x_B = l + r).
        lower: f64,
        /// Upper end of the usable stroke (dead point x_B = l - r).
        upper: f64,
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
            allowed: format!("({lo}, {hi})"),
        })
    }
}
