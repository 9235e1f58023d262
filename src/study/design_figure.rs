//! The design study's figures: the optimum's frequency response against the paper's prototype,
//! a classic inerter and no inerter, with its steady motions in the crank angle; and the SQP
//! convergence from every start.

use super::crank_check::CrankAngleCheck;
use super::draw::{marker_kind, runs};
use super::families::Family;
use super::rig::{RigAttractor, RigTest};
use crate::model::classic_transmissibility;
use crate::model::isolator_outputs::TR_PEAK;
use crate::optimise::{self, DesignProblem, Evaluation};
use crate::plot::{Axis, Bar, Figure, LegendPosition, LineStyle, Marker, MarkerKind, Panel};
use crate::response::{CrankMotion, EventKind, FrequencyResponse};

/// One colour per family in the response figure (palette indices).
mod colour {
    /// The optimum, swinging: HB in Y and the census's swinging states.
    pub const OPTIMUM: usize = 0;
    /// The paper's prototype.
    pub const BASELINE: usize = 1;
    /// The classic inerter of the prototype's inertance.
    pub const CLASSIC: usize = 2;
    /// The optimum's turning crank: HB in phi and the census's turning states.
    pub const TURNING: usize = 3;
    /// The optimum's motions over a dead point (census).
    pub const OVER_DEAD_POINT: usize = 4;
    /// No inerter; in the basins figure, states that did not settle.
    pub const NONE: usize = 7;
    /// In the basins figure, states whose integration failed.
    pub const FAILED: usize = 6;
    /// The optimum's swinging motions of two or more periods (rig test).
    pub const SUBHARMONIC: usize = 5;
}

/// (frequency in Hz, TR, stable) along each branch of a response.
fn tr_lines(resp: &FrequencyResponse, hz: f64) -> Vec<Vec<(f64, f64, bool)>> {
    resp.branches
        .iter()
        .map(|b| {
            b.points
                .iter()
                .map(|p| (p.omega * hz, p.output(TR_PEAK), p.stable))
                .collect()
        })
        .collect()
}

/// Adds a response's branches to a panel: stable solid, unstable dashed, events marked.
fn add_response(panel: &mut Panel, resp: &FrequencyResponse, hz: f64, colour: usize, label: &str) {
    let mut labelled = false;
    for line in tr_lines(resp, hz) {
        for (stable, run) in runs(&line) {
            let style = if stable {
                LineStyle::Solid
            } else {
                LineStyle::Dashed
            };
            let l = (stable && !labelled).then(|| {
                labelled = true;
                label.to_owned()
            });
            panel.add_line(l.as_deref(), colour, style, run);
        }
    }
    // The events that bound a stable part or end a branch.
    let drawn = |k: EventKind| !matches!(k, EventKind::BranchPoint | EventKind::StabilityChange);
    for e in resp.branches.iter().flat_map(|b| &b.events) {
        if drawn(e.kind) {
            panel.markers.push(Marker {
                at: (e.omega * hz, e.point.output(TR_PEAK)),
                kind: marker_kind(e.kind),
                colour,
            });
        }
    }
}

/// The optimum's response over the band against the prototype, the classic inerter of the
/// prototype's inertance (`classic_mu`) and no inerter, with the optimum's steady motions in the
/// crank angle; each family one colour, one legend entry. The title says when no design met
/// every limit (`feasible` false: `optimum` is the least-violating design).
pub fn frc_figure(
    problem: &DesignProblem,
    optimum: &Evaluation,
    baseline: &Evaluation,
    classic_mu: f64,
    crank: &CrankAngleCheck,
    families: &[Family],
    feasible: bool,
) -> Figure {
    let iso = &problem.isolator;
    let hz = iso.omega0() / (2.0 * std::f64::consts::PI);
    let [f_lo, f_hi] = iso.band_hz;
    let turning_tr = families
        .iter()
        .flat_map(|f| f.curve.iter().flatten().map(|p| p.1));
    let tr_max = [optimum.peak_tr, baseline.peak_tr, 1.0 / (2.0 * iso.xi())]
        .into_iter()
        .chain(turning_tr)
        .fold(0.0, f64::max);
    let mut panel = Panel::new(
        "peak force transmissibility over the band   ● fold   ▲ period doubling   ■ dead point",
        Axis::log("excitation frequency f (Hz)", f_lo, f_hi),
        Axis::log("TR = max|f_T| / f_e", 0.1, 1.3 * tr_max),
    );
    panel.legend = LegendPosition::Clear;
    add_response(
        &mut panel,
        &baseline.response,
        hz,
        colour::BASELINE,
        "paper's prototype",
    );
    // What the design is called in the legend.
    let who = if feasible {
        "optimum"
    } else {
        "least-violating design"
    };
    add_response(
        &mut panel,
        &optimum.response,
        hz,
        colour::OPTIMUM,
        &format!("{who}, swinging (dots: census)"),
    );
    add_references(&mut panel, problem, classic_mu, hz);
    add_families(&mut panel, families, who);
    add_census(&mut panel, crank, who);
    Figure {
        title: if feasible {
            "Design: optimum crank inerter against the prototype and a classic inerter"
        } else {
            "No feasible design: the least-violating crank inerter against the references"
        }
        .into(),
        panels: vec![panel],
        grid: (1, 1),
        size: (1100, 750),
    }
}

/// The linear references in closed form: the classic inerter and no inerter.
fn add_references(panel: &mut Panel, problem: &DesignProblem, classic_mu: f64, hz: f64) {
    let iso = &problem.isolator;
    let [f_lo, f_hi] = iso.band_hz;
    let n = 600;
    let line = |mu: f64| -> Vec<(f64, f64)> {
        (0..=n)
            .map(|i| {
                let f = f_lo * (f_hi / f_lo).powf(i as f64 / n as f64);
                (f, classic_transmissibility(mu, iso.xi(), f / hz))
            })
            .collect()
    };
    let label = format!("classic inerter, b = {:.1} kg", classic_mu * iso.m);
    panel.add_line(
        Some(&label),
        colour::CLASSIC,
        LineStyle::Solid,
        line(classic_mu),
    );
    panel.add_line(
        Some("no inerter"),
        colour::NONE,
        LineStyle::Dotted,
        line(0.0),
    );
}

/// The optimum's families beyond its period-one swing (period-2 and -4 swings from branch
/// switching; over a dead point and turning, traced in the crank angle from the steady motions
/// found), one colour per kind, stable solid and unstable dashed; `who` names the design.
fn add_families(panel: &mut Panel, families: &[Family], who: &str) {
    let mut labelled: Vec<usize> = Vec::new();
    for f in families {
        let (colour, kind) = match (f.motion, f.period) {
            (CrankMotion::Swinging, 1) => continue,
            (CrankMotion::Swinging, _) => (colour::SUBHARMONIC, "swinging, period 2 or more"),
            (CrankMotion::OverDeadPoint, _) => (colour::OVER_DEAD_POINT, OVER_DEAD_POINT),
            (CrankMotion::Turning, _) => (colour::TURNING, "turning (circles: census)"),
        };
        let label = format!("{who}, {kind}");
        // The legend shows a stable run (solid) where the kind has one.
        let any_stable = f.curve.iter().flatten().any(|p| p.2);
        for curve in &f.curve {
            for (stable, run) in runs(curve) {
                let first = !labelled.contains(&colour) && (stable || !any_stable);
                if first {
                    labelled.push(colour);
                }
                let style = if stable {
                    LineStyle::Solid
                } else {
                    LineStyle::Dashed
                };
                panel.add_line(first.then_some(label.as_str()), colour, style, run);
            }
        }
    }
}

/// The steady motions the crank-angle census found from several initial states at each
/// frequency, a marker each, coloured by family; the motions over a dead point get their own
/// legend entry (the others share their family's); `who` names the design.
fn add_census(panel: &mut Panel, crank: &CrankAngleCheck, who: &str) {
    let kinds = [
        (CrankMotion::Swinging, MarkerKind::Point, colour::OPTIMUM),
        (
            CrankMotion::OverDeadPoint,
            MarkerKind::NeimarkSacker,
            colour::OVER_DEAD_POINT,
        ),
        (
            CrankMotion::Turning,
            MarkerKind::BranchPoint,
            colour::TURNING,
        ),
    ];
    for (motion, kind, colour) in kinds {
        for c in &crank.census {
            for a in c.attractors.iter().filter(|a| a.motion == Some(motion)) {
                panel.markers.push(Marker {
                    at: (c.hz, a.tr),
                    kind,
                    colour,
                });
            }
        }
    }
    let over = crank.census.iter().flat_map(|c| &c.attractors);
    let labelled = panel
        .series
        .iter()
        .any(|s| s.colour == colour::OVER_DEAD_POINT && s.label.is_some());
    if !labelled
        && over
            .into_iter()
            .any(|a| a.motion == Some(CrankMotion::OverDeadPoint))
    {
        panel.add_line(
            Some(&format!("{who}, {OVER_DEAD_POINT}")),
            colour::OVER_DEAD_POINT,
            LineStyle::Solid,
            Vec::new(),
        );
    }
}

/// The legend's name of the motions over a dead point (a family's line or the census alone).
const OVER_DEAD_POINT: &str = "over a dead point (crosses: census)";

/// Peak TR and the largest limit violation at every SQP iteration, a line per start.
pub fn convergence_figure(opt: &optimise::Optimum) -> Figure {
    let mut tr = Panel::new(
        "(a) peak TR; the other starts dashed or dotted",
        Axis::linear("SQP iteration", 0.0, 1.0),
        Axis::log("peak TR", 0.1, 100.0),
    );
    let mut viol = Panel::new(
        "(b) largest normalised limit violation (0 = feasible)",
        Axis::linear("SQP iteration", 0.0, 1.0),
        Axis::log("max(violation, 1e-8)", 1e-8, 10.0),
    );
    let (mut it_max, mut t_lo, mut t_hi, mut v_hi) = (1.0f64, f64::INFINITY, 0.0f64, 1e-6f64);
    for (i, o) in opt.outcomes.iter().enumerate() {
        let Ok(run) = &o.run else { continue };
        let pts: Vec<(f64, f64)> = run
            .history
            .iter()
            .map(|h| (h.iteration as f64, h.peak_tr))
            .collect();
        let vs: Vec<(f64, f64)> = run
            .history
            .iter()
            .map(|h| (h.iteration as f64, h.max_violation.max(1e-8)))
            .collect();
        for &(x, y) in &pts {
            it_max = it_max.max(x);
            t_lo = t_lo.min(y);
            t_hi = t_hi.max(y);
        }
        for &(_, v) in &vs {
            v_hi = v_hi.max(v);
        }
        let best = i == opt.best_start;
        let label = match (best, opt.feasible) {
            (true, true) => format!("start {} (optimum)", i + 1),
            (true, false) => format!("start {} (least violating)", i + 1),
            (false, _) => format!("start {}", i + 1),
        };
        // Colour and stroke together name a start: dashed for the palette's first round,
        // dotted for the second.
        let style = match (best, i / crate::plot::PALETTE.len()) {
            (true, _) => LineStyle::Solid,
            (false, 0) => LineStyle::Dashed,
            (false, _) => LineStyle::Dotted,
        };
        // Only the best start is named: a legend of a dozen starts fits no corner clear of
        // the data, and one lifted above them made the log axis decades taller than the data.
        tr.add_line(best.then_some(label.as_str()), i, style, pts);
        viol.add_line(None, i, style, vs);
    }
    for p in [&mut tr, &mut viol] {
        p.x = Axis::linear("SQP iteration", 0.0, it_max);
    }
    tr.y = Axis::log(
        "peak TR",
        10f64.powf(t_lo.max(1e-3).log10().floor()),
        10f64.powf(t_hi.max(1e-3).log10().ceil()),
    );
    viol.y = Axis::log(
        "max(violation, 1e-8)",
        1e-8,
        10f64.powf(v_hi.log10().ceil()),
    );
    tr.legend = LegendPosition::Clear;
    Figure {
        title: "Design: SQP convergence from every start".into(),
        panels: vec![tr, viol],
        grid: (1, 2),
        size: (1400, 600),
    }
}

/// The rig test's kinds of attractor, each one colour: (colour, legend text).
fn rig_kind(a: &RigAttractor) -> (usize, &'static str) {
    match (a.motion, a.period) {
        (Some(CrankMotion::Swinging), 1) => (colour::OPTIMUM, "swinging, period 1"),
        (Some(CrankMotion::Swinging), _) => (colour::SUBHARMONIC, "swinging, period 2 or more"),
        (Some(CrankMotion::OverDeadPoint), _) => (colour::OVER_DEAD_POINT, "over a dead point"),
        _ => (colour::TURNING, "turning"),
    }
}

/// The rig test: (a) the basin share of each kind of attractor at each frequency tested, as
/// stacked bars (states that did not settle in grey, those whose integration failed in light
/// blue, on top); (b) the TR of every attractor found against the peak TR the design reports.
pub fn basins_figure(rig: &RigTest) -> Figure {
    let x = FrequencyBars::of(rig);
    Figure {
        title: format!(
            "Rig test: {} random initial states at each of {} frequencies",
            rig.spec.states,
            rig.points.len()
        ),
        panels: vec![shares_panel(rig, &x), attractor_tr_panel(rig, &x)],
        grid: (1, 2),
        size: (1600, 700),
    }
}

/// The frequencies' range and the bars' half-width (a factor, on the log axis).
struct FrequencyBars {
    lo: f64,
    hi: f64,
    half: f64,
}

impl FrequencyBars {
    /// Bars 0.7 of the closest spacing wide.
    fn of(rig: &RigTest) -> Self {
        let mut hz: Vec<f64> = rig.points.iter().map(|p| p.hz).collect();
        hz.sort_by(f64::total_cmp);
        let closest = hz
            .windows(2)
            .map(|w| w[1] / w[0])
            .filter(|r| *r > 1.0)
            .fold(f64::INFINITY, f64::min);
        Self {
            lo: hz.first().copied().unwrap_or(1.0),
            hi: hz.last().copied().unwrap_or(1.0),
            half: if closest.is_finite() {
                closest.powf(0.35)
            } else {
                1.05
            },
        }
    }

    fn axis(&self) -> Axis {
        Axis::log(
            "forcing frequency [Hz]",
            self.lo / self.half,
            self.hi * self.half,
        )
    }
}

/// Panel (a): the basin shares as stacked bars, one colour per kind of attractor.
fn shares_panel(rig: &RigTest, x: &FrequencyBars) -> Panel {
    let mut shares = Panel::new(
        "(a) basin shares of the attractors",
        x.axis(),
        Axis::linear("share of the initial states", 0.0, 1.0),
    );
    let mut labelled: Vec<usize> = Vec::new();
    for p in &rig.points {
        let span = (p.hz / x.half, p.hz * x.half);
        let n: usize = p.attractors.iter().map(|a| a.count).sum::<usize>() + p.unsettled + p.failed;
        let share = |k: usize| k as f64 / n.max(1) as f64;
        let layers = p.attractors.iter().map(|a| (rig_kind(a), a.share)).chain([
            ((colour::NONE, "not settled"), share(p.unsettled)),
            ((colour::FAILED, "integration failed"), share(p.failed)),
        ]);
        let mut y0 = 0.0;
        for ((c, text), share) in layers.filter(|l| l.1 > 0.0) {
            let label = (!labelled.contains(&c)).then(|| text.to_owned());
            labelled.push(c);
            shares.bars.push(Bar {
                label,
                colour: c,
                x: span,
                y: (y0, y0 + share),
            });
            y0 += share;
        }
    }
    shares.legend = LegendPosition::UpperRight;
    shares
}

/// Panel (b): every attractor's TR (a square where it breaks a limit) and the reported peak.
fn attractor_tr_panel(rig: &RigTest, x: &FrequencyBars) -> Panel {
    let trs_of = || {
        rig.points
            .iter()
            .flat_map(|p| p.attractors.iter().map(|a| a.tr))
    };
    let mut trs = Panel::new(
        "(b) TR of every attractor found",
        x.axis(),
        tr_axis(trs_of().chain([rig.limits.peak_tr]).collect()),
    );
    for p in &rig.points {
        for a in &p.attractors {
            trs.markers.push(Marker {
                at: (p.hz, a.tr),
                kind: if a.breaks.is_empty() {
                    MarkerKind::Point
                } else {
                    MarkerKind::DeadPoint
                },
                colour: rig_kind(a).0,
            });
        }
    }
    let peak = rig.limits.peak_tr;
    trs.add_line(
        Some("peak TR reported (square: breaks a limit)"),
        colour::NONE,
        LineStyle::Dotted,
        vec![(x.lo / x.half, peak), (x.hi * x.half, peak)],
    );
    trs.legend = LegendPosition::Clear;
    trs
}

/// A TR axis fitted to the values: logarithmic when they span more than a decade and a half
/// (turning motions beside swinging ones), linear from 0 otherwise.
fn tr_axis(values: Vec<f64>) -> Axis {
    let finite = || values.iter().copied().filter(|v| v.is_finite() && *v > 0.0);
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(0.0, f64::max);
    if lo.is_finite() && hi / lo > 30.0 {
        Axis::log("TR", lo / 1.5, hi * 1.5)
    } else {
        Axis::fit("TR", finite().chain([0.0]))
    }
}
