//! Basins of attraction by Monte Carlo: from each of a set of initial states, integrate to a
//! steady motion (the sweep's settling, [`crate::sweep::settle`]), group the motions reached into
//! distinct attractors, and count each one's share of the states with its confidence interval.
//! What the states are (a disturbance about rest, the whole phase space) is the caller's; given
//! the same states the census is the same, however many threads run it. A state that comes
//! close to an attractor already found stops there ([`BasinOptions::capture_tol`]).
//!
//! ```
//! use crank_inerter::basins::{census, BasinOptions};
//! use crank_inerter::model::Duffing;
//!
//! // A hardening Duffing oscillator between its folds (Omega 1.5: amplitudes 0.247 and 1.371
//! // are stable, 1.18 is not) has two stable motions; rest settles on the small one.
//! let duffing = Duffing { xi: 0.05, alpha: 1.0, forcing: 0.3 };
//! let states: Vec<Vec<f64>> = (0..8).map(|i| vec![0.25 * i as f64, 0.0]).collect();
//! let c = census(&duffing, 1.5, &states, &BasinOptions::default()).unwrap();
//! assert_eq!(c.basins.len(), 2);
//! assert_eq!(c.basins.iter().map(|b| b.count).sum::<usize>() + c.unsettled + c.failed, 8);
//! assert!(c.basins[0].point.tr < c.basins[1].point.tr);
//! assert!((c.basins[0].point.y_max - 0.247).abs() < 0.02 && (c.basins[1].point.y_max - 1.371).abs() < 0.05);
//! ```

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::sweep::{
    self, Integrator, Settled, SweepEnd, SweepError, SweepModel, SweepOptions, SweepPoint,
};

/// Options of a basin census.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BasinOptions {
    /// How each state is settled: integrator, steadiness test and most periods (default the
    /// sweep's, with up to 10 000 periods: lightly damped motions settle slowly).
    pub settle: SweepOptions,
    /// Two steady motions are the same attractor if their kind (motion, period, turns) is the
    /// same and their TR and displacement extremes agree to this share (default 1e-3).
    pub same_tol: f64,
    /// The normal quantile of the shares' intervals (default 1.96: 95 % Wilson intervals).
    pub z: f64,
    /// A state within this distance (the steadiness test's measure) of an attractor already
    /// found, in two consecutive periods, counts as reaching it without settling to
    /// `steady_tol` (default 1e-4, a tenth of `same_tol`; 0 settles every state fully).
    pub capture_tol: f64,
    /// States settled in parallel against the same known attractors (default 8). The states
    /// are taken in fixed batches of this size, each batch against the attractors of the
    /// batches before, so the census does not depend on the number of threads. A smaller
    /// batch captures more (1: every state against all before it) and runs in parallel less;
    /// a caller that runs censuses side by side (one per frequency) wants 1.
    pub batch: usize,
    /// The integrator a state is settled again by when its integration by `settle`'s diverged
    /// (a fixed RK4 step chosen for the motion near rest can be unstable where the motion is
    /// far faster: a light flywheel's crank spinning through a dead point); None keeps the
    /// divergence as a failure. Default Dopri5 at relative tolerance 1e-11. Retried states
    /// are counted ([`BasinCensus::retried`]).
    pub retry: Option<Integrator>,
}

/// The relative tolerance of the default retry ([`BasinOptions::retry`]).
pub const RETRY_RTOL: f64 = 1e-11;

impl BasinOptions {
    /// The settling options of a retry: `settle` with the `retry` integrator.
    fn retry_settle(&self) -> Option<SweepOptions> {
        self.retry.map(|integrator| SweepOptions {
            integrator,
            ..self.settle.clone()
        })
    }
}

impl Default for BasinOptions {
    fn default() -> Self {
        Self {
            settle: SweepOptions {
                max_periods: 10_000,
                ..SweepOptions::default()
            },
            same_tol: 1e-3,
            z: 1.96,
            capture_tol: 1e-4,
            batch: 8,
            retry: Some(Integrator::Adaptive { rtol: RETRY_RTOL }),
        }
    }
}

/// One attractor and the states that reached it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Basin {
    /// The steady motion (its first occurrence).
    pub point: SweepPoint,
    /// States that settled on it.
    pub count: usize,
    /// count over all states.
    pub share: f64,
    /// The share's Wilson score interval at the options' z.
    pub interval: (f64, f64),
    /// Index of the first state that reached it.
    pub first_state: usize,
}

/// The attractors reached from a set of states at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BasinCensus {
    /// Frequency.
    pub omega: f64,
    /// States integrated.
    pub states: usize,
    /// The attractors, by increasing TR.
    pub basins: Vec<Basin>,
    /// States not steady within the periods allowed (a long transient, a quasi-periodic or
    /// chaotic motion, a cycle longer than four periods).
    pub unsettled: usize,
    /// The share of unsettled states and its interval.
    pub unsettled_interval: (f64, f64),
    /// States whose integration failed (diverged or stopped at a limit).
    pub failed: usize,
    /// How the first failed state ended.
    pub first_failure: Option<SweepEnd>,
    /// States whose first integration diverged and that were settled again by the options'
    /// `retry` integrator (counted where the retry ended: an attractor, unsettled or failed).
    pub retried: usize,
    /// Forcing periods integrated over the states that did not fail (to steadiness or to an
    /// attractor found before), not counting the recorded cycles.
    pub periods: usize,
}

/// Wilson's score interval of a share k / n at the normal quantile z (the whole [0, 1] for
/// n = 0).
pub fn wilson(k: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// True if two steady motions are the same attractor to `tol`.
pub fn same_attractor(a: &SweepPoint, b: &SweepPoint, tol: f64) -> bool {
    let span = (a.y_max - a.y_min).abs().max(f64::MIN_POSITIVE);
    (a.motion, a.period, a.turns) == (b.motion, b.period, b.turns)
        && (a.tr - b.tr).abs() <= tol * a.tr.abs().max(f64::MIN_POSITIVE)
        && (a.y_max - b.y_max).abs() <= tol * span
        && (a.y_min - b.y_min).abs() <= tol * span
}

/// Settles every state at omega (in parallel) and counts the attractors reached. Refuses
/// options the sweep refuses, and states of the wrong size or not finite, before any
/// integration.
pub fn census<O: SweepModel>(
    model: &O,
    omega: f64,
    states: &[Vec<f64>],
    opts: &BasinOptions,
) -> Result<BasinCensus, SweepError> {
    check(model, states, opts)?;
    // Each fully settled steady motion's cycle, with the motion it is (a mirror image of a
    // motion has the same measures and a cycle of its own).
    let mut known: Vec<SweepPoint> = Vec::new();
    let mut cycles: Vec<Vec<Vec<f64>>> = Vec::new();
    let (mut ends, mut periods, mut retried) = (Vec::with_capacity(states.len()), 0, 0);
    for batch in states.chunks(opts.batch) {
        let settled: Vec<_> = batch
            .par_iter()
            .map(|z| {
                let known = (cycles.as_slice(), opts.capture_tol);
                settle_with_retry(model, omega, z, opts, known)
            })
            .collect::<Result<_, _>>()?;
        for (end, again) in settled {
            retried += usize::from(again);
            ends.push(match end {
                Ok(Settled::Steady { point, cycle }) => {
                    periods += point.periods;
                    if point.steady() && !cycle.is_empty() {
                        known.push(point.clone());
                        cycles.push(cycle);
                    }
                    Ok(point)
                }
                Ok(Settled::Reached { motion, periods: n }) => {
                    periods += n;
                    Ok(SweepPoint {
                        periods: n,
                        ..known[motion].clone()
                    })
                }
                Err(e) => Err(e),
            });
        }
    }
    Ok(count(omega, ends, (periods, retried), opts))
}

/// Settles z by the census's integrator and, if that diverged, once more by the options'
/// `retry` integrator (true then).
fn settle_with_retry<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    opts: &BasinOptions,
    known: (&[Vec<Vec<f64>>], f64),
) -> Result<(Result<Settled, SweepEnd>, bool), SweepError> {
    let first = sweep::settle_or_reach(model, omega, z, &opts.settle, known)?;
    if !matches!(first, Err(SweepEnd::Diverged { .. })) {
        return Ok((first, false));
    }
    match opts.retry_settle() {
        Some(settle) if settle.integrator != opts.settle.integrator => Ok((
            sweep::settle_or_reach(model, omega, z, &settle, known)?,
            true,
        )),
        _ => Ok((first, false)),
    }
}

fn check<O: SweepModel>(
    model: &O,
    states: &[Vec<f64>],
    opts: &BasinOptions,
) -> Result<(), SweepError> {
    let invalid = |field: &'static str, value: f64, allowed: &'static str| {
        Err(SweepError::InvalidOption {
            field,
            value,
            allowed,
        })
    };
    if !(opts.same_tol > 0.0 && opts.same_tol < 1.0) {
        return invalid("same_tol", opts.same_tol, "(0, 1)");
    }
    if !(opts.z > 0.0 && opts.z.is_finite()) {
        return invalid("z", opts.z, "(0, inf)");
    }
    if !(0.0..opts.same_tol).contains(&opts.capture_tol) {
        return invalid("capture_tol", opts.capture_tol, "[0, same_tol)");
    }
    if !(1..=1 << 20).contains(&opts.batch) {
        return invalid("batch", opts.batch as f64, "1 to 1048576");
    }
    if let Some(settle) = opts.retry_settle() {
        settle.validate()?;
    }
    if states.is_empty() {
        return invalid("states", 0.0, "at least one initial state");
    }
    let n = 2 * model.dofs();
    for z in states {
        if z.len() != n || z.iter().any(|v| !v.is_finite()) {
            return invalid(
                "initial_state",
                z.len() as f64,
                "finite (q, dq/dtheta) of the model's size",
            );
        }
    }
    Ok(())
}

/// Groups the settled motions into attractors, in the states' order.
fn count(
    omega: f64,
    ends: Vec<Result<SweepPoint, SweepEnd>>,
    (periods, retried): (usize, usize),
    opts: &BasinOptions,
) -> BasinCensus {
    let n = ends.len();
    let mut basins: Vec<Basin> = Vec::new();
    let (mut unsettled, mut failed, mut first_failure) = (0, 0, None);
    for (i, end) in ends.into_iter().enumerate() {
        match end {
            Ok(p) if !p.steady() => unsettled += 1,
            Ok(p) => match basins
                .iter_mut()
                .find(|b| same_attractor(&b.point, &p, opts.same_tol))
            {
                Some(b) => b.count += 1,
                None => basins.push(Basin {
                    point: p,
                    count: 1,
                    share: 0.0,
                    interval: (0.0, 1.0),
                    first_state: i,
                }),
            },
            Err(e) => {
                failed += 1;
                first_failure.get_or_insert(e);
            }
        }
    }
    for b in &mut basins {
        b.share = b.count as f64 / n as f64;
        b.interval = wilson(b.count, n, opts.z);
    }
    basins.sort_by(|a, b| a.point.tr.total_cmp(&b.point.tr));
    BasinCensus {
        omega,
        states: n,
        basins,
        unsettled,
        unsettled_interval: wilson(unsettled, n, opts.z),
        failed,
        first_failure,
        retried,
        periods,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_its_closed_form_and_bounds() {
        // k = 5 of n = 20 at z = 1.96: (0.1119, 0.4687) from the closed form worked by hand.
        let (lo, hi) = wilson(5, 20, 1.96);
        assert!((lo - 0.111_86).abs() < 1e-4 && (hi - 0.468_70).abs() < 1e-4);
        // None or all: the interval touches 0 or 1 and is not a point.
        let (lo0, hi0) = wilson(0, 50, 1.96);
        assert!(lo0 == 0.0 && hi0 > 0.05 && hi0 < 0.1);
        let (lo1, hi1) = wilson(50, 50, 1.96);
        assert!(hi1 == 1.0 && (1.0 - lo1 - hi0).abs() < 1e-12);
        assert_eq!(wilson(0, 0, 1.96), (0.0, 1.0));
    }

    #[test]
    fn census_refuses_bad_options_by_name_before_integrating() {
        let duffing = crate::model::Duffing {
            xi: 0.05,
            alpha: 1.0,
            forcing: 0.3,
        };
        let refused =
            |opts: BasinOptions, states: &[Vec<f64>]| match census(&duffing, 1.5, states, &opts) {
                Err(SweepError::InvalidOption { field, .. }) => field,
                other => panic!("accepted: {other:?}"),
            };
        let rest = [vec![0.0, 0.0]];
        let d = BasinOptions::default;
        assert_eq!(
            refused(
                BasinOptions {
                    same_tol: 0.0,
                    ..d()
                },
                &rest
            ),
            "same_tol"
        );
        assert_eq!(refused(BasinOptions { z: f64::NAN, ..d() }, &rest), "z");
        assert_eq!(
            refused(
                BasinOptions {
                    capture_tol: 1e-3,
                    ..d()
                },
                &rest
            ),
            "capture_tol"
        );
        assert_eq!(refused(BasinOptions { batch: 0, ..d() }, &rest), "batch");
        assert_eq!(refused(d(), &[]), "states");
        assert_eq!(refused(d(), &[vec![0.0, f64::INFINITY]]), "initial_state");
        assert_eq!(refused(d(), &[vec![0.0]]), "initial_state");
    }
}
