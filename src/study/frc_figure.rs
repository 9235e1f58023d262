//! The figures of a frequency-response study (Fig. 15 and its kin): the paper's comparison of
//! isolators in the slider displacement Y, and, when the study has crank-angle curves or
//! sweeps, the crank inerter's families beyond the paper in a figure of their own.

use super::draw::branches;
use super::frc::{Coordinate, Fig15Spec, FrcSpec, InerterChoice};
use crate::model::backbone::backbone_frequency;
use crate::model::isolator_outputs::TR_PEAK;
use crate::model::{classic_transmissibility, NondimIsolator};
use crate::plot::{Axis, Figure, LegendPosition, LineStyle, Marker, MarkerKind, Panel};
use crate::response::{FrequencyResponse, ResponsePoint};
use crate::sweep::{SweepEnd, SweepResult};

/// The palette index of the grey reference lines (analytic curve, backbone).
const REFERENCE: usize = 7;

/// The study's figures by file stem: `{name}` (the paper's comparison, if the study has curves
/// in Y) and, if it has crank-angle curves or sweeps, `{name}_crank_angle`.
pub fn figures(
    spec: &Fig15Spec,
    responses: &[FrequencyResponse],
    sweeps: &[SweepResult],
) -> Vec<(String, Figure)> {
    let mut out = Vec::new();
    if spec.curves.iter().any(|c| c.coordinate == Coordinate::Y) {
        out.push((spec.name.clone(), paper_figure(spec, responses)));
    }
    let beyond = spec.curves.iter().any(|c| c.coordinate == Coordinate::Phi) || !sweeps.is_empty();
    if beyond {
        out.push((
            format!("{}_crank_angle", spec.name),
            crank_angle_figure(spec, responses, sweeps),
        ));
    }
    out
}

/// The peak transmissibility of a point.
fn tr(p: &ResponsePoint) -> Option<f64> {
    Some(p.output(TR_PEAK))
}

/// The Omega range the study's curves span.
fn band(spec: &Fig15Spec) -> (f64, f64) {
    let lo = spec.curves.iter().map(|c| c.omega_min);
    let hi = spec.curves.iter().map(|c| c.omega_max);
    (lo.fold(f64::INFINITY, f64::min), hi.fold(0.0, f64::max))
}

/// The curves drawn in the paper's comparison: those in Y, with their palette index.
fn y_curves<'a>(
    spec: &'a Fig15Spec,
    responses: &'a [FrequencyResponse],
) -> impl Iterator<Item = (usize, &'a FrcSpec, &'a FrequencyResponse)> {
    spec.curves
        .iter()
        .zip(responses)
        .enumerate()
        .filter(|(_, (c, _))| c.coordinate == Coordinate::Y)
        .map(|(i, (c, r))| (i, c, r))
}

/// The paper's Fig. 15: TR over the whole range (log-log) and in the resonance region, for the
/// curves in Y and the classic inerter's analytic curve; one legend, in a corner free of data.
fn paper_figure(spec: &Fig15Spec, responses: &[FrequencyResponse]) -> Figure {
    let (lo, hi) = band(spec);
    let drawn: Vec<&FrequencyResponse> = y_curves(spec, responses).map(|(_, _, r)| r).collect();
    let all_tr = drawn
        .iter()
        .flat_map(|r| r.branches.iter().flat_map(|b| &b.points))
        .map(|p| p.output(TR_PEAK));
    let (tmin, tmax) = all_tr.fold((f64::INFINITY, 0.0f64), |(a, b), t| (a.min(t), b.max(t)));
    let tmin = 10f64.powf(tmin.max(1e-6).log10().floor());
    let mut full = Panel::new(
        format!("(a) force transmissibility, Omega in [{lo}, {hi}]"),
        Axis::log("frequency ratio Omega = omega / omega_0", lo, hi),
        Axis::log(
            "force transmissibility TR = max|F_T| / F_e",
            tmin,
            (1.3 * tmax).max(tmin * 10.0),
        ),
    );
    full.legend = LegendPosition::Clear;
    let mut zoom = Panel::new(
        "(b) resonance region; ● fold ▲ period doubling ■ dead-point margin (the branch ends)",
        Axis::linear("frequency ratio Omega", spec.zoom[0], spec.zoom[1]),
        Axis::fit("TR = max|F_T| / F_e", zoom_tr(spec, &drawn).chain([0.0])),
    );
    for (ci, c, r) in y_curves(spec, responses) {
        branches(&mut full, r, ci, &c.label, &tr);
        branches(&mut zoom, r, ci, &c.label, &tr);
    }
    if let Some(c) = spec
        .curves
        .iter()
        .find(|c| c.inerter == InerterChoice::Classic)
    {
        full.add_line(
            Some("classic, analytic (section 6)"),
            REFERENCE,
            LineStyle::Dotted,
            classic_line(c, lo, hi),
        );
    }
    // The colours are the same in both panels: one legend serves them.
    for s in &mut zoom.series {
        s.label = None;
    }
    Figure {
        title: spec.title.clone(),
        panels: vec![full, zoom],
        grid: (1, 2),
        size: (2100, 820),
    }
}

/// TR of the points inside the zoom window.
fn zoom_tr<'a>(
    spec: &'a Fig15Spec,
    drawn: &'a [&'a FrequencyResponse],
) -> impl Iterator<Item = f64> + 'a {
    drawn
        .iter()
        .flat_map(|r| r.branches.iter().flat_map(|b| &b.points))
        .filter(|p| p.omega >= spec.zoom[0] && p.omega <= spec.zoom[1])
        .map(|p| p.output(TR_PEAK))
}

/// The classic inerter's analytic TR over [lo, hi], log-spaced.
fn classic_line(c: &FrcSpec, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let n = 400;
    (0..=n)
        .map(|i| {
            let w = lo * (hi / lo).powf(i as f64 / n as f64);
            (w, classic_transmissibility(c.mu_in, c.xi, w))
        })
        .collect()
}

/// Beyond the paper: the crank inerter's curves in Y and in the crank angle and the sweeps, TR
/// and amplitude in the resonance region, with the backbone and the dead points.
fn crank_angle_figure(
    spec: &Fig15Spec,
    responses: &[FrequencyResponse],
    sweeps: &[SweepResult],
) -> Figure {
    let crank: Vec<(usize, &FrcSpec, &FrequencyResponse)> = spec
        .curves
        .iter()
        .zip(responses)
        .enumerate()
        .filter(|(_, (c, _))| c.inerter == InerterChoice::Crank)
        .map(|(i, (c, r))| (i, c, r))
        .collect();
    let drawn: Vec<&FrequencyResponse> = crank.iter().map(|&(_, _, r)| r).collect();
    // The sweeps' TR within the zoom only: the axis fits what is drawn.
    let zoom = spec.zoom[0]..=spec.zoom[1];
    let sweep_tr = sweeps.iter().flat_map(|s| {
        s.points
            .iter()
            .filter(|p| zoom.contains(&p.omega))
            .map(|p| p.tr)
    });
    let mut trp = Panel::new(
        "(a) TR, dashed where unstable; ● fold ▲ period doubling ■ dead-point margin",
        Axis::linear("frequency ratio Omega", spec.zoom[0], spec.zoom[1]),
        Axis::fit(
            "TR = max|F_T| / F_e",
            zoom_tr(spec, &drawn).chain(sweep_tr).chain([0.0]),
        ),
    );
    let mut amp = Panel::new(
        "(b) amplitude max|Y| and the backbone (xi = 0, F_e = 0)",
        Axis::linear("frequency ratio Omega", spec.zoom[0], spec.zoom[1]),
        Axis::linear("max |Y| = max |y| / r", 0.0, 1.05 * stroke_extent(spec)),
    );
    trp.legend = LegendPosition::Clear;
    amp.legend = LegendPosition::Clear;
    for &(ci, c, r) in &crank {
        branches(&mut trp, r, ci, &c.label, &tr);
        add_amplitudes(&mut amp, r, ci, &c.label);
    }
    add_sweeps(&mut trp, &mut amp, spec, sweeps);
    once_per_colour(&mut trp);
    // The curves' colours are the same in both panels: (a)'s legend names them, (b)'s the
    // reference lines only.
    for s in &mut amp.series {
        s.label = None;
    }
    if let Some(iso) = crank.iter().find_map(|(_, c, _)| c.isolator().ok()) {
        add_backbone(&mut amp, &iso);
        add_dead_points(&mut amp, spec, &iso);
    }
    Figure {
        title: format!("{}: the crank inerter beyond the paper", spec.title),
        panels: vec![trp, amp],
        grid: (1, 2),
        size: (2100, 820),
    }
}

/// One legend entry per colour (a curve's stable and unstable parts share it; the panel's
/// title says dashed is unstable): a legend of half the entries fits a corner clear of the
/// data instead of being lifted above them (the axis of the optimum's TR to 25 for data to 11).
fn once_per_colour(panel: &mut Panel) {
    // The entry goes on a labelled solid (stable) series of the colour if there is one, so
    // that its swatch does not read as unstable.
    let labelled: Vec<(usize, bool)> = panel
        .series
        .iter()
        .filter(|s| s.label.is_some())
        .map(|s| (s.colour, s.style == LineStyle::Solid))
        .collect();
    let has_solid = |c: usize| labelled.contains(&(c, true));
    let mut named: Vec<usize> = Vec::new();
    for s in &mut panel.series {
        let Some(label) = s.label.take() else {
            continue;
        };
        let solid = s.style == LineStyle::Solid;
        if !named.contains(&s.colour) && (solid || !has_solid(s.colour)) {
            named.push(s.colour);
            s.label = Some(label.trim_end_matches(" (unstable)").to_owned());
        }
    }
}

/// A response's amplitude max |Y| on every branch, solid where stable and dashed where not.
fn add_amplitudes(panel: &mut Panel, r: &FrequencyResponse, colour: usize, label: &str) {
    let amplitude = |p: &ResponsePoint| Some(p.y_max().abs().max(p.y_min().abs()));
    branches(panel, r, colour, label, &amplitude);
}

/// The sweeps, in the palette after the curves: their steady responses joined in sweep order (a
/// jump is a vertical segment), and a square where a sweep ran into the dead-point margin.
fn add_sweeps(trp: &mut Panel, amp: &mut Panel, spec: &Fig15Spec, sweeps: &[SweepResult]) {
    for (si, (s, r)) in spec.sweeps.iter().zip(sweeps).enumerate() {
        let colour = spec.curves.len() + si;
        let tr_pts: Vec<(f64, f64)> = r.points.iter().map(|p| (p.omega, p.tr)).collect();
        trp.add_line(Some(&s.label), colour, LineStyle::Dotted, tr_pts);
        let amp_pts: Vec<(f64, f64)> = r
            .points
            .iter()
            .map(|p| (p.omega, p.y_max.abs().max(p.y_min.abs())))
            .collect();
        amp.add_line(None, colour, LineStyle::Dotted, amp_pts);
        if let (SweepEnd::DeadPoint { omega }, Some(last)) = (&r.end, r.points.last()) {
            trp.markers.push(Marker {
                at: (*omega, last.tr),
                kind: MarkerKind::DeadPoint,
                colour,
            });
        }
    }
}

/// The backbone of the free undamped motion by energy quadrature (a dotted line) and by HB
/// continuation of free orbits (circles on it).
fn add_backbone(amp: &mut Panel, iso: &NondimIsolator) {
    let backbone: Vec<(f64, f64)> = (1..=400)
        .map(|i| 0.995 * f64::from(i) / 400.0)
        .filter_map(|a| backbone_frequency(iso, a).map(|w| (w, a)))
        .collect();
    amp.add_line(
        Some("backbone (energy quadrature)"),
        REFERENCE,
        LineStyle::Dotted,
        backbone,
    );
    if let Ok(points) = crate::hb::free::backbone(iso, 32, 0.01, 0.95) {
        for p in points.iter().step_by(3) {
            amp.markers.push(Marker {
                at: (p.omega, p.amplitude),
                kind: MarkerKind::BranchPoint,
                colour: REFERENCE,
            });
        }
        amp.add_line(
            Some("backbone, HB free orbits (circles)"),
            REFERENCE,
            LineStyle::Solid,
            Vec::new(),
        );
    }
}

/// The dead points' |Y| as horizontal lines, in a colour no curve or sweep of the figure uses.
fn add_dead_points(amp: &mut Panel, spec: &Fig15Spec, iso: &NondimIsolator) {
    let Some((lo, hi)) = iso.stroke() else {
        return;
    };
    let used: Vec<usize> = amp.series.iter().map(|s| s.colour).collect();
    let colour = (0..REFERENCE)
        .find(|c| !used.contains(c))
        .unwrap_or(REFERENCE);
    let same = (hi.abs() - lo.abs()).abs() < 1e-12;
    let lines: Vec<(String, f64, LineStyle)> = if same {
        vec![(
            format!("dead points |Y| = {:.3}", hi.abs()),
            hi.abs(),
            LineStyle::Dashed,
        )]
    } else {
        vec![
            (
                format!("upper dead point |Y| = {:.3}", hi.abs()),
                hi.abs(),
                LineStyle::Dotted,
            ),
            (
                format!("lower dead point |Y| = {:.3}", lo.abs()),
                lo.abs(),
                LineStyle::Dashed,
            ),
        ]
    };
    for (label, d, style) in lines {
        amp.add_line(
            Some(&label),
            colour,
            style,
            vec![(spec.zoom[0], d), (spec.zoom[1], d)],
        );
    }
}

/// The largest |Y| of a dead point of the study's crank curves (1 for X_B0 = L).
fn stroke_extent(spec: &Fig15Spec) -> f64 {
    spec.curves
        .iter()
        .filter(|c| c.inerter == InerterChoice::Crank)
        .filter_map(|c| c.isolator().ok().and_then(|i| i.stroke()))
        .map(|(lo, hi)| lo.abs().max(hi.abs()))
        .fold(1.0, f64::max)
}
