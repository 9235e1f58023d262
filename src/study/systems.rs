//! Frequency responses of mechanical networks side by side (`kind = "system_responses"`): a
//! device on a structure against the same structure with another device or none, one panel per
//! quantity (a node's displacement, a drift, a force), each curve a system file.
//!
//! Writes per curve `data/<name>_<label>.csv` (every point, named columns) and
//! `_summary.json`, `data/<name>_summary.json` (per curve: the natural frequencies of the
//! linearisation at rest and per panel the largest value on a stable response), and the figure
//! `<name>.png` / `.svg`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::frc::{add_response, slug, FrcSpec};
use super::output::{check_name, OutputSet};
use super::StudyError;
use crate::model::{natural_frequencies, ForcedSystem};
use crate::plot::{Axis, Figure, LegendPosition, Panel};
use crate::response::{FrequencyResponse, ResponsePoint};

/// One panel: a quantity against Omega.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanelSpec {
    /// The quantity: an output a curve's system declares (e.g. "primary_peak"), a degree of
    /// freedom's `<node>_max` / `<node>_min`, or a node's name for its largest |displacement|.
    pub output: String,
    /// The y axis's label, short, with units.
    pub label: String,
    /// The panel's title (default: the label).
    #[serde(default)]
    pub title: String,
    /// Logarithmic y axis (default true).
    #[serde(default = "yes")]
    pub log_y: bool,
}

fn yes() -> bool {
    true
}

/// The study.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemsSpec {
    /// The study's kind, "system_responses".
    pub kind: String,
    /// Output file stem.
    pub name: String,
    /// Figure title.
    #[serde(default)]
    pub title: String,
    /// The panels, drawn in one column.
    pub panels: Vec<PanelSpec>,
    /// The responses; each takes a `system` (and may `add` a device to it).
    pub curves: Vec<FrcSpec>,
}

/// The largest value of one panel's quantity on a stable response of one curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StablePeak {
    /// The panel's quantity.
    pub output: String,
    /// Its largest value over the stable points and events (None: no stable point has it).
    pub value: Option<f64>,
    /// Where.
    pub omega: Option<f64>,
}

/// What one curve gave.
#[derive(Debug, Clone, Serialize)]
pub struct CurveSummary {
    /// The curve's label.
    pub label: String,
    /// Undamped natural frequencies of the system linearised about rest (an inerter counted
    /// with its inertance there), ascending.
    pub natural_frequencies: Option<Vec<f64>>,
    /// Per panel, the stable peak.
    pub stable_peaks: Vec<StablePeak>,
    /// The response's branches and events.
    pub response: crate::response::Summary,
}

/// A point's value of a panel quantity: a named value, or a node's largest |displacement|.
pub fn value(resp: &FrequencyResponse, p: &ResponsePoint, key: &str) -> Option<f64> {
    if let Some(i) = resp.outputs.iter().position(|o| o == key) {
        return p.outputs.get(i).copied();
    }
    if let Some(i) = resp.dofs.iter().position(|d| d == key) {
        return Some(p.q_max[i].abs().max(p.q_min[i].abs()));
    }
    resp.named_values(p).get(key).copied()
}

/// The names a curve's system offers to panels, before any work.
fn offered(curve: &FrcSpec) -> Result<Vec<String>, StudyError> {
    let net = curve.network()?.ok_or_else(|| {
        StudyError::invalid(
            "system",
            "(missing)",
            "a system file or table in every curve of a system_responses study",
        )
    })?;
    let mut names: Vec<String> = net.outputs().into_iter().map(|o| o.name).collect();
    for d in net.dof_names() {
        names.push(format!("{d}_max"));
        names.push(format!("{d}_min"));
        names.push(d);
    }
    Ok(names)
}

impl SystemsSpec {
    /// Checks every key before any work: names, each curve, and that every panel's quantity is
    /// offered by at least one curve.
    pub fn validate(&self) -> Result<(), StudyError> {
        check_name("name", &self.name)?;
        if self.kind != "system_responses" {
            return Err(StudyError::invalid(
                "kind",
                format!("{:?}", self.kind),
                "\"system_responses\"",
            ));
        }
        if self.panels.is_empty() || self.panels.len() > 6 {
            return Err(StudyError::invalid(
                "panels",
                format!("{} panels", self.panels.len()),
                "1 to 6 panels",
            ));
        }
        if self.curves.is_empty() || self.curves.len() > 8 {
            return Err(StudyError::invalid(
                "curves",
                format!("{} curves", self.curves.len()),
                "1 to 8 curves (one colour each)",
            ));
        }
        let mut offers = Vec::new();
        let mut stems = std::collections::BTreeSet::new();
        for (i, c) in self.curves.iter().enumerate() {
            let at = |e: StudyError| e.at(&format!("curves[{i}]"));
            c.validate().map_err(at)?;
            offers.push(offered(c).map_err(at)?);
            if !stems.insert(slug(&c.label)) {
                return Err(StudyError::invalid(
                    format!("curves[{i}].label"),
                    format!("{:?}", c.label),
                    "a label whose file name differs from the other curves'",
                ));
            }
        }
        for (i, p) in self.panels.iter().enumerate() {
            if !offers.iter().any(|o| o.contains(&p.output)) {
                let mut all: Vec<&String> = offers.iter().flatten().collect();
                all.sort();
                all.dedup();
                return Err(StudyError::invalid(
                    format!("panels[{i}].output"),
                    format!("{:?}", p.output),
                    format!("a quantity one of the curves offers: {all:?}"),
                ));
            }
        }
        Ok(())
    }
}

/// The stable peak of one quantity on one response (stable points and the events with a
/// stable side).
fn stable_peak(resp: &FrequencyResponse, key: &str) -> StablePeak {
    let mut best: Option<(f64, f64)> = None;
    let stable_events = resp
        .branches
        .iter()
        .flat_map(|b| b.events.iter().map(|e| &e.point));
    let points = resp.branches.iter().flat_map(|b| &b.points);
    for p in points.filter(|p| p.stable).chain(stable_events) {
        if let Some(v) = value(resp, p, key).filter(|v| v.is_finite()) {
            if best.is_none_or(|(b, _)| v > b) {
                best = Some((v, p.omega));
            }
        }
    }
    StablePeak {
        output: key.to_owned(),
        value: best.map(|b| b.0),
        omega: best.map(|b| b.1),
    }
}

/// Runs the study into `out`.
pub fn run(spec: &SystemsSpec, out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    spec.validate()?;
    let responses: Vec<FrequencyResponse> = spec
        .curves
        .par_iter()
        .enumerate()
        .map(|(i, c)| c.run().map_err(|e| e.at(&format!("curves[{i}]"))))
        .collect::<Result<_, _>>()?;
    let mut summaries = Vec::new();
    let mut set = OutputSet::new(out);
    for (c, r) in spec.curves.iter().zip(&responses) {
        let stem = format!("{}_{}", spec.name, slug(&c.label));
        add_response(&mut set, "data", &stem, r)?;
        let net = c.network()?;
        summaries.push(CurveSummary {
            label: c.label.clone(),
            natural_frequencies: net.as_ref().and_then(natural_frequencies),
            stable_peaks: spec
                .panels
                .iter()
                .map(|p| stable_peak(r, &p.output))
                .collect(),
            response: r.summary(),
        });
    }
    let summary: BTreeMap<&str, &[CurveSummary]> = [("curves", summaries.as_slice())].into();
    set.json(format!("data/{}_summary.json", spec.name), &summary)?;
    set.figure(&spec.name, &figure(spec, &responses))?;
    set.commit()
}

/// One column of panels, every curve in its own colour on each (solid stable, dashed unstable,
/// markers at events).
fn figure(spec: &SystemsSpec, responses: &[FrequencyResponse]) -> Figure {
    let lo = spec
        .curves
        .iter()
        .map(|c| c.omega_min)
        .fold(f64::INFINITY, f64::min);
    let hi = spec.curves.iter().map(|c| c.omega_max).fold(0.0, f64::max);
    let letters = "abcdef".chars();
    let panels = spec
        .panels
        .iter()
        .zip(letters)
        .map(|(ps, letter)| {
            let values = responses.iter().flat_map(|r| {
                r.branches
                    .iter()
                    .flat_map(|b| b.points.iter().filter_map(|p| value(r, p, &ps.output)))
            });
            let y = y_axis(ps, values);
            let title = if ps.title.is_empty() {
                &ps.label
            } else {
                &ps.title
            };
            let mut panel = Panel::new(
                format!("({letter}) {title}"),
                Axis::linear("frequency ratio Omega", lo, hi),
                y,
            );
            panel.legend = LegendPosition::UpperRight;
            for (ci, (c, r)) in spec.curves.iter().zip(responses).enumerate() {
                super::draw::branches(&mut panel, r, ci, &c.label, &|p| value(r, p, &ps.output));
            }
            panel
        })
        .collect::<Vec<_>>();
    let rows = panels.len();
    Figure {
        title: spec.title.clone(),
        panels,
        grid: (rows, 1),
        size: (1100, 80 + 420 * rows as u32),
    }
}

/// A y axis that fits the values (log: from a decade below the smallest positive one).
fn y_axis(ps: &PanelSpec, values: impl Iterator<Item = f64>) -> Axis {
    let vals: Vec<f64> = values.filter(|v| v.is_finite()).collect();
    if !ps.log_y {
        return Axis::fit(ps.label.clone(), vals.into_iter().chain([0.0]));
    }
    let pos = vals.iter().copied().filter(|v| *v > 0.0);
    let (mn, mx) = pos.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    if !mn.is_finite() {
        return Axis::log(ps.label.clone(), 1e-3, 1.0);
    }
    let lo = 10f64.powf((mn.log10() - 0.05).floor());
    Axis::log(ps.label.clone(), lo, (1.3 * mx).max(lo * 10.0))
}
