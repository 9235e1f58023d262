//! One cell of a design-space map at a time, from the core's public pieces.
//!
//! The core evaluates a cell in a private function of `study::design_space` (`cell`), reached
//! only through `run_design_space` for a whole grid or shard. [`cell`] here is that function's
//! computation step for step from public items (the resolved study, `optimise::evaluate`, the
//! problem's scaled linear limits); the Dask test checks that a map built from these cells is
//! the one `crank study` writes. [`map`] hands the cells to the core as one complete shard set
//! and lets its `--merge` draw the map, so the files are the core's own.

use std::path::{Path, PathBuf};

use core_::optimise::{self, Design};
use core_::study::design_space::{
    self, Cell, DesignSpaceSpec, GridAxis, Resolved, Shard, SpaceMode, LIMITS,
};
use core_::study::output::OutputSet;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::errors::study_error;

fn var_index(name: &str) -> Option<usize> {
    optimise::design::NAMES.iter().position(|n| *n == name)
}

/// The centre of cell i along an axis (SI), for the fixed design.
fn centre(a: &GridAxis, i: usize, fixed: &Design) -> f64 {
    let base = if a.relative {
        fixed.to_array()[var_index(&a.variable).unwrap_or(0)]
    } else {
        0.0
    };
    base + a.range[0] + (a.range[1] - a.range[0]) * i as f64 / (a.cells - 1) as f64
}

/// Evaluates cell `index` (row-major, j * nx + i) of a resolved design-space study.
pub fn cell(spec: &DesignSpaceSpec, r: &Resolved, index: usize) -> Cell {
    let (problem, fixed) = (&r.problem, &r.fixed);
    let nx = spec.x.cells;
    let (i, j) = (index % nx, index / nx);
    let (x, y) = (centre(&spec.x, i, fixed), centre(&spec.y, j, fixed));
    let mut p = fixed.to_array();
    p[var_index(&spec.x.variable).unwrap_or(0)] = x;
    p[var_index(&spec.y.variable).unwrap_or(1)] = y;
    let z = problem.scaled(&Design::from_array(p));
    let finite = |v: f64| v.is_finite().then_some(v);
    let lin: Vec<Option<f64>> = problem
        .scaled_linear_constraints()
        .into_iter()
        .filter(|c| LIMITS.contains(&c.2))
        .map(|(a, b, _)| finite((0..5).map(|k| a[k] * z[k]).sum::<f64>() - b))
        .collect();
    let mut c = Cell {
        index,
        i,
        j,
        x,
        y,
        peak_tr: None,
        violations: [vec![None; 4], lin.clone()].concat(),
        feasible: false,
        error: None,
    };
    match optimise::evaluate(problem, &z, &r.design.optimiser.evaluation) {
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
            let tol = r.design.optimiser.sqp.feasibility_tolerance;
            let holds = v.iter().all(|v| v.is_some_and(|v| v <= tol));
            c.peak_tr = finite(e.peak_tr);
            c.feasible = holds && problem.linear_violation(&z).0 <= tol;
            c.violations = v;
        }
        Err(e) => c.error = Some(core_::study::error_chain(&e)),
    }
    c
}

/// Writes every cell as the one shard of a set of one into `<out>/<name>_shards/`, then merges
/// it as `crank study --merge` does (cells CSV, summary, figure); returns the files written.
pub fn map(
    spec: &DesignSpaceSpec,
    path: &Path,
    mut cells: Vec<Cell>,
    out: &Path,
) -> PyResult<Vec<PathBuf>> {
    let total = spec.x.cells * spec.y.cells;
    cells.sort_by_key(|c| c.index);
    let missing: Vec<usize> = (0..total)
        .filter(|k| cells.binary_search_by_key(k, |c| c.index).is_err())
        .collect();
    if !missing.is_empty() || cells.len() != total {
        return Err(PyValueError::new_err(format!(
            "`cells`: {} cells given for a grid of {total} (missing indices {missing:?}; each cell once)",
            cells.len()
        )));
    }
    let fixed = spec.resolve(path).map_err(|e| study_error(&e))?.fixed;
    let shard = Shard {
        spec: spec.clone(),
        fixed,
        k: 1,
        n: 1,
        cells,
    };
    let mut set = OutputSet::new(out);
    let file = format!("{}_shards/shard-1-of-1.json", spec.name);
    set.json(&file, &shard).map_err(|e| study_error(&e))?;
    let mut written = set.commit().map_err(|e| study_error(&e))?;
    let merged = design_space::run_design_space(spec, path, out, SpaceMode::Merge, &|| {})
        .map_err(|e| study_error(&e))?;
    written.extend(merged);
    Ok(written)
}
