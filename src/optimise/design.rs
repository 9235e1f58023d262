//! The dimensional design problem: an SI isolator (eq 27), the five crank-inerter variables
//! (r, l, R, m0, x_B0) with their bounds, and the engineering limits. No solver code.
//!
//! The optimiser works in scaled variables z in [0, 1]^5, p = lower + z (upper - lower), so a
//! trust region and finite-difference steps mean the same for a 15 mm crank and a 2 kg flywheel.

use serde::{Deserialize, Serialize};

use super::OptimiseError;
use crate::model::{Friction, ModelError, NondimIsolator};

/// Names of the design variables, in the order of [`Design::to_array`].
pub const NAMES: [&str; 5] = ["r", "l", "R", "m0", "x_b0"];

/// A crank-inerter design (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Design {
    /// Crank radius r (m).
    pub r: f64,
    /// Connecting-rod length l (m).
    pub l: f64,
    /// Flywheel radius R (m).
    #[serde(rename = "R")]
    pub flywheel_radius: f64,
    /// Flywheel mass m0 (kg).
    pub m0: f64,
    /// Slider position at rest x_B0 (m).
    pub x_b0: f64,
}

impl Design {
    /// The variables in the order of [`NAMES`].
    pub fn to_array(&self) -> [f64; 5] {
        [self.r, self.l, self.flywheel_radius, self.m0, self.x_b0]
    }

    /// A design from variables in the order of [`NAMES`].
    pub fn from_array(a: [f64; 5]) -> Self {
        Self {
            r: a[0],
            l: a[1],
            flywheel_radius: a[2],
            m0: a[3],
            x_b0: a[4],
        }
    }
}

/// The isolator the inerter is designed for, as written in a study file (SI units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IsolatorSpec {
    /// Isolated mass m (kg).
    pub m: f64,
    /// Spring stiffness k (N/m).
    pub k: f64,
    /// Viscous damping c (N s/m); give this or `xi`.
    #[serde(default)]
    pub c: Option<f64>,
    /// Damping ratio xi = c / (2 sqrt(m k)); give this or `c`.
    #[serde(default)]
    pub xi: Option<f64>,
    /// Amplitude of the harmonic force f_e (N).
    pub f_e: f64,
    /// Frequency band [f_lo, f_hi] (Hz) over which the peak transmissibility counts.
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub band_hz: [f64; 2],
    /// Rotational inertia of the crankshaft itself, added to the flywheel's m0 R^2 / 2 (kg m^2,
    /// default 0).
    #[serde(default)]
    pub crankshaft_inertia: f64,
    /// The device's Coulomb friction f_c (N, eq 24; default 0, as section 6 assumes).
    #[serde(default)]
    pub friction: f64,
    /// The velocity eps of the friction's smoothing f_c tanh(y' / eps) (m/s, default 1 mm/s;
    /// used only with friction).
    #[serde(default = "default_friction_smoothing")]
    pub friction_smoothing: f64,
}

fn default_friction_smoothing() -> f64 {
    1e-3
}

/// The isolator with its damping resolved (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DesignIsolator {
    /// Isolated mass m (kg).
    pub m: f64,
    /// Spring stiffness k (N/m).
    pub k: f64,
    /// Viscous damping c (N s/m).
    pub c: f64,
    /// Amplitude of the harmonic force f_e (N).
    pub f_e: f64,
    /// Frequency band (Hz).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub band_hz: [f64; 2],
    /// Crankshaft inertia (kg m^2).
    pub crankshaft_inertia: f64,
    /// The device's friction (N, m/s; none by default).
    #[serde(default)]
    pub friction: Friction,
}

impl DesignIsolator {
    /// Natural frequency omega_0 = sqrt(k/m) without inerter (rad/s), the time scale of eq 28.
    pub fn omega0(&self) -> f64 {
        (self.k / self.m).sqrt()
    }

    /// Damping ratio xi.
    pub fn xi(&self) -> f64 {
        self.c / (2.0 * (self.m * self.k).sqrt())
    }

    /// The band as non-dimensional frequencies Omega = 2 pi f / omega_0.
    pub fn band_omega(&self) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI / self.omega0();
        (self.band_hz[0] * w, self.band_hz[1] * w)
    }
}

/// Lower and upper bounds of the design variables.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Crank radius r (m).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub r: [f64; 2],
    /// Connecting-rod length l (m).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub l: [f64; 2],
    /// Flywheel radius R (m).
    #[serde(rename = "R")]
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub flywheel_radius: [f64; 2],
    /// Flywheel mass m0 (kg).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub m0: [f64; 2],
    /// Slider position at rest x_B0 (m).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub x_b0: [f64; 2],
}

impl Bounds {
    /// The bounds in the order of [`NAMES`].
    pub fn to_array(&self) -> [[f64; 2]; 5] {
        [self.r, self.l, self.flywheel_radius, self.m0, self.x_b0]
    }
}

/// The engineering limits (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Largest |y| of any stable response in the band (m).
    pub stroke_max: f64,
    /// Smallest distance between the slider and either dead point over any stable response
    /// in the band, and at rest (m).
    pub dead_point_margin: f64,
    /// Largest peak inerter force of any stable response in the band (N).
    pub force_max: f64,
    /// Flywheel mass budget (kg).
    pub flywheel_mass_max: f64,
    /// Flywheel radius budget (m).
    pub flywheel_radius_max: f64,
    /// Smallest rod-to-crank ratio l / r (> 1).
    pub rod_crank_ratio_min: f64,
}

/// A constraint linear in the design variables: coefficients . p <= bound.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinearConstraint {
    /// The limit it expresses.
    pub name: Limit,
    /// Coefficients on (r, l, R, m0, x_b0).
    pub coefficients: [f64; 5],
    /// Right-hand side.
    pub bound: f64,
}

/// A limit of the design problem: the nonlinear ones the evaluation measures and the linear
/// ones on the variables. Named in files and messages by [`Limit::name`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Limit {
    /// Largest |y| of any counted response against `stroke_max`.
    Stroke,
    /// Smallest distance to a dead point against `dead_point_margin`.
    DeadPoint,
    /// Peak inerter force against `force_max`.
    Force,
    /// Some frequency of the band has no counted stable response.
    Coverage,
    /// The flywheel mass budget.
    FlywheelMass,
    /// The flywheel radius budget.
    FlywheelRadius,
    /// l / r at least `rod_crank_ratio_min`.
    RodCrankRatio,
    /// x_B0 at least the margin below the upper dead point l + r.
    #[serde(rename = "x_b0_below_upper_dead_point")]
    XB0BelowUpperDeadPoint,
    /// x_B0 at least the margin above the lower dead point l - r.
    #[serde(rename = "x_b0_above_lower_dead_point")]
    XB0AboveLowerDeadPoint,
}

impl Limit {
    /// The limit's name in files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Limit::Stroke => "stroke",
            Limit::DeadPoint => "dead_point",
            Limit::Force => "force",
            Limit::Coverage => "coverage",
            Limit::FlywheelMass => "flywheel_mass",
            Limit::FlywheelRadius => "flywheel_radius",
            Limit::RodCrankRatio => "rod_crank_ratio",
            Limit::XB0BelowUpperDeadPoint => "x_b0_below_upper_dead_point",
            Limit::XB0AboveLowerDeadPoint => "x_b0_above_lower_dead_point",
        }
    }
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The whole design problem.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignProblem {
    /// The isolator.
    pub isolator: DesignIsolator,
    /// Bounds of the variables.
    pub bounds: Bounds,
    /// The limits.
    pub limits: Limits,
}

fn check(field: &str, value: f64, ok: bool, allowed: &str) -> Result<(), OptimiseError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(OptimiseError::InvalidInput {
            field: field.to_owned(),
            value,
            allowed: allowed.to_owned(),
        })
    }
}

/// The range of a device friction f_c against the forcing amplitude f_e: from f_c = f_e on, the
/// friction holds the mass still (it sticks), which the smoothed model is not meant to describe.
pub(crate) fn friction_allowed(f_e: f64) -> String {
    format!(
        "[0, f_e = {} N] (from f_c = f_e on the device sticks)",
        crate::numeric::Num(f_e)
    )
}

impl IsolatorSpec {
    /// Checks the spec and resolves the damping.
    pub fn resolve(&self) -> Result<DesignIsolator, OptimiseError> {
        check("isolator.m", self.m, self.m > 0.0, "> 0 kg")?;
        check("isolator.k", self.k, self.k > 0.0, "> 0 N/m")?;
        check("isolator.f_e", self.f_e, self.f_e > 0.0, "> 0 N")?;
        let [lo, hi] = self.band_hz;
        check("isolator.band_hz[0]", lo, lo > 0.0, "> 0 Hz")?;
        check("isolator.band_hz[1]", hi, hi > lo, "> band_hz[0]")?;
        check(
            "isolator.crankshaft_inertia",
            self.crankshaft_inertia,
            self.crankshaft_inertia >= 0.0,
            ">= 0 kg m^2",
        )?;
        check(
            "isolator.friction",
            self.friction,
            (0.0..=self.f_e).contains(&self.friction),
            &friction_allowed(self.f_e),
        )?;
        check(
            "isolator.friction_smoothing",
            self.friction_smoothing,
            self.friction_smoothing > 0.0,
            "> 0 m/s",
        )?;
        let c = match (self.c, self.xi) {
            (Some(c), None) => {
                check("isolator.c", c, c >= 0.0, ">= 0 N s/m")?;
                c
            }
            (None, Some(xi)) => {
                check("isolator.xi", xi, xi >= 0.0, ">= 0")?;
                2.0 * xi * (self.m * self.k).sqrt()
            }
            (c, _) => {
                return Err(OptimiseError::InvalidInput {
                    field: "isolator.c / isolator.xi".into(),
                    value: c.unwrap_or(f64::NAN),
                    allowed: "exactly one of the two".into(),
                })
            }
        };
        Ok(DesignIsolator {
            m: self.m,
            k: self.k,
            c,
            f_e: self.f_e,
            band_hz: self.band_hz,
            crankshaft_inertia: self.crankshaft_inertia,
            friction: Friction {
                force: self.friction,
                smoothing: self.friction_smoothing,
            },
        })
    }
}

impl DesignProblem {
    /// A checked problem: finite positive bounds with lower < upper, positive limits, l/r > 1.
    pub fn new(
        isolator: DesignIsolator,
        bounds: Bounds,
        limits: Limits,
    ) -> Result<Self, OptimiseError> {
        for (name, [lo, hi]) in NAMES.iter().zip(bounds.to_array()) {
            check(&format!("bounds.{name}[0]"), lo, lo > 0.0, "> 0")?;
            if !(hi.is_finite() && hi > lo) {
                return Err(OptimiseError::InvalidInput {
                    field: format!("bounds.{name}"),
                    value: hi,
                    allowed: format!("upper > lower = {lo} (the bounds are inverted or equal)"),
                });
            }
        }
        let l = &limits;
        check(
            "limits.stroke_max",
            l.stroke_max,
            l.stroke_max > 0.0,
            "> 0 m",
        )?;
        check(
            "limits.dead_point_margin",
            l.dead_point_margin,
            l.dead_point_margin > 0.0,
            "> 0 m",
        )?;
        check("limits.force_max", l.force_max, l.force_max > 0.0, "> 0 N")?;
        check(
            "limits.flywheel_mass_max",
            l.flywheel_mass_max,
            l.flywheel_mass_max > 0.0,
            "> 0 kg",
        )?;
        check(
            "limits.flywheel_radius_max",
            l.flywheel_radius_max,
            l.flywheel_radius_max > 0.0,
            "> 0 m",
        )?;
        check(
            "limits.rod_crank_ratio_min",
            l.rod_crank_ratio_min,
            l.rod_crank_ratio_min > 1.0,
            "> 1 (the rod must be longer than the crank)",
        )?;
        Ok(Self {
            isolator,
            bounds,
            limits,
        })
    }

    /// The design at scaled variables z (z in [0, 1]^5).
    pub fn design(&self, z: &[f64; 5]) -> Design {
        let b = self.bounds.to_array();
        Design::from_array(std::array::from_fn(|i| {
            b[i][0] + z[i] * (b[i][1] - b[i][0])
        }))
    }

    /// The scaled variables of a design.
    pub fn scaled(&self, d: &Design) -> [f64; 5] {
        let b = self.bounds.to_array();
        let p = d.to_array();
        std::array::from_fn(|i| (p[i] - b[i][0]) / (b[i][1] - b[i][0]))
    }

    /// Widths upper - lower of the bounds (the chain-rule factor from z to SI).
    pub fn widths(&self) -> [f64; 5] {
        self.bounds.to_array().map(|[lo, hi]| hi - lo)
    }

    /// Rotational inertia I_m = m0 R^2 / 2 + the crankshaft's (kg m^2).
    pub fn inertia(&self, d: &Design) -> f64 {
        0.5 * d.m0 * d.flywheel_radius * d.flywheel_radius + self.isolator.crankshaft_inertia
    }

    /// Nominal inertance I_m / r^2 (kg), the constant of a classic inerter of the same size.
    pub fn nominal_inertance(&self, d: &Design) -> f64 {
        self.inertia(d) / (d.r * d.r)
    }

    /// Checks that the model can describe a design: its SI geometry (r > 0, l > r, x_B0 within
    /// (l - r, l + r)), a positive flywheel, and the non-dimensional isolator it gives.
    pub fn check_design(&self, d: &Design) -> Result<(), ModelError> {
        crate::model::CrankGeometry::new(d.r, d.l, d.x_b0)?;
        crate::model::CrankDevice::new(
            crate::model::CrankGeometry::new(d.r, d.l, d.x_b0)?,
            d.m0,
            d.flywheel_radius,
            self.isolator.crankshaft_inertia,
            0.0,
        )?;
        self.nondim(d).map(|_| ())
    }

    /// The non-dimensional isolator of a design (eqs 28-32): mu_in = I_m / (m r^2),
    /// L = l / r, X_B0 = x_B0 / r, F_e = f_e / (k r), and the friction f_c / (k r) with its
    /// smoothing eps / (r omega_0).
    pub fn nondim(&self, d: &Design) -> Result<NondimIsolator, ModelError> {
        let iso = &self.isolator;
        let friction = Friction::new(
            iso.friction.force / (iso.k * d.r),
            iso.friction.smoothing / (d.r * iso.omega0()),
        )?;
        Ok(NondimIsolator::crank(
            self.inertia(d) / (iso.m * d.r * d.r),
            iso.xi(),
            d.l / d.r,
            d.x_b0 / d.r,
            iso.f_e / (iso.k * d.r),
        )?
        .with_friction(friction))
    }

    /// The constraints that are linear in the variables: flywheel budgets, rod-to-crank ratio,
    /// and x_B0 at least the dead-point margin inside (l - r, l + r).
    pub fn linear_constraints(&self) -> Vec<LinearConstraint> {
        let l = &self.limits;
        let d = l.dead_point_margin;
        vec![
            LinearConstraint {
                name: Limit::FlywheelMass,
                coefficients: [0.0, 0.0, 0.0, 1.0, 0.0],
                bound: l.flywheel_mass_max,
            },
            LinearConstraint {
                name: Limit::FlywheelRadius,
                coefficients: [0.0, 0.0, 1.0, 0.0, 0.0],
                bound: l.flywheel_radius_max,
            },
            LinearConstraint {
                name: Limit::RodCrankRatio,
                coefficients: [l.rod_crank_ratio_min, -1.0, 0.0, 0.0, 0.0],
                bound: 0.0,
            },
            LinearConstraint {
                name: Limit::XB0BelowUpperDeadPoint,
                coefficients: [-1.0, -1.0, 0.0, 0.0, 1.0],
                bound: -d,
            },
            LinearConstraint {
                name: Limit::XB0AboveLowerDeadPoint,
                coefficients: [-1.0, 1.0, 0.0, 0.0, -1.0],
                bound: -d,
            },
        ]
    }

    /// The linear constraints in scaled variables, each row normalised: (a, b) with a . z <= b.
    pub fn scaled_linear_constraints(&self) -> Vec<([f64; 5], f64, Limit)> {
        let b = self.bounds.to_array();
        self.linear_constraints()
            .into_iter()
            .map(|c| {
                let a: [f64; 5] = std::array::from_fn(|i| c.coefficients[i] * (b[i][1] - b[i][0]));
                let rhs = c.bound - (0..5).map(|i| c.coefficients[i] * b[i][0]).sum::<f64>();
                let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-300);
                (a.map(|v| v / norm), rhs / norm, c.name)
            })
            .collect()
    }

    /// The largest normalised violation of the linear constraints at z, with its limit.
    pub fn linear_violation(&self, z: &[f64; 5]) -> (f64, Limit) {
        self.scaled_linear_constraints()
            .into_iter()
            .map(|(a, b, name)| ((0..5).map(|i| a[i] * z[i]).sum::<f64>() - b, name))
            .fold((f64::NEG_INFINITY, Limit::FlywheelMass), |acc, v| {
                if v.0 > acc.0 {
                    v
                } else {
                    acc
                }
            })
    }
}
