//! The crank inerter as a device in SI units: flywheel, crankshaft inertia and Coulomb friction
//! (paper eqs 14-16, 22-26), and its response to a prescribed harmonic motion (sections 4-5).

use serde::{Deserialize, Serialize};

use super::error::{non_negative, positive, ModelError};
use super::geometry::CrankGeometry;
use super::inerter::{CrankInerter, Inerter};

/// How the sign of the velocity in the friction law is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum FrictionLaw {
    /// The exact Coulomb law, sgn(v) with sgn(0) = 0 (eqs 24-25).
    #[default]
    Coulomb,
    /// tanh(v / velocity_scale), a smooth sign for smooth solvers; it differs from sgn(v) by less
    /// than 1 % once |v| > 2.65 velocity_scale (m/s).
    Regularised {
        /// Velocity over which the sign goes from -0.76 to +0.76 (m/s).
        velocity_scale: f64,
    },
}

impl FrictionLaw {
    /// The sign of `v` under this law (eq 25 or its tanh regularisation).
    pub fn sign(&self, v: f64) -> f64 {
        match *self {
            FrictionLaw::Coulomb => {
                if v > 0.0 {
                    1.0
                } else if v < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
            FrictionLaw::Regularised { velocity_scale } => (v / velocity_scale).tanh(),
        }
    }
}

/// A crank inerter device in SI units (m, kg, N).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawDevice")]
pub struct CrankDevice {
    /// Slider-crank geometry (m).
    pub geometry: CrankGeometry,
    /// Flywheel mass m0 (kg).
    pub flywheel_mass: f64,
    /// Flywheel radius R (m).
    pub flywheel_radius: f64,
    /// Inertia of the crankshaft and flange without the flywheel, I_m0 (kg m^2), added to m0 R^2/2.
    pub crankshaft_inertia: f64,
    /// Coulomb friction force f_c (N, eq 24).
    pub friction: f64,
}

/// Unvalidated device as read from a file.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDevice {
    geometry: CrankGeometry,
    flywheel_mass: f64,
    flywheel_radius: f64,
    #[serde(default)]
    crankshaft_inertia: f64,
    #[serde(default)]
    friction: f64,
}

impl TryFrom<RawDevice> for CrankDevice {
    type Error = ModelError;
    fn try_from(d: RawDevice) -> Result<Self, ModelError> {
        CrankDevice::new(
            d.geometry,
            d.flywheel_mass,
            d.flywheel_radius,
            d.crankshaft_inertia,
            d.friction,
        )
    }
}

/// The parts of the device force at one instant (N).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForceParts {
    /// f_I1 = I_m a(x) x'' (eq 16).
    pub f_i1: f64,
    /// f_I2 = I_m b(x) x'^2 (eq 16).
    pub f_i2: f64,
    /// Inertia force F_I = f_I1 + f_I2 (eq 16).
    pub inertia: f64,
    /// Friction F_f = f_c sgn(x') (eq 24).
    pub friction: f64,
    /// Total force F = F_I + F_f (eq 26).
    pub total: f64,
}

impl CrankDevice {
    /// A device; masses, radius, inertia and friction must be finite, m0 and R positive.
    pub fn new(
        geometry: CrankGeometry,
        flywheel_mass: f64,
        flywheel_radius: f64,
        crankshaft_inertia: f64,
        friction: f64,
    ) -> Result<Self, ModelError> {
        positive("flywheel_mass", flywheel_mass)?;
        positive("flywheel_radius", flywheel_radius)?;
        non_negative("crankshaft_inertia", crankshaft_inertia)?;
        non_negative("friction", friction)?;
        Ok(Self {
            geometry,
            flywheel_mass,
            flywheel_radius,
            crankshaft_inertia,
            friction,
        })
    }

    /// Rotational inertia I_m = m0 R^2 / 2 + I_m0 (kg m^2): a solid disc flywheel (eq 14) on a
    /// crankshaft of measured inertia I_m0; both turn with the crank, so the inertias add.
    pub fn rotational_inertia(&self) -> f64 {
        0.5 * self.flywheel_mass * self.flywheel_radius.powi(2) + self.crankshaft_inertia
    }

    /// The device's inertia part as an [`Inerter`].
    pub fn inerter(&self) -> CrankInerter {
        CrankInerter {
            geometry: self.geometry,
            inertia: self.rotational_inertia(),
        }
    }

    /// The force parts at displacement x (m), velocity v (m/s) and acceleration acc (m/s^2).
    pub fn force(&self, x: f64, v: f64, acc: f64, law: FrictionLaw) -> ForceParts {
        let t = self.inerter().terms(x);
        let f_i1 = t.inertance * acc;
        let f_i2 = t.velocity * v * v;
        let friction = self.friction * law.sign(v);
        ForceParts {
            f_i1,
            f_i2,
            inertia: f_i1 + f_i2,
            friction,
            total: f_i1 + f_i2 + friction,
        }
    }

    /// Inertance under harmonic motion of amplitude X, m_in = I_m [a(x) + b(x)(x - X^2/x)] (eq 22),
    /// in kg. `None` at x = 0, where the acceleration vanishes and F_I / x'' is undefined.
    pub fn harmonic_inertance(&self, x: f64, amplitude: f64) -> Option<f64> {
        if x == 0.0 {
            return None;
        }
        let c = self.geometry.coefficients(x);
        Some(self.rotational_inertia() * (c.a + c.b * (x - amplitude * amplitude / x)))
    }

    /// Negative stiffness under harmonic motion, k_in = -omega^2 m_in (eq 23), in N/m.
    pub fn harmonic_negative_stiffness(&self, x: f64, amplitude: f64, omega: f64) -> Option<f64> {
        self.harmonic_inertance(x, amplitude)
            .map(|m| -omega * omega * m)
    }
}

/// A prescribed motion x = X sin(2 pi f t), as in the device tests of section 4.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HarmonicMotion {
    /// Amplitude X (m).
    pub amplitude: f64,
    /// Frequency f (Hz).
    pub frequency: f64,
}

/// Highest frequency of a simulated device test (Hz).
pub const MAX_TEST_FREQUENCY: f64 = 1000.0;

impl HarmonicMotion {
    /// A motion that stays strictly inside the device's stroke.
    pub fn new(amplitude: f64, frequency: f64, device: &CrankDevice) -> Result<Self, ModelError> {
        positive("amplitude", amplitude)?;
        positive("frequency", frequency)?;
        if frequency > MAX_TEST_FREQUENCY {
            return Err(ModelError::OutOfRange {
                field: "frequency",
                value: frequency,
                allowed: "(0, 1000] Hz (the forces grow as its square; beyond, no rig runs)".into(),
            });
        }
        let (lo, hi) = device.geometry.stroke();
        let max = hi.min(-lo);
        if amplitude >= max {
            return Err(ModelError::OutOfRange {
                field: "amplitude",
                value: amplitude,
                allowed: format!(
                    "(0, {}) so that x_b0 -+ X stays between the dead points",
                    crate::numeric::Num(max)
                ),
            });
        }
        Ok(Self {
            amplitude,
            frequency,
        })
    }

    /// Circular frequency omega = 2 pi f (rad/s).
    pub fn omega(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.frequency
    }

    /// Displacement, velocity and acceleration at time t.
    pub fn state(&self, t: f64) -> (f64, f64, f64) {
        let w = self.omega();
        let (s, c) = (w * t).sin_cos();
        let x = self.amplitude * s;
        (x, self.amplitude * w * c, -w * w * x)
    }
}

/// The force record of a simulated device test: one row per sample over whole cycles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestRecord {
    /// Time (s).
    pub t: Vec<f64>,
    /// Displacement (m).
    pub x: Vec<f64>,
    /// Velocity (m/s).
    pub v: Vec<f64>,
    /// Acceleration (m/s^2).
    pub acc: Vec<f64>,
    /// The force parts (N).
    pub force: Vec<ForceParts>,
}

/// Simulates a device test: the device forces under the prescribed motion over `cycles` periods,
/// `samples_per_cycle` samples each (end point of the last cycle included).
pub fn simulate_test(
    device: &CrankDevice,
    motion: &HarmonicMotion,
    cycles: usize,
    samples_per_cycle: usize,
    law: FrictionLaw,
) -> TestRecord {
    let n = cycles * samples_per_cycle + 1;
    let dt = 1.0 / (motion.frequency * samples_per_cycle as f64);
    let mut rec = TestRecord {
        t: Vec::with_capacity(n),
        x: Vec::with_capacity(n),
        v: Vec::with_capacity(n),
        acc: Vec::with_capacity(n),
        force: Vec::with_capacity(n),
    };
    for i in 0..n {
        let t = i as f64 * dt;
        let (x, v, acc) = motion.state(t);
        rec.t.push(t);
        rec.x.push(x);
        rec.v.push(v);
        rec.acc.push(acc);
        rec.force.push(device.force(x, v, acc, law));
    }
    rec
}

/// Work done by a force history over the record, the integral of F x' dt (eq 19), by the
/// trapezoidal rule (spectrally accurate for a smooth periodic integrand over whole cycles).
pub fn work(rec: &TestRecord, force: impl Fn(&ForceParts) -> f64) -> f64 {
    let mut w = 0.0;
    for i in 1..rec.t.len() {
        let dt = rec.t[i] - rec.t[i - 1];
        w += 0.5 * dt * (force(&rec.force[i]) * rec.v[i] + force(&rec.force[i - 1]) * rec.v[i - 1]);
    }
    w
}
