//! Drawing responses on panels the same way in every study: a curve's colour on every branch,
//! solid where stable and dashed where unstable, a marker per event, and the legend entry once.

use crate::plot::{LineStyle, Marker, MarkerKind, Panel};
use crate::response::{EventKind, FrequencyResponse, ResponsePoint};

/// Splits a branch into runs of equal stability: (stable, points), each run starting at the
/// last point of the one before so the line is unbroken.
pub fn runs(points: &[(f64, f64, bool)]) -> Vec<(bool, Vec<(f64, f64)>)> {
    let mut out: Vec<(bool, Vec<(f64, f64)>)> = Vec::new();
    for &(x, y, s) in points {
        match out.last_mut() {
            Some((st, pts)) if *st == s => pts.push((x, y)),
            Some((_, pts)) => {
                let joint = *pts.last().unwrap_or(&(x, y));
                out.push((s, vec![joint, (x, y)]));
            }
            None => out.push((s, vec![(x, y)])),
        }
    }
    out
}

/// The marker of an event kind.
pub fn marker_kind(k: EventKind) -> MarkerKind {
    match k {
        EventKind::Fold => MarkerKind::Fold,
        EventKind::PeriodDoubling => MarkerKind::PeriodDoubling,
        EventKind::NeimarkSacker => MarkerKind::NeimarkSacker,
        EventKind::BranchPoint => MarkerKind::BranchPoint,
        EventKind::DeadPoint => MarkerKind::DeadPoint,
        EventKind::StabilityChange => MarkerKind::Point,
    }
}

/// Draws every branch of `resp` on `panel` in `colour`, the quantity `value` against Omega
/// (points where it is None are left out), with markers at the events inside the panel's
/// Omega range; the legend names `label` once for the stable and once for the unstable parts.
pub fn branches(
    panel: &mut Panel,
    resp: &FrequencyResponse,
    colour: usize,
    label: &str,
    value: &dyn Fn(&ResponsePoint) -> Option<f64>,
) {
    let (mut solid, mut dashed) = (false, false);
    let inside = |w: f64| w >= panel.x.min && w <= panel.x.max;
    let mut markers = Vec::new();
    let mut lines = Vec::new();
    for b in &resp.branches {
        let pts: Vec<(f64, f64, bool)> = b
            .points
            .iter()
            .filter_map(|p| value(p).map(|v| (p.omega, v, p.stable)))
            .collect();
        for (stable, run) in runs(&pts) {
            let seen = if stable { &mut solid } else { &mut dashed };
            let name = (!*seen).then(|| {
                if stable {
                    label.to_owned()
                } else {
                    format!("{label} (unstable)")
                }
            });
            *seen = true;
            let style = if stable {
                LineStyle::Solid
            } else {
                LineStyle::Dashed
            };
            lines.push((name, style, run));
        }
        for e in b.events.iter().filter(|e| inside(e.omega)) {
            if let Some(v) = value(&e.point) {
                markers.push(Marker {
                    at: (e.omega, v),
                    kind: marker_kind(e.kind),
                    colour,
                });
            }
        }
    }
    for (name, style, run) in lines {
        panel.add_line(
            name.as_deref().filter(|s| !s.is_empty()),
            colour,
            style,
            run,
        );
    }
    panel.markers.extend(markers);
}
