//! The families a design evaluation traces by harmonic balance in the crank angle (with
//! `motions = "all"`): the turning crank, and the motions over a dead point and back. Both are
//! found from seeds (a Y evaluation cannot reach them: the crank goes over the dead points);
//! what is seeded, and so what can be missed, is stated on each function.

use super::evaluate::Family;
use crate::branch::{trace_through, BranchRequest, BranchSolver, Start};
use crate::hb::phi::PhiSolver;
use crate::hb::{self, HbOptions};
use crate::model::{CrankAngleIsolator, NondimIsolator};
use crate::periodic::{FrcRequest, StartPoint};
use crate::response::{
    CrankMotion, EndReason, EventKind, FrequencyResponse, ResponseBranch, ResponsePoint,
};

/// The turning crank's frequency response over the band (HB in the crank angle, one turn per
/// forcing period), from the first of these seeds that converges: a uniform turn phi = theta at
/// 0.9, 0.8, 0.75, 0.7, 0.6, 0.5, 0.4 and 0.3 of the energy bound Omega = F_e / (2 xi) near
/// which the turning family ends (docs/design.md), each at the phases 0, pi/2, pi and 3 pi/2,
/// each frequency inside the band. A family that is an isola (a closed curve between two folds)
/// is reached only from seeds near it: at the end of one SQP start (r 12.69 mm) only the share
/// 0.75 converges, onto an isola with TR 100. None if no seed converges.
pub fn trace_turning(
    model: &NondimIsolator,
    req: &FrcRequest,
    hb_opts: &HbOptions,
) -> Result<Option<FrequencyResponse>, hb::HbError> {
    let phi_model = CrankAngleIsolator::new(model)?;
    let bound = model.f_e / (2.0 * model.xi);
    let inside = |w: f64| w.clamp(req.omega_min, req.omega_max);
    let shares = [0.9, 0.8, 0.75, 0.7, 0.6, 0.5, 0.4, 0.3];
    let quarter = std::f64::consts::FRAC_PI_2;
    let seeds = shares
        .into_iter()
        .flat_map(|share| (0..4).map(move |k| (share, k as f64 * quarter)));
    for (share, phase) in seeds {
        let seeded = FrcRequest {
            limit_margin: 0.0,
            starts: vec![StartPoint {
                omega: inside(share * bound),
                amplitude: phase,
                sine: 1.0,
            }],
            ..req.clone()
        };
        let Ok(r) = crate::periodic::phi_harmonic_balance(&phi_model, &seeded, hb_opts, 1, 1)
        else {
            continue;
        };
        if r.branches.iter().any(|b| b.points.len() > 1) {
            return Ok(Some(r));
        }
    }
    Ok(None)
}

/// The crank's rate dphi/dtheta at a dead point in the seeds of [`trace_over_dead_point`].
const SEED_RATES: [f64; 2] = [0.3, -0.3];

/// At most this many seed frequencies.
const MAX_SEED_FREQUENCIES: usize = 8;

/// The families of motion over a dead point and back, of one and of two forcing periods (HB in
/// the crank angle, no turn), each traced over the band once. Seeded where a swing can be
/// thrown over a dead point: at the frequencies where a stable part of the Y response `swings`
/// ends (its folds, period doublings, Neimark-Sacker points and dead-point ends, where the
/// swing jumps) and at the linearised crank's resonance, the crank at either dead point
/// (phi = 0, pi) moving either way at dphi/dtheta = 0.3. Each seed is first solved alone (one
/// continuation point); a solution that is over a dead point and lies on no family traced so
/// far is traced both ways over the band. A solution over two periods that is one over one
/// period (no odd harmonic of half the forcing frequency) is left to the one-period seeds.
/// Then, at every located branch point of those families (and of the families found so), the
/// other branch through it is traced if it goes over a dead point and is new
/// ([`switch_at_branch_points`]): a family born at a branch point of another is found whether
/// or not a seed lands on it. Motions over a dead point of four or more periods are not seeded.
/// The families with a stable motion over a dead point are returned (empty if no seed reaches
/// one).
pub fn trace_over_dead_point(
    model: &NondimIsolator,
    req: &FrcRequest,
    hb_opts: &HbOptions,
    swings: &FrequencyResponse,
) -> Result<Vec<ResponseBranch>, hb::HbError> {
    let phi_model = CrankAngleIsolator::new(model)?;
    let frequencies = seed_frequencies(&phi_model, req, swings);
    let hb_opts = &family_options(hb_opts);
    // The families of one and of two periods are found apart (a solution is compared with
    // families of its own period only): side by side.
    let of_cycle = |cycle| families_over_dead_point(&phi_model, req, hb_opts, &frequencies, cycle);
    let (one, two) = rayon::join(|| of_cycle(1), || of_cycle(2));
    let over =
        |b: &ResponseBranch| !super::evaluate::counted_runs(b, Family::OverDeadPoint).is_empty();
    Ok(one?.into_iter().chain(two?).filter(over).collect())
}

/// The families over a dead point of `cycle` forcing periods of [`trace_over_dead_point`],
/// every one traced (stable or not).
fn families_over_dead_point(
    phi_model: &CrankAngleIsolator,
    req: &FrcRequest,
    hb_opts: &HbOptions,
    frequencies: &[f64],
    cycle: usize,
) -> Result<Vec<ResponseBranch>, hb::HbError> {
    let solver = PhiSolver::new(phi_model, 0, cycle, hb_opts.clone())?;
    let mut families: Vec<ResponseBranch> = Vec::new();
    let whole = BranchRequest {
        margin: 0.0,
        max_points: Some(OVER_DEAD_POINT_MAX_POINTS),
        ..req.branch_request()
    };
    // A seed is judged by its first point, a switch by a point a few steps from the
    // branch point (near it the branches are close and Newton at a fixed Omega, nearly
    // singular, can land on either).
    let probe = BranchRequest {
        max_points: Some(2),
        ..whole
    };
    let switch_probe = BranchRequest {
        max_points: Some(SWITCH_PROBE_POINTS),
        ..whole
    };
    let seeds = frequencies.iter().flat_map(|&omega| {
        [0.0, std::f64::consts::PI]
            .into_iter()
            .flat_map(move |phi0| {
                SEED_RATES.map(move |rate| Start::Guess {
                    omega,
                    amplitude: phi0,
                    sine: rate,
                })
            })
    });
    for start in seeds {
        let Ok(first) = solver.branch(&start, 1.0, &probe) else {
            continue;
        };
        if let Some(p) = first.points.first() {
            trace_if_new(&start, p, (&solver, &probe, &whole), cycle, &mut families);
        }
    }
    let requests = (&solver, &probe, &whole);
    switch_at_branch_points(requests, &switch_probe, cycle, &mut families);
    Ok(families)
}

/// Traces the branch of `start` into `families` if `p` (a point of it, from a probe) goes over
/// a dead point and lies on no family there; true if it did. The branch alone (the driver would
/// also start swings at the range's ends over one period).
fn trace_if_new(
    start: &Start,
    p: &ResponsePoint,
    (solver, probe, whole): (&PhiSolver, &BranchRequest, &BranchRequest),
    cycle: usize,
    families: &mut Vec<ResponseBranch>,
) -> bool {
    if !is_new_motion_over(p, (solver, probe), cycle, families) {
        return false;
    }
    match trace_through(solver, start, whole) {
        Ok(b) if b.points.len() > 1 => {
            families.push(b);
            true
        }
        _ => false,
    }
}

/// The points of the probe that decides whether a switch at a branch point is new.
const SWITCH_PROBE_POINTS: usize = 8;

/// At most this many branch points tried for each number of periods.
const MAX_BRANCH_SWITCHES: usize = 8;

/// The families born at the located branch points of `families` (and of those in
/// turn): at each, the other branch through it ([`Start::Switch`] along the event's direction,
/// both halves joined) is traced if the last point of a `switch_probe` (a few steps from the
/// branch point) along either half goes over a dead point and lies on no family found so far
/// (the halves of a symmetry-breaking branch point are one motion's mirror images, or one
/// another shifted by a period). A switch over two periods that lands on a motion of one
/// period is not followed.
fn switch_at_branch_points(
    requests: (&PhiSolver, &BranchRequest, &BranchRequest),
    switch_probe: &BranchRequest,
    cycle: usize,
    families: &mut Vec<ResponseBranch>,
) {
    let solver = requests.0;
    // The Omega of every branch point switched at: a branch point is met again on the family
    // switched onto, on the other family through it, and on a family's images.
    let mut switched: Vec<f64> = Vec::new();
    let mut tries = 0;
    let mut k = 0;
    while k < families.len() && tries < MAX_BRANCH_SWITCHES {
        for start in branch_point_starts(&families[k]) {
            let omega = start.omega();
            let seen = switched
                .iter()
                .any(|w| (w - omega).abs() <= SAME_BRANCH_POINT * (1.0 + omega.abs()));
            if seen || tries >= MAX_BRANCH_SWITCHES {
                continue;
            }
            tries += 1;
            // Both halves: they are mirror images at a symmetry-breaking branch point, two
            // motions at a transcritical one.
            let mut probed = false;
            for sign in [1.0, -1.0] {
                let Ok(probe) = solver.branch(&start, sign, switch_probe) else {
                    continue;
                };
                probed = true;
                let Some(p) = probe.points.last() else {
                    continue;
                };
                if trace_if_new(&start, p, requests, cycle, families) {
                    break;
                }
            }
            // A branch point no probe could leave is tried again from another family.
            if probed {
                switched.push(omega);
            }
        }
        k += 1;
    }
}

/// The switches at the located branch points of `b` that have a direction.
fn branch_point_starts(b: &ResponseBranch) -> Vec<Start> {
    b.events
        .iter()
        .filter(|e| e.kind == EventKind::BranchPoint && e.located)
        .filter_map(|e| {
            e.direction.as_ref().map(|d| Start::Switch {
                omega: e.omega,
                state: e.point.state.clone(),
                direction: d.clone(),
            })
        })
        .collect()
}

/// Branch points this close in Omega (relative) are one: HB locates one to about 1e-10.
const SAME_BRANCH_POINT: f64 = 1e-7;

/// The largest H of a motion over a dead point. Its force peaks sharply where the crank passes
/// the dead point: at 64 harmonics (the swings' limit) a family of the offset optimum at
/// r = 12.7 mm, swinging nearly a turn either way, had its peak TR 1.2e-4 below shooting's.
const OVER_DEAD_POINT_MAX_HARMONICS: usize = 128;

/// At most this many continuation points each way from a seed of a family over a dead point:
/// the families traced have 110-200 over the band, but a continuation can crawl (at the end of
/// one all-motions SQP start, r 9.95 mm, two families took 10 609 and 15 877 points and 170 s).
const OVER_DEAD_POINT_MAX_POINTS: usize = 400;

/// The options of a family over a dead point: automatic H allowed up to
/// [`OVER_DEAD_POINT_MAX_HARMONICS`] (or the evaluation's largest H, if larger).
fn family_options(opts: &HbOptions) -> HbOptions {
    let harmonics = match opts.harmonics {
        hb::Harmonics::Auto { tol, start, max } => hb::Harmonics::Auto {
            tol,
            start,
            max: max.max(OVER_DEAD_POINT_MAX_HARMONICS),
        },
        fixed => fixed,
    };
    HbOptions {
        harmonics,
        ..opts.clone()
    }
}

/// The seed frequencies of [`trace_over_dead_point`], sorted, inside the band, at most
/// [`MAX_SEED_FREQUENCIES`] (the linear resonance first, then the Y response's part ends in
/// Omega order).
fn seed_frequencies(
    phi: &CrankAngleIsolator,
    req: &FrcRequest,
    swings: &FrequencyResponse,
) -> Vec<f64> {
    let rest = phi.rest_angle();
    let slope = phi.position(rest).y_phi;
    let resonance = 1.0 / (1.0 + phi.mu_in / (slope * slope)).sqrt();
    let mut ends: Vec<f64> = swings
        .branches
        .iter()
        .flat_map(|b| {
            let events = b.events.iter().filter(|e| {
                matches!(
                    e.kind,
                    EventKind::Fold | EventKind::PeriodDoubling | EventKind::NeimarkSacker
                )
            });
            let dead_end = (b.end_reason == EndReason::DeadPoint)
                .then(|| b.points.last().map(|p| p.omega))
                .flatten();
            events.map(|e| e.omega).chain(dead_end).collect::<Vec<_>>()
        })
        .collect();
    ends.sort_by(f64::total_cmp);
    let mut out: Vec<f64> = Vec::new();
    for w in std::iter::once(resonance).chain(ends) {
        let w = w.clamp(req.omega_min, req.omega_max);
        let known = out.iter().any(|v| (v - w).abs() < 1e-3 * (1.0 + w));
        if !known && w.is_finite() && out.len() < MAX_SEED_FREQUENCIES {
            out.push(w);
        }
    }
    out
}

/// True if the solution `p` (over `cycle` forcing periods) goes over a dead point, is not a
/// motion of fewer periods, and lies on none of `families`.
fn is_new_motion_over(
    p: &ResponsePoint,
    (solver, probe): (&PhiSolver, &BranchRequest),
    cycle: usize,
    families: &[ResponseBranch],
) -> bool {
    if p.motion != Some(CrankMotion::OverDeadPoint) {
        return false;
    }
    if cycle > 1 && !has_odd_harmonics(&p.state) {
        return false;
    }
    !families
        .iter()
        .filter(|b| b.cycle.max(1) == cycle)
        .any(|b| lies_on(b, p, (solver, probe), cycle))
}

/// True if HB coefficients [c0, a1, b1, a2, b2, ...] in psi = theta / 2 have a harmonic of odd
/// order above 1e-6 of the largest.
fn has_odd_harmonics(x: &[f64]) -> bool {
    let largest = x.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let h = x.len().saturating_sub(1) / 2;
    (1..=h)
        .step_by(2)
        .any(|j| x[2 * j - 1].hypot(x[2 * j]) > 1e-6 * largest)
}

/// The distance between two HB solutions in the crank angle of `cycle` forcing periods,
/// relative to the first's size, over the images of one motion: the crank angle is defined up
/// to whole turns (c0 mod 2 pi), the mirror phi -> -phi about a dead point gives the same
/// slider motion (Y is even in phi), and a motion of two periods shifted by one (its odd
/// harmonics of psi = theta / 2 with their sign changed) is the same motion. Coefficients
/// beyond the shorter series count as zeros.
fn distance(x: &[f64], y: &[f64], cycle: usize) -> f64 {
    let n = x.len().max(y.len());
    let at = |v: &[f64], k: usize| v.get(k).copied().unwrap_or(0.0);
    let odd = |k: usize| cycle == 2 && k > 0 && k.div_ceil(2) % 2 == 1;
    let norm = (0..n)
        .map(|k| at(x, k).powi(2))
        .sum::<f64>()
        .sqrt()
        .max(1e-300);
    let images = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)];
    images
        .iter()
        .map(|&(mirror, shift)| {
            let c0 = at(x, 0) - mirror * at(y, 0);
            let turns = (c0 / std::f64::consts::TAU).round();
            let mut d = (c0 - turns * std::f64::consts::TAU).powi(2);
            for k in 1..n {
                let sign = if odd(k) { mirror * shift } else { mirror };
                d += (at(x, k) - sign * at(y, k)).powi(2);
            }
            d
        })
        .fold(f64::INFINITY, f64::min)
        .sqrt()
        / norm
}

/// A solution within this distance ([`distance`]) of the chord between two neighbouring
/// points of a branch lies on it: a chord strays from its arc by about max_angle / 8 of its
/// length (2 % at the default 0.15 rad), far less relative to the state; Newton at a fixed
/// Omega near a branch point, nearly singular, can land on the other branch.
const ON_THE_CHORD: f64 = 2e-3;

/// True if `p` lies on the branch `b`: between two neighbouring points of `b` that bracket
/// its Omega, the state interpolated linearly is within [`ON_THE_CHORD`] of p's ([`distance`]),
/// or within 5 % and Newton from it at p's Omega (one probe of the solver) converges to p to
/// 1e-6.
fn lies_on(
    b: &ResponseBranch,
    p: &ResponsePoint,
    (solver, probe): (&PhiSolver, &BranchRequest),
    cycle: usize,
) -> bool {
    b.points.windows(2).any(|w| {
        let (lo, hi) = (w[0].omega.min(w[1].omega), w[0].omega.max(w[1].omega));
        if !(lo <= p.omega && p.omega <= hi) {
            return false;
        }
        let s = if hi > lo {
            (p.omega - w[0].omega) / (w[1].omega - w[0].omega)
        } else {
            0.0
        };
        let n = w[0].state.len().max(w[1].state.len());
        let at = |v: &[f64], k: usize| v.get(k).copied().unwrap_or(0.0);
        let guess: Vec<f64> = (0..n)
            .map(|k| at(&w[0].state, k) + s * (at(&w[1].state, k) - at(&w[0].state, k)))
            .collect();
        let d = distance(&p.state, &guess, cycle);
        if d <= ON_THE_CHORD {
            return true;
        }
        if d > 5e-2 {
            return false;
        }
        let start = Start::State {
            omega: p.omega,
            state: guess,
        };
        let Ok(q) = solver.branch(&start, 1.0, probe) else {
            return false;
        };
        q.points
            .first()
            .is_some_and(|q| distance(&p.state, &q.state, cycle) < 1e-6)
    })
}
