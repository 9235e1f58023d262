//! What is reported of a harmonic-balance solution of a [`ForcedSystem`]: each degree of
//! freedom's extremes, the model's declared outputs and limit distances, and the stability, by
//! Hill's method or by the monodromy along the orbit.
//!
//! Extremes and peaks are read off an output grid of max(16 (H + 1), 256) phases and refined
//! from every local maximum of the samples within the grid's resolution of the largest (so the
//! true maximum is among them): signals linear in the motion by Newton on the Fourier series
//! (exact in the HB sense), signals with a nonlinear part by Brent's method on the exactly
//! evaluated signal. The monodromy samples its coefficients on a grid of its own, finer.

use super::aft::{Dense, HarmonicBalance};
use super::{hill, HbError, StabilityMethod};
use crate::floquet;
use crate::model::{
    ForcedSystem, LimitSpec, LinearPart, NonlinearTerms, OutputSpec, Signal, Statistic,
};
use crate::response::ResponsePoint;

/// What the outputs need of a model once: its linear part, outputs and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelView {
    /// Degrees of freedom.
    pub dofs: usize,
    /// M, C, K.
    pub linear: LinearPart,
    /// Declared outputs.
    pub outputs: Vec<OutputSpec>,
    /// Declared limits.
    pub limits: Vec<LimitSpec>,
}

impl ModelView {
    /// The view of a model.
    pub fn of<S: ForcedSystem + ?Sized>(model: &S) -> Self {
        Self {
            dofs: model.dofs(),
            linear: model.linear(),
            outputs: model.outputs(),
            limits: model.limits(),
        }
    }
}

/// Value and the first four theta-derivatives of the Fourier series x at phase theta.
pub fn series(x: &[f64], theta: f64) -> [f64; 5] {
    let mut d = [x[0], 0.0, 0.0, 0.0, 0.0];
    // cos(k theta), sin(k theta) by the angle-addition recurrence (one sin_cos in all).
    let (s1, c1) = theta.sin_cos();
    let (mut s, mut c) = (0.0, 1.0);
    for k in 1..=(x.len() - 1) / 2 {
        (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        let (a, b) = (x[2 * k - 1], x[2 * k]);
        let kf = k as f64;
        let (p, q) = (a * c + b * s, -a * s + b * c);
        d[0] += p;
        d[1] += kf * q;
        d[2] -= kf * kf * p;
        d[3] -= kf * kf * kf * q;
        d[4] += kf.powi(4) * p;
    }
    d
}

/// Refines a maximum of f(theta) (with f', f'') by Newton from a grid maximum at `theta`
/// (grid spacing `dt`); keeps the grid value if Newton leaves the neighbouring cells.
pub fn refine_max(theta: f64, dt: f64, grid_value: f64, f: impl Fn(f64) -> (f64, f64, f64)) -> f64 {
    let mut t = theta;
    for _ in 0..10 {
        let (_, d1, d2) = f(t);
        if d2.is_nan() || d2 >= 0.0 {
            return grid_value;
        }
        let next = t - d1 / d2;
        if (next - theta).abs() > dt {
            return grid_value;
        }
        let done = (next - t).abs() < 1e-14;
        t = next;
        if done {
            break;
        }
    }
    f(t).0.max(grid_value)
}

/// The index and value of the largest element.
pub fn argmax(v: impl Iterator<Item = f64>) -> (usize, f64) {
    v.enumerate()
        .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, x)| {
            if x > bv {
                (i, x)
            } else {
                (bi, bv)
            }
        })
}

/// Share of a series' amplitude carried by the upper half of its harmonics (every degree of
/// freedom together; x holds one block of 2H + 1 per degree of freedom).
pub fn tail_share_blocks(x: &[f64], dofs: usize) -> f64 {
    let m = x.len() / dofs.max(1);
    let h = (m - 1) / 2;
    let (mut total, mut tail) = (0.0, 0.0);
    for j in 0..dofs {
        let b = &x[j * m..(j + 1) * m];
        for k in 1..=h {
            let a2 = b[2 * k - 1].powi(2) + b[2 * k].powi(2);
            total += a2;
            if k > h / 2 {
                tail += a2;
            }
        }
    }
    if total > 0.0 {
        (tail / total).sqrt()
    } else {
        0.0
    }
}

/// The series of one degree of freedom's block.
fn block(x: &[f64], dofs: usize, j: usize) -> &[f64] {
    let m = x.len() / dofs;
    &x[j * m..(j + 1) * m]
}

/// The series' fundamental w (Omega / P) and the forcing's harmonic P in it.
#[derive(Debug, Clone, Copy)]
struct Rate {
    w: f64,
    p: f64,
}

/// A linear signal's value and two psi-derivatives at the series' phase psi (the forcing's
/// phase P psi), from the series.
fn linear_signal(s: &Signal, x: &[f64], dofs: usize, rate: Rate, psi: f64) -> [f64; 3] {
    let mut out = [0.0; 3];
    let (w, w2) = (rate.w, rate.w * rate.w);
    let mut add = |terms: &[(usize, f64)], scale: f64, order: usize| {
        for (j, c) in terms {
            let d = series(block(x, dofs, *j), psi);
            for (k, o) in out.iter_mut().enumerate() {
                *o += c * scale * d[order + k];
            }
        }
    };
    add(&s.q, 1.0, 0);
    add(&s.v, w, 1);
    add(&s.a, w2, 2);
    let p = rate.p;
    let (sn, cs) = (p * psi).sin_cos();
    out[0] += s.cos * cs + s.sin * sn;
    out[1] += p * (-s.cos * sn + s.sin * cs);
    out[2] += p * p * (-s.cos * cs - s.sin * sn);
    out
}

/// The state (q, q', q'') of every degree of freedom at the series' phase psi, w its
/// fundamental.
fn state_at(x: &[f64], dofs: usize, w: f64, psi: f64, out: &mut [Vec<f64>; 3]) {
    for j in 0..dofs {
        let d = series(block(x, dofs, j), psi);
        out[0][j] = d[0];
        out[1][j] = w * d[1];
        out[2][j] = w * w * d[2];
    }
}

/// The sampled motion of an HB solution: per degree of freedom y, y_theta, y_thetatheta on the
/// output grid (the extremes and peaks) and on the monodromy's grid.
pub struct Samples {
    /// The monodromy's grid, per degree of freedom: its RK4 takes the variational coefficients
    /// at these phases (two per step).
    dense: Vec<Dense>,
    /// The output grid, per degree of freedom, for the H it was made for ([`output_grid_len`]).
    grids: Vec<Dense>,
    grids_h: Option<usize>,
    /// (sin, cos) of the forcing's phase P theta_i at each output phase, for the P of
    /// `phases_p` (None until first filled): the outputs' forcing terms and first harmonics at
    /// every point, computed once per grid.
    phases: Vec<(f64, f64)>,
    phases_p: Option<f64>,
}

/// Phases of the output grid for H harmonics with a monodromy grid of `dense` phases:
/// max(16 (H + 1), 256), at most `dense`. Sixteen samples to the shortest wavelength of the
/// series resolve its extremes for refinement, and 256 keep the aliasing of a nonlinear
/// signal's first harmonic below rounding at small H.
pub fn output_grid_len(harmonics: usize, dense: usize) -> usize {
    (16 * (harmonics + 1)).max(256).min(dense)
}

impl Samples {
    /// The grids of N degrees of freedom with a monodromy grid of m phases.
    pub fn new(dofs: usize, m: usize) -> Self {
        Self {
            dense: (0..dofs).map(|_| Dense::new(m)).collect(),
            grids: Vec::new(),
            grids_h: None,
            phases: Vec::new(),
            phases_p: None,
        }
    }

    /// Fills the table of the forcing's phase P theta_i for the cycle P, if not filled for it.
    fn ensure_phases(&mut self, p: f64) {
        let m = self.len();
        if self.phases_p != Some(p) || self.phases.len() != m {
            let dt = std::f64::consts::TAU / m as f64;
            self.phases = (0..m).map(|i| (p * (i as f64 * dt)).sin_cos()).collect();
            self.phases_p = Some(p);
        }
    }

    /// Number of phases of the output grid (0 before the first solution is sampled).
    pub fn len(&self) -> usize {
        self.grids.first().map_or(0, Dense::len)
    }

    /// True if no solution was sampled yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The output grid of degree of freedom j, as last sampled.
    pub fn grid(&self, j: usize) -> &Dense {
        &self.grids[j]
    }

    /// Number of phases of the monodromy's grid.
    pub fn monodromy_len(&self) -> usize {
        self.dense.first().map_or(0, Dense::len)
    }

    /// Samples x on the output grid, made for x's H if it was made for another.
    fn eval(&mut self, x: &[f64]) {
        let dofs = self.dense.len();
        let h = (x.len() / dofs.max(1)).saturating_sub(1) / 2;
        if self.grids_h != Some(h) {
            let m = output_grid_len(h, self.monodromy_len());
            self.grids = (0..dofs).map(|_| Dense::new(m)).collect();
            self.grids_h = Some(h);
        }
        for (j, g) in self.grids.iter_mut().enumerate() {
            g.eval(block(x, dofs, j));
        }
    }

    /// Samples x on the monodromy's grid.
    fn eval_dense(&mut self, x: &[f64]) {
        let dofs = self.dense.len();
        for (j, g) in self.dense.iter_mut().enumerate() {
            g.eval(block(x, dofs, j));
        }
    }
}

/// The grid's resolution of the periodic samples `vals`: their largest second difference,
/// about f'' dt^2, eight times the most that a sample half a cell from a maximum lies below it.
fn resolution(vals: &[f64]) -> f64 {
    let m = vals.len() as isize;
    let at = |i: isize| vals[i.rem_euclid(m) as usize];
    (0..m)
        .map(|i| (at(i + 1) - 2.0 * at(i) + at(i - 1)).abs())
        .fold(0.0, f64::max)
}

/// The grid indices from which the maximum of the periodic samples `vals` is refined: every
/// local maximum whose sample lies within the grid's [`resolution`] of the largest, so that
/// the true maximum's nearest sample is among them (a flat run of samples once, at its first).
/// The largest sample always is.
fn peak_candidates(vals: &[f64]) -> Vec<usize> {
    let m = vals.len() as isize;
    let (imax, vmax) = argmax(vals.iter().copied());
    let floor = vmax - resolution(vals);
    let at = |i: isize| vals[i.rem_euclid(m) as usize];
    let mut out = vec![imax];
    out.extend((0..m).filter_map(|i| {
        let v = at(i);
        let near = v >= floor && v > at(i - 1) && v >= at(i + 1);
        (near && i as usize != imax).then_some(i as usize)
    }));
    out
}

/// The maximum of sign times a signal over the period from its output-grid samples `vals`:
/// each candidate ([`peak_candidates`]) refined by `refine` (its phase, its sample), the
/// largest kept.
pub(super) fn refined_max(vals: &[f64], sign: f64, mut refine: impl FnMut(f64, f64) -> f64) -> f64 {
    let dt = std::f64::consts::TAU / vals.len() as f64;
    let signed: Vec<f64> = vals.iter().map(|v| sign * v).collect();
    peak_candidates(&signed)
        .into_iter()
        .map(|i| refine(i as f64 * dt, signed[i]))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The statistic of one output over the period.
fn output_value<S: ForcedSystem + ?Sized>(
    model: &S,
    spec: &OutputSpec,
    x: &[f64],
    dofs: usize,
    rate: Rate,
    grid_values: &[f64],
    phases: &[(f64, f64)],
) -> f64 {
    let m = grid_values.len();
    let dt = std::f64::consts::TAU / m as f64;
    match spec.statistic {
        Statistic::FirstHarmonic if spec.signal.is_linear() => {
            // Exact harmonic at the forcing frequency Omega = P w (the series' harmonic P):
            // q -> (a, b), q' -> Omega (b, -a), q'' -> -Omega^2 (a, b).
            let (mut c, mut s) = (spec.signal.cos, spec.signal.sin);
            let (w, i) = (rate.w * rate.p, 2 * rate.p as usize);
            for (j, k) in &spec.signal.q {
                let b = block(x, dofs, *j);
                (c, s) = (c + k * b[i - 1], s + k * b[i]);
            }
            for (j, k) in &spec.signal.v {
                let b = block(x, dofs, *j);
                (c, s) = (c + k * w * b[i], s - k * w * b[i - 1]);
            }
            for (j, k) in &spec.signal.a {
                let b = block(x, dofs, *j);
                (c, s) = (c - k * w * w * b[i - 1], s - k * w * w * b[i]);
            }
            c.hypot(s) * spec.scale.abs()
        }
        Statistic::FirstHarmonic => {
            let (re, im) = grid_values
                .iter()
                .zip(phases)
                .fold((0.0, 0.0), |(r, i), (v, (sn, cs))| (r + v * cs, i + v * sn));
            2.0 * re.hypot(im) / m as f64 * spec.scale.abs()
        }
        Statistic::PeakAbs if spec.signal.is_linear() => {
            let f = |t| {
                let d = linear_signal(&spec.signal, x, dofs, rate, t);
                (d[0], d[1], d[2])
            };
            peak_abs(grid_values, f) * spec.scale.abs()
        }
        Statistic::PeakAbs => {
            let mut st: [Vec<f64>; 3] = std::array::from_fn(|_| vec![0.0; dofs]);
            let peak = |sg: f64| {
                refined_max(grid_values, sg, |theta, sample| {
                    crate::numeric::brent_max(theta - dt, theta + dt, 1e-10, |t| {
                        state_at(x, dofs, rate.w, t, &mut st);
                        let v = spec.signal.value(model, &st[0], &st[1], &st[2], rate.p * t);
                        Some((sg * v, ()))
                    })
                    .map_or(sample, |(_, v, _)| v.max(sample))
                })
            };
            largest_abs(grid_values, peak) * spec.scale.abs()
        }
    }
}

/// The largest |f| over the period of a smooth f(theta) sampled at `vals` on an equally spaced
/// grid: the side (or both) whose extreme can be the largest, each candidate maximum refined
/// by Newton with `f` giving (f, f', f'').
pub fn peak_abs(vals: &[f64], f: impl Fn(f64) -> (f64, f64, f64)) -> f64 {
    let dt = std::f64::consts::TAU / vals.len() as f64;
    largest_abs(vals, |sg| {
        refined_max(vals, sg, |theta, sample| {
            refine_max(theta, dt, sample, |t| {
                let d = f(t);
                (sg * d.0, sg * d.1, sg * d.2)
            })
        })
    })
}

/// max |v| over the period from `peak(sign)`, the refined maximum of sign times v, asked only
/// of the sides whose largest sample is within the grid's resolution of the other's.
pub(super) fn largest_abs(vals: &[f64], mut peak: impl FnMut(f64) -> f64) -> f64 {
    let (hi, lo) = vals
        .iter()
        .fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |(h, l), v| {
            (h.max(*v), l.max(-v))
        });
    let res = resolution(vals);
    let mut side = |sg: f64, own: f64, other: f64| {
        if own >= other - res {
            peak(sg)
        } else {
            f64::NEG_INFINITY
        }
    };
    side(1.0, hi, lo).max(side(-1.0, lo, hi))
}

/// Max and min over the period of a linear signal of q, refined on the series.
fn extremes(s: &Signal, x: &[f64], dofs: usize, rate: Rate, samples: &Samples) -> (f64, f64) {
    let m = samples.len();
    let dt = std::f64::consts::TAU / m as f64;
    let value = |i: usize| -> f64 { s.q.iter().map(|(j, c)| c * samples.grids[*j].y[i]).sum() };
    let vals: Vec<f64> = (0..m).map(value).collect();
    let refine = |sign: f64| {
        sign * refined_max(&vals, sign, |theta, sample| {
            refine_max(theta, dt, sample, |t| {
                let d = linear_signal(s, x, dofs, rate, t);
                (sign * d[0], sign * d[1], sign * d[2])
            })
        })
    };
    (refine(1.0), refine(-1.0))
}

/// Each output's signal at every phase of the output grid (each nonlinear signal evaluated
/// once per phase for all the outputs that use it).
fn output_pass<S: ForcedSystem + ?Sized>(
    model: &S,
    view: &ModelView,
    w: f64,
    samples: &Samples,
) -> Vec<Vec<f64>> {
    let (dofs, m) = (view.dofs, samples.len());
    let mut st: [Vec<f64>; 3] = std::array::from_fn(|_| vec![0.0; dofs]);
    let mut out_samples = vec![vec![0.0; m]; view.outputs.len()];
    let mut nonlinear: Vec<usize> = view
        .outputs
        .iter()
        .flat_map(|o| o.signal.nonlinear.iter().map(|(k, _)| *k))
        .collect();
    nonlinear.sort_unstable();
    nonlinear.dedup();
    // Per output, the slot in `nl` of each of its nonlinear terms.
    let slots: Vec<Vec<usize>> = view
        .outputs
        .iter()
        .map(|o| {
            let slot = |k: &usize| nonlinear.partition_point(|j| j < k);
            let terms = &o.signal.nonlinear;
            debug_assert!(terms.iter().all(|(k, _)| nonlinear[slot(k)] == *k));
            terms.iter().map(|(k, _)| slot(k)).collect()
        })
        .collect();
    let mut nl = vec![0.0; nonlinear.len()];
    for i in 0..m {
        state_on(&samples.grids, i, w, &mut st);
        for (slot, k) in nonlinear.iter().enumerate() {
            nl[slot] = model.nonlinear_signal(*k, &st[0], &st[1], &st[2]);
        }
        for (k, spec) in view.outputs.iter().enumerate() {
            let slot = &slots[k];
            let cached = |j: usize| nl[slot[j]];
            out_samples[k][i] =
                spec.signal
                    .value_with_terms(&st[0], &st[1], &st[2], samples.phases[i], cached);
        }
    }
    out_samples
}

/// The state (q, q', q'') of every degree of freedom at phase i of `grids`, w the fundamental.
fn state_on(grids: &[Dense], i: usize, w: f64, st: &mut [Vec<f64>; 3]) {
    for (j, g) in grids.iter().enumerate() {
        (st[0][j], st[1][j], st[2][j]) = (g.y[i], w * g.yt[i], w * w * g.ytt[i]);
    }
}

/// The variational coefficients K and C at every phase of the monodromy's grid (flat,
/// row-major, phase after phase), sampled there from x.
fn monodromy_coefficients<S: ForcedSystem + ?Sized>(
    model: &S,
    view: &ModelView,
    x: &[f64],
    w: f64,
    samples: &mut Samples,
) -> (Vec<f64>, Vec<f64>) {
    samples.eval_dense(x);
    let (dofs, m) = (view.dofs, samples.monodromy_len());
    let mut terms = NonlinearTerms::new(dofs);
    let mut st: [Vec<f64>; 3] = std::array::from_fn(|_| vec![0.0; dofs]);
    let (mut kk, mut cc) = (
        Vec::with_capacity(m * dofs * dofs),
        Vec::with_capacity(m * dofs * dofs),
    );
    for i in 0..m {
        state_on(&samples.dense, i, w, &mut st);
        model.nonlinear(&st[0], &st[1], &st[2], &mut terms);
        variational(&view.linear, &terms, &mut kk, &mut cc);
    }
    (kk, cc)
}

/// Everything reported of the HB solution x at omega; `samples` holds the output grid and the
/// monodromy's. With Hill's method `hb` (the same H) gives the Hill matrices.
pub fn outputs<S: ForcedSystem + ?Sized>(
    hb: &mut HarmonicBalance<'_, S>,
    view: &ModelView,
    x: &[f64],
    omega: f64,
    samples: &mut Samples,
    stability: StabilityMethod,
) -> ResponsePoint {
    let model = hb.model;
    let dofs = view.dofs;
    let rate = Rate {
        w: hb.fundamental(omega),
        p: hb.cycle() as f64,
    };
    let w = rate.w;
    samples.eval(x);
    samples.ensure_phases(rate.p);
    // Each degree of freedom's extremes.
    let (mut q_max, mut q_min) = (vec![0.0; dofs], vec![0.0; dofs]);
    for j in 0..dofs {
        (q_max[j], q_min[j]) = extremes(&Signal::displacement(j), x, dofs, rate, samples);
    }
    let out_samples = output_pass(model, view, rate.w, samples);
    let outputs: Vec<f64> = view
        .outputs
        .iter()
        .zip(&out_samples)
        .map(|(spec, vals)| output_value(model, spec, x, dofs, rate, vals, &samples.phases))
        .collect();
    let limits = limits_on(view, x, rate, samples);
    let hill = match stability {
        StabilityMethod::Hill => hill_stability(hb, x, omega),
        _ => None,
    };
    let monodromy = stability == StabilityMethod::Monodromy
        || (stability == StabilityMethod::Hill && hill.is_none());
    let multipliers = match hill {
        Some(s) => Some(s.multipliers),
        None if monodromy => {
            let (kk, cc) = monodromy_coefficients(model, view, x, w, samples);
            monodromy_floquet(model, view, x, w, kk, cc).map(|f| f.multipliers)
        }
        None => None,
    };
    let multipliers = multipliers.unwrap_or_default();
    ResponsePoint {
        omega,
        q_max,
        q_min,
        outputs,
        limits,
        stable: floquet::stable(&multipliers),
        multipliers,
        harmonics: Some(hb.harmonics()),
        tail_share: Some(tail_share_blocks(x, dofs)),
        motion: None,
        state: x.to_vec(),
    }
}

/// Each of `view`'s limits' distances (upper - highest, lowest - lower) at the solution x, as
/// [`outputs`] gives them, without the other outputs or the stability.
pub fn limit_distances<S: ForcedSystem + ?Sized>(
    hb: &HarmonicBalance<'_, S>,
    view: &ModelView,
    x: &[f64],
    omega: f64,
    samples: &mut Samples,
) -> Vec<(f64, f64)> {
    let rate = Rate {
        w: hb.fundamental(omega),
        p: hb.cycle() as f64,
    };
    samples.eval(x);
    samples.ensure_phases(rate.p);
    limits_on(view, x, rate, samples)
}

/// [`limit_distances`] on `samples`, already evaluated at x.
fn limits_on(view: &ModelView, x: &[f64], rate: Rate, samples: &Samples) -> Vec<(f64, f64)> {
    view.limits
        .iter()
        .map(|l| {
            let (hi, lo) = extremes(&l.signal, x, view.dofs, rate, samples);
            (l.upper - hi, lo - l.lower)
        })
        .collect()
}

/// Hill's stability of x at omega (the exponents that meet Liouville's formula best, searched
/// for from the last solution's eigenvectors first, see [`hill::stability_from`]); None if it
/// fails, and the caller takes the monodromy along the orbit
/// instead. Exponents that miss the formula by truncation error are kept: they are the
/// truncated solution's, as at every other point of its branch.
fn hill_stability<S: ForcedSystem + ?Sized>(
    hb: &mut HarmonicBalance<'_, S>,
    x: &[f64],
    omega: f64,
) -> Option<hill::HillStability> {
    let h = hb.hill(x, omega).ok()?;
    let search = hill::stability_from(&h, Some(&hb.hill_start))?;
    hb.hill_start = search.start;
    Some(search.stability)
}

/// The coefficients of the variational equation d'' + C d' + K d = 0 at one instant, appended
/// to `k_out` and `c_out` (N x N each, row-major): K = M_e^-1 (K + dg/dq),
/// C = M_e^-1 (C + dg/dq'), M_e = M + dg/dq''. For one degree of freedom,
/// k = (1 + g_y) / (1 + g_a) and c = (2 xi + g_v) / (1 + g_a).
pub fn variational(
    lin: &LinearPart,
    t: &NonlinearTerms,
    k_out: &mut Vec<f64>,
    c_out: &mut Vec<f64>,
) {
    if lin.n == 1 {
        let mass = lin.mass[0] + t.da[0];
        k_out.push((lin.stiffness[0] + t.dq[0]) / mass);
        c_out.push((lin.damping[0] + t.dv[0]) / mass);
        return;
    }
    let (k, c) = variational_n(lin, t);
    k_out.extend(k);
    c_out.extend(c);
}

/// [`variational`] for N > 1: the 2 N columns of [K + g_q | C + g_v] solved together against
/// M_e (NaN if M_e is singular).
fn variational_n(lin: &LinearPart, t: &NonlinearTerms) -> (Vec<f64>, Vec<f64>) {
    let n = lin.n;
    let mut me: Vec<f64> = (0..n * n).map(|e| lin.mass[e] + t.da[e]).collect();
    let (mut k, mut c) = (vec![f64::NAN; n * n], vec![f64::NAN; n * n]);
    let mut cols = vec![0.0; 2 * n * n];
    crate::model::system::pack_columns(lin, t, &mut cols);
    if crate::model::system::solve_dense_columns(n, &mut me, &mut cols) {
        crate::model::system::unpack_columns(n, &cols, &mut k, &mut c);
    }
    (k, c)
}

/// Most RK4 steps of one monodromy (a rate of 1e4 at Omega = 1e-3 needs about 1.3e8).
const MAX_MONODROMY_STEPS: usize = 1 << 22;

/// Floquet multipliers by the monodromy of the variational equation along the HB orbit, from
/// its coefficients on the monodromy's grid; where that grid's RK4 step would exceed 0.5 over the
/// fastest local rate (a long period at low Omega), on a grid fine enough.
fn monodromy_floquet<S: ForcedSystem + ?Sized>(
    model: &S,
    view: &ModelView,
    x: &[f64],
    w: f64,
    kk: Vec<f64>,
    cc: Vec<f64>,
) -> Option<floquet::Floquet> {
    let n = view.dofs;
    let rate = floquet::fastest_rate(n, &kk, &cc);
    let period = std::f64::consts::TAU / w;
    let needed = (period * rate / 0.5).ceil();
    if needed.is_nan() || needed > MAX_MONODROMY_STEPS as f64 {
        // Stiffer than any grid we would integrate on: the stability is left unknown.
        return None;
    }
    let needed = needed as usize;
    if needed <= kk.len() / (n * n).max(1) / 2 {
        return floquet::monodromy(n, &kk, &cc, w);
    }
    // The coefficients from the series itself (no FFT plan for an odd size of grid).
    let m = 2 * needed;
    let mut terms = NonlinearTerms::new(n);
    let mut st: [Vec<f64>; 3] = std::array::from_fn(|_| vec![0.0; n]);
    let (mut k2, mut c2) = (Vec::with_capacity(m * n * n), Vec::with_capacity(m * n * n));
    for i in 0..m {
        let theta = std::f64::consts::TAU * i as f64 / m as f64;
        state_at(x, n, w, theta, &mut st);
        model.nonlinear(&st[0], &st[1], &st[2], &mut terms);
        variational(&view.linear, &terms, &mut k2, &mut c2);
    }
    floquet::monodromy(n, &k2, &c2, w)
}

/// Floquet exponents of the HB solution x by Hill's method (for tests and studies that want
/// the exponents themselves, not only the multipliers).
pub fn hill_exponents<S: ForcedSystem + ?Sized>(
    model: &S,
    harmonics: usize,
    x: &[f64],
    omega: f64,
) -> Result<Option<hill::HillStability>, HbError> {
    let mut hb = HarmonicBalance::new(model, harmonics)?;
    let m = hb.hill(x, omega)?;
    Ok(hill::stability(&m))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f = cos 3(t - c) + d cos(t - c) with (f, f', f'').
    fn three_bumps(c: f64, d: f64) -> impl Fn(f64) -> (f64, f64, f64) {
        move |t| {
            let u = t - c;
            (
                (3.0 * u).cos() + d * u.cos(),
                -3.0 * (3.0 * u).sin() - d * u.sin(),
                -9.0 * (3.0 * u).cos() - d * u.cos(),
            )
        }
    }

    #[test]
    fn the_peak_is_refined_from_the_true_maximum_when_another_sample_is_larger() {
        // On 16 phases the true maximum 1.05 at t = dt/2 lies half a cell from its samples
        // (0.881), while a lower maximum (about 0.975) has a sample at 0.953: the largest
        // sample's neighbourhood alone would give the wrong peak.
        let m = 16;
        let dt = std::f64::consts::TAU / m as f64;
        let f = three_bumps(dt / 2.0, 0.05);
        let vals: Vec<f64> = (0..m).map(|i| f(i as f64 * dt).0).collect();
        let (imax, _) = argmax(vals.iter().copied());
        assert!(
            imax != 0 && imax != 1,
            "the largest sample is not beside the peak"
        );
        assert!((peak_abs(&vals, &f) - 1.05).abs() < 1e-14);
        // The same for the minimum (|f| of -f).
        let neg: Vec<f64> = vals.iter().map(|v| -v).collect();
        let g = |t| {
            let (a, b, c) = f(t);
            (-a, -b, -c)
        };
        assert!((peak_abs(&neg, g) - 1.05).abs() < 1e-14);
    }

    #[test]
    fn every_local_maximum_within_the_resolution_is_a_candidate_and_no_other() {
        let vals = [0.0, 1.0, 0.0, 0.9, 0.0, 0.2, 0.1, -0.1];
        // Second differences up to 2: every local maximum (1.0, 0.9, 0.2) is within 2 of 1.0.
        assert_eq!(peak_candidates(&vals), vec![1, 3, 5]);
        let smooth: Vec<f64> = (0..64)
            .map(|i| (std::f64::consts::TAU * i as f64 / 64.0).cos())
            .collect();
        assert_eq!(peak_candidates(&smooth), vec![0]);
        // A second bump far below the largest sample (resolution about 0.01) is not refined.
        let bump: Vec<f64> = (0..64)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / 64.0;
                t.cos() + 0.05 * (-(t - std::f64::consts::PI).powi(2) * 20.0).exp()
            })
            .collect();
        assert_eq!(peak_candidates(&bump), vec![0]);
        // A flat signal (a degree of freedom at rest) has one candidate, not one per sample.
        assert_eq!(peak_candidates(&[0.0; 16]), vec![0]);
    }
}
