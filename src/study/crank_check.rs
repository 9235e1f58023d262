//! What a crank isolator does beyond its slider model: time-domain sweeps in the crank angle (no
//! dead-point stop) with two integrators, and a census of the steady motions reached from a set
//! of initial states (swinging, over a dead point, turning; period one or subharmonic) on a grid
//! of frequencies. The periodic-response evaluation of a design, in Y, sees only the swinging
//! responses; this is the check that looks for the others.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::rig::CensusIntegrator;
use super::StudyError;
use crate::basins::{self, BasinOptions};
use crate::model::CrankAngleIsolator;
use crate::response::CrankMotion;
use crate::sweep::{self, Direction, Integrator, SweepOptions, SweepPoint, SweepResult};

/// How finely the crank-angle check looks (the `[crank_angle_check]` table of a design study).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CrankCheckSpec {
    /// Frequency steps of each sweep over the sweep check's range (default 300).
    pub sweep_steps: usize,
    /// Log-spaced frequencies of the census over the band (default 33).
    pub census_frequencies: usize,
}

impl Default for CrankCheckSpec {
    fn default() -> Self {
        Self {
            sweep_steps: 300,
            census_frequencies: 33,
        }
    }
}

impl CrankCheckSpec {
    /// Refuses counts that give no answer or no end, naming the key.
    pub fn validate(&self) -> Result<(), StudyError> {
        if !(10..=100_000).contains(&self.sweep_steps) {
            return Err(StudyError::invalid(
                "crank_angle_check.sweep_steps",
                self.sweep_steps,
                "10 to 100000",
            ));
        }
        if !(2..=10_000).contains(&self.census_frequencies) {
            return Err(StudyError::invalid(
                "crank_angle_check.census_frequencies",
                self.census_frequencies,
                "2 to 10000",
            ));
        }
        Ok(())
    }
}

/// A run of neighbouring sweep frequencies with the same kind of motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionRange {
    /// How the crank moves.
    pub motion: Option<CrankMotion>,
    /// Forcing periods per cycle (0: not steady within the sweep's periods).
    pub period: usize,
    /// Whole turns per cycle.
    pub turns: i32,
    /// First frequency of the run (Hz).
    pub from_hz: f64,
    /// Last frequency of the run (Hz).
    pub to_hz: f64,
    /// Highest TR in the run.
    pub max_tr: f64,
}

/// One sweep in the crank angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhiSweepReport {
    /// "rk4, 200 steps per period" (more where needed, then named) or "dopri5, rtol 1e-12".
    pub integrator: String,
    /// Up or down.
    pub direction: Direction,
    /// Highest steady TR.
    pub max_tr: f64,
    /// Jumps (from, to) in Hz.
    pub jumps_hz: Vec<(f64, f64)>,
    /// The runs of equal motion, in sweep order.
    pub motions: Vec<MotionRange>,
}

/// A steady motion reached at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attractor {
    /// How the crank moves.
    pub motion: Option<CrankMotion>,
    /// Forcing periods per cycle (0: not steady within 3000 periods).
    pub period: usize,
    /// Whole turns per cycle.
    pub turns: i32,
    /// TR over the cycle.
    pub tr: f64,
    /// Largest slider displacement (non-dimensional, units of r).
    pub y_max: f64,
    /// Smallest slider displacement.
    pub y_min: f64,
    /// The state (phi, dphi/dtheta) at phase 0 on it, a start for continuation.
    pub state: Vec<f64>,
}

/// A family of turning responses traced by harmonic balance in phi from a turning motion the
/// census or a sweep found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TurningFamily {
    /// Whole turns per period (the sign is the direction).
    pub turns: i32,
    /// Where it was found (Hz).
    pub found_at_hz: f64,
    /// The frequency ranges (Hz) over which it is stable.
    pub stable_hz: Vec<(f64, f64)>,
    /// Its highest stable TR, and where (Hz).
    pub max_stable_tr: Option<(f64, f64)>,
    /// How the traced branch ended.
    pub end_message: String,
    /// The branch as (Hz, TR, stable) points.
    pub curve: Vec<(f64, f64, bool)>,
}

/// The distinct steady motions found at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CensusPoint {
    /// Frequency (Hz).
    pub hz: f64,
    /// The motions, by increasing TR.
    pub attractors: Vec<Attractor>,
    /// States not steady within 10 000 periods.
    pub unsettled: usize,
    /// States whose integration failed.
    pub failed: usize,
    /// States whose RK4 integration diverged and that Dopri5 settled again.
    #[serde(default)]
    pub retried: usize,
}

/// The crank-angle check of one design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrankAngleCheck {
    /// The range swept (Hz).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub range_hz: [f64; 2],
    /// The range of the census (Hz).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub census_hz: [f64; 2],
    /// Sweeps up and down with RK4 (200 steps per period, more where a light flywheel needs
    /// them to be stable) and Dopri5 (rtol 1e-12).
    pub sweeps: Vec<PhiSweepReport>,
    /// The steady motions reached from the initial states of [`initial_states`] on a log grid.
    pub census: Vec<CensusPoint>,
    /// The motion with the highest TR found by the census or a sweep: (Hz, attractor).
    pub worst: Option<(f64, Attractor)>,
    /// Highest TR among the swinging period-one motions found (what the Y evaluation sees).
    pub max_tr_swinging: f64,
    /// The turning families through the turning motions found, traced over the census range.
    pub turning: Vec<TurningFamily>,
}

/// The census's initial states (phi, dphi/dtheta): at rest, at either dead point with a small
/// push either way, and spinning either way.
pub fn initial_states(model: &CrankAngleIsolator) -> Vec<[f64; 2]> {
    let (rest, pi) = (model.rest_angle(), std::f64::consts::PI);
    vec![
        [rest, 0.0],
        [pi, 0.3],
        [pi, -0.3],
        [0.0, 0.3],
        [0.0, -0.3],
        [rest, 2.0],
        [rest, -2.0],
        [-rest, 0.0],
    ]
}

fn attractor(p: &SweepPoint) -> Attractor {
    Attractor {
        motion: p.motion,
        period: p.period,
        turns: p.turns,
        tr: p.tr,
        y_max: p.y_max,
        y_min: p.y_min,
        state: p.state(),
    }
}

fn motion_ranges(r: &SweepResult, hz: f64) -> Vec<MotionRange> {
    let mut out: Vec<MotionRange> = Vec::new();
    for p in &r.points {
        match out.last_mut() {
            Some(m) if (m.motion, m.period, m.turns) == (p.motion, p.period, p.turns) => {
                m.to_hz = p.omega * hz;
                m.max_tr = m.max_tr.max(p.tr);
            }
            _ => out.push(MotionRange {
                motion: p.motion,
                period: p.period,
                turns: p.turns,
                from_hz: p.omega * hz,
                to_hz: p.omega * hz,
                max_tr: p.tr,
            }),
        }
    }
    out
}

/// Checks the crank-angle model: sweeps over [lo, hi] with `step` and the census on a log grid
/// of `census_frequencies` over `census` (non-dimensional frequencies; `hz` converts to Hz).
/// Runs the sweeps and the census frequencies in parallel.
pub fn check(
    model: &CrankAngleIsolator,
    (lo, hi): (f64, f64),
    step: f64,
    (census, census_frequencies): ((f64, f64), usize),
    hz: f64,
) -> Result<CrankAngleCheck, StudyError> {
    if !(census.0 > 0.0 && census.1 > census.0 && census.1.is_finite()) {
        return Err(StudyError::invalid(
            "census",
            format!("[{}, {}]", census.0, census.1),
            "[lo, hi] with 0 < lo < hi",
        ));
    }
    let sweeps = phi_sweeps(model, (lo, hi), step, hz)?;
    let census_points = take_census(model, (census, census_frequencies), hz)?;
    let from_census = census_points
        .iter()
        .flat_map(|c| c.attractors.iter().map(move |a| (c.hz, a.clone())));
    let from_sweeps = sweeps
        .iter()
        .flat_map(|(_, r)| r.points.iter().map(move |p| (p.omega * hz, attractor(p))));
    let all: Vec<(f64, Attractor)> = from_census.chain(from_sweeps).collect();
    let worst = all
        .iter()
        .filter(|(_, a)| a.period > 0)
        .max_by(|a, b| a.1.tr.total_cmp(&b.1.tr))
        .cloned();
    let max_tr_swinging = all
        .iter()
        .filter(|(_, a)| a.period == 1 && a.motion == Some(CrankMotion::Swinging))
        .map(|(_, a)| a.tr)
        .fold(0.0, f64::max);
    let turning = turning_families(model, &all, census, hz);
    Ok(CrankAngleCheck {
        turning,
        range_hz: [lo * hz, hi * hz],
        census_hz: [census.0 * hz, census.1 * hz],
        sweeps: sweeps.into_iter().map(|(r, _)| r).collect(),
        census: census_points,
        worst,
        max_tr_swinging,
    })
}

/// The RK4 sweep's name: the paper's 200 steps per period, or up to `needed` (the most a sweep
/// needs, at its lowest frequency) where fewer would not be stable.
fn rk4_label(needed: usize) -> String {
    if needed <= sweep::DEFAULT_RK4_STEPS {
        format!("rk4, {} steps per period", sweep::DEFAULT_RK4_STEPS)
    } else {
        format!(
            "rk4, {} to {needed} steps per period (as stability needs)",
            sweep::DEFAULT_RK4_STEPS
        )
    }
}

fn solver(e: sweep::SweepError) -> StudyError {
    StudyError::solver("the crank-angle check", e)
}

/// Sweeps in phi up and down over (lo, hi) by RK4 (200 steps per period, or more where a
/// light flywheel needs them to be stable) and by Dopri5 (rtol 1e-12), in parallel, each with
/// its report.
fn phi_sweeps(
    model: &CrankAngleIsolator,
    (lo, hi): (f64, f64),
    step: f64,
    hz: f64,
) -> Result<Vec<(PhiSweepReport, SweepResult)>, StudyError> {
    let integrators = [
        (
            rk4_label(sweep::rk4_steps_needed(model, lo)),
            Integrator::Rk4 {
                steps_per_period: None,
            },
        ),
        (
            "dopri5, rtol 1e-12".to_string(),
            Integrator::Adaptive { rtol: 1e-12 },
        ),
    ];
    let cases: Vec<(usize, Direction)> = (0..2)
        .flat_map(|i| [(i, Direction::Up), (i, Direction::Down)])
        .collect();
    cases
        .par_iter()
        .map(|&(i, direction)| {
            let opts = SweepOptions {
                omega_min: lo,
                omega_max: hi,
                omega_step: step,
                direction,
                integrator: integrators[i].1,
                ..SweepOptions::default()
            };
            let r = sweep::sweep(model, &opts).map_err(solver)?;
            let report = PhiSweepReport {
                integrator: integrators[i].0.clone(),
                direction,
                max_tr: r.points.iter().map(|p| p.tr).fold(0.0, f64::max),
                jumps_hz: r
                    .jumps
                    .iter()
                    .map(|j| (j.omega_from * hz, j.omega_to * hz))
                    .collect(),
                motions: motion_ranges(&r, hz),
            };
            Ok((report, r))
        })
        .collect()
}

/// The distinct steady motions that the initial states reach at each of `count` (at least 2)
/// log-spaced frequencies over `census`: a basin census at each (by [`CensusIntegrator::Auto`]
/// whatever the rig test's key says, up to 10 000 periods a state, capture on), the
/// frequencies in parallel and the states of one in order. Motions are the same attractor by
/// [`basins::same_attractor`] (kind, TR and extremes); states that do not settle or fail are
/// counted, not listed.
fn take_census(
    model: &CrankAngleIsolator,
    ((c_lo, c_hi), count): ((f64, f64), usize),
    hz: f64,
) -> Result<Vec<CensusPoint>, StudyError> {
    let states: Vec<Vec<f64>> = initial_states(model).iter().map(|z| z.to_vec()).collect();
    (0..count)
        .into_par_iter()
        .map(|i| {
            let t = i as f64 / (count.max(2) - 1) as f64;
            let omega = c_lo * (c_hi / c_lo).powf(t);
            let opts = BasinOptions {
                batch: 1,
                ..CensusIntegrator::Auto.basin_options(omega)
            };
            let c = basins::census(model, omega, &states, &opts).map_err(solver)?;
            Ok(CensusPoint {
                hz: omega * hz,
                attractors: c.basins.iter().map(|b| attractor(&b.point)).collect(),
                unsettled: c.unsettled,
                failed: c.failed,
                retried: c.retried,
            })
        })
        .collect()
}

/// Traces by HB in phi (automatic H) the family through each turning motion found (period one),
/// once per family, over `range` (non-dimensional).
fn turning_families(
    model: &CrankAngleIsolator,
    found: &[(f64, Attractor)],
    range: (f64, f64),
    hz: f64,
) -> Vec<TurningFamily> {
    let mut out: Vec<(TurningFamily, crate::response::ResponseBranch)> = Vec::new();
    for (f, a) in found
        .iter()
        .filter(|(_, a)| a.period == 1 && a.motion == Some(CrankMotion::Turning))
    {
        let omega = f / hz;
        if !(omega > range.0 && omega < range.1) {
            continue;
        }
        // A family already traced through this motion is not traced again.
        let on_traced = out.iter().any(|(t, b)| {
            t.turns == a.turns
                && b.points.windows(2).any(|w| {
                    let (p, q) = (&w[0], &w[1]);
                    (p.omega - omega) * (q.omega - omega) <= 0.0
                        && (p.output(crate::model::isolator_outputs::TR_PEAK) - a.tr)
                            .abs()
                            .min((q.output(crate::model::isolator_outputs::TR_PEAK) - a.tr).abs())
                            < 0.05 * a.tr
                })
        });
        if on_traced {
            continue;
        }
        let req = crate::periodic::FrcRequest {
            omega_min: range.0,
            omega_max: range.1,
            limit_margin: 0.0,
            starts: vec![crate::periodic::StartPoint {
                omega,
                amplitude: a.state[0],
                sine: a.state[1],
            }],
        };
        let Ok(r) = crate::periodic::phi_harmonic_balance(
            model,
            &req,
            &crate::hb::HbOptions::default(),
            a.turns,
            1,
        ) else {
            continue;
        };
        let Some(b) = r.branches.into_iter().next() else {
            continue;
        };
        let max_stable_tr = b
            .points
            .iter()
            .filter(|p| p.stable)
            .max_by(|p, q| {
                p.output(crate::model::isolator_outputs::TR_PEAK)
                    .total_cmp(&q.output(crate::model::isolator_outputs::TR_PEAK))
            })
            .map(|p| {
                (
                    p.output(crate::model::isolator_outputs::TR_PEAK),
                    p.omega * hz,
                )
            });
        let family = TurningFamily {
            turns: a.turns,
            found_at_hz: *f,
            stable_hz: b
                .stable_ranges()
                .into_iter()
                .map(|(x, y)| (x * hz, y * hz))
                .collect(),
            max_stable_tr,
            end_message: b.end_message.clone(),
            curve: b
                .points
                .iter()
                .map(|p| {
                    (
                        p.omega * hz,
                        p.output(crate::model::isolator_outputs::TR_PEAK),
                        p.stable,
                    )
                })
                .collect(),
        };
        out.push((family, b));
    }
    out.into_iter().map(|(t, _)| t).collect()
}
