//! A frequency sweep by time integration of one isolator (`crank sweep`, and the sweeps drawn
//! in the figures): the isolator of a [`FrcSpec`], a coordinate, and the sweep's own options,
//! all checked before any integration.

use serde::{Deserialize, Serialize};

use super::frc::{check_omega_range, Coordinate, Excitation, FrcSpec, InerterChoice};
use super::StudyError;
use crate::model::{BaseExcited, CrankAngleIsolator};
use crate::numeric::Num;
use crate::sweep::{self, Direction, Integrator, Start, SweepOptions, SweepResult};

/// Most frequencies one sweep may visit.
pub const MAX_FREQUENCIES: f64 = 1e5;

/// Which integrator a sweep uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorChoice {
    /// Fixed-step RK4, the paper's.
    #[default]
    Rk4,
    /// Adaptive Dopri5.
    Adaptive,
}

/// One sweep: what to integrate and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepSpec {
    /// Name in messages and file names.
    pub label: String,
    /// The slider displacement y (stops at the dead-point margin) or the crank angle phi (goes
    /// over the dead points; force excitation, crank inerter).
    pub coordinate: Coordinate,
    /// Up or down.
    pub direction: Direction,
    /// Each frequency from the previous state (a real sweep) or from rest.
    pub start: Start,
    /// Lower end of the range.
    pub omega_min: f64,
    /// Upper end of the range.
    pub omega_max: f64,
    /// Frequency step.
    pub omega_step: f64,
    /// The integrator.
    pub integrator: IntegratorChoice,
    /// RK4 only: steps per forcing period (default: 200, more where 200 would not be stable).
    pub steps_per_period: Option<usize>,
    /// Adaptive only: relative tolerance (default 1e-9).
    pub rtol: Option<f64>,
}

impl Default for SweepSpec {
    fn default() -> Self {
        Self {
            label: String::new(),
            coordinate: Coordinate::Y,
            direction: Direction::Up,
            start: Start::Continue,
            omega_min: 0.1,
            omega_max: 10.0,
            omega_step: 0.001,
            integrator: IntegratorChoice::Rk4,
            steps_per_period: None,
            rtol: None,
        }
    }
}

impl SweepSpec {
    fn context(&self) -> String {
        if self.label.is_empty() {
            "the sweep".into()
        } else {
            format!("the sweep `{}`", self.label)
        }
    }

    /// The options of the sweep layer, for the isolator `model` (its dead-point margin).
    pub fn options(&self, model: &FrcSpec) -> SweepOptions {
        SweepOptions {
            omega_min: self.omega_min,
            omega_max: self.omega_max,
            omega_step: self.omega_step,
            direction: self.direction,
            start: self.start,
            integrator: match self.integrator {
                IntegratorChoice::Rk4 => Integrator::Rk4 {
                    steps_per_period: self.steps_per_period,
                },
                IntegratorChoice::Adaptive => Integrator::Adaptive {
                    rtol: self.rtol.unwrap_or(1e-9),
                },
            },
            dead_point_margin: model.dead_point_margin,
            ..SweepOptions::default()
        }
    }

    /// Checks the sweep and its isolator (or system) before any integration.
    pub fn validate(&self, model: &FrcSpec) -> Result<(), StudyError> {
        super::frc::check_label("label", &self.label)?;
        check_omega_range("omega_min", self.omega_min, "omega_max", self.omega_max)?;
        let span = self.omega_max - self.omega_min;
        if !(self.omega_step > 0.0 && self.omega_step <= span * (1.0 + 1e-12)) {
            return Err(StudyError::invalid(
                "omega_step",
                Num(self.omega_step),
                format!("(0, {}], at most the range", Num(span)),
            ));
        }
        if span / self.omega_step > MAX_FREQUENCIES {
            return Err(StudyError::invalid(
                "omega_step",
                Num(self.omega_step),
                format!(
                    "at least {} (at most 1e5 frequencies per sweep)",
                    Num(span / MAX_FREQUENCIES)
                ),
            ));
        }
        match (self.integrator, self.steps_per_period, self.rtol) {
            (IntegratorChoice::Adaptive, Some(n), _) => {
                return Err(StudyError::invalid(
                    "steps_per_period",
                    n,
                    "none with the adaptive integrator (it chooses its own steps; give `rtol`)",
                ))
            }
            (IntegratorChoice::Rk4, _, Some(r)) => {
                return Err(StudyError::invalid(
                    "rtol",
                    Num(r),
                    "none with RK4 (a fixed step; give `steps_per_period`)",
                ))
            }
            _ => {}
        }
        let check = |e: sweep::SweepError| StudyError::solver(self.context(), e);
        let opts = self.options(model);
        opts.validate().map_err(check)?;
        if let Some(net) = model.network()? {
            if self.coordinate == Coordinate::Phi {
                return Err(StudyError::invalid(
                    "coordinate",
                    "\"phi\"",
                    "\"y\" with a system (the crank angle is a one-node isolator's form)",
                ));
            }
            return sweep::check(&net, &opts).map_err(check);
        }
        let iso = model.isolator()?;
        super::frc::check_damped(model.xi)?;
        if self.coordinate == Coordinate::Phi {
            let phi_ok = model.inerter == InerterChoice::Crank
                && model.excitation == Excitation::Force
                && model.mu_in > 0.0;
            if !phi_ok {
                return Err(StudyError::invalid(
                    "coordinate",
                    "\"phi\"",
                    "\"y\" unless the isolator has a crank inerter with mu_in > 0 under force excitation",
                ));
            }
            if model.dead_point_margin != FrcSpec::default().dead_point_margin {
                return Err(StudyError::invalid(
                    "dead_point_margin",
                    Num(model.dead_point_margin),
                    "not given with coordinate = \"phi\" (the crank angle goes over the dead points)",
                ));
            }
        }
        // The model-dependent checks (a stable RK4 step, the rest position inside the margin).
        match (self.coordinate, model.excitation) {
            (Coordinate::Phi, _) => {
                let ca = CrankAngleIsolator::new(&iso)
                    .map_err(|source| StudyError::model(self.context(), source))?;
                sweep::check(&ca, &opts).map_err(check)
            }
            (Coordinate::Y, Excitation::Force) => sweep::check(&iso, &opts).map_err(check),
            (Coordinate::Y, Excitation::Base) => {
                let base = BaseExcited::new(&iso, model.fe)
                    .map_err(|source| StudyError::model(self.context(), source))?;
                sweep::check(&base, &opts).map_err(check)
            }
        }
    }

    /// Runs the sweep of the isolator `model` (after [`SweepSpec::validate`]).
    pub fn run(&self, model: &FrcSpec) -> Result<SweepResult, StudyError> {
        self.validate(model)?;
        let opts = self.options(model);
        let err = |e: sweep::SweepError| StudyError::solver(self.context(), e);
        if let Some(net) = model.network()? {
            return sweep::sweep(&net, &opts).map_err(err);
        }
        let iso = model.isolator()?;
        let model_err = |source| StudyError::model(self.context(), source);
        match (self.coordinate, model.excitation) {
            (Coordinate::Phi, _) => {
                let ca = CrankAngleIsolator::new(&iso).map_err(model_err)?;
                sweep::sweep(&ca, &opts).map_err(err)
            }
            (Coordinate::Y, Excitation::Force) => sweep::sweep(&iso, &opts).map_err(err),
            (Coordinate::Y, Excitation::Base) => {
                let base = BaseExcited::new(&iso, model.fe).map_err(model_err)?;
                sweep::sweep(&base, &opts).map_err(err)
            }
        }
    }
}
