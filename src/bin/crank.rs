//! The `crank` command: reproduce the paper's figures and tables, trace frequency responses.
//!
//! Every subcommand turns its flags into a study spec, which validates them before any work,
//! runs it and prints or writes the result; the logic lives in the library's `study` room.

// The doc comments below are clap's --help text, written for a terminal: <OUT> and [:DPHI0]
// are placeholders there, not HTML or intra-doc links.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use crank_inerter::hb::StartPoint;
use crank_inerter::identify;
use crank_inerter::study::frc::{FrcSpec, HarmonicsChoice, InerterChoice, Method};
use crank_inerter::study::output::OutputSet;
use crank_inerter::study::sweep::{IntegratorChoice, SweepSpec};
use crank_inerter::study::{self, design_space, frc, loops, table2, StudyFile};
use crank_inerter::sweep::{Direction, Start};

/// Nonlinear dynamics of crank-inerter vibration isolators.
#[derive(Debug, Parser)]
#[command(name = "crank", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulated device tests: the theoretical curves of Figs 5 and 7-13 as PNG, SVG and CSV.
    Loops {
        /// Study file.
        #[arg(long, default_value = "studies/loops.toml")]
        spec: PathBuf,
        /// Output directory (created if missing).
        #[arg(long, default_value = "figures")]
        out: PathBuf,
    },
    /// Frequency response of one isolator: every branch, its stability and its events.
    Frc(FrcArgs),
    /// Frequency sweep by time integration, as the paper did: steady TR at each step, jumps.
    Sweep(SweepArgs),
    /// Runs a study file (e.g. studies/fig15.toml) and draws its figure.
    Study {
        /// The study file.
        spec: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "figures")]
        out: PathBuf,
        /// Design-space studies only: compute shard k of n (e.g. 3/8, or auto in a SLURM job array)
        /// into <out>/<name>_shards/.
        #[arg(long)]
        shard: Option<String>,
        /// Design-space studies only: merge the shards in <out>/<name>_shards/ and draw the map.
        #[arg(long, conflicts_with = "shard")]
        merge: bool,
    },
    /// Identifies x_B0, the crankshaft inertia I_m0 and the friction f_c from a device test
    /// (CSV with columns t in s, x in m, f in N and optionally a in m/s^2).
    Identify(IdentifyArgs),
    /// Optimises a crank inerter for an isolator (studies/design.toml): summary.json, figures.
    Optimise {
        /// The design study file.
        spec: PathBuf,
        /// Output directory (summary.json and the figures go here).
        #[arg(long, default_value = "figures/design")]
        out: PathBuf,
        /// The steady motions each design evaluation counts, in place of the file's
        /// `optimiser.evaluation.motions`: period-one swings, or also the period-2 and period-4
        /// swings switched at every period doubling.
        #[arg(long, value_enum)]
        motions: Option<MotionsArg>,
    },
    /// Table 2: inertance and negative stiffness at X = 11, 12, 13 mm beside the paper's values.
    Table2 {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// The isolator and the range (non-dimensional, eq 32); defaults are Fig. 15's. With
/// `--system`, the flags --mu-in, --xi, --l-ratio, --xb0-ratio and --fe given set the system's
/// parameters of those names.
#[derive(Debug, clap::Args)]
struct ModelArgs {
    /// A mechanical network from a system file (e.g. studies/systems/isolator.toml) instead of
    /// the isolator of the flags below.
    #[arg(long)]
    system: Option<PathBuf>,
    /// Inerter: crank, classic or none.
    #[arg(long, value_enum)]
    inerter: Option<InerterArg>,
    /// Nominal inertance-to-mass ratio mu_in, in [0, 1e6] (default 0.5).
    #[arg(long, allow_negative_numbers = true)]
    mu_in: Option<f64>,
    /// Damping ratio xi (>= 0; default 0.02).
    #[arg(long, allow_negative_numbers = true)]
    xi: Option<f64>,
    /// L = l / r (> 1; default 10).
    #[arg(long, allow_negative_numbers = true)]
    l_ratio: Option<f64>,
    /// X_B0 = x_B0 / r, in (L - 1, L + 1) (default 10).
    #[arg(long, allow_negative_numbers = true)]
    xb0_ratio: Option<f64>,
    /// Force amplitude F_e = f_e / (k r) (> 0; default 0.05); with --excitation base, the base
    /// amplitude U = u_g / r.
    #[arg(long, allow_negative_numbers = true)]
    fe: Option<f64>,
    /// What drives the isolator: a force on the mass, or harmonic base motion (TR is then the
    /// absolute displacement transmissibility).
    #[arg(long, value_enum)]
    excitation: Option<ExcitationArg>,
    /// Lower end of the Omega range, in [1e-3, 1e3).
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    omega_min: f64,
    /// Upper end of the Omega range, in (omega-min, 1e3].
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    omega_max: f64,
    /// Stop this fraction of the crank radius before a dead point, in [0, 0.5) (with a system:
    /// this share of each crank's half-stroke).
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    dead_point_margin: f64,
}

impl ModelArgs {
    fn spec(&self) -> Result<FrcSpec> {
        let d = FrcSpec::default();
        let named = [
            ("mu_in", self.mu_in),
            ("xi", self.xi),
            ("l_ratio", self.l_ratio),
            ("xb0_ratio", self.xb0_ratio),
            ("fe", self.fe),
        ];
        let parameters = match &self.system {
            Some(_) => {
                if self.inerter.is_some() || self.excitation.is_some() {
                    return Err(not_applicable(
                        "--inerter / --excitation",
                        "with --system (the system file says what it holds)",
                    ));
                }
                named
                    .iter()
                    .filter_map(|(k, v)| v.map(|v| (k.to_string(), v)))
                    .collect()
            }
            None => Default::default(),
        };
        let base = FrcSpec {
            omega_min: self.omega_min,
            omega_max: self.omega_max,
            dead_point_margin: self.dead_point_margin,
            system: self.system.clone().map(frc::SystemSource::Path),
            parameters,
            ..d
        };
        if self.system.is_some() {
            // The system holds the model; the flags above set its parameters.
            return Ok(base);
        }
        Ok(FrcSpec {
            label: String::new(),
            inerter: match self.inerter.unwrap_or(InerterArg::Crank) {
                InerterArg::Crank => InerterChoice::Crank,
                InerterArg::Classic => InerterChoice::Classic,
                InerterArg::None => InerterChoice::None,
            },
            mu_in: self.mu_in.unwrap_or(base.mu_in),
            xi: self.xi.unwrap_or(base.xi),
            l_ratio: self.l_ratio.unwrap_or(base.l_ratio),
            xb0_ratio: self.xb0_ratio.unwrap_or(base.xb0_ratio),
            fe: self.fe.unwrap_or(base.fe),
            excitation: match self.excitation.unwrap_or(ExcitationArg::Force) {
                ExcitationArg::Force => frc::Excitation::Force,
                ExcitationArg::Base => frc::Excitation::Base,
            },
            ..base
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum CoordinateArg {
    Y,
    Phi,
}

impl From<CoordinateArg> for frc::Coordinate {
    fn from(c: CoordinateArg) -> Self {
        match c {
            CoordinateArg::Y => frc::Coordinate::Y,
            CoordinateArg::Phi => frc::Coordinate::Phi,
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ExcitationArg {
    Force,
    Base,
}

/// A frequency response by continuation.
#[derive(Debug, clap::Args)]
struct FrcArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Solver: hb (harmonic balance) or shooting.
    #[arg(long, value_enum, default_value = "hb")]
    method: MethodArg,
    /// HB only: harmonics, a number in [1, 1024] or "auto" (the default).
    #[arg(long)]
    harmonics: Option<String>,
    /// HB with automatic harmonics only: tolerance (share of the top half of the harmonics;
    /// default 1e-6).
    #[arg(long, allow_negative_numbers = true)]
    harmonics_tol: Option<f64>,
    /// HB only: stability by Hill's method (hill, the default) or by the monodromy along the
    /// orbit (monodromy).
    #[arg(long, value_enum)]
    stability: Option<StabilityArg>,
    /// An extra starting point OMEGA:AMPLITUDE (guess y = AMPLITUDE cos(Omega tau)); repeatable.
    /// With --coordinate phi: OMEGA:PHI0[:DPHI0] (phi(0) and dphi/dtheta(0)).
    #[arg(long, value_name = "OMEGA:AMPLITUDE")]
    start: Vec<String>,
    /// Coordinate: y (the slider, eq 32) or phi (the crank angle, which goes over the dead
    /// points; force excitation, with --method hb or shooting).
    #[arg(long, value_enum, default_value = "y")]
    coordinate: CoordinateArg,
    /// With --coordinate phi only: whole crank turns per forcing period (0 swings back, 1 turns).
    #[arg(long, allow_negative_numbers = true)]
    turns: Option<i32>,
    /// With --coordinate phi only: forcing periods per response period (2 for a period-doubled
    /// response; needs --start, e.g. a sweep's q0:dq0), in [1, 8].
    #[arg(long, allow_negative_numbers = true)]
    cycle: Option<usize>,
    /// Switch branches: at every branch point, the other branch through it (in y and in phi);
    /// in y also at every period doubling the branch of twice the period, and at theirs (to
    /// period 4), each traced until it comes back onto the orbit it doubled (HB or shooting).
    #[arg(long)]
    switch: bool,
    /// Write frc.csv (every point) and frc_summary.json here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the JSON summary to stdout.
    #[arg(long)]
    json: bool,
}

/// A frequency sweep by time integration.
#[derive(Debug, clap::Args)]
struct SweepArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Sweep direction: up or down.
    #[arg(long, value_enum, default_value = "up")]
    direction: DirectionArg,
    /// Each frequency starts from the previous state (continue) or from rest.
    #[arg(long, value_enum, default_value = "continue")]
    start: StartArg,
    /// Frequency step (the default places a jump to within 0.001).
    #[arg(long, default_value_t = 0.001, allow_negative_numbers = true)]
    omega_step: f64,
    /// Integrator: rk4 (fixed step, the paper's) or adaptive (Dopri5).
    #[arg(long, value_enum, default_value = "rk4")]
    integrator: IntegratorArg,
    /// RK4 only: steps per forcing period (default 200, more where 200 is not stable).
    #[arg(long, allow_negative_numbers = true)]
    steps_per_period: Option<usize>,
    /// Adaptive only: relative tolerance (default 1e-9).
    #[arg(long, allow_negative_numbers = true)]
    rtol: Option<f64>,
    /// Coordinate: y (the slider, eq 32; stops at the dead-point margin) or phi (the crank
    /// angle: goes over the dead points and records whole turns; force excitation).
    #[arg(long, value_enum, default_value = "y")]
    coordinate: CoordinateArg,
    /// Write sweep.csv and sweep.json here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the JSON result to stdout.
    #[arg(long)]
    json: bool,
}

/// Identification from a device test.
#[derive(Debug, clap::Args)]
struct IdentifyArgs {
    /// The data file.
    data: PathBuf,
    /// Crank radius r (m).
    #[arg(long, allow_negative_numbers = true)]
    r: f64,
    /// Rod length l (m).
    #[arg(long, allow_negative_numbers = true)]
    l: f64,
    /// Flywheel mass m0 (kg).
    #[arg(long, allow_negative_numbers = true)]
    flywheel_mass: f64,
    /// Flywheel radius R (m).
    #[arg(long, allow_negative_numbers = true)]
    flywheel_radius: f64,
    /// Starting guess for x_B0 (m; default l).
    #[arg(long, allow_negative_numbers = true)]
    x_b0_guess: Option<f64>,
    /// Half-width in samples of the window that differentiates the displacement (default: a
    /// sixteenth of the samples per cycle, found from the record).
    #[arg(long, allow_negative_numbers = true)]
    half_window: Option<usize>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MotionsArg {
    /// The period-one swinging responses only.
    #[value(name = "period_one")]
    PeriodOne,
    /// Also the period-2 and period-4 swings switched at every period doubling.
    Swinging,
    /// Every swing, and the turning crank traced by HB in the crank angle.
    All,
}

impl From<MotionsArg> for crank_inerter::optimise::evaluate::Motions {
    fn from(m: MotionsArg) -> Self {
        match m {
            MotionsArg::PeriodOne => Self::PeriodOne,
            MotionsArg::Swinging => Self::Swinging,
            MotionsArg::All => Self::All,
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum DirectionArg {
    Up,
    Down,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum StartArg {
    Continue,
    Rest,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum IntegratorArg {
    Rk4,
    Adaptive,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum InerterArg {
    Crank,
    Classic,
    None,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum StabilityArg {
    Hill,
    Monodromy,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MethodArg {
    Hb,
    Shooting,
}

/// A flag that does not apply to the other flags given.
fn not_applicable(flag: &str, why: &str) -> anyhow::Error {
    anyhow::anyhow!("`{flag}` does not apply {why}")
}

impl FrcArgs {
    fn spec(&self) -> Result<FrcSpec> {
        let hb = self.method == MethodArg::Hb;
        if !hb && (self.harmonics.is_some() || self.harmonics_tol.is_some()) {
            return Err(not_applicable(
                "--harmonics / --harmonics-tol",
                "with --method shooting (harmonics are HB's)",
            ));
        }
        if !hb && self.stability.is_some() {
            return Err(not_applicable(
                "--stability",
                "with --method shooting (its multipliers are the monodromy's)",
            ));
        }
        if self.coordinate == CoordinateArg::Y && (self.turns.is_some() || self.cycle.is_some()) {
            return Err(not_applicable(
                "--turns / --cycle",
                "with --coordinate y (they describe the crank angle)",
            ));
        }
        let harmonics = match self.harmonics.as_deref() {
            None | Some("auto") => HarmonicsChoice::default(),
            Some(text) => match text.parse::<usize>() {
                Ok(h) => HarmonicsChoice::Fixed(h),
                Err(_) => anyhow::bail!(
                    "`--harmonics` = {text} is outside the allowed range: a whole number in [1, 1024] or \"auto\""
                ),
            },
        };
        if matches!(harmonics, HarmonicsChoice::Fixed(_)) && self.harmonics_tol.is_some() {
            return Err(not_applicable(
                "--harmonics-tol",
                "with a fixed number of harmonics",
            ));
        }
        Ok(FrcSpec {
            method: if hb { Method::Hb } else { Method::Shooting },
            harmonics,
            stability: match self.stability {
                Some(StabilityArg::Monodromy) => crank_inerter::hb::StabilityMethod::Monodromy,
                _ => crank_inerter::hb::StabilityMethod::Hill,
            },
            harmonics_tol: self
                .harmonics_tol
                .unwrap_or(crank_inerter::hb::DEFAULT_TAIL_TOL),
            starts: self
                .start
                .iter()
                .map(|s| parse_start(s))
                .collect::<Result<_>>()?,
            coordinate: self.coordinate.into(),
            turns: self.turns.unwrap_or(0),
            cycle: self.cycle.unwrap_or(1),
            switch: self.switch,
            // One response, someone waiting for it: the range ends traced at once.
            starts_at_once: true,
            ..self.model.spec()?
        })
    }
}

/// OMEGA:AMPLITUDE or OMEGA:AMPLITUDE:SINE.
fn parse_start(s: &str) -> Result<StartPoint> {
    let parts: Vec<Option<f64>> = s.split(':').map(|p| p.trim().parse::<f64>().ok()).collect();
    let (omega, amplitude, sine) = match parts.as_slice() {
        [Some(w), Some(a)] => (*w, *a, 0.0),
        [Some(w), Some(a), Some(b)] => (*w, *a, *b),
        _ => anyhow::bail!(
            "`--start` = {s} is not of the form OMEGA:AMPLITUDE or OMEGA:AMPLITUDE:SINE (numbers)"
        ),
    };
    Ok(StartPoint {
        omega,
        amplitude,
        sine,
    })
}

impl SweepArgs {
    fn spec(&self) -> SweepSpec {
        SweepSpec {
            label: String::new(),
            coordinate: self.coordinate.into(),
            direction: match self.direction {
                DirectionArg::Up => Direction::Up,
                DirectionArg::Down => Direction::Down,
            },
            start: match self.start {
                StartArg::Continue => Start::Continue,
                StartArg::Rest => Start::Rest,
            },
            omega_min: self.model.omega_min,
            omega_max: self.model.omega_max,
            omega_step: self.omega_step,
            integrator: match self.integrator {
                IntegratorArg::Rk4 => IntegratorChoice::Rk4,
                IntegratorArg::Adaptive => IntegratorChoice::Adaptive,
            },
            steps_per_period: self.steps_per_period,
            rtol: self.rtol,
        }
    }
}

/// Standard output: a closed pipe ends the command quietly (as other Unix tools do), any
/// other failure to write (a full disk) is an error.
struct Stdout;

/// Writing to standard output failed because its reader went away.
#[derive(Debug, thiserror::Error)]
#[error("standard output was closed")]
struct ClosedPipe;

impl Stdout {
    fn print(&self, text: &str) -> Result<()> {
        let mut out = std::io::stdout().lock();
        let r = out.write_all(text.as_bytes()).and_then(|_| out.flush());
        match r {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(ClosedPipe.into()),
            r => r.context("writing to standard output"),
        }
    }

    fn json<T: serde::Serialize>(&self, value: &T) -> Result<()> {
        self.print(&format!("{}\n", serde_json::to_string_pretty(value)?))
    }

    fn written(&self, paths: &[PathBuf]) -> Result<()> {
        let lines: String = paths
            .iter()
            .map(|p| format!("wrote {}\n", p.display()))
            .collect();
        self.print(&lines)
    }
}

/// Says on stderr which files were written (stdout carries the result); a closed stderr is
/// not an error of the command.
fn note_written(paths: &[PathBuf]) {
    let mut err = std::io::stderr().lock();
    for p in paths {
        let _ = writeln!(err, "wrote {}", p.display());
    }
}

fn frc_command(args: &FrcArgs, out: &Stdout) -> Result<()> {
    let spec = args.spec()?;
    let resp = spec.run()?;
    if let Some(dir) = &args.out {
        let mut set = OutputSet::new(dir);
        frc::add_response(&mut set, "", "frc", &resp)?;
        note_written(&set.commit()?);
    }
    if args.json {
        return out.json(&resp.summary());
    }
    let mut text = String::new();
    for (i, b) in resp.branches.iter().enumerate() {
        text += &format!(
            "branch {i}{}: {} points, {}, ends at {} ({})\n",
            if b.cycle > 1 {
                format!(" (period {})", b.cycle)
            } else {
                String::new()
            },
            b.points.len(),
            b.harmonics
                .map_or("shooting".to_owned(), |h| format!("H = {h}")),
            b.end_reason,
            b.end_message
        );
        for e in &b.events {
            text += &format!(
                "  {} at Omega = {:.10}, TR = {:.6}, y in [{:.6}, {:.6}], stable after: {}\n",
                e.kind,
                e.omega,
                e.point
                    .output(crank_inerter::model::isolator_outputs::TR_PEAK),
                e.point.y_min(),
                e.point.y_max(),
                e.stable_after
            );
        }
    }
    out.print(&text)
}

fn sweep_command(args: &SweepArgs, out: &Stdout) -> Result<()> {
    let model = args.model.spec()?;
    let res = args.spec().run(&model)?;
    if let Some(dir) = &args.out {
        let mut set = OutputSet::new(dir);
        set.csv("sweep.csv", &res.points)?;
        set.json("sweep.json", &res)?;
        note_written(&set.commit()?);
    }
    if args.json {
        return out.json(&res);
    }
    let mut text = format!("{} frequencies; ended: {}\n", res.points.len(), res.end);
    for j in &res.jumps {
        text += &format!(
            "  jump from Omega = {:.4} (TR {:.4}) to Omega = {:.4} (TR {:.4})\n",
            j.omega_from, j.tr_from, j.omega_to, j.tr_to
        );
    }
    out.print(&text)
}

fn study_command(spec: &Path, out_dir: &Path, shard: Option<&str>, merge: bool) -> Result<()> {
    let s = StudyFile::read(spec)?;
    let context = || format!("running the study {}", spec.display());
    let written = match (&s, shard, merge) {
        (StudyFile::DesignSpace(d, path), shard, merge) if shard.is_some() || merge => {
            let mode = match shard {
                Some(text) => {
                    let (k, n) = design_space::parse_shard(text)?;
                    design_space::SpaceMode::Shard(k, n)
                }
                None => design_space::SpaceMode::Merge,
            };
            let bar = progress(if merge { 0 } else { s.work() });
            let r = design_space::run_design_space(d, path, out_dir, mode, &|| bar.inc(1));
            bar.finish_and_clear();
            r.with_context(context)?
        }
        (_, Some(_), _) | (_, _, true) => {
            anyhow::bail!("--shard and --merge apply to design-space studies only")
        }
        (StudyFile::Design(d), None, false) => {
            let bar = progress(s.work());
            let r = study::design::run_design(d, &d.study_dir(out_dir), &|| bar.inc(1));
            bar.finish_and_clear();
            let (summary, written) = r.with_context(context)?;
            Stdout.print(&design_outcome(&summary))?;
            written
        }
        _ => {
            let bar = progress(s.work());
            let r = s.run(out_dir, &|| bar.inc(1));
            bar.finish_and_clear();
            r.with_context(context)?
        }
    };
    Stdout.written(&written)
}

fn identify_command(a: &IdentifyArgs, out: &Stdout) -> Result<()> {
    let text = std::fs::read_to_string(&a.data)
        .with_context(|| format!("reading {}", a.data.display()))?;
    let d = identify::TestData::from_csv(&text, &a.data.display().to_string())?;
    let opts = identify::IdentifyOptions {
        r: a.r,
        l: a.l,
        flywheel_mass: a.flywheel_mass,
        flywheel_radius: a.flywheel_radius,
        x_b0_guess: a.x_b0_guess,
        half_window: a.half_window,
    };
    let fit = identify::identify(&d, &opts)?;
    if a.json {
        return out.json(&fit);
    }
    out.print(&format!(
        "x_B0 = {:.4} +- {:.4} mm\nI_m0 = {:.5e} +- {:.2e} kg m^2\nf_c  = {:.4} +- {:.4} N\nrms residual {:.4} N over {} samples ({} iterations{})\n",
        1e3 * fit.x_b0,
        1e3 * fit.x_b0_se,
        fit.crankshaft_inertia,
        fit.crankshaft_inertia_se,
        fit.friction,
        fit.friction_se,
        fit.rms,
        fit.samples,
        fit.iterations,
        if fit.differentiated {
            format!(
                "; velocity and acceleration from the displacement, half-window {} samples",
                fit.half_window
            )
        } else {
            String::new()
        }
    ))
}

fn optimise_command(
    spec: &Path,
    out_dir: &Path,
    motions: Option<MotionsArg>,
    out: &Stdout,
) -> Result<()> {
    let mut s = StudyFile::read_design(spec)?;
    if let Some(m) = motions {
        s.optimiser.evaluation.motions = m.into();
    }
    let bar = progress((s.optimiser.starts * s.optimiser.sqp.max_iterations) as u64);
    let result = study::design::run_design(&s, out_dir, &|| bar.inc(1));
    bar.finish_and_clear();
    let (summary, written) = result.with_context(|| format!("optimising {}", spec.display()))?;
    let text = design_outcome(&summary) + &design_checks(&summary);
    out.print(&text)?;
    out.written(&written)
}

/// What a design study found: the optimum (or, with no feasible design, the least-violating
/// one and the limit it breaks, under `robust` in its worst case), its peak TR and the effort.
fn design_outcome(summary: &study::design::Summary) -> String {
    let judged = summary
        .robust
        .as_ref()
        .map_or(&summary.optimum, |r| &r.worst);
    let d = &summary.design;
    let mut text = if summary.feasible {
        String::new()
    } else {
        format!(
            "NO FEASIBLE DESIGN from {} starts: the least-violating design breaks `{}` by {:.3e} (normalised); it is written and checked as an optimum would be\n",
            summary.starts.len(),
            judged.worst_limit,
            judged.max_violation
        )
    };
    text += &format!(
        "{}: r = {:.2} mm, l = {:.2} mm, R = {:.2} mm, m0 = {:.3} kg, x_B0 = {:.2} mm\n",
        if summary.feasible {
            "optimum"
        } else {
            "least-violating design"
        },
        1e3 * d.r,
        1e3 * d.l,
        1e3 * d.flywheel_radius,
        d.m0,
        1e3 * d.x_b0
    );
    text += &format!(
        "peak TR {:.4} (baseline {:.4}, classic inerter {:.4}); active: {}; {} iterations, {} evaluations, {:.1} s\n",
        summary.peak_tr,
        summary.baseline_peak_tr,
        summary.classic_peak_tr,
        summary.active.join(", "),
        summary.iterations,
        summary.evaluations,
        summary.seconds
    );
    text
}

/// How the design study's checks judged it: reachability, the robust worst case, shooting and
/// the sweeps.
fn design_checks(summary: &study::design::Summary) -> String {
    let mut text = String::new();
    if let Some(r) = &summary.reachability {
        let reached = r.families.iter().filter(|f| f.reached).count();
        text += &format!(
            "reachability from rest within {} rad and {} rad/s ({:.3} m/s): {} of {} families reached; limits broken by those: {:?}\n",
            r.spec.angle_max,
            r.spec.speed_max,
            r.velocity_max,
            reached,
            r.families.len(),
            r.verdict.broken
        );
    }
    if let Some(r) = &summary.robust {
        text += &format!(
            "worst case over the {} robust scenarios: peak TR {:.4}, {}\n",
            r.scenarios.len(),
            r.worst.peak_tr,
            if r.worst.feasible {
                "limits met"
            } else {
                "limits NOT met"
            }
        );
    }
    text += &format!(
        "shooting re-evaluation: peak TR {:.6}, limits {}\n",
        summary.shooting_check.peak_tr,
        if summary.shooting_check.satisfies_limits {
            "met"
        } else {
            "NOT met"
        }
    );
    let sw = &summary.sweep_check;
    for (name, r) in [("up", &sw.up), ("down", &sw.down)] {
        text += &format!(
            "sweep {name} over [{:.3}, {:.3}] Hz: max TR {:.4}, jumps {:?} Hz{}\n",
            sw.range_hz[0],
            sw.range_hz[1],
            r.max_tr,
            r.jumps_hz,
            r.dead_point_at_hz.map_or(String::new(), |f| format!(
                "; reached the dead-point margin at {f:.4} Hz"
            ))
        );
    }
    text
}

/// The output folder a command writes into, if any.
fn out_dir(command: &Command) -> Option<&Path> {
    match command {
        Command::Loops { out, .. } | Command::Study { out, .. } | Command::Optimise { out, .. } => {
            Some(out)
        }
        Command::Frc(a) => a.out.as_deref(),
        Command::Sweep(a) => a.out.as_deref(),
        Command::Identify(_) | Command::Table2 { .. } => None,
    }
}

fn run(cli: Cli) -> Result<()> {
    let out = Stdout;
    if let Some(dir) = out_dir(&cli.command) {
        crank_inerter::study::output::check_out("--out", dir)?;
    }
    match cli.command {
        Command::Frc(args) => frc_command(&args, &out),
        Command::Sweep(args) => sweep_command(&args, &out),
        Command::Study {
            spec,
            out: dir,
            shard,
            merge,
        } => study_command(&spec, &dir, shard.as_deref(), merge),
        Command::Identify(args) => identify_command(&args, &out),
        Command::Optimise {
            spec,
            out: dir,
            motions,
        } => optimise_command(&spec, &dir, motions, &out),
        Command::Loops { spec, out: dir } => {
            let s: loops::LoopsSpec = study::read_spec(&spec)?;
            s.validate().map_err(|e| e.in_file(&spec))?;
            let written = loops::run(&s, &dir)
                .with_context(|| format!("running the loops study {}", spec.display()))?;
            out.written(&written)
        }
        Command::Table2 { json } => {
            let t = table2::compute()?;
            if json {
                out.json(&t)
            } else {
                out.print(&table2::render_text(&t))
            }
        }
    }
}

/// A progress bar on stderr for `len` units of work; indicatif draws nothing when stderr is not
/// a terminal (CI logs, pipes).
fn progress(len: u64) -> indicatif::ProgressBar {
    if len == 0 {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Help and version go to standard output like any other result (a full device is an error,
/// a closed pipe ends quietly); usage errors go to standard error with clap's exit code 2.
fn parse() -> Result<Cli, ExitCode> {
    match Cli::try_parse() {
        Ok(cli) => Ok(cli),
        Err(e) if e.use_stderr() => {
            let _ = e.print();
            Err(ExitCode::from(2))
        }
        Err(e) => match Stdout.print(&e.render().to_string()) {
            Ok(()) => Err(ExitCode::SUCCESS),
            Err(e) if e.is::<ClosedPipe>() => Err(ExitCode::SUCCESS),
            Err(e) => {
                let _ = writeln!(std::io::stderr(), "error: {e:#}");
                Err(ExitCode::FAILURE)
            }
        },
    }
}

fn main() -> ExitCode {
    let cli = match parse() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is::<ClosedPipe>() => ExitCode::SUCCESS,
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
