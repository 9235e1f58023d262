//! Options of pseudo-arclength continuation, with documented defaults, validated once.

use serde::{Deserialize, Serialize};

use super::ContinuationError;

/// Options of [`super::trace`]. Steps are arclengths in the joint (x, p) space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContinuationOptions {
    /// First step (default 0.01).
    pub initial_step: f64,
    /// Smallest step before the branch is given up (default 1e-9).
    pub min_step: f64,
    /// Largest step (default 0.2; the tangent-angle limit keeps curved parts finely resolved;
    /// studies that draw branches use 0.02).
    pub max_step: f64,
    /// Lower bound of the parameter: the branch ends on it (default -inf).
    pub p_min: f64,
    /// Upper bound of the parameter (default +inf).
    pub p_max: f64,
    /// Largest number of points per branch (default 5000).
    pub max_points: usize,
    /// Newton converges when the residual 2-norm is below this (default 1e-12)...
    pub residual_tol: f64,
    /// ...and the Newton step 2-norm below this (default 1e-10).
    pub step_tol: f64,
    /// Newton also converges, with a residual above `residual_tol`, when a full Newton step
    /// (the Jacobian evaluated there) is below `step_tol` and the residual is below this and no
    /// longer falls (not halved by the last iteration): the residual is at the problem's noise
    /// floor, as an integrated one is, where the integration error amplified by the orbit's
    /// multipliers exceeds `residual_tol` (default 1e-9; below `residual_tol` it is
    /// `residual_tol`).
    pub noise_residual_tol: f64,
    /// Most Newton iterations per correction (default 12).
    pub max_iterations: usize,
    /// Newton-chord iterations the step control aims for: fewer grow the step, more shrink it
    /// (default 6).
    pub target_iterations: usize,
    /// Largest angle between successive unit tangents, radians (default 0.15).
    pub max_angle: f64,
    /// Tolerance on the parameter of a located event (default 1e-11).
    pub event_tol: f64,
    /// End the branch at its first branch point (default false: go on through it). A branch
    /// started at a period doubling ends so where it comes back onto the orbit it doubled.
    pub stop_at_branch_point: bool,
}

impl Default for ContinuationOptions {
    fn default() -> Self {
        Self {
            initial_step: 0.01,
            min_step: 1e-9,
            max_step: 0.2,
            p_min: f64::NEG_INFINITY,
            p_max: f64::INFINITY,
            max_points: 5000,
            residual_tol: 1e-12,
            step_tol: 1e-10,
            noise_residual_tol: 1e-9,
            max_iterations: 12,
            target_iterations: 6,
            max_angle: 0.15,
            event_tol: 1e-11,
            stop_at_branch_point: false,
        }
    }
}

/// An option outside its allowed range: what [`ContinuationOptions::check`] finds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InvalidOption {
    /// The option.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// The allowed range.
    pub allowed: &'static str,
}

impl ContinuationOptions {
    /// Whether Newton has converged: the step below `step_tol` and the residual below
    /// `residual_tol`, or, for a full Newton step (`full_step`: the Jacobian evaluated at this
    /// iterate), below `noise_residual_tol` and no longer falling from `previous`.
    pub(super) fn converged(
        &self,
        residual: f64,
        previous: f64,
        step: f64,
        full_step: bool,
    ) -> bool {
        let at_noise_floor =
            self.stagnant(residual, previous, step, full_step) && residual < self.noise_cap();
        step < self.step_tol && (residual < self.residual_tol || at_noise_floor)
    }

    /// Whether Newton has stalled at a noise floor above `noise_residual_tol`: a full step
    /// below `step_tol` and a residual that no longer falls, but too large to accept.
    pub(super) fn stalled(&self, residual: f64, previous: f64, step: f64, full_step: bool) -> bool {
        self.stagnant(residual, previous, step, full_step) && residual >= self.noise_cap()
    }

    /// The largest residual accepted at a noise floor: `noise_residual_tol`, or `residual_tol`
    /// where that is the larger.
    pub(super) fn noise_cap(&self) -> f64 {
        self.noise_residual_tol.max(self.residual_tol)
    }

    /// A full Newton step below `step_tol` that left the residual above half its last value.
    fn stagnant(&self, residual: f64, previous: f64, step: f64, full_step: bool) -> bool {
        full_step && step < self.step_tol && residual > 0.5 * previous
    }

    /// Checks every option against its allowed range, as the error of a continuation run.
    pub fn validate<E: std::error::Error>(&self) -> Result<(), ContinuationError<E>> {
        self.check().map_err(|o| ContinuationError::InvalidOption {
            field: o.field,
            value: o.value,
            allowed: o.allowed,
        })
    }

    /// Checks every option against its allowed range: the first one outside it.
    pub fn check(&self) -> Result<(), InvalidOption> {
        let bad = |field, value, allowed| {
            Err(InvalidOption {
                field,
                value,
                allowed,
            })
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.min_step) {
            return bad("min_step", self.min_step, "> 0");
        }
        if !(pos(self.max_step) && self.max_step >= self.min_step) {
            return bad("max_step", self.max_step, ">= min_step");
        }
        if !(self.initial_step >= self.min_step && self.initial_step <= self.max_step) {
            return bad("initial_step", self.initial_step, "[min_step, max_step]");
        }
        if self.p_min.is_nan() || self.p_max.is_nan() || self.p_min >= self.p_max {
            return bad("p_max", self.p_max, "> p_min");
        }
        if self.max_points < 2 {
            return bad("max_points", self.max_points as f64, ">= 2");
        }
        if !pos(self.residual_tol) {
            return bad("residual_tol", self.residual_tol, "> 0");
        }
        if !pos(self.step_tol) {
            return bad("step_tol", self.step_tol, "> 0");
        }
        if !pos(self.noise_residual_tol) {
            return bad("noise_residual_tol", self.noise_residual_tol, "> 0");
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, ">= 1");
        }
        if self.target_iterations == 0 {
            return bad("target_iterations", 0.0, ">= 1");
        }
        if !(pos(self.max_angle) && self.max_angle < std::f64::consts::FRAC_PI_2) {
            return bad("max_angle", self.max_angle, "(0, pi/2)");
        }
        if !pos(self.event_tol) {
            return bad("event_tol", self.event_tol, "> 0");
        }
        Ok(())
    }
}
