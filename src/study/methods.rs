//! Solver comparison studies: the Fig. 15 resonance by the three methods in one figure, and a
//! work-precision study (error of the fold frequency and of the stable peak TR against time).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::model::isolator_outputs::TR_PEAK;
use serde::{Deserialize, Serialize};

use super::frc::{FrcSpec, HarmonicsChoice, Method};
use super::output::{check_name, OutputSet};
use super::peers::{self, PeerRow};
use super::sweep::SweepSpec;
use super::StudyError;
use crate::numeric::Num;
use crate::plot::{Arrow, Axis, Figure, LegendPosition, LineStyle, Marker, MarkerKind, Panel};
use crate::response::{EventKind, FrequencyResponse};
use crate::sweep::{Direction, Start, SweepResult};

/// The three-method figure of the Fig. 15 resonance.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodsSpec {
    /// The study's kind (read first to choose this spec).
    pub kind: String,
    /// Output file stem.
    pub name: String,
    /// The isolator (its Omega range is the continuation range).
    pub model: FrcSpec,
    /// Omega range of the figure and of the sweeps.
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub window: [f64; 2],
    /// Sweep step.
    pub sweep_step: f64,
}

/// The work-precision study.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkPrecisionSpec {
    /// The study's kind (read first to choose this spec).
    pub kind: String,
    /// Output file stem.
    pub name: String,
    /// The isolator and the continuation range.
    pub model: FrcSpec,
    /// Harmonics tried by HB.
    pub hb_harmonics: Vec<usize>,
    /// Relative tolerances tried by shooting.
    pub shooting_rtols: Vec<f64>,
    /// Sweep steps tried (RK4, 200 steps per period, over the model's whole Omega range).
    pub sweep_steps: Vec<f64>,
    /// Harmonics of the reference solution (HB, whatever `model.method` says).
    pub reference_harmonics: usize,
    /// Optional results CSV of the peer tools (`benches/peers/run.sh` writes one), relative to
    /// the study file: its rows join the figure as their own series, with errors against this
    /// study's reference, and `data/<name>_peers.csv`. Their times come from that script's own
    /// run (whole process), not from this one.
    #[serde(default)]
    pub peers: Option<PathBuf>,
}

/// A sweep of the study's isolator: RK4 with the paper's 200 steps per period, continued.
fn sweep_spec(lo: f64, hi: f64, step: f64, direction: Direction) -> SweepSpec {
    SweepSpec {
        label: format!(
            "sweep {}",
            if direction == Direction::Up {
                "up"
            } else {
                "down"
            }
        ),
        direction,
        start: Start::Continue,
        omega_min: lo,
        omega_max: hi,
        omega_step: step,
        steps_per_period: Some(200),
        ..SweepSpec::default()
    }
}

/// A comparison runs every method itself: a model that names one would have its curves
/// labelled by a method they were not computed with.
fn check_every_method(model: &FrcSpec) -> Result<(), StudyError> {
    if model.method != Method::Hb {
        return Err(StudyError::invalid(
            "model.method",
            "\"shooting\"",
            "not given in a comparison of methods (the study runs HB, shooting and sweeps itself)",
        ));
    }
    Ok(())
}

/// The window must lie inside the model's range (the continuation covers it).
fn check_window(window: [f64; 2], model: &FrcSpec) -> Result<(), StudyError> {
    let [lo, hi] = window;
    let inside = lo > 0.0 && hi > lo && lo >= model.omega_min && hi <= model.omega_max;
    if inside {
        return Ok(());
    }
    Err(StudyError::invalid(
        "window",
        format!("[{}, {}]", Num(lo), Num(hi)),
        format!(
            "[lo, hi] with lo < hi inside the model's range [{}, {}]",
            Num(model.omega_min),
            Num(model.omega_max)
        ),
    ))
}

impl MethodsSpec {
    /// Checks every key before any work.
    pub fn validate(&self) -> Result<(), StudyError> {
        check_name("name", &self.name)?;
        check_every_method(&self.model)?;
        self.model.validate().map_err(|e| e.at("model"))?;
        check_window(self.window, &self.model)?;
        let [lo, hi] = self.window;
        for d in [Direction::Up, Direction::Down] {
            sweep_spec(lo, hi, self.sweep_step, d)
                .validate(&self.model)
                .map_err(|e| match e {
                    StudyError::Invalid {
                        key,
                        value,
                        allowed,
                    } if key == "omega_step" => StudyError::Invalid {
                        key: "sweep_step".into(),
                        value,
                        allowed,
                    },
                    e => e,
                })?;
        }
        Ok(())
    }
}

/// Runs the three-method study and draws `<out>/<name>.png|svg`.
pub fn run_methods(spec: &MethodsSpec, out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    spec.validate()?;
    let [lo, hi] = spec.window;
    let hb = spec.model.run()?;
    let shooting = FrcSpec {
        method: Method::Shooting,
        ..spec.model.clone()
    }
    .run()?;
    let up = sweep_spec(lo, hi, spec.sweep_step, Direction::Up).run(&spec.model)?;
    let down = sweep_spec(lo, hi, spec.sweep_step, Direction::Down).run(&spec.model)?;
    let mut set = OutputSet::new(out);
    for (name, s) in [("up", &up), ("down", &down)] {
        set.json(format!("data/{}_sweep_{name}.json", spec.name), s)?;
    }
    set.figure(
        &spec.name,
        &methods_figure(spec, &hb, &shooting, &up, &down),
    )?;
    set.commit()
}

fn methods_figure(
    spec: &MethodsSpec,
    hb: &FrequencyResponse,
    shooting: &FrequencyResponse,
    up: &SweepResult,
    down: &SweepResult,
) -> Figure {
    let [lo, hi] = spec.window;
    let in_window = |w: f64| w >= lo && w <= hi;
    let trs = hb
        .branches
        .iter()
        .flat_map(|b| b.points.iter())
        .filter(|p| in_window(p.omega))
        .map(|p| p.output(TR_PEAK))
        .chain(up.points.iter().map(|p| p.tr))
        .chain(down.points.iter().map(|p| p.tr));
    let mut panel = Panel::new(
        "Fig. 15 resonance by three methods   ● fold   ▲ period doubling   ■ dead-point margin",
        Axis::linear("frequency ratio Omega", lo, hi),
        Axis::fit("TR = max|F_T| / F_e", trs.chain([0.0])),
    );
    panel.legend = LegendPosition::UpperRight;
    add_hb(&mut panel, hb);
    for b in &shooting.branches {
        for p in b.points.iter().filter(|p| in_window(p.omega)) {
            panel.markers.push(Marker {
                at: (p.omega, p.output(TR_PEAK)),
                kind: MarkerKind::BranchPoint,
                colour: 5,
            });
        }
    }
    // A legend entry for the shooting markers: a line of zero length is not drawn.
    panel.add_line(
        Some("shooting (hollow circles)"),
        5,
        LineStyle::Dotted,
        Vec::new(),
    );
    add_sweeps(&mut panel, up, down, (lo, hi));
    Figure {
        title: format!(
            "Harmonic balance, shooting and RK4 sweeps (step {}): mu_in = {}, xi = {}, F_e = {}",
            spec.sweep_step, spec.model.mu_in, spec.model.xi, spec.model.fe
        ),
        panels: vec![panel],
        grid: (1, 1),
        size: (1500, 900),
    }
}

/// The HB branches in black, stable solid and unstable dashed, with their events marked.
fn add_hb(panel: &mut Panel, hb: &FrequencyResponse) {
    let mut first = [true, true];
    for b in &hb.branches {
        let pts: Vec<(f64, f64, bool)> = b
            .points
            .iter()
            .map(|p| (p.omega, p.output(TR_PEAK), p.stable))
            .collect();
        for (stable, run) in super::draw::runs(&pts) {
            let i = usize::from(!stable);
            let label = first[i].then_some(if stable { "HB, stable" } else { "HB, unstable" });
            first[i] = false;
            let style = if stable {
                LineStyle::Solid
            } else {
                LineStyle::Dashed
            };
            panel.add_line(label, 0, style, run);
        }
        for e in &b.events {
            let kind = match e.kind {
                EventKind::Fold => MarkerKind::Fold,
                EventKind::PeriodDoubling => MarkerKind::PeriodDoubling,
                EventKind::DeadPoint => MarkerKind::DeadPoint,
                EventKind::NeimarkSacker => MarkerKind::NeimarkSacker,
                _ => MarkerKind::BranchPoint,
            };
            panel.markers.push(Marker {
                at: (e.omega, e.point.output(TR_PEAK)),
                kind,
                colour: 0,
            });
        }
    }
}

/// The sweeps up and down as dotted lines, an arrow at each jump, and direction arrows along
/// the bottom of the window (lo, hi).
fn add_sweeps(panel: &mut Panel, up: &SweepResult, down: &SweepResult, (lo, hi): (f64, f64)) {
    for (s, colour, label) in [(up, 1, "sweep up (RK4)"), (down, 2, "sweep down (RK4)")] {
        panel.add_line(
            Some(label),
            colour,
            LineStyle::Dotted,
            s.points.iter().map(|p| (p.omega, p.tr)).collect(),
        );
        for j in &s.jumps {
            panel.arrows.push(Arrow {
                from: (j.omega_from, j.tr_from),
                to: (j.omega_to, j.tr_to),
                colour,
            });
        }
    }
    let (ymin, ymax) = (panel.y.min, panel.y.max);
    let y_at = |f: f64| ymin + f * (ymax - ymin);
    let span = hi - lo;
    panel.arrows.push(Arrow {
        from: (lo + 0.05 * span, y_at(0.08)),
        to: (lo + 0.25 * span, y_at(0.08)),
        colour: 1,
    });
    panel.arrows.push(Arrow {
        from: (lo + 0.25 * span, y_at(0.03)),
        to: (lo + 0.05 * span, y_at(0.03)),
        colour: 2,
    });
}

/// One row of the work-precision study.
#[derive(Debug, Clone, Serialize)]
pub struct WorkRow {
    /// "hb", "shooting" or "sweep".
    pub method: String,
    /// H, rtol or sweep step.
    pub setting: f64,
    /// Wall time (s), one run.
    pub seconds: f64,
    /// |fold frequency - reference| (sweep: jump midpoint), or none if not found.
    pub fold_error: Option<f64>,
    /// |highest stable TR - reference| / reference, or none if not found.
    pub peak_error: Option<f64>,
}

fn fold_of(r: &FrequencyResponse) -> Option<f64> {
    r.branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == EventKind::Fold)
        .map(|e| e.omega)
}

fn peak_of(r: &FrequencyResponse) -> Option<f64> {
    r.branches
        .iter()
        .filter_map(|b| b.peak())
        .map(|p| p.tr)
        .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.max(t))))
}

/// Most settings of one method in a work-precision study.
const MAX_SETTINGS: usize = 64;

impl WorkPrecisionSpec {
    /// Checks every key before any work.
    pub fn validate(&self) -> Result<(), StudyError> {
        check_name("name", &self.name)?;
        check_every_method(&self.model)?;
        self.model.validate().map_err(|e| e.at("model"))?;
        let many = |key: &str, n: usize| {
            if n > MAX_SETTINGS {
                Err(StudyError::invalid(
                    key,
                    format!("{n} entries"),
                    "at most 64 settings",
                ))
            } else {
                Ok(())
            }
        };
        many("hb_harmonics", self.hb_harmonics.len())?;
        many("shooting_rtols", self.shooting_rtols.len())?;
        many("sweep_steps", self.sweep_steps.len())?;
        if self.hb_harmonics.len() + self.shooting_rtols.len() + self.sweep_steps.len() == 0 {
            return Err(StudyError::invalid(
                "hb_harmonics",
                "[] (and shooting_rtols = [], sweep_steps = [])",
                "at least one setting of one method",
            ));
        }
        if let Some(p) = &self.peers {
            peers::read(p).map_err(|e| {
                StudyError::invalid(
                    "peers",
                    format!("{:?}", p.display().to_string()),
                    format!(
                        "a results CSV of benches/peers/run.sh, relative to the study file ({})",
                        super::error_chain(&e)
                    ),
                )
            })?;
        }
        for (i, &h) in self.hb_harmonics.iter().enumerate() {
            if !(1..=1024).contains(&h) {
                return Err(StudyError::invalid(
                    format!("hb_harmonics[{i}]"),
                    h,
                    "[1, 1024]",
                ));
            }
        }
        if !(1..=1024).contains(&self.reference_harmonics) {
            return Err(StudyError::invalid(
                "reference_harmonics",
                self.reference_harmonics,
                "[1, 1024]",
            ));
        }
        for (i, &r) in self.shooting_rtols.iter().enumerate() {
            shooting_options(r)
                .validate()
                .map_err(|e| StudyError::solver(format!("shooting_rtols[{i}]"), e))?;
        }
        let (lo, hi) = (self.model.omega_min, self.model.omega_max);
        for (i, &step) in self.sweep_steps.iter().enumerate() {
            sweep_spec(lo, hi, step, Direction::Up)
                .validate(&self.model)
                .map_err(|e| match e {
                    StudyError::Invalid { value, allowed, .. } => StudyError::Invalid {
                        key: format!("sweep_steps[{i}]"),
                        value,
                        allowed,
                    },
                    e => e.at(&format!("sweep_steps[{i}]")),
                })?;
        }
        Ok(())
    }
}

/// Shooting at one tolerance of the work-precision study.
fn shooting_options(rtol: f64) -> crate::shooting::ShootingOptions {
    crate::shooting::ShootingOptions {
        rtol,
        atol: rtol * 0.1,
        ..Default::default()
    }
}

/// Runs the work-precision study: CSV, JSON and `<out>/<name>.png|svg`.
pub fn run_work_precision(
    spec: &WorkPrecisionSpec,
    out: &Path,
) -> Result<Vec<PathBuf>, StudyError> {
    spec.validate()?;
    let peer_rows = spec.peers.as_deref().map(peers::read).transpose()?;
    let reference = FrcSpec {
        method: Method::Hb,
        harmonics: HarmonicsChoice::Fixed(spec.reference_harmonics),
        ..spec.model.clone()
    }
    .run()?;
    let (fold_ref, peak_ref) = match (fold_of(&reference), peak_of(&reference)) {
        (Some(f), Some(p)) => (f, p),
        _ => {
            return Err(StudyError::invalid(
                "model",
                "this isolator",
                "a response with a fold and a stable peak (the reference response has none to measure errors against)",
            ))
        }
    };
    let mut rows = Vec::new();
    let mut timed = |method: &str,
                     setting: f64,
                     f: &mut dyn FnMut() -> Result<(Option<f64>, Option<f64>), StudyError>|
     -> Result<(), StudyError> {
        let t = Instant::now();
        let (fold, peak) = f()?;
        rows.push(WorkRow {
            method: method.to_owned(),
            setting,
            seconds: t.elapsed().as_secs_f64(),
            fold_error: fold.map(|f| (f - fold_ref).abs()),
            peak_error: peak.map(|p| (p - peak_ref).abs() / peak_ref),
        });
        Ok(())
    };
    for &h in &spec.hb_harmonics {
        let s = FrcSpec {
            method: Method::Hb,
            harmonics: HarmonicsChoice::Fixed(h),
            ..spec.model.clone()
        };
        timed("hb", h as f64, &mut || {
            s.run().map(|r| (fold_of(&r), peak_of(&r)))
        })?;
    }
    for &rtol in &spec.shooting_rtols {
        let s = &spec.model;
        timed("shooting", rtol, &mut || {
            let iso = s.isolator()?;
            let req = crate::hb::FrcRequest {
                omega_min: s.omega_min,
                omega_max: s.omega_max,
                limit_margin: s.dead_point_margin,
                starts: Vec::new(),
            };
            let r = crate::periodic::shooting(&iso, &req, &shooting_options(rtol))
                .map_err(|e| StudyError::solver("shooting", e))?;
            Ok((fold_of(&r), peak_of(&r)))
        })?;
    }
    for &step in &spec.sweep_steps {
        let (lo, hi) = (spec.model.omega_min, spec.model.omega_max);
        timed("sweep", step, &mut || {
            let up = sweep_spec(lo, hi, step, Direction::Up).run(&spec.model)?;
            let down = sweep_spec(lo, hi, step, Direction::Down).run(&spec.model)?;
            // The fold as the sweep sees it: the middle of the upward jump nearest the reference.
            let fold = up
                .jumps
                .iter()
                .map(|j| 0.5 * (j.omega_from + j.omega_to))
                .min_by(|a, b| (a - fold_ref).abs().total_cmp(&(b - fold_ref).abs()));
            let peak = up
                .points
                .iter()
                .chain(&down.points)
                .map(|p| p.tr)
                .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.max(t))));
            Ok((fold, peak))
        })?;
    }
    let peer_rows = peer_rows
        .map(|p| peers::errors(&p, fold_ref, peak_ref))
        .unwrap_or_default();
    let mut set = OutputSet::new(out);
    set.csv(format!("data/{}.csv", spec.name), &rows)?;
    if spec.peers.is_some() {
        set.csv(format!("data/{}_peers.csv", spec.name), &peer_rows)?;
    }
    set.figure(&spec.name, &work_precision_figure(spec, &rows, &peer_rows))?;
    set.commit()
}

fn work_precision_figure(
    spec: &WorkPrecisionSpec,
    rows: &[WorkRow],
    peer_rows: &[PeerRow],
) -> Figure {
    let floor = 1e-14;
    let times = rows
        .iter()
        .map(|r| r.seconds)
        .chain(peer_rows.iter().map(|r| r.seconds));
    let (tmin, tmax) = times.fold((f64::INFINITY, 0.0f64), |(a, b), t| (a.min(t), b.max(t)));
    let x = Axis::log("wall time [s] (one run, one core)", tmin / 2.0, tmax * 2.0);
    let mut panels = Vec::new();
    for (title, pick) in [
        ("(a) error of the fold frequency", 0usize),
        ("(b) relative error of the stable peak TR", 1),
    ] {
        let error = |fold: Option<f64>, peak: Option<f64>| if pick == 0 { fold } else { peak };
        let top = rows
            .iter()
            .filter_map(|r| error(r.fold_error, r.peak_error))
            .chain(
                peer_rows
                    .iter()
                    .filter_map(|r| error(r.fold_error, r.peak_error)),
            )
            .fold(floor, f64::max);
        let mut p = Panel::new(
            title,
            x.clone(),
            Axis::log(
                if pick == 0 {
                    "|Omega_fold - reference|"
                } else {
                    "|TR_peak - reference| / reference"
                },
                floor,
                top * 3.0,
            ),
        );
        // The lower right corner holds the slow and accurate, where no method lies.
        p.legend = LegendPosition::LowerRight;
        for (c, method) in ["hb", "shooting", "sweep"].iter().enumerate() {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.method == *method)
                .filter_map(|r| {
                    error(r.fold_error, r.peak_error).map(|e| (r.seconds, e.max(floor)))
                })
                .collect();
            for &q in &pts {
                p.markers.push(Marker {
                    at: q,
                    kind: MarkerKind::Fold,
                    colour: c + 1,
                });
            }
            let label = match *method {
                "hb" => format!(
                    "HB, H = {} .. {}",
                    spec.hb_harmonics.iter().min().unwrap_or(&0),
                    spec.hb_harmonics.iter().max().unwrap_or(&0)
                ),
                "shooting" => "shooting, rtol as listed".to_owned(),
                _ => "RK4 sweeps up + down".to_owned(),
            };
            p.add_line(Some(&label), c + 1, LineStyle::Solid, pts);
        }
        peers::draw(&mut p, peer_rows, pick, floor, 4);
        panels.push(p);
    }
    Figure {
        title: if peer_rows.is_empty() {
            "Work-precision of the three methods on the Fig. 15 crank response (errors floored at 1e-14)".into()
        } else {
            "Work-precision on the Fig. 15 crank response: our three methods (this run) and the peers (dotted, their own run; errors floored at 1e-14)".into()
        },
        panels,
        grid: (1, 2),
        size: (2000, 800),
    }
}
