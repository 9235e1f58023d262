//! Other tools' results on the work-precision axes: the rows `benches/peers/run.sh` writes
//! (AUTO-07p, pyHarm, harmonicbalance, and our own binary timed as a whole process), with their
//! errors measured against the work-precision study's own reference. Their times are that
//! script's run, each tool timed as `benches/peers/README.md` says, not this study's run.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::StudyError;
use crate::plot::{LineStyle, Marker, MarkerKind, Panel};

/// One row of a peers results CSV, as `benches/peers/run.sh` writes it (other columns ignored).
#[derive(Debug, Clone, Deserialize)]
struct CsvRow {
    tool: String,
    setting: String,
    wall_time_s: f64,
    fold_omega: Option<f64>,
    peak_stable_tr: Option<f64>,
}

/// One peer run with its errors against the study's reference.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeerRow {
    /// The tool (and version) as the CSV names it.
    pub tool: String,
    /// Its accuracy setting.
    pub setting: String,
    /// Wall time (s) as the peers script measured it.
    pub seconds: f64,
    /// |fold frequency - reference|, or none if the tool reports no fold.
    pub fold_error: Option<f64>,
    /// |highest stable TR - reference| / reference, or none if it reports no stable peak.
    pub peak_error: Option<f64>,
}

/// Most rows read from a peers file.
const MAX_ROWS: usize = 1000;

/// Reads a peers CSV; every row must carry a tool name and a positive, finite wall time.
pub fn read(path: &Path) -> Result<Vec<CsvRowChecked>, StudyError> {
    let spec_error = |message: String| StudyError::Spec {
        path: path.to_owned(),
        message,
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| match e.into_kind() {
        csv::ErrorKind::Io(source) => StudyError::Read {
            path: path.to_owned(),
            source,
        },
        other => spec_error(format!("{other:?}")),
    })?;
    let mut rows = Vec::new();
    for (i, row) in reader.deserialize::<CsvRow>().enumerate() {
        let row = row.map_err(|e| spec_error(format!("row {}: {e}", i + 1)))?;
        if rows.len() == MAX_ROWS {
            return Err(spec_error(format!("more than {MAX_ROWS} rows")));
        }
        if row.tool.trim().is_empty() || !(row.wall_time_s.is_finite() && row.wall_time_s > 0.0) {
            return Err(spec_error(format!(
                "row {}: a tool name and a positive wall_time_s are required",
                i + 1
            )));
        }
        rows.push(CsvRowChecked(row));
    }
    if rows.is_empty() {
        return Err(spec_error("no rows".into()));
    }
    Ok(rows)
}

/// A row that passed [`read`]'s checks.
#[derive(Debug, Clone)]
pub struct CsvRowChecked(CsvRow);

/// The errors of each peer row against the reference fold and stable peak.
pub fn errors(rows: &[CsvRowChecked], fold_ref: f64, peak_ref: f64) -> Vec<PeerRow> {
    rows.iter()
        .map(|CsvRowChecked(r)| PeerRow {
            tool: r.tool.clone(),
            setting: r.setting.clone(),
            seconds: r.wall_time_s,
            fold_error: r.fold_omega.map(|f| (f - fold_ref).abs()),
            peak_error: r.peak_stable_tr.map(|p| (p - peak_ref).abs() / peak_ref),
        })
        .collect()
}

/// The fastest-for-its-error points of one tool: sorted by time, each more accurate than every
/// faster one (the front a user choosing a setting would pick from).
fn front(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut best = f64::INFINITY;
    pts.into_iter()
        .filter(|&(_, e)| {
            let keep = e < best;
            best = best.min(e);
            keep
        })
        .collect()
}

/// Draws the peers on a work-precision panel: one colour per tool from `first_colour` on, every
/// run a dot, the tool's front a dotted line. `pick` chooses the fold (0) or the peak (1) error;
/// errors are floored at `floor`. Rows without that error are left out (the CSV says why).
pub fn draw(panel: &mut Panel, rows: &[PeerRow], pick: usize, floor: f64, first_colour: usize) {
    let tools: Vec<&str> = rows.iter().fold(Vec::new(), |mut v, r| {
        if !v.contains(&r.tool.as_str()) {
            v.push(r.tool.as_str());
        }
        v
    });
    for (k, tool) in tools.iter().enumerate() {
        let colour = first_colour + k;
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.tool == *tool)
            .filter_map(|r| {
                let e = if pick == 0 {
                    r.fold_error
                } else {
                    r.peak_error
                };
                e.map(|e| (r.seconds, e.max(floor)))
            })
            .collect();
        for &at in &pts {
            panel.markers.push(Marker {
                at,
                kind: MarkerKind::Point,
                colour,
            });
        }
        let label = if pts.is_empty() {
            format!("{tool} (none)")
        } else {
            (*tool).to_owned()
        };
        panel.add_line(Some(&label), colour, LineStyle::Dotted, front(pts));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_keeps_only_points_more_accurate_than_every_faster_one() {
        let f = front(vec![(2.0, 1e-3), (1.0, 1e-2), (3.0, 1e-2), (4.0, 1e-6)]);
        assert_eq!(f, vec![(1.0, 1e-2), (2.0, 1e-3), (4.0, 1e-6)]);
    }

    #[test]
    fn errors_are_measured_against_the_reference_given() {
        let rows = vec![CsvRowChecked(CsvRow {
            tool: "t".into(),
            setting: "s".into(),
            wall_time_s: 1.0,
            fold_omega: Some(0.75),
            peak_stable_tr: None,
        })];
        let e = errors(&rows, 0.7, 10.0);
        assert!((e[0].fold_error.unwrap() - 0.05).abs() < 1e-15);
        assert_eq!(e[0].peak_error, None);
    }
}
