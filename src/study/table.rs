//! A frequency response as a table: one row per point, a named column for each degree of
//! freedom's extremes and for every output and limit the model declares (so a network's CSV
//! names its own quantities, and the isolator's keeps `tr_peak`, `tr_h1`, `y_max`, ...).

use crate::response::FrequencyResponse;

/// A table of named columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows, each as many cells as the header.
    pub rows: Vec<Vec<String>>,
}

/// The points of a response, one row each: branch, omega, stable, harmonics, the crank motion
/// (crank-angle solvers only), `<dof>_max` and `<dof>_min` per degree of freedom, each output
/// by name, and per limit `<limit>_upper_clearance`, `<limit>_lower_clearance` (the distances
/// of the signal's extremes from the limit's ends).
pub fn response_table(resp: &FrequencyResponse) -> Table {
    let points = || resp.branches.iter().flat_map(|b| &b.points);
    let motion = points().any(|p| p.motion.is_some());
    let mut header: Vec<String> = ["branch", "omega", "stable", "harmonics"]
        .map(String::from)
        .to_vec();
    if motion {
        header.push("motion".into());
    }
    for d in &resp.dofs {
        header.push(format!("{d}_max"));
        header.push(format!("{d}_min"));
    }
    header.extend(resp.outputs.iter().cloned());
    for l in &resp.limits {
        header.push(format!("{l}_upper_clearance"));
        header.push(format!("{l}_lower_clearance"));
    }
    let num = |v: f64| format!("{v:?}");
    let mut rows = Vec::new();
    for (i, b) in resp.branches.iter().enumerate() {
        for p in &b.points {
            let mut row = vec![
                i.to_string(),
                num(p.omega),
                p.stable.to_string(),
                p.harmonics.map_or(String::new(), |h| h.to_string()),
            ];
            if motion {
                row.push(p.motion.map(|m| m.name().to_owned()).unwrap_or_default());
            }
            for (hi, lo) in p.q_max.iter().zip(&p.q_min) {
                row.push(num(*hi));
                row.push(num(*lo));
            }
            row.extend(p.outputs.iter().map(|v| num(*v)));
            for (up, down) in &p.limits {
                row.push(num(*up));
                row.push(num(*down));
            }
            rows.push(row);
        }
    }
    Table { header, rows }
}
