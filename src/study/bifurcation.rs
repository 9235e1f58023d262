//! The bifurcation map (`studies/bifurcation_map.toml`): the fold curve of the crank isolator in
//! (Omega, F_e) by two-parameter continuation, its cusp (where the jump begins), and the regions
//! of one stable response, coexisting stable responses, and no stable periodic response short
//! of the stroke limit, counted from one-parameter responses on a grid of F_e.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::frc::check_omega_range;
use super::output::{check_name, OutputSet};
use super::StudyError;
use crate::continuation::{ContinuationOptions, EndReason, EventKind as CEvent};
use crate::hb::augmented::{condition_curve, Condition, CurvePoint};
use crate::hb::fold::{fold_curve, FoldPoint};
use crate::hb::{FrcRequest, Harmonics, HbError, HbOptions};
use crate::model::NondimIsolator;
use crate::numeric::Num;
use crate::periodic::harmonic_balance as frequency_response;
use crate::plot::{Axis, Figure, HeatMap, LegendPosition, LineStyle, Marker, MarkerKind, Panel};
use crate::response::EventKind;

/// The second parameter of a map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Parameter {
    /// The forcing F_e = f_e / (k r).
    #[serde(rename = "f_e")]
    Fe,
    /// The inertance ratio mu_in.
    #[serde(rename = "mu_in")]
    MuIn,
}

impl Parameter {
    fn label(self) -> &'static str {
        match self {
            Parameter::Fe => "forcing F_e = f_e / (k r)",
            Parameter::MuIn => "inertance ratio mu_in = I_m / (m r^2)",
        }
    }
}

/// A bifurcation-map study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BifurcationSpec {
    /// Must be "bifurcation_map".
    pub kind: String,
    /// Stem of the output files.
    pub name: String,
    /// The second parameter, "f_e" or "mu_in" (the other one is fixed below).
    pub parameter: Parameter,
    /// mu_in (fixed unless it is the parameter).
    pub mu_in: f64,
    /// F_e (fixed unless it is the parameter).
    pub f_e: f64,
    /// xi.
    pub xi: f64,
    /// L = l / r.
    pub l_ratio: f64,
    /// X_B0 = x_B0 / r.
    pub xb0_ratio: f64,
    /// The curves start from the response at this value of the parameter.
    pub start: f64,
    /// Range of the parameter [lo, hi].
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub range: [f64; 2],
    /// Rows of the region map.
    pub cells: usize,
    /// The stroke level |Y| whose curve is traced (the response "at the stroke limit").
    pub stroke_level: f64,
    /// Omega range of the map [lo, hi].
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub omega_range: [f64; 2],
    /// Columns of the region map.
    pub omega_cells: usize,
    /// Dead-point margin (fraction of r), as in the frequency responses.
    pub dead_point_margin: f64,
    /// Harmonics (fixed).
    pub harmonics: usize,
}

/// Where the largest |Y| over the stable responses first reaches a level as the parameter
/// grows: the minimum of the parameter along the level curve restricted to stable responses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    /// The parameter's value.
    pub q: f64,
    /// The frequency there.
    pub omega: f64,
    /// Which side reaches the level: "upper" (y_max = level) or "lower" (y_min = -level).
    pub side: String,
    /// What the point is.
    pub case: ThresholdCase,
    /// True if it was located to the continuation's event tolerance.
    pub located: bool,
}

/// What kind of point a threshold is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThresholdCase {
    /// A turning point of the level curve in the parameter on its stable part: there the
    /// largest |Y| is an interior maximum along the response.
    InteriorTurningPoint,
    /// The stable part of the level curve ends at a fold of the response.
    Fold,
    /// The stable part ends at a period doubling of the response.
    PeriodDoubling,
    /// The level curve's stable part reaches the end of the parameter range.
    RangeEnd,
}

/// The threshold on one traced level curve: the lowest parameter among its located turning
/// points on stable responses, the located ends of its stable parts, and its stable ends.
pub fn level_threshold<E: std::error::Error>(
    curve: &crate::continuation::Branch<CurvePoint, E>,
    side: &str,
) -> Option<Threshold> {
    use crate::hb::augmented::{FOLD, PERIOD_DOUBLING};
    let mut candidates: Vec<Threshold> = Vec::new();
    let at = |p: &crate::continuation::Point<CurvePoint>, case, located| Threshold {
        q: p.p,
        omega: p.info.omega,
        side: side.to_owned(),
        case,
        located,
    };
    // A stability boundary counts where a stable part of the curve ends (one side stable).
    let bounds_stable = |after: usize| {
        let side = |i: usize| curve.points.get(i).is_some_and(|p| p.info.stable);
        side(after) || side(after + 1)
    };
    for e in &curve.events {
        let case = match e.kind {
            CEvent::Fold if e.point.info.stable => ThresholdCase::InteriorTurningPoint,
            CEvent::Monitor(FOLD) if bounds_stable(e.after) => ThresholdCase::Fold,
            CEvent::Monitor(PERIOD_DOUBLING) if bounds_stable(e.after) => {
                ThresholdCase::PeriodDoubling
            }
            _ => continue,
        };
        candidates.push(at(&e.point, case, e.converged));
    }
    for p in [curve.points.first(), curve.points.last()]
        .into_iter()
        .flatten()
    {
        if p.info.stable && matches!(curve.end, EndReason::ParameterBound) {
            candidates.push(at(p, ThresholdCase::RangeEnd, true));
        }
    }
    candidates.into_iter().min_by(|a, b| a.q.total_cmp(&b.q))
}

/// The map's data.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BifurcationMap {
    /// The fold curve (parameter, Omega, y range).
    pub fold_curve: Vec<FoldPoint>,
    /// The cusp (parameter, Omega): the smallest parameter with a jump.
    pub cusp: Option<(f64, f64)>,
    /// Other turning points of the fold curve in the parameter (value, Omega).
    pub turning_points: Vec<(f64, f64)>,
    /// Why the fold curve ended.
    pub end: String,
    /// The period-doubling curve.
    pub period_doubling_curve: Vec<CurvePoint>,
    /// The curve on which the response reaches the stroke level on the upper side (y_max).
    pub stroke_curve: Vec<CurvePoint>,
    /// The same on the lower side (y_min = -level).
    pub stroke_curve_lower: Vec<CurvePoint>,
    /// The smallest parameter at which a stable response reaches the stroke level, located
    /// on the level curves (|Y| = level on either side).
    pub stroke_reached: Option<Threshold>,
    /// Rows of the parameter (cell centres).
    pub fe: Vec<f64>,
    /// Columns of Omega (cell centres).
    pub omega: Vec<f64>,
    /// Number of stable periodic responses, counts[row][column]; null in a row whose
    /// frequency response could not be computed (see `failed_rows`).
    pub counts: Vec<Vec<Option<u32>>>,
    /// The rows whose frequency response could not be computed, and why.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failed_rows: Vec<FailedRow>,
}

/// A row of the count grid without counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailedRow {
    /// The parameter's value (the row's centre).
    pub parameter: f64,
    /// Why its frequency response could not be computed.
    pub reason: String,
}

fn model(s: &BifurcationSpec, q: f64) -> Result<NondimIsolator, HbError> {
    let (mu, fe) = match s.parameter {
        Parameter::Fe => (s.mu_in, q),
        Parameter::MuIn => (q, s.f_e),
    };
    Ok(NondimIsolator::crank(mu, s.xi, s.l_ratio, s.xb0_ratio, fe)?)
}

impl BifurcationSpec {
    /// Checks the spec (each key with its allowed range) before any work.
    pub fn validate(&self) -> Result<(), StudyError> {
        if self.kind != "bifurcation_map" {
            return Err(StudyError::invalid(
                "kind",
                format!("{:?}", self.kind),
                "\"bifurcation_map\"",
            ));
        }
        check_name("name", &self.name)?;
        let pair = |a: [f64; 2]| format!("[{}, {}]", Num(a[0]), Num(a[1]));
        let [a, b] = self.range;
        if !(a > 0.0 && b > a && b.is_finite()) {
            return Err(StudyError::invalid(
                "range",
                pair(self.range),
                "[lo, hi] with 0 < lo < hi",
            ));
        }
        let (top, why) = match self.parameter {
            Parameter::Fe => (
                1.0,
                "F_e < 1 (at 1 the static deflection reaches the crank radius)",
            ),
            Parameter::MuIn => (
                100.0,
                "mu_in <= 100 (beyond, the flywheel's inertia alone acts)",
            ),
        };
        if !(b < top || (self.parameter == Parameter::MuIn && b <= top)) {
            return Err(StudyError::invalid(
                "range",
                pair(self.range),
                format!("[lo, hi] with 0 < lo < hi and {why}"),
            ));
        }
        // The fixed values too, whichever is the parameter; `f_e` under this file's key (the
        // model names its own field `fe`).
        if !(self.f_e > 0.0 && self.f_e.is_finite()) {
            return Err(StudyError::invalid(
                "f_e",
                Num(self.f_e),
                "a finite F_e > 0",
            ));
        }
        NondimIsolator::crank(self.mu_in, self.xi, self.l_ratio, self.xb0_ratio, self.f_e)
            .map_err(|e| StudyError::model("the isolator's fixed values", e))?;
        if !(self.start >= a && self.start <= b) {
            return Err(StudyError::invalid(
                "start",
                Num(self.start),
                format!("inside `range` = {}", pair(self.range)),
            ));
        }
        let [wa, wb] = self.omega_range;
        check_omega_range("omega_range[0]", wa, "omega_range[1]", wb)?;
        if !(2..=400).contains(&self.cells) {
            return Err(StudyError::invalid("cells", self.cells, "[2, 400]"));
        }
        if !(2..=2000).contains(&self.omega_cells) {
            return Err(StudyError::invalid(
                "omega_cells",
                self.omega_cells,
                "[2, 2000]",
            ));
        }
        if !(1..=256).contains(&self.harmonics) {
            return Err(StudyError::invalid("harmonics", self.harmonics, "[1, 256]"));
        }
        if !(self.dead_point_margin >= 0.0 && self.dead_point_margin < 0.5) {
            return Err(StudyError::invalid(
                "dead_point_margin",
                Num(self.dead_point_margin),
                "[0, 0.5) (a fraction of the crank radius)",
            ));
        }
        let usable = 1.0 - self.dead_point_margin;
        if !(self.stroke_level > 0.0 && self.stroke_level < usable) {
            return Err(StudyError::invalid(
                "stroke_level",
                Num(self.stroke_level),
                format!(
                    "(0, {}): |Y| inside the usable stroke 1 - dead_point_margin",
                    Num(usable)
                ),
            ));
        }
        // The model at both ends of the range and at the start.
        for (key, q) in [("range[0]", a), ("range[1]", b), ("start", self.start)] {
            model(self, q)
                .map_err(|e| StudyError::solver(format!("the isolator at `{key}`"), e))?;
        }
        Ok(())
    }
}

/// The fixed-H options and the request every response of a map uses.
fn setup(s: &BifurcationSpec) -> (HbOptions, FrcRequest, ContinuationOptions) {
    let opts = HbOptions {
        harmonics: Harmonics::Fixed(s.harmonics),
        ..HbOptions::default()
    };
    let req = FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        limit_margin: s.dead_point_margin,
        starts: Vec::new(),
    };
    let copts = ContinuationOptions {
        max_step: 0.05,
        ..ContinuationOptions::default()
    };
    (opts, req, copts)
}

/// The one-parameter response at `start`, from which every curve starts.
fn start_response(
    s: &BifurcationSpec,
) -> Result<(NondimIsolator, crate::response::FrequencyResponse), StudyError> {
    let (opts, req, _) = setup(s);
    let m0 = model(s, s.start).map_err(|e| StudyError::solver("the isolator at `start`", e))?;
    let r0 = frequency_response(&m0, &req, &opts)
        .map_err(|e| StudyError::solver("the frequency response at `start`", e))?;
    Ok((m0, r0))
}

/// A fold curve's points, its turning points in the parameter (value, Omega) and how its two
/// halves ended.
type FoldCurve = (Vec<FoldPoint>, Vec<(f64, f64)>, String);

/// The fold curve through the start response's fold, both ways.
fn fold_curve_both_ways(
    s: &BifurcationSpec,
    r0: &crate::response::FrequencyResponse,
    limits: Option<(f64, f64)>,
) -> Result<FoldCurve, StudyError> {
    let (.., copts) = setup(s);
    let fold = r0
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == EventKind::Fold && !e.point.state.is_empty())
        .ok_or_else(|| {
            StudyError::invalid(
                "start",
                Num(s.start),
                "a value at which the frequency response has a fold to start the fold curve from",
            )
        })?;
    let trace = |dir: f64| {
        fold_curve(
            |q| model(s, q),
            s.harmonics,
            &fold.point.state,
            fold.omega,
            s.start,
            dir,
            (s.range[0], s.range[1]),
            limits,
            &copts,
        )
        .map_err(|e| StudyError::solver("the fold curve", e))
    };
    // A closed fold curve is whole after one half.
    let up = trace(1.0)?;
    let down = match up.end {
        EndReason::Closed => None,
        _ => Some(trace(-1.0)?),
    };
    let mut curve: Vec<FoldPoint> = up.points.iter().rev().map(|p| p.info.clone()).collect();
    if let Some(down) = &down {
        curve.extend(down.points.iter().skip(1).map(|p| p.info.clone()));
    }
    let down_events = down.iter().flat_map(|d| &d.events);
    let turns: Vec<(f64, f64)> = down_events
        .chain(&up.events)
        .filter(|e| e.kind == CEvent::Fold)
        .map(|e| (e.point.p, e.point.info.omega))
        .collect();
    let describe = |e: &EndReason<HbError>| match e {
        EndReason::ParameterBound => "parameter bound".to_owned(),
        EndReason::Terminal { .. } => "dead-point margin".to_owned(),
        EndReason::MaxPoints => "point limit".to_owned(),
        EndReason::BranchPoint => "branch point".to_owned(),
        EndReason::Closed => "closed curve".to_owned(),
        EndReason::Failure { p, cause, .. } => format!("failed at {p}: {cause}"),
    };
    let end = match &down {
        Some(down) => format!("down: {}; up: {}", describe(&down.end), describe(&up.end)),
        None => format!("up: {}", describe(&up.end)),
    };
    Ok((curve, turns, end))
}

/// A condition curve traced both ways from (x, Omega) at `start`: every point in order, and
/// each half as traced.
fn condition_both_ways(
    s: &BifurcationSpec,
    condition: Condition,
    x: &[f64],
    omega: f64,
    limits: Option<(f64, f64)>,
) -> (
    Vec<CurvePoint>,
    Vec<crate::continuation::Branch<CurvePoint, HbError>>,
) {
    let (.., copts) = setup(s);
    let mut halves = Vec::new();
    for dir in [1.0, -1.0] {
        let half = condition_curve(
            |q| model(s, q),
            s.harmonics,
            condition,
            x,
            omega,
            s.start,
            dir,
            (s.range[0], s.range[1]),
            limits,
            &copts,
        );
        let Ok(b) = half else { continue };
        // A closed curve is whole after the first half.
        let closed = matches!(b.end, EndReason::Closed);
        halves.push((dir, b));
        if closed {
            break;
        }
    }
    let mut points: Vec<CurvePoint> = Vec::new();
    for (dir, b) in &halves {
        let pts = b.points.iter().map(|p| p.info.clone());
        if *dir > 0.0 {
            points = pts.rev().collect();
        } else {
            points.extend(pts.skip(1));
        }
    }
    (points, halves.into_iter().map(|(_, b)| b).collect())
}

/// The level curves |Y| = level on either side (y_max = level, y_min = -level), each from the
/// first stable point of the start response where it crosses the level, and the threshold:
/// the lower of the two sides' [`level_threshold`]s.
fn level_curves(
    s: &BifurcationSpec,
    r0: &crate::response::FrequencyResponse,
    limits: Option<(f64, f64)>,
) -> ([Vec<CurvePoint>; 2], Option<Threshold>) {
    let level = s.stroke_level;
    let mut curves: [Vec<CurvePoint>; 2] = [Vec::new(), Vec::new()];
    let mut reached: Option<Threshold> = None;
    for (k, upper) in [true, false].into_iter().enumerate() {
        let reach = |p: &crate::response::ResponsePoint| if upper { p.y_max() } else { -p.y_min() };
        let crossing = r0.branches.iter().find_map(|b| {
            b.points
                .windows(2)
                .find(|w| (reach(&w[0]) - level) * (reach(&w[1]) - level) <= 0.0 && w[0].stable)
                .map(|w| (w[0].state.clone(), w[0].omega))
        });
        let Some((x, w)) = crossing else { continue };
        let (points, halves) =
            condition_both_ways(s, Condition::Stroke { level, upper }, &x, w, limits);
        curves[k] = points;
        let side = if upper { "upper" } else { "lower" };
        for t in halves.iter().filter_map(|b| level_threshold(b, side)) {
            if reached.as_ref().is_none_or(|r| t.q < r.q) {
                reached = Some(t);
            }
        }
    }
    (curves, reached)
}

/// The smallest parameter at which a stable response first reaches the study's stroke level.
pub fn stroke_threshold(s: &BifurcationSpec) -> Result<Option<Threshold>, StudyError> {
    s.validate()?;
    let (m0, r0) = start_response(s)?;
    let (_, req, _) = setup(s);
    Ok(level_curves(s, &r0, req.limits(&m0)).1)
}

/// Stable periodic responses per cell of the (Omega, parameter) grid: rows of the parameter
/// (cell centres), columns of Omega, counts (None in a row that failed), the failed rows.
struct Counts {
    fe: Vec<f64>,
    omega: Vec<f64>,
    counts: Vec<Vec<Option<u32>>>,
    failed: Vec<FailedRow>,
}

fn region_counts(s: &BifurcationSpec) -> Counts {
    let (opts, req, _) = setup(s);
    let cell = |r: [f64; 2], n: usize, i: usize| r[0] + (r[1] - r[0]) * (i as f64 + 0.5) / n as f64;
    let fe: Vec<f64> = (0..s.cells).map(|j| cell(s.range, s.cells, j)).collect();
    let omega: Vec<f64> = (0..s.omega_cells)
        .map(|i| cell(s.omega_range, s.omega_cells, i))
        .collect();
    let rows: Vec<Result<Vec<Option<u32>>, FailedRow>> = fe
        .par_iter()
        .map(|&f| {
            let failed = |reason: String| FailedRow {
                parameter: f,
                reason,
            };
            let m = model(s, f).map_err(|e| failed(e.to_string()))?;
            let r = frequency_response(&m, &req, &opts).map_err(|e| failed(e.to_string()))?;
            let ranges: Vec<(f64, f64)> =
                r.branches.iter().flat_map(|b| b.stable_ranges()).collect();
            Ok(omega
                .iter()
                .map(|w| Some(ranges.iter().filter(|(a, b)| w >= a && w <= b).count() as u32))
                .collect())
        })
        .collect();
    let mut out = Counts {
        fe,
        omega,
        counts: Vec::new(),
        failed: Vec::new(),
    };
    for row in rows {
        match row {
            Ok(c) => out.counts.push(c),
            Err(f) => {
                out.counts.push(vec![None; out.omega.len()]);
                out.failed.push(f);
            }
        }
    }
    out
}

/// Computes the map.
pub fn compute(s: &BifurcationSpec) -> Result<BifurcationMap, StudyError> {
    s.validate()?;
    let (m0, r0) = start_response(s)?;
    let (_, req, _) = setup(s);
    let limits = req.limits(&m0);
    let (curve, turns, end) = fold_curve_both_ways(s, &r0, limits)?;
    let cusp = turns.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0));
    let pd = r0
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == EventKind::PeriodDoubling && !e.point.state.is_empty());
    let period_doubling_curve = pd.map_or_else(Vec::new, |e| {
        condition_both_ways(
            s,
            Condition::PeriodDoubling,
            &e.point.state,
            e.omega,
            limits,
        )
        .0
    });
    let ([upper, lower], stroke_reached) = level_curves(s, &r0, limits);
    let Counts {
        fe,
        omega,
        counts,
        failed,
    } = region_counts(s);
    Ok(BifurcationMap {
        fold_curve: curve,
        period_doubling_curve,
        stroke_curve: upper,
        stroke_curve_lower: lower,
        stroke_reached,
        cusp,
        turning_points: turns,
        end,
        fe,
        omega,
        counts,
        failed_rows: failed,
    })
}

fn figure(s: &BifurcationSpec, m: &BifurcationMap) -> Figure {
    let mut p = Panel::new(
        "stable periodic responses per cell: 1 = one, 2 = two coexist (jumps), 0 = none short of the stroke",
        Axis::linear("frequency ratio Omega", s.omega_range[0], s.omega_range[1]),
        Axis::linear(s.parameter.label(), s.range[0], s.range[1]),
    );
    p.heat_map = Some(HeatMap {
        x_edges: crate::plot::cell_edges(&m.omega),
        y_edges: crate::plot::cell_edges(&m.fe),
        values: m
            .counts
            .iter()
            .map(|r| r.iter().map(|c| c.map_or(f64::NAN, f64::from)).collect())
            .collect(),
        label: "stable responses".into(),
    });
    p.add_line(
        Some("fold curve (two-parameter continuation)"),
        0,
        LineStyle::Solid,
        m.fold_curve.iter().map(|f| (f.omega, f.q)).collect(),
    );
    p.add_line(
        Some("period doubling"),
        1,
        LineStyle::Dashed,
        m.period_doubling_curve
            .iter()
            .map(|c| (c.omega, c.q))
            .collect(),
    );
    p.add_line(
        Some(&format!("response reaches |Y| = {}", s.stroke_level)),
        2,
        LineStyle::Dotted,
        m.stroke_curve.iter().map(|c| (c.omega, c.q)).collect(),
    );
    p.add_line(
        None,
        2,
        LineStyle::Dotted,
        m.stroke_curve_lower
            .iter()
            .map(|c| (c.omega, c.q))
            .collect(),
    );
    if let Some(t) = &m.stroke_reached {
        p.markers.push(Marker {
            at: (t.omega, t.q),
            kind: MarkerKind::DeadPoint,
            colour: 2,
        });
    }
    if let Some((fe, w)) = m.cusp {
        p.markers.push(Marker {
            at: (w, fe),
            kind: MarkerKind::Fold,
            colour: 0,
        });
    }
    for &(fe, w) in m.turning_points.iter().filter(|t| Some(**t) != m.cusp) {
        p.markers.push(Marker {
            at: (w, fe),
            kind: MarkerKind::BranchPoint,
            colour: 0,
        });
    }
    p.legend = LegendPosition::UpperLeft;
    Figure {
        title: format!(
            "Folds in (Omega, {}){}",
            match s.parameter {
                Parameter::Fe => "F_e",
                Parameter::MuIn => "mu_in",
            },
            m.cusp
                .map_or("; no cusp in the range".to_owned(), |(q, w)| format!(
                    "; ● cusp at {q:.6}, Omega = {w:.6}"
                ))
        ),
        panels: vec![p],
        grid: (1, 1),
        size: (1200, 850),
    }
}

/// Runs the study: `<out>/<name>.png|svg`, `<out>/data/<name>.json` and the count grid as
/// `.npy` files (`data/<name>_counts.npy`, f64, NaN in a failed row; rows of the parameter by
/// columns of Omega, with the
/// cell centres in `data/<name>_omega.npy` and `data/<name>_parameter.npy`).
pub fn run(s: &BifurcationSpec, out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    let map = compute(s)?;
    let mut set = OutputSet::new(out);
    set.json(format!("data/{}.json", s.name), &map)?;
    let (rows, cols) = (map.fe.len(), map.omega.len());
    // Counts as f64 so that a failed row reads NaN, not 0 stable responses.
    let counts = ndarray::Array2::from_shape_fn((rows, cols), |(j, i)| {
        map.counts
            .get(j)
            .and_then(|r| r.get(i))
            .copied()
            .flatten()
            .map_or(f64::NAN, f64::from)
    });
    set.npy(format!("data/{}_counts.npy", s.name), &counts)?;
    let omega = ndarray::Array1::from(map.omega.clone());
    set.npy(format!("data/{}_omega.npy", s.name), &omega)?;
    let parameter = ndarray::Array1::from(map.fe.clone());
    set.npy(format!("data/{}_parameter.npy", s.name), &parameter)?;
    set.figure(&s.name, &figure(s, &map))?;
    set.commit()
}
