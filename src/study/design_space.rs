//! The design-space study: peak TR over a grid of two design variables (the others fixed),
//! each limit's feasibility boundary drawn on it and the optimum marked. Every cell is an
//! independent evaluation, so a grid can be split into shards (`--shard k/n`), run anywhere and
//! merged (`--merge`).

use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::design::DesignSpec;
use super::output::{check_name, OutputSet};
use super::{read_spec, StudyError};
use crate::numeric::Num;
use crate::optimise::evaluate::Motions;
use crate::optimise::{self, Design, DesignProblem, Limit};
use crate::plot::{
    cell_edges, Axis, Figure, HeatMap, LegendPosition, LineStyle, Marker, MarkerKind, Panel,
};

/// One axis of the grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridAxis {
    /// The design variable: r, l, R, m0 or x_b0.
    pub variable: String,
    /// Range of cell centres [first, last] (SI).
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub range: [f64; 2],
    /// If true, `range` is an offset from the fixed design's value (default false).
    #[serde(default)]
    pub relative: bool,
    /// Number of cells (>= 2).
    pub cells: usize,
}

/// A design-space study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSpaceSpec {
    /// Must be "design_space".
    pub kind: String,
    /// Stem of the output files.
    #[serde(default = "default_name")]
    pub name: String,
    /// The design study whose problem is mapped (path relative to this file).
    pub problem: PathBuf,
    /// The fixed values of the other variables, given outright ...
    #[serde(default)]
    pub fixed: Option<Design>,
    /// ... or read from a design study's summary.json (the optimum; relative to the working
    /// directory). The optimum is then marked on the map.
    #[serde(default)]
    pub fixed_from: Option<PathBuf>,
    /// Horizontal axis.
    pub x: GridAxis,
    /// Vertical axis.
    pub y: GridAxis,
}

fn default_name() -> String {
    "design_space".into()
}

/// One evaluated cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Row-major index j * nx + i.
    pub index: usize,
    /// Column.
    pub i: usize,
    /// Row.
    pub j: usize,
    /// x value (SI).
    pub x: f64,
    /// y value (SI).
    pub y: f64,
    /// Peak TR (none if the design could not be evaluated).
    pub peak_tr: Option<f64>,
    /// Normalised violations (<= 0 holds) of each limit, in [`LIMITS`] order (none if unknown).
    pub violations: Vec<Option<f64>>,
    /// Every limit holds.
    pub feasible: bool,
    /// Why the cell could not be evaluated.
    pub error: Option<String>,
}

/// The limits drawn, in the order of [`Cell::violations`].
pub const LIMITS: [Limit; 7] = [
    Limit::Stroke,
    Limit::DeadPoint,
    Limit::Force,
    Limit::Coverage,
    Limit::RodCrankRatio,
    Limit::XB0BelowUpperDeadPoint,
    Limit::XB0AboveLowerDeadPoint,
];

/// A shard file: the spec it belongs to and its cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    /// The spec (with the fixed design resolved), to check that shards belong together.
    pub spec: DesignSpaceSpec,
    /// The fixed design.
    pub fixed: Design,
    /// This shard's number k (1-based) ...
    pub k: usize,
    /// ... of n.
    pub n: usize,
    /// Its cells.
    pub cells: Vec<Cell>,
}

/// What a design-space map takes from a design study's summary.json: the optimum, its peak
/// TR, the motions it counted and whether it is feasible (the rest of the summary, whichever
/// version wrote it, is not read).
#[derive(Debug, Deserialize)]
struct SummaryOptimum {
    design: Design,
    peak_tr: f64,
    /// Absent in a summary written before it was recorded.
    #[serde(default)]
    motions: Option<Motions>,
    /// Absent in a summary written before it was recorded (one was written only when feasible).
    #[serde(default)]
    feasible: Option<bool>,
}

/// The optimum of a design study's summary.json (`fixed_from`), refused unless it is feasible,
/// its peak TR finite and >= 0 and its motions those the problem counts (`counted`).
fn read_fixed_from(p: &Path, counted: Motions) -> Result<SummaryOptimum, StudyError> {
    let text = std::fs::read_to_string(p).map_err(|source| {
        StudyError::invalid(
            "fixed_from",
            format!("{:?}", p.display().to_string()),
            format!(
                "a design summary.json that can be read, relative to the working folder ({source})"
            ),
        )
    })?;
    let s: SummaryOptimum = serde_json::from_str(&text)
        .map_err(|e| spec_error(p, format!("not a design summary (`fixed_from`): {e}")))?;
    if !(s.peak_tr.is_finite() && s.peak_tr >= 0.0) {
        return Err(StudyError::invalid(
            "fixed_from",
            format!(
                "{:?} (its peak_tr = {})",
                p.display().to_string(),
                Num(s.peak_tr)
            ),
            "a summary whose peak_tr is finite and >= 0",
        ));
    }
    // The optimum's peak TR is compared with the cells', so both must count the
    // same motions.
    if let Some(m) = s.motions.filter(|&m| m != counted) {
        return Err(StudyError::invalid(
                "fixed_from",
                format!(
                    "{:?} (its optimum counted `{}` motions)",
                    p.display().to_string(),
                    m.name()
                ),
                format!(
                    "a summary of the motions the problem counts, `{}` (its `optimiser.evaluation.motions`)",
                    counted.name()
                ),
            ));
    }
    if s.feasible == Some(false) {
        return Err(StudyError::invalid(
            "fixed_from",
            format!(
                "{:?} (no design met every limit: its design is the least-violating one)",
                p.display().to_string()
            ),
            "a summary of a feasible optimum",
        ));
    }
    Ok(s)
}

/// The study's summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SpaceSummary {
    /// The fixed design.
    pub fixed: Design,
    /// Cells evaluated.
    pub cells: usize,
    /// Feasible cells.
    pub feasible_cells: usize,
    /// Lowest peak TR of a feasible cell.
    pub best_feasible_tr: Option<f64>,
    /// Where (x, y).
    pub best_feasible_at: Option<(f64, f64)>,
    /// The optimum's peak TR (when read from a summary).
    pub optimum_peak_tr: Option<f64>,
    /// best_feasible_tr / optimum_peak_tr - 1 (negative: a cell beats the optimum).
    pub best_cell_vs_optimum: Option<f64>,
}

fn var_index(name: &str) -> Option<usize> {
    optimise::design::NAMES.iter().position(|n| *n == name)
}

fn spec_error(path: &Path, message: String) -> StudyError {
    StudyError::Spec {
        path: path.to_owned(),
        message,
    }
}

/// Everything a design-space map needs, resolved from its file: the design study, its
/// problem, the fixed design and the optimum's peak TR (when read from a summary).
pub struct Resolved {
    /// The design study mapped.
    pub design: DesignSpec,
    /// Its problem.
    pub problem: DesignProblem,
    /// The fixed values of the other variables.
    pub fixed: Design,
    /// The optimum's peak TR.
    pub optimum_tr: Option<f64>,
}

impl DesignSpaceSpec {
    /// Checks the keys that need no other file.
    fn check_axes(&self) -> Result<(), StudyError> {
        if self.kind != "design_space" {
            return Err(StudyError::invalid(
                "kind",
                format!("{:?}", self.kind),
                "\"design_space\"",
            ));
        }
        check_name("name", &self.name)?;
        for (axis, a) in [("x", &self.x), ("y", &self.y)] {
            if var_index(&a.variable).is_none() {
                return Err(StudyError::invalid(
                    format!("{axis}.variable"),
                    format!("{:?}", a.variable),
                    "one of r, l, R, m0, x_b0",
                ));
            }
            if !(a.range[0].is_finite() && a.range[1].is_finite() && a.range[1] > a.range[0]) {
                return Err(StudyError::invalid(
                    format!("{axis}.range"),
                    format!("[{}, {}]", Num(a.range[0]), Num(a.range[1])),
                    "[lo, hi] with lo < hi",
                ));
            }
            if !(2..=400).contains(&a.cells) {
                return Err(StudyError::invalid(
                    format!("{axis}.cells"),
                    a.cells,
                    "[2, 400]",
                ));
            }
        }
        if self.x.variable == self.y.variable {
            return Err(StudyError::invalid(
                "y.variable",
                format!("{:?}", self.y.variable),
                "a variable other than `x.variable`",
            ));
        }
        Ok(())
    }

    /// Reads the problem and the fixed design, checking every key (the fixed design must be
    /// one the model can describe), before any work.
    pub fn resolve(&self, path: &Path) -> Result<Resolved, StudyError> {
        self.check_axes()?;
        let base = path.parent().unwrap_or(Path::new("."));
        let design_path = base.join(&self.problem);
        let design: DesignSpec = read_spec(&design_path)?;
        design.validate().map_err(|e| e.in_file(&design_path))?;
        let problem = design.problem()?;
        let (fixed, optimum_tr) = match (&self.fixed, &self.fixed_from) {
            (Some(d), None) => (*d, None),
            (None, Some(p)) => {
                let s = read_fixed_from(p, design.optimiser.evaluation.motions)?;
                (s.design, Some(s.peak_tr))
            }
            _ => {
                return Err(StudyError::invalid(
                    "fixed",
                    "both or neither of `fixed` and `fixed_from`",
                    "exactly one of `fixed` (a design) and `fixed_from` (a summary.json)",
                ))
            }
        };
        let which = match self.fixed {
            Some(_) => "the fixed design (`fixed`)",
            None => "the fixed design (`fixed_from`'s optimum)",
        };
        problem
            .check_design(&fixed)
            .map_err(|source| StudyError::model(which, source))?;
        self.check_span(&design, &fixed)?;
        Ok(Resolved {
            design,
            problem,
            fixed,
            optimum_tr,
        })
    }
}

impl DesignSpaceSpec {
    /// Every cell's value is a physical size: positive, and at most ten times the design
    /// study's upper bound of that variable (a map may look past the bounds, not past reason).
    fn check_span(&self, design: &DesignSpec, fixed: &Design) -> Result<(), StudyError> {
        for (axis, a) in [("x", &self.x), ("y", &self.y)] {
            let k = var_index(&a.variable).unwrap_or(0);
            let upper = design.bounds.to_array()[k][1];
            let (lo, hi) = (centre(a, 0, fixed), centre(a, a.cells - 1, fixed));
            if !(lo > 0.0 && hi <= 10.0 * upper) {
                return Err(StudyError::invalid(
                    format!("{axis}.range"),
                    format!("cells from {} to {}", Num(lo), Num(hi)),
                    format!(
                        "cells in (0, {}], above zero and at most ten times the upper bound of `{}` in the design study",
                        Num(10.0 * upper),
                        a.variable
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The centre of cell i along an axis (SI), for the fixed design `fixed`.
fn centre(a: &GridAxis, i: usize, fixed: &Design) -> f64 {
    let base = if a.relative {
        fixed.to_array()[var_index(&a.variable).unwrap_or(0)]
    } else {
        0.0
    };
    base + a.range[0] + (a.range[1] - a.range[0]) * i as f64 / (a.cells - 1) as f64
}

/// Evaluates one cell.
/// The shard of a SLURM job array task (`--shard auto`): k = SLURM_ARRAY_TASK_ID -
/// SLURM_ARRAY_TASK_MIN + 1 (minimum 0 if unset), n = SLURM_ARRAY_TASK_COUNT; the array must be
/// contiguous (`--array=1-8`, not `--array=1,5`). `var` reads a variable (the environment, or a
/// test's table).
pub fn shard_from_env(var: impl Fn(&str) -> Option<String>) -> Result<(usize, usize), StudyError> {
    let read = |name: &str| -> Result<usize, StudyError> {
        let v = var(name).ok_or_else(|| {
            StudyError::invalid(
                name,
                "(not set)",
                "a whole number: `--shard auto` is for a SLURM job array task",
            )
        })?;
        v.trim()
            .parse()
            .map_err(|_| StudyError::invalid(name, format!("{v:?}"), "a whole number"))
    };
    let (id, count) = (
        read("SLURM_ARRAY_TASK_ID")?,
        read("SLURM_ARRAY_TASK_COUNT")?,
    );
    let min = match var("SLURM_ARRAY_TASK_MIN") {
        Some(_) => read("SLURM_ARRAY_TASK_MIN")?,
        None => 0,
    };
    let k = id
        .checked_sub(min)
        .map(|d| d + 1)
        .filter(|k| *k >= 1 && *k <= count)
        .ok_or_else(|| {
            StudyError::invalid(
                "SLURM_ARRAY_TASK_ID",
                id,
                format!(
                    "one of the {count} tasks from SLURM_ARRAY_TASK_MIN = {min} on (the array must be contiguous)"
                ),
            )
        })?;
    Ok((k, count))
}

/// Cell `index` (row-major, x fastest) of a resolved map: the design there, evaluated. Cells are
/// independent, so a distributed engine may compute them anywhere and give them to
/// [`map_cells`].
pub fn evaluate_cell(spec: &DesignSpaceSpec, resolved: &Resolved, index: usize) -> Cell {
    cell(
        spec,
        &resolved.design,
        &resolved.problem,
        &resolved.fixed,
        index,
    )
}

/// Writes the map (CSV, summary, figure) into `out` from every cell, computed anywhere.
pub fn map_cells(
    spec: &DesignSpaceSpec,
    resolved: &Resolved,
    cells: Vec<Cell>,
    out: &Path,
) -> Result<Vec<PathBuf>, StudyError> {
    check_cells(spec, &resolved.fixed, &cells)?;
    let mut cells = cells;
    cells.sort_by_key(|c| c.index);
    finish(spec, &resolved.fixed, resolved.optimum_tr, cells, out)
}

/// Every cell of the map exactly once, each where its index says (column, row and the
/// variables' values): cells from shards or another engine are checked before they are drawn.
fn check_cells(spec: &DesignSpaceSpec, fixed: &Design, cells: &[Cell]) -> Result<(), StudyError> {
    let (nx, total) = (spec.x.cells, spec.x.cells * spec.y.cells);
    let mut seen = vec![false; total];
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-300);
    for c in cells {
        let wrong = |what: &str| {
            StudyError::invalid(
                format!("cells[index = {}].{what}", c.index),
                match what {
                    "i" => c.i.to_string(),
                    "j" => c.j.to_string(),
                    "x" => Num(c.x).to_string(),
                    _ => Num(c.y).to_string(),
                },
                "the value of the map's grid at that index (the cell belongs to another map)",
            )
        };
        match seen.get_mut(c.index) {
            Some(s) if !*s => *s = true,
            _ => {
                return Err(StudyError::invalid(
                    "cells",
                    format!("cell {}", c.index),
                    format!("each of the {total} cells once"),
                ))
            }
        }
        let (i, j) = (c.index % nx, c.index / nx);
        if c.i != i {
            return Err(wrong("i"));
        }
        if c.j != j {
            return Err(wrong("j"));
        }
        if !close(c.x, centre(&spec.x, i, fixed)) {
            return Err(wrong("x"));
        }
        if !close(c.y, centre(&spec.y, j, fixed)) {
            return Err(wrong("y"));
        }
        let bad_number = |v: &Option<f64>| v.is_some_and(|v| !v.is_finite());
        if c.peak_tr.is_some_and(|t| !(t.is_finite() && t >= 0.0))
            || c.violations.len() != LIMITS.len()
            || c.violations.iter().any(bad_number)
        {
            return Err(StudyError::invalid(
                format!("cells[index = {}]", c.index),
                "its peak_tr or violations",
                "a finite peak TR >= 0 and one finite violation (or none) per limit",
            ));
        }
    }
    let missing: Vec<usize> = (0..total).filter(|&k| !seen[k]).collect();
    if !missing.is_empty() {
        let shown: Vec<usize> = missing.iter().copied().take(20).collect();
        return Err(StudyError::invalid(
            "cells",
            format!("{} cells, missing indices {shown:?}", cells.len()),
            format!("each of the {total} cells once"),
        ));
    }
    Ok(())
}

fn cell(
    spec: &DesignSpaceSpec,
    design: &DesignSpec,
    problem: &DesignProblem,
    fixed: &Design,
    index: usize,
) -> Cell {
    let nx = spec.x.cells;
    let (i, j) = (index % nx, index / nx);
    let (x, y) = (centre(&spec.x, i, fixed), centre(&spec.y, j, fixed));
    let mut p = fixed.to_array();
    p[var_index(&spec.x.variable).unwrap_or(0)] = x;
    p[var_index(&spec.y.variable).unwrap_or(1)] = y;
    let d = Design::from_array(p);
    let z = problem.scaled(&d);
    let finite = |v: f64| v.is_finite().then_some(v);
    let lin: Vec<Option<f64>> = problem
        .scaled_linear_constraints()
        .into_iter()
        .filter(|c| LIMITS.contains(&c.2))
        .map(|(a, b, _)| finite((0..5).map(|k| a[k] * z[k]).sum::<f64>() - b))
        .collect();
    let blank = |error: String| Cell {
        index,
        i,
        j,
        x,
        y,
        peak_tr: None,
        violations: [vec![None; 4], lin.clone()].concat(),
        feasible: false,
        error: Some(error),
    };
    match optimise::evaluate(problem, &z, &design.optimiser.evaluation) {
        Ok(e) => {
            let (lo, hi) = problem.isolator.band_omega();
            let coverage = e
                .coverage
                .iter()
                .map(|g| g.value)
                .fold(f64::NEG_INFINITY, f64::max)
                / (hi - lo);
            let mut v = vec![
                finite(e.stroke.violation),
                finite(e.dead_point.violation),
                finite(e.force.violation),
                Some(if coverage.is_finite() { coverage } else { -1.0 }),
            ];
            v.extend(lin.iter().copied());
            let tol = design.optimiser.sqp.feasibility_tolerance;
            let holds = v.iter().all(|v| v.is_some_and(|v| v <= tol));
            Cell {
                index,
                i,
                j,
                x,
                y,
                peak_tr: finite(e.peak_tr),
                feasible: holds && problem.linear_violation(&z).0 <= tol,
                violations: v,
                error: None,
            }
        }
        Err(e) => blank(crate::study::error_chain(&e)),
    }
}

/// Parses `--shard`: "k/n" (whole numbers, 1 <= k <= n) or "auto" (a SLURM job array task).
/// Whether n fits the study (at most one shard per cell) is checked when it runs.
pub fn parse_shard(s: &str) -> Result<(usize, usize), StudyError> {
    if s.trim() == "auto" {
        return shard_from_env(|k| std::env::var(k).ok());
    }
    let bad = || {
        StudyError::invalid(
            "--shard",
            format!("{s:?}"),
            "k/n with whole numbers 1 <= k <= n (e.g. 2/8), or auto in a SLURM job array",
        )
    };
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if !(n >= 1 && k >= 1 && k <= n) {
        return Err(bad());
    }
    Ok((k, n))
}

/// What `run_design_space` should do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpaceMode {
    /// Every cell, then the figure.
    All,
    /// Only shard k of n, written as a shard file.
    Shard(usize, usize),
    /// Merge the shard files in the output directory, then the figure.
    Merge,
}

fn shard_dir(out: &Path, name: &str) -> PathBuf {
    out.join(format!("{name}_shards"))
}

/// Runs the study (or one shard of it, or the merge of the shards).
pub fn run_design_space(
    spec: &DesignSpaceSpec,
    path: &Path,
    out: &Path,
    mode: SpaceMode,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<PathBuf>, StudyError> {
    let Resolved {
        design,
        problem,
        fixed,
        optimum_tr,
    } = spec.resolve(path)?;
    let total = spec.x.cells * spec.y.cells;
    let compute = |indices: Vec<usize>| -> Vec<Cell> {
        indices
            .into_par_iter()
            .map(|k| {
                let c = cell(spec, &design, &problem, &fixed, k);
                tick();
                c
            })
            .collect()
    };
    let cells = match mode {
        SpaceMode::All => compute((0..total).collect()),
        SpaceMode::Shard(k, n) => {
            if n > total {
                return Err(StudyError::invalid(
                    "--shard",
                    format!("{k}/{n}"),
                    format!("n at most the number of cells, {total} (one cell per shard or more)"),
                ));
            }
            let cells = compute((0..total).filter(|i| i % n == k - 1).collect());
            let shard = Shard {
                spec: spec.clone(),
                fixed,
                k,
                n,
                cells,
            };
            let mut set = OutputSet::new(out);
            set.json(
                format!("{}_shards/shard-{k}-of-{n}.json", spec.name),
                &shard,
            )?;
            return set.commit();
        }
        SpaceMode::Merge => merge(spec, &fixed, &shard_dir(out, &spec.name), total)?,
    };
    finish(spec, &fixed, optimum_tr, cells, out)
}

/// The cells of the complete shard set in `dir` (every k of one n, for this spec and fixed
/// design). Shards of another n, or of another study, are left aside; if several sets are
/// complete, the most recently written one is used.
fn merge(
    spec: &DesignSpaceSpec,
    fixed: &Design,
    dir: &Path,
    total: usize,
) -> Result<Vec<Cell>, StudyError> {
    let read_dir = std::fs::read_dir(dir).map_err(|source| StudyError::Read {
        path: dir.to_owned(),
        source,
    })?;
    // n -> (shards, newest modification time)
    let mut sets: std::collections::BTreeMap<usize, (Vec<Shard>, std::time::SystemTime)> =
        Default::default();
    let mut foreign = 0;
    for entry in read_dir.flatten() {
        let p = entry.path();
        if p.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let text = std::fs::read_to_string(&p).map_err(|source| StudyError::Read {
            path: p.clone(),
            source,
        })?;
        let s: Shard = serde_json::from_str(&text)
            .map_err(|e| spec_error(&p, format!("not a shard file: {e}")))?;
        if s.spec != *spec || s.fixed != *fixed {
            foreign += 1;
            continue;
        }
        if !(s.k >= 1 && s.k <= s.n && s.n <= total) {
            return Err(StudyError::invalid(
                "k/n",
                format!("{}/{}", s.k, s.n),
                format!("1 <= k <= n <= {total}, the number of cells (not a shard of this map)"),
            )
            .in_file(&p));
        }
        let time = entry
            .metadata()
            .and_then(|m| m.modified())
            .unwrap_or(std::time::UNIX_EPOCH);
        let e = sets
            .entry(s.n)
            .or_insert((Vec::new(), std::time::UNIX_EPOCH));
        e.1 = e.1.max(time);
        e.0.push(s);
    }
    let missing = |n: usize, shards: &[Shard]| -> Vec<usize> {
        (1..=n)
            .filter(|k| !shards.iter().any(|s| s.k == *k))
            .collect()
    };
    let complete = sets
        .iter()
        .filter(|(n, (shards, _))| missing(**n, shards).is_empty())
        .max_by_key(|(_, (_, time))| *time)
        .map(|(n, _)| *n);
    let Some(n) = complete else {
        let found: Vec<String> = sets
            .iter()
            .map(|(n, (shards, _))| format!("n = {n}: missing {:?}", missing(*n, shards)))
            .collect();
        return Err(spec_error(
            dir,
            format!(
                "no complete shard set for this study ({}; {foreign} shard files of another study or fixed design left aside)",
                if found.is_empty() { "no shards".to_owned() } else { found.join("; ") }
            ),
        ));
    };
    let shards = sets.remove(&n).map(|s| s.0).unwrap_or_default();
    let mut cells: Vec<Cell> = shards.into_iter().flat_map(|s| s.cells).collect();
    check_cells(spec, fixed, &cells).map_err(|e| e.in_file(dir))?;
    cells.sort_by_key(|c| c.index);
    Ok(cells)
}

/// Marching squares: segments where the field v (cell centres, `v[j][i]`) crosses zero.
pub fn zero_contour(xs: &[f64], ys: &[f64], v: &[Vec<f64>]) -> Vec<[(f64, f64); 2]> {
    let mut segs = Vec::new();
    let cross = |a: (f64, f64, f64), b: (f64, f64, f64)| -> Option<(f64, f64)> {
        if !(a.2.is_finite() && b.2.is_finite()) || (a.2 > 0.0) == (b.2 > 0.0) {
            return None;
        }
        let t = a.2 / (a.2 - b.2);
        Some((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)))
    };
    for j in 0..ys.len().saturating_sub(1) {
        for i in 0..xs.len().saturating_sub(1) {
            let c = |ii: usize, jj: usize| (xs[ii], ys[jj], v[jj][ii]);
            let corners = [c(i, j), c(i + 1, j), c(i + 1, j + 1), c(i, j + 1)];
            let pts: Vec<(f64, f64)> = (0..4)
                .filter_map(|k| cross(corners[k], corners[(k + 1) % 4]))
                .collect();
            if pts.len() >= 2 {
                segs.push([pts[0], pts[1]]);
            }
            if pts.len() == 4 {
                segs.push([pts[2], pts[3]]);
            }
        }
    }
    segs
}

fn unit(var: &str) -> (f64, &'static str) {
    if var == "m0" {
        (1.0, "kg")
    } else {
        (1000.0, "mm")
    }
}

fn finish(
    spec: &DesignSpaceSpec,
    fixed: &Design,
    optimum_tr: Option<f64>,
    cells: Vec<Cell>,
    out: &Path,
) -> Result<Vec<PathBuf>, StudyError> {
    let grids = Grids::new(spec, fixed, &cells);
    let summary = summarise(fixed, optimum_tr, &cells);
    let figure = map_figure(spec, fixed, &summary, &grids);
    let mut set = OutputSet::new(out);
    let rows: Vec<CellRow> = cells.iter().map(CellRow::from).collect();
    set.csv(format!("{}_cells.csv", spec.name), &rows)?;
    set.json(format!("{}_summary.json", spec.name), &summary)?;
    grids.write(&mut set, &spec.name)?;
    set.figure(&spec.name, &figure)?;
    set.commit()
}

/// The map as arrays indexed [j, i] (row j of the y variable, column i of the x variable):
/// the cell centres in display units, peak TR (NaN where a cell has none), peak TR of the
/// feasible cells only, and each limit's normalised violation (NaN where not evaluated).
struct Grids {
    xs: Array1<f64>,
    ys: Array1<f64>,
    tr: Array2<f64>,
    feasible_tr: Array2<f64>,
    violations: Vec<Array2<f64>>,
}

impl Grids {
    fn new(spec: &DesignSpaceSpec, fixed: &Design, cells: &[Cell]) -> Self {
        let (nx, ny) = (spec.x.cells, spec.y.cells);
        let (sx, _) = unit(&spec.x.variable);
        let (sy, _) = unit(&spec.y.variable);
        let xs = Array1::from_shape_fn(nx, |i| centre(&spec.x, i, fixed) * sx);
        let ys = Array1::from_shape_fn(ny, |j| centre(&spec.y, j, fixed) * sy);
        let mut tr = Array2::from_elem((ny, nx), f64::NAN);
        let mut feasible_tr = tr.clone();
        let mut violations = vec![tr.clone(); LIMITS.len()];
        for c in cells {
            let t = c.peak_tr.unwrap_or(f64::NAN);
            tr[[c.j, c.i]] = t;
            if c.feasible {
                feasible_tr[[c.j, c.i]] = t;
            }
            for (k, v) in violations.iter_mut().enumerate() {
                v[[c.j, c.i]] = c.violations.get(k).copied().flatten().unwrap_or(f64::NAN);
            }
        }
        Self {
            xs,
            ys,
            tr,
            feasible_tr,
            violations,
        }
    }

    /// The grids as .npy files beside the CSV: `{name}_x.npy`, `{name}_y.npy` (cell centres,
    /// display units), `{name}_peak_tr.npy` and `{name}_feasible_peak_tr.npy` (ny x nx).
    fn write(&self, set: &mut OutputSet, name: &str) -> Result<(), StudyError> {
        set.npy(format!("{name}_x.npy"), &self.xs)?;
        set.npy(format!("{name}_y.npy"), &self.ys)?;
        set.npy(format!("{name}_peak_tr.npy"), &self.tr)?;
        set.npy(format!("{name}_feasible_peak_tr.npy"), &self.feasible_tr)
    }
}

/// A grid as the rows a heat map draws.
fn rows(a: &Array2<f64>) -> Vec<Vec<f64>> {
    a.rows().into_iter().map(|r| r.to_vec()).collect()
}

/// The map's summary: the best feasible cell against the optimum.
fn summarise(fixed: &Design, optimum_tr: Option<f64>, cells: &[Cell]) -> SpaceSummary {
    let best = cells
        .iter()
        .filter_map(|c| c.peak_tr.filter(|_| c.feasible).map(|t| (c, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, _)| c);
    SpaceSummary {
        fixed: *fixed,
        cells: cells.len(),
        feasible_cells: cells.iter().filter(|c| c.feasible).count(),
        best_feasible_tr: best.and_then(|c| c.peak_tr),
        best_feasible_at: best.map(|c| (c.x, c.y)),
        optimum_peak_tr: optimum_tr,
        best_cell_vs_optimum: best
            .and_then(|c| c.peak_tr)
            .zip(optimum_tr)
            .map(|(t, o)| t / o - 1.0),
    }
}

/// (a) every cell with the limits' boundaries, (b) the feasible cells only; the fixed design and
/// the best feasible cell marked on both.
fn map_figure(
    spec: &DesignSpaceSpec,
    fixed: &Design,
    summary: &SpaceSummary,
    grids: &Grids,
) -> Figure {
    let (sx, ux) = unit(&spec.x.variable);
    let (sy, uy) = unit(&spec.y.variable);
    let (xe, ye) = (
        cell_edges(&grids.xs.to_vec()),
        cell_edges(&grids.ys.to_vec()),
    );
    let mut panel = Panel::new(
        format!(
            "(a) peak TR over {} and {}, others fixed; lines: limit boundaries",
            spec.x.variable, spec.y.variable
        ),
        Axis::linear(
            format!("{} ({ux})", spec.x.variable),
            xe[0],
            xe[xe.len() - 1],
        ),
        Axis::linear(
            format!("{} ({uy})", spec.y.variable),
            ye[0],
            ye[ye.len() - 1],
        ),
    );
    panel.heat_map = Some(HeatMap {
        x_edges: xe,
        y_edges: ye,
        values: rows(&grids.tr),
        label: "peak TR".into(),
    });
    let (xs, ys) = (grids.xs.to_vec(), grids.ys.to_vec());
    for (k, name) in LIMITS.iter().enumerate() {
        let segs = zero_contour(&xs, &ys, &rows(&grids.violations[k]));
        for (m, s) in segs.into_iter().enumerate() {
            let label = (m == 0).then(|| format!("{name} limit"));
            panel.add_line(label.as_deref(), k + 1, LineStyle::Solid, s.to_vec());
        }
    }
    let p = fixed.to_array();
    panel.markers.push(Marker {
        at: (
            p[var_index(&spec.x.variable).unwrap_or(0)] * sx,
            p[var_index(&spec.y.variable).unwrap_or(1)] * sy,
        ),
        kind: MarkerKind::Fold,
        colour: 0,
    });
    if let Some((x, y)) = summary.best_feasible_at {
        panel.markers.push(Marker {
            at: (x * sx, y * sy),
            kind: MarkerKind::BranchPoint,
            colour: 7,
        });
    }
    panel.legend = LegendPosition::UpperRight;
    let mut feasible_only = Panel::new(
        "(b) feasible designs only",
        panel.x.clone(),
        panel.y.clone(),
    );
    feasible_only.heat_map = panel.heat_map.clone().map(|h| HeatMap {
        values: rows(&grids.feasible_tr),
        label: "peak TR (feasible)".into(),
        ..h
    });
    feasible_only.markers = panel.markers.clone();
    let marked = if summary.optimum_peak_tr.is_some() {
        "optimum"
    } else {
        "fixed design"
    };
    Figure {
        title: format!(
            "Design space ({} feasible of {} cells; ● {marked} ○ best feasible cell)",
            summary.feasible_cells, summary.cells,
        ),
        panels: vec![panel, feasible_only],
        grid: (1, 2),
        size: (2000, 850),
    }
}

/// A cell as a CSV row.
#[derive(Debug, Clone, Serialize)]
struct CellRow {
    i: usize,
    j: usize,
    x: f64,
    y: f64,
    peak_tr: Option<f64>,
    feasible: bool,
    stroke: Option<f64>,
    dead_point: Option<f64>,
    force: Option<f64>,
    coverage: Option<f64>,
    rod_crank_ratio: Option<f64>,
    x_b0_upper: Option<f64>,
    x_b0_lower: Option<f64>,
    error: String,
}

impl From<&Cell> for CellRow {
    fn from(c: &Cell) -> Self {
        let v = |k: usize| c.violations.get(k).copied().flatten();
        Self {
            i: c.i,
            j: c.j,
            x: c.x,
            y: c.y,
            peak_tr: c.peak_tr,
            feasible: c.feasible,
            stroke: v(0),
            dead_point: v(1),
            force: v(2),
            coverage: v(3),
            rod_crank_ratio: v(4),
            x_b0_upper: v(5),
            x_b0_lower: v(6),
            error: c.error.clone().unwrap_or_default(),
        }
    }
}
