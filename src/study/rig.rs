//! The Monte Carlo rig test of a crank isolator design: at each of a set of frequencies, draw
//! random initial states of the crank (angle and flywheel speed, deterministic seeds), integrate
//! each in the crank angle to its steady motion, and report every attractor reached with its
//! basin share (and its confidence interval), its TR, stroke, dead-point clearance and inerter
//! force, and which limit it breaks. What a test rig started by hand would find; what the design
//! summary must list.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::StudyError;
use crate::basins::{self, BasinCensus, BasinOptions};
use crate::model::CrankAngleIsolator;
use crate::numeric::{periodic_max, Num};
use crate::response::CrankMotion;
use crate::sweep::{self, Integrator, SweepEnd};

/// RK4 steps per forcing period of the recorded cycle from which an attractor's measures are
/// taken (the TR's sampled peak is then within 1e-6 of its refined value).
const RECORD_STEPS: usize = 1024;

/// How a census integrates its states in the crank angle (the `integrator` key of the `[rig]`
/// and `[reachability]` tables).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CensusIntegrator {
    /// RK4 below [`DOPRI5_ABOVE`] times the natural frequency, Dopri5 at or above it (the
    /// default). There the forcing period, not the isolator's, sets Dopri5's step, while the
    /// transients die out over many forcing periods that RK4 resolves with 200 steps each:
    /// on the optimum's rig states Dopri5 takes a half to a third of RK4's time at 4.9 and
    /// 20 Hz (Omega 2.5 and 10), and three to four times as long at Omega 0.2 and 0.5
    /// (BENCHMARKS.md, `benches/basins.rs`).
    #[default]
    Auto,
    /// RK4, the paper's 200 steps per period or more where 200 would not be stable.
    Rk4,
    /// Dopri5 at relative tolerance [`DOPRI5_RTOL`].
    Dopri5,
}

/// Above this frequency ratio (Omega = f / f0) [`CensusIntegrator::Auto`] integrates by Dopri5.
pub const DOPRI5_ABOVE: f64 = 2.0;

/// The relative tolerance of a census's Dopri5 (on the optimum's rig states at 4.9 and 20 Hz
/// the attractors' TR agrees with RK4's to 1e-12; their extremes differ by RK4's error at 200
/// steps a period, up to 1e-5 at Omega 2).
pub const DOPRI5_RTOL: f64 = 1e-11;

impl CensusIntegrator {
    /// The integrator at frequency ratio omega.
    pub fn at(self, omega: f64) -> Integrator {
        let rk4 = Integrator::Rk4 {
            steps_per_period: None,
        };
        let dopri5 = Integrator::Adaptive { rtol: DOPRI5_RTOL };
        match self {
            Self::Rk4 => rk4,
            Self::Dopri5 => dopri5,
            Self::Auto if omega >= DOPRI5_ABOVE => dopri5,
            Self::Auto => rk4,
        }
    }

    /// The basin census's options at frequency ratio omega: the default ones, integrated by
    /// this integrator.
    pub fn basin_options(self, omega: f64) -> BasinOptions {
        let mut opts = BasinOptions::default();
        opts.settle.integrator = self.at(omega);
        opts
    }
}

/// What the rig test draws and where (the `[rig]` table of a design study).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigSpec {
    /// Frequencies (Hz); empty (the default) for `count` log-spaced over the design's band.
    pub frequencies_hz: Vec<f64>,
    /// Log-spaced frequencies when none are listed (default 24).
    pub count: usize,
    /// Initial states per frequency (default 48).
    pub states: usize,
    /// Largest initial crank angle away from rest (rad, default pi: any angle).
    pub angle_max: f64,
    /// Largest initial flywheel speed (rad/s, default 25, about four turns a second).
    pub speed_max: f64,
    /// Seed of the draws (default 1); frequency i draws from stream i.
    pub seed: u64,
    /// How each state is integrated (default `auto`).
    pub integrator: CensusIntegrator,
}

impl Default for RigSpec {
    fn default() -> Self {
        Self {
            frequencies_hz: Vec::new(),
            count: 24,
            states: 48,
            angle_max: std::f64::consts::PI,
            speed_max: 25.0,
            seed: 1,
            integrator: CensusIntegrator::Auto,
        }
    }
}

impl RigSpec {
    /// Refuses a spec that cannot give an answer, naming the key.
    pub fn validate(&self, band_hz: (f64, f64)) -> Result<(), StudyError> {
        self.validate_as("rig", band_hz)
    }

    /// Refuses a spec that cannot give an answer, naming the key within `table`.
    pub fn validate_as(&self, table: &str, band_hz: (f64, f64)) -> Result<(), StudyError> {
        if !(1..=100_000).contains(&self.states) {
            return Err(StudyError::invalid(
                format!("{table}.states"),
                self.states,
                "1 to 100000",
            ));
        }
        if self.frequencies_hz.is_empty() && !(1..=1000).contains(&self.count) {
            return Err(StudyError::invalid(
                format!("{table}.count"),
                self.count,
                "1 to 1000",
            ));
        }
        for (i, f) in self.frequencies_hz.iter().enumerate() {
            if !(f.is_finite() && *f > 0.0) {
                return Err(StudyError::invalid(
                    format!("{table}.frequencies_hz[{i}]"),
                    Num(*f),
                    "a positive frequency (Hz)",
                ));
            }
        }
        if !(self.angle_max >= 0.0 && self.angle_max <= std::f64::consts::PI) {
            return Err(StudyError::invalid(
                format!("{table}.angle_max"),
                Num(self.angle_max),
                "[0, pi] rad",
            ));
        }
        if !(self.speed_max >= 0.0 && self.speed_max <= 1e4) {
            return Err(StudyError::invalid(
                format!("{table}.speed_max"),
                Num(self.speed_max),
                "[0, 1e4] rad/s",
            ));
        }
        if !(band_hz.0 > 0.0 && band_hz.1 >= band_hz.0) {
            return Err(StudyError::invalid(
                "band_hz",
                format!("[{}, {}]", Num(band_hz.0), Num(band_hz.1)),
                "0 < lo <= hi",
            ));
        }
        Ok(())
    }

    /// The frequencies tested (Hz).
    pub fn frequencies(&self, (lo, hi): (f64, f64)) -> Vec<f64> {
        if !self.frequencies_hz.is_empty() {
            return self.frequencies_hz.clone();
        }
        let n = self.count;
        (0..n)
            .map(|i| match n {
                1 => (lo * hi).sqrt(),
                _ => lo * (hi / lo).powf(i as f64 / (n - 1) as f64),
            })
            .collect()
    }

    /// The initial states (phi, dphi/dtheta) drawn at forcing frequency `hz` (the i-th tested)
    /// about the rest angle: uniform in angle and flywheel speed.
    pub fn draw(&self, i: usize, hz: f64, rest: f64) -> Vec<Vec<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(i as u64);
        (0..self.states)
            .map(|_| {
                let a: f64 = rng.random_range(-1.0..=1.0);
                let s: f64 = rng.random_range(-1.0..=1.0);
                // theta = 2 pi f t, so dphi/dtheta = (dphi/dt) / (2 pi f).
                vec![
                    rest + self.angle_max * a,
                    self.speed_max * s / (std::f64::consts::TAU * hz),
                ]
            })
            .collect()
    }
}

/// The design's scale (SI) and the limits its summary claims.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RigLimits {
    /// Crank radius r (m): the unit of the non-dimensional displacements.
    pub r: f64,
    /// Spring stiffness k (N/m): k r is the unit of the non-dimensional forces.
    pub k: f64,
    /// Natural frequency (Hz): Omega = f / f0.
    pub f0_hz: f64,
    /// Largest |y| allowed (m).
    pub stroke_max: f64,
    /// Smallest distance to either dead point allowed (m).
    pub dead_point_margin: f64,
    /// Largest inerter force allowed (N).
    pub force_max: f64,
    /// The peak TR the summary reports.
    pub peak_tr: f64,
}

impl RigLimits {
    /// The non-dimensional rig with no limits: unit scale (r = k = 1, f0 = 1 Hz, so the
    /// frequencies are Omega) and nothing to break, for a census of what the model settles on.
    pub fn unbounded() -> Self {
        Self {
            r: 1.0,
            k: 1.0,
            f0_hz: 1.0,
            stroke_max: f64::INFINITY,
            dead_point_margin: 0.0,
            force_max: f64::INFINITY,
            peak_tr: f64::INFINITY,
        }
    }
}

/// A limit an attractor breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigLimit {
    /// Its stroke is above stroke_max.
    Stroke,
    /// It comes closer to a dead point than the margin (or goes over one).
    DeadPoint,
    /// Its inerter force is above force_max.
    Force,
    /// Its TR is above the peak the summary reports.
    PeakTr,
}

/// One attractor the rig found at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigAttractor {
    /// How the crank moves.
    pub motion: Option<CrankMotion>,
    /// Forcing periods per cycle.
    pub period: usize,
    /// Whole turns per cycle.
    pub turns: i32,
    /// TR over the cycle.
    pub tr: f64,
    /// Largest |y| (m).
    pub stroke: f64,
    /// Closest approach to a dead point (m; 0 if it goes over one).
    pub clearance: f64,
    /// Largest |inerter force| (N).
    pub force: f64,
    /// States that reached it.
    pub count: usize,
    /// Its basin share, count / states.
    pub share: f64,
    /// The share's 95 % Wilson interval.
    pub interval: (f64, f64),
    /// The limits it breaks (empty if none).
    pub breaks: Vec<RigLimit>,
    /// The state (phi, dphi/dtheta) at phase 0 on it.
    pub state: Vec<f64>,
}

/// The rig's findings at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigPoint {
    /// Frequency (Hz).
    pub hz: f64,
    /// The attractors, by increasing TR.
    pub attractors: Vec<RigAttractor>,
    /// States not steady within the periods allowed, and the share's interval.
    pub unsettled: usize,
    /// The unsettled share's 95 % Wilson interval.
    pub unsettled_interval: (f64, f64),
    /// States whose integration failed.
    pub failed: usize,
    /// How the first of them ended.
    pub first_failure: Option<SweepEnd>,
    /// States whose RK4 integration diverged and that Dopri5 settled again (counted where
    /// that ended: an attractor, unsettled or failed).
    #[serde(default)]
    pub retried: usize,
}

/// The rig test of one design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigTest {
    /// What was drawn.
    pub spec: RigSpec,
    /// The limits checked.
    pub limits: RigLimits,
    /// The findings by frequency.
    pub points: Vec<RigPoint>,
    /// Attractors (counted once per frequency) that break a limit.
    pub breaking: usize,
    /// States in all that did not settle or failed.
    pub unresolved: usize,
    /// True if no attractor breaks a limit and every state settled.
    pub passed: bool,
}

/// Runs the rig test of the crank-angle model `model` with the scale and limits `limits` at
/// the frequencies of `spec` over `band_hz`.
pub fn rig_test(
    model: &CrankAngleIsolator,
    limits: RigLimits,
    spec: &RigSpec,
    band_hz: (f64, f64),
) -> Result<RigTest, StudyError> {
    spec.validate(band_hz)?;
    let rest = model.rest_angle();
    let points = spec
        .frequencies(band_hz)
        .into_iter()
        .enumerate()
        .map(|(i, hz)| {
            let omega = hz / limits.f0_hz;
            let states = spec.draw(i, hz, rest);
            let opts = spec.integrator.basin_options(omega);
            let c = basins::census(model, omega, &states, &opts)
                .map_err(|e| StudyError::solver(format!("the rig test at {hz} Hz"), e))?;
            Ok(rig_point(model, &limits, hz, c))
        })
        .collect::<Result<Vec<_>, StudyError>>()?;
    let breaking = points
        .iter()
        .flat_map(|p| &p.attractors)
        .filter(|a| !a.breaks.is_empty())
        .count();
    let unresolved = points.iter().map(|p| p.unsettled + p.failed).sum();
    Ok(RigTest {
        spec: spec.clone(),
        limits,
        points,
        breaking,
        unresolved,
        passed: breaking == 0 && unresolved == 0,
    })
}

fn rig_point(model: &CrankAngleIsolator, limits: &RigLimits, hz: f64, c: BasinCensus) -> RigPoint {
    let (mut failed, mut first_failure) = (c.failed, c.first_failure);
    let mut attractors = Vec::with_capacity(c.basins.len());
    for b in &c.basins {
        let p = &b.point;
        // A cycle that settled once and fails on the finer record counts as failed states.
        let (stroke, clearance, force, tr) =
            match cycle_measures(model, c.omega, &p.state(), p.period) {
                Ok(m) => m,
                Err(e) => {
                    failed += b.count;
                    first_failure.get_or_insert(e);
                    continue;
                }
            };
        let mut a = RigAttractor {
            motion: p.motion,
            period: p.period,
            turns: p.turns,
            tr,
            stroke: limits.r * stroke,
            clearance: limits.r * clearance,
            force: limits.k * limits.r * force,
            count: b.count,
            share: b.share,
            interval: b.interval,
            breaks: Vec::new(),
            state: p.state(),
        };
        a.breaks = breaks(&a, limits);
        attractors.push(a);
    }
    RigPoint {
        hz,
        attractors,
        unsettled: c.unsettled,
        unsettled_interval: c.unsettled_interval,
        failed,
        first_failure,
        retried: c.retried,
    }
}

/// The limits an attractor breaks.
fn breaks(a: &RigAttractor, l: &RigLimits) -> Vec<RigLimit> {
    let mut out = Vec::new();
    if a.stroke > l.stroke_max {
        out.push(RigLimit::Stroke);
    }
    if a.clearance < l.dead_point_margin {
        out.push(RigLimit::DeadPoint);
    }
    if a.force > l.force_max {
        out.push(RigLimit::Force);
    }
    // The sampled TR of the recorded cycle lies within 1e-6 of its peak.
    if a.tr > l.peak_tr * (1.0 + 1e-6) {
        out.push(RigLimit::PeakTr);
    }
    out
}

/// Largest |Y|, the closest approach to a dead point (0 if the crank goes over one), the
/// largest |inerter force| and the TR over `cycle` periods from z, non-dimensional, each peak
/// refined by a parabola through its sample and the two beside it. The inerter force is eq 32
/// read for it: F_I = F_e cos(theta) - Y'' - 2 xi Y' - Y.
pub fn cycle_measures(
    model: &CrankAngleIsolator,
    omega: f64,
    z: &[f64],
    cycle: usize,
) -> Result<(f64, f64, f64, f64), SweepEnd> {
    let trace = sweep::record_cycle(model, omega, z, cycle.max(1), RECORD_STEPS)?;
    let n = trace.len();
    let (mut y, mut force, mut tr) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let first_side = (trace[0].1[0] / std::f64::consts::PI).floor();
    let mut over = false;
    for (i, (theta, s)) in trace.iter().enumerate() {
        let (phi, phi_t) = (s[0], omega * s[1]);
        let phi_tt = model.acceleration(phi, phi_t, *theta);
        let (yi, yt, ytt) = model.slider(phi, phi_t, phi_tt);
        let f = model.f_e * theta.cos();
        y[i] = yi;
        force[i] = f - ytt - 2.0 * model.xi * yt - yi;
        tr[i] = (f - ytt) / model.f_e;
        over |= (phi / std::f64::consts::PI).floor() != first_side;
    }
    let (a, b) = (
        model.position(0.0).y,
        model.position(std::f64::consts::PI).y,
    );
    let (bottom, top) = (a.min(b), a.max(b));
    let y_max = periodic_max(&y);
    let y_min = -periodic_max(&neg(&y));
    let clearance = if over {
        0.0
    } else {
        (top - y_max).min(y_min - bottom)
    };
    Ok((
        y_max.abs().max(y_min.abs()),
        clearance,
        periodic_max(&force).max(periodic_max(&neg(&force))),
        periodic_max(&tr).max(periodic_max(&neg(&tr))),
    ))
}

/// -v.
fn neg(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| -x).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_deterministic_per_frequency_and_inside_the_disturbance() {
        let spec = RigSpec {
            states: 100,
            angle_max: 0.5,
            speed_max: 10.0,
            ..RigSpec::default()
        };
        let a = spec.draw(3, 2.0, 1.0);
        assert_eq!(a, spec.draw(3, 2.0, 1.0));
        assert_ne!(a, spec.draw(4, 2.0, 1.0));
        let w = 10.0 / (std::f64::consts::TAU * 2.0);
        assert!(a
            .iter()
            .all(|z| (z[0] - 1.0).abs() <= 0.5 && z[1].abs() <= w));
        // Uniform draws fill the box: some near each corner's quadrant.
        assert!(a.iter().any(|z| z[0] > 1.25 && z[1] > 0.5 * w));
        assert!(a.iter().any(|z| z[0] < 0.75 && z[1] < -0.5 * w));
    }

    #[test]
    fn spec_refuses_bad_keys_by_name() {
        let band = (0.2, 20.0);
        let bad = |s: RigSpec| s.validate(band).unwrap_err().to_string();
        assert!(bad(RigSpec {
            states: 0,
            ..RigSpec::default()
        })
        .contains("rig.states"));
        assert!(bad(RigSpec {
            angle_max: 4.0,
            ..RigSpec::default()
        })
        .contains("rig.angle_max"));
        assert!(bad(RigSpec {
            speed_max: f64::NAN,
            ..RigSpec::default()
        })
        .contains("rig.speed_max"));
        let f = RigSpec {
            frequencies_hz: vec![1.0, -2.0],
            ..RigSpec::default()
        };
        assert!(bad(f).contains("rig.frequencies_hz[1]"));
        assert_eq!(RigSpec::default().frequencies(band).len(), 24);
    }
}
