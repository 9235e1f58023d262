//! The bifurcation map (`studies/bifurcation_map.toml`): the fold curve of the crank isolator in
//! (Omega, F_e) by two-parameter continuation, its cusp (where the jump begins), and the regions
//! of one stable response, coexisting stable responses, and no stable periodic response short
//! of the stroke limit, counted from one-parameter responses on a grid of F_e.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::output::write_json;
use super::StudyError;
use crate::continuation::{ContinuationOptions, EndReason, EventKind as CEvent};
use crate::hb::augmented::{condition_curve, Condition, CurvePoint};
use crate::hb::fold::{fold_curve, FoldPoint};
use crate::hb::{frequency_response, FrcRequest, Harmonics, HbError, HbOptions};
use crate::model::NondimIsolator;
use crate::plot::{
    render, Axis, Figure, HeatMap, LegendPosition, LineStyle, Marker, MarkerKind, Panel,
};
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
    pub range: [f64; 2],
    /// Rows of the region map.
    pub cells: usize,
    /// The stroke level |Y| whose curve is traced (the response "at the stroke limit").
    pub stroke_level: f64,
    /// Omega range of the map [lo, hi].
    pub omega_range: [f64; 2],
    /// Columns of the region map.
    pub omega_cells: usize,
    /// Dead-point margin (fraction of r), as in the frequency responses.
    pub dead_point_margin: f64,
    /// Harmonics (fixed).
    pub harmonics: usize,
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
    /// The curve on which the response reaches the stroke level.
    pub stroke_curve: Vec<CurvePoint>,
    /// The smallest parameter at which a stable response reaches the stroke level (value,
    /// Omega).
    pub stroke_reached: Option<(f64, f64)>,
    /// Rows of the parameter (cell centres).
    pub fe: Vec<f64>,
    /// Columns of Omega (cell centres).
    pub omega: Vec<f64>,
    /// Number of stable periodic responses, counts[row][column].
    pub counts: Vec<Vec<u32>>,
}

fn model(s: &BifurcationSpec, q: f64) -> Result<NondimIsolator, HbError> {
    let (mu, fe) = match s.parameter {
        Parameter::Fe => (s.mu_in, q),
        Parameter::MuIn => (q, s.f_e),
    };
    NondimIsolator::crank(mu, s.xi, s.l_ratio, s.xb0_ratio, fe).map_err(|e| {
        HbError::InvalidOption {
            field: "model",
            value: q,
            allowed: if e.to_string().contains("f_e") {
                "f_e > 0"
            } else {
                "a valid crank isolator (see the message of `crank frc` with these values)"
            },
        }
    })
}

fn solver(context: &str, e: impl std::fmt::Display) -> StudyError {
    StudyError::Solver {
        context: context.into(),
        message: e.to_string(),
    }
}

/// Checks the spec (each field with its allowed range).
fn check(s: &BifurcationSpec, path: &Path) -> Result<(), StudyError> {
    let bad = |m: String| {
        Err(StudyError::Spec {
            path: path.to_owned(),
            message: m,
        })
    };
    if s.kind != "bifurcation_map" {
        return bad(format!("`kind` = {:?} must be \"bifurcation_map\"", s.kind));
    }
    let [a, b] = s.range;
    if !(a > 0.0 && b > a && b.is_finite()) {
        return bad(format!(
            "`range` = {:?} must be [lo, hi] with 0 < lo < hi",
            s.range
        ));
    }
    if !(s.start >= a && s.start <= b) {
        return bad(format!("`start` = {} must lie in `range`", s.start));
    }
    let [a, b] = s.omega_range;
    if !(a > 0.0 && b > a && b.is_finite()) {
        return bad(format!(
            "`omega_range` = {:?} must be [lo, hi] with 0 < lo < hi",
            s.omega_range
        ));
    }
    if !(2..=400).contains(&s.cells) || !(2..=2000).contains(&s.omega_cells) {
        return bad("`cells` must be in [2, 400] and `omega_cells` in [2, 2000]".into());
    }
    if !(1..=256).contains(&s.harmonics) {
        return bad(format!("`harmonics` = {} must be in [1, 256]", s.harmonics));
    }
    model(s, s.start).map_err(|e| solver("model", e))?;
    Ok(())
}

/// Computes the map.
pub fn compute(s: &BifurcationSpec, path: &Path) -> Result<BifurcationMap, StudyError> {
    check(s, path)?;
    let opts = HbOptions {
        harmonics: Harmonics::Fixed(s.harmonics),
        ..HbOptions::default()
    };
    let req = |_: f64| FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        dead_point_margin: s.dead_point_margin,
        starts: Vec::new(),
    };
    // The fold of the response at `start`.
    let m0 = model(s, s.start).map_err(|e| solver("model", e))?;
    let r0 = frequency_response(&m0, &req(s.start), &opts)
        .map_err(|e| solver("frequency response", e))?;
    let fold = r0
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == EventKind::Fold && !e.state.is_empty())
        .ok_or_else(|| {
            solver(
                "fold curve",
                format!(
                    "the response at the start value {} has no fold to start from",
                    s.start
                ),
            )
        })?;
    let limits = req(s.start).limits(&m0);
    let copts = ContinuationOptions {
        max_step: 0.05,
        ..ContinuationOptions::default()
    };
    let trace = |dir: f64| {
        fold_curve(
            |q| model(s, q),
            s.harmonics,
            &fold.state,
            fold.omega,
            s.start,
            dir,
            (s.range[0], s.range[1]),
            limits,
            &copts,
        )
        .map_err(|e| solver("fold curve", e))
    };
    let (down, up) = (trace(-1.0)?, trace(1.0)?);
    let mut curve: Vec<FoldPoint> = up.points.iter().rev().map(|p| p.info.clone()).collect();
    curve.extend(down.points.iter().skip(1).map(|p| p.info.clone()));
    let turns: Vec<(f64, f64)> = down
        .events
        .iter()
        .chain(&up.events)
        .filter(|e| e.kind == CEvent::Fold)
        .map(|e| (e.point.p, e.point.info.omega))
        .collect();
    let cusp = turns.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0));
    let describe = |e: &EndReason<HbError>| match e {
        EndReason::ParameterBound => "parameter bound".to_owned(),
        EndReason::Terminal { .. } => "dead-point margin".to_owned(),
        EndReason::MaxPoints => "point limit".to_owned(),
        EndReason::Failure { p, cause, .. } => format!("failed at {p}: {cause}"),
    };
    // Period doubling and stroke curves, from the response at `start`, both ways.
    let both = |condition: Condition, x: &[f64], omega: f64| -> Vec<CurvePoint> {
        let run = |dir: f64| {
            condition_curve(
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
            )
            .map(|b| b.points.into_iter().map(|p| p.info).collect::<Vec<_>>())
            .unwrap_or_default()
        };
        let mut c: Vec<CurvePoint> = run(1.0).into_iter().rev().collect();
        c.extend(run(-1.0).into_iter().skip(1));
        c
    };
    let pd = r0
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == EventKind::PeriodDoubling && !e.state.is_empty());
    let period_doubling_curve = pd.map_or_else(Vec::new, |e| {
        both(Condition::PeriodDoubling, &e.state, e.omega)
    });
    // The first point of a stable part whose y_max crosses the stroke level.
    let level = s.stroke_level;
    let crossing = r0.branches.iter().find_map(|b| {
        b.points
            .windows(2)
            .find(|w| (w[0].y_max - level) * (w[1].y_max - level) <= 0.0 && w[0].stable)
            .map(|w| (w[0].state.clone(), w[0].omega))
    });
    let stroke_curve = crossing.map_or_else(Vec::new, |(x, w)| {
        both(Condition::Stroke { level, upper: true }, &x, w)
    });
    let stroke_reached = stroke_curve
        .iter()
        .filter(|p| p.stable)
        .min_by(|a, b| a.q.total_cmp(&b.q))
        .map(|p| (p.q, p.omega));
    // Region counts on the grid.
    let cell = |r: [f64; 2], n: usize, i: usize| r[0] + (r[1] - r[0]) * (i as f64 + 0.5) / n as f64;
    let fe: Vec<f64> = (0..s.cells).map(|j| cell(s.range, s.cells, j)).collect();
    let omega: Vec<f64> = (0..s.omega_cells)
        .map(|i| cell(s.omega_range, s.omega_cells, i))
        .collect();
    let counts: Vec<Vec<u32>> = fe
        .par_iter()
        .map(|&f| {
            let Ok(m) = model(s, f) else {
                return vec![0; omega.len()];
            };
            let Ok(r) = frequency_response(&m, &req(f), &opts) else {
                return vec![0; omega.len()];
            };
            let ranges: Vec<(f64, f64)> =
                r.branches.iter().flat_map(|b| b.stable_ranges()).collect();
            omega
                .iter()
                .map(|w| ranges.iter().filter(|(a, b)| w >= a && w <= b).count() as u32)
                .collect()
        })
        .collect();
    Ok(BifurcationMap {
        fold_curve: curve,
        period_doubling_curve,
        stroke_curve,
        stroke_reached,
        cusp,
        turning_points: turns,
        end: format!("down: {}; up: {}", describe(&down.end), describe(&up.end)),
        fe,
        omega,
        counts,
    })
}

fn figure(s: &BifurcationSpec, m: &BifurcationMap) -> Figure {
    let edges = |c: &[f64]| -> Vec<f64> {
        let h = 0.5 * (c[1] - c[0]);
        let mut e: Vec<f64> = c.iter().map(|v| v - h).collect();
        e.push(c[c.len() - 1] + h);
        e
    };
    let mut p = Panel::new(
        "stable periodic responses per cell: 1 = one, 2 = two coexist (jumps), 0 = none short of the stroke",
        Axis::linear("frequency ratio Omega", s.omega_range[0], s.omega_range[1]),
        Axis::linear(s.parameter.label(), s.range[0], s.range[1]),
    );
    p.heat_map = Some(HeatMap {
        x_edges: edges(&m.omega),
        y_edges: edges(&m.fe),
        values: m
            .counts
            .iter()
            .map(|r| r.iter().map(|&c| c as f64).collect())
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
    if let Some((q, w)) = m.stroke_reached {
        p.markers.push(Marker {
            at: (w, q),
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

/// Runs the study: `<out>/<name>.png|svg` and `<out>/data/<name>.json`.
pub fn run(s: &BifurcationSpec, path: &Path, out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    let map = compute(s, path)?;
    let mut written = Vec::new();
    let p = out.join("data").join(format!("{}.json", s.name));
    write_json(&p, &map)?;
    written.push(p);
    written.extend(render(&figure(s, &map), &out.join(&s.name))?);
    Ok(written)
}
