//! The `crank` command: reproduce the paper's figures and tables, trace frequency responses.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use crank_inerter::hb::StartPoint;
use crank_inerter::identify;
use crank_inerter::study::frc::{FrcSpec, HarmonicsChoice, InerterChoice, Method};
use crank_inerter::study::{self, design, design_space, frc, loops, table2};
use crank_inerter::sweep::{self, Direction, Integrator, Start, SweepOptions};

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
        /// Output directory.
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
        /// Design-space studies only: compute shard k of n (e.g. 3/8) into <out>/<name>_shards/.
        #[arg(long)]
        shard: Option<String>,
        /// Design-space studies only: merge the shards in <out>/<name>_shards/ and draw the map.
        #[arg(long, conflicts_with = "shard")]
        merge: bool,
    },
    /// Identifies x_B0, the crankshaft inertia I_m0 and the friction f_c from a device test
    /// (CSV with columns t [s], x [m], f [N] and optionally a [m/s^2]).
    Identify {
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
        /// Half-width in samples of the differentiation window without an `a` column
        /// (default: 1 % of the samples).
        #[arg(long, default_value_t = 0)]
        half_window: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Optimises a crank inerter for an isolator (studies/design.toml): summary.json, figures.
    Optimise {
        /// The design study file.
        spec: PathBuf,
        /// Output directory (summary.json and the figures go here).
        #[arg(long, default_value = "figures/design")]
        out: PathBuf,
    },
    /// Table 2: inertance and negative stiffness at X = 11, 12, 13 mm beside the paper's values.
    Table2 {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// The isolator and the range (non-dimensional, eq 32); defaults are Fig. 15's.
#[derive(Debug, clap::Args)]
struct ModelArgs {
    /// Inerter: crank, classic or none.
    #[arg(long, value_enum, default_value = "crank")]
    inerter: InerterArg,
    /// Nominal inertance-to-mass ratio mu_in (>= 0).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    mu_in: f64,
    /// Damping ratio xi (>= 0).
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    xi: f64,
    /// L = l / r (> 1).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    l_ratio: f64,
    /// X_B0 = x_B0 / r, in (L - 1, L + 1).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    xb0_ratio: f64,
    /// Force amplitude F_e = f_e / (k r) (> 0); with --excitation base, the base amplitude
    /// U = u_g / r.
    #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
    fe: f64,
    /// What drives the isolator: a force on the mass, or harmonic base motion (TR is then the
    /// absolute displacement transmissibility).
    #[arg(long, value_enum, default_value = "force")]
    excitation: ExcitationArg,
    /// Lower end of the Omega range (> 0).
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    omega_min: f64,
    /// Upper end of the Omega range (> omega-min).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    omega_max: f64,
    /// Stop this fraction of the crank radius before a dead point.
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    dead_point_margin: f64,
}

impl ModelArgs {
    fn spec(&self) -> FrcSpec {
        FrcSpec {
            label: "frc".into(),
            inerter: match self.inerter {
                InerterArg::Crank => InerterChoice::Crank,
                InerterArg::Classic => InerterChoice::Classic,
                InerterArg::None => InerterChoice::None,
            },
            mu_in: self.mu_in,
            xi: self.xi,
            l_ratio: self.l_ratio,
            xb0_ratio: self.xb0_ratio,
            fe: self.fe,
            excitation: match self.excitation {
                ExcitationArg::Force => frc::Excitation::Force,
                ExcitationArg::Base => frc::Excitation::Base,
            },
            omega_min: self.omega_min,
            omega_max: self.omega_max,
            dead_point_margin: self.dead_point_margin,
            ..FrcSpec::default()
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum CoordinateArg {
    Y,
    Phi,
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
    /// Harmonics: a number >= 1 or "auto".
    #[arg(long, default_value = "auto")]
    harmonics: String,
    /// Tolerance of --harmonics auto (share of the top half of the harmonics).
    #[arg(long, default_value_t = 1e-7, allow_negative_numbers = true)]
    harmonics_tol: f64,
    /// An extra starting point OMEGA:AMPLITUDE (guess y = AMPLITUDE cos(Omega tau)); repeatable.
    /// With --coordinate phi: OMEGA:PHI0[:DPHI0] (phi(0) and dphi/dtheta(0)).
    #[arg(long, value_name = "OMEGA:AMPLITUDE")]
    start: Vec<String>,
    /// Coordinate: y (the slider, eq 32) or phi (the crank angle, which goes over the dead
    /// points; force excitation, with --method hb or shooting).
    #[arg(long, value_enum, default_value = "y")]
    coordinate: CoordinateArg,
    /// With --coordinate phi: whole crank turns per forcing period (0 swings back, 1 turns).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    turns: i32,
    /// With --coordinate phi: forcing periods per response period (2 for a period-doubled
    /// response; needs --start, e.g. a sweep's q0:dq0).
    #[arg(long, default_value_t = 1)]
    cycle: usize,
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
    /// RK4 steps per forcing period.
    #[arg(long, default_value_t = 200)]
    steps_per_period: usize,
    /// Relative tolerance of the adaptive integrator.
    #[arg(long, default_value_t = 1e-9, allow_negative_numbers = true)]
    rtol: f64,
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

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    Hb,
    Shooting,
}

impl FrcArgs {
    fn spec(&self) -> Result<FrcSpec> {
        let harmonics = if self.harmonics == "auto" {
            HarmonicsChoice::default()
        } else {
            match self.harmonics.parse::<usize>() {
                Ok(h) if h >= 1 => HarmonicsChoice::Fixed(h),
                _ => anyhow::bail!(
                    "`--harmonics` = {} is outside the allowed range: a whole number >= 1 or \"auto\"",
                    self.harmonics
                ),
            }
        };
        let mut starts = Vec::new();
        for s in &self.start {
            let parts: Vec<Option<f64>> =
                s.split(':').map(|p| p.trim().parse::<f64>().ok()).collect();
            match parts.as_slice() {
                [Some(omega), Some(amplitude)] => starts.push(StartPoint {
                    omega: *omega,
                    amplitude: *amplitude,
                    sine: 0.0,
                }),
                [Some(omega), Some(amplitude), Some(sine)] => starts.push(StartPoint {
                    omega: *omega,
                    amplitude: *amplitude,
                    sine: *sine,
                }),
                _ => anyhow::bail!(
                    "`--start` = {s} is not of the form OMEGA:AMPLITUDE or OMEGA:AMPLITUDE:SINE (numbers)"
                ),
            }
        }
        Ok(FrcSpec {
            method: match self.method {
                MethodArg::Hb => Method::Hb,
                MethodArg::Shooting => Method::Shooting,
            },
            harmonics,
            harmonics_tol: self.harmonics_tol,
            starts,
            coordinate: match self.coordinate {
                CoordinateArg::Y => frc::Coordinate::Y,
                CoordinateArg::Phi => frc::Coordinate::Phi,
            },
            turns: self.turns,
            cycle: self.cycle,
            ..self.model.spec()
        })
    }
}

impl SweepArgs {
    fn options(&self) -> SweepOptions {
        SweepOptions {
            omega_min: self.model.omega_min,
            omega_max: self.model.omega_max,
            omega_step: self.omega_step,
            direction: match self.direction {
                DirectionArg::Up => Direction::Up,
                DirectionArg::Down => Direction::Down,
            },
            start: match self.start {
                StartArg::Continue => Start::Continue,
                StartArg::Rest => Start::Rest,
            },
            integrator: match self.integrator {
                IntegratorArg::Rk4 => Integrator::Rk4 {
                    steps_per_period: self.steps_per_period,
                },
                IntegratorArg::Adaptive => Integrator::Adaptive { rtol: self.rtol },
            },
            dead_point_margin: self.model.dead_point_margin,
            ..SweepOptions::default()
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Frc(args) => {
            let spec = args.spec()?;
            let resp = spec.run()?;
            if let Some(dir) = &args.out {
                for p in frc::write_response(&resp, dir, "frc")? {
                    eprintln!("wrote {}", p.display());
                }
            }
            if args.json {
                println!("{}", serde_json::to_string_pretty(&resp.summary())?);
            } else {
                for (i, b) in resp.branches.iter().enumerate() {
                    println!(
                        "branch {i}: {} points, H = {}, ends: {:?} ({})",
                        b.points.len(),
                        b.harmonics,
                        b.end_reason,
                        b.end_message
                    );
                    for e in &b.events {
                        println!(
                            "  {:?} at Omega = {:.10}, TR = {:.6}, y in [{:.6}, {:.6}], stable after: {}",
                            e.kind, e.omega, e.tr, e.y_min, e.y_max, e.stable_after
                        );
                    }
                }
            }
        }
        Command::Sweep(args) => {
            let spec = args.model.spec();
            let iso = spec.isolator()?;
            let res = match (spec.excitation, args.coordinate) {
                (frc::Excitation::Force, CoordinateArg::Y) => sweep::sweep(&iso, &args.options())?,
                (frc::Excitation::Force, CoordinateArg::Phi) => sweep::sweep(
                    &crank_inerter::model::CrankAngleIsolator::new(&iso)?,
                    &args.options(),
                )?,
                (frc::Excitation::Base, CoordinateArg::Y) => sweep::sweep(
                    &crank_inerter::model::BaseExcited::new(&iso, spec.fe)?,
                    &args.options(),
                )?,
                (frc::Excitation::Base, CoordinateArg::Phi) => anyhow::bail!(
                    "`--coordinate` = phi is outside the allowed range: the crank angle takes force excitation only"
                ),
            };
            if let Some(dir) = &args.out {
                study::output::write_csv(&dir.join("sweep.csv"), &res.points)?;
                study::output::write_json(&dir.join("sweep.json"), &res)?;
            }
            if args.json {
                println!("{}", serde_json::to_string_pretty(&res)?);
            } else {
                println!("{} frequencies, ends: {:?}", res.points.len(), res.end);
                for j in &res.jumps {
                    println!(
                        "  jump from Omega = {:.4} (TR {:.4}) to Omega = {:.4} (TR {:.4})",
                        j.omega_from, j.tr_from, j.omega_to, j.tr_to
                    );
                }
            }
        }
        Command::Study {
            spec,
            out,
            shard,
            merge,
        } => {
            let s = study::StudyFile::read(&spec)?;
            let written = match (&s, shard, merge) {
                (study::StudyFile::DesignSpace(d, path), shard, merge)
                    if shard.is_some() || merge =>
                {
                    let mode = match shard {
                        Some(text) => {
                            let (k, n) =
                                design_space::parse_shard(&text).map_err(anyhow::Error::msg)?;
                            design_space::SpaceMode::Shard(k, n)
                        }
                        None => design_space::SpaceMode::Merge,
                    };
                    let bar = progress(if merge { 0 } else { s.work() });
                    let r = design_space::run_design_space(d, path, &out, mode, &|| bar.inc(1));
                    bar.finish_and_clear();
                    r
                }
                (_, Some(_), _) | (_, _, true) => {
                    anyhow::bail!("--shard and --merge apply to design-space studies only")
                }
                _ => {
                    let bar = progress(s.work());
                    let r = s.run(&out, &|| bar.inc(1));
                    bar.finish_and_clear();
                    r
                }
            }
            .with_context(|| format!("running the study {}", spec.display()))?;
            for p in written {
                println!("wrote {}", p.display());
            }
        }
        Command::Identify {
            data,
            r,
            l,
            flywheel_mass,
            flywheel_radius,
            x_b0_guess,
            half_window,
            json,
        } => {
            let text = std::fs::read_to_string(&data)
                .with_context(|| format!("reading {}", data.display()))?;
            let d = identify::TestData::from_csv(&text, &data.display().to_string())?;
            let opts = identify::IdentifyOptions {
                r,
                l,
                flywheel_mass,
                flywheel_radius,
                x_b0_guess,
                half_window,
            };
            let fit = identify::identify(&d, &opts)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&fit)?);
            } else {
                println!(
                    "x_B0 = {:.4} +- {:.4} mm\nI_m0 = {:.5e} +- {:.2e} kg m^2\nf_c  = {:.4} +- {:.4} N\nrms residual {:.4} N over {} samples ({} iterations{})",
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
                        "; velocity and acceleration from the displacement"
                    } else {
                        ""
                    }
                );
            }
        }
        Command::Optimise { spec, out } => {
            let s: design::DesignSpec = study::read_spec(&spec)?;
            let bar = progress((s.optimiser.starts * s.optimiser.sqp.max_iterations) as u64);
            let result = design::run_design(&s, &out, &|| bar.inc(1));
            bar.finish_and_clear();
            let (summary, written) =
                result.with_context(|| format!("optimising {}", spec.display()))?;
            let d = &summary.design;
            println!(
                "optimum: r = {:.2} mm, l = {:.2} mm, R = {:.2} mm, m0 = {:.3} kg, x_B0 = {:.2} mm",
                1e3 * d.r,
                1e3 * d.l,
                1e3 * d.flywheel_radius,
                d.m0,
                1e3 * d.x_b0
            );
            println!(
                "peak TR {:.4} (baseline {:.4}, classic inerter {:.4}); active: {}; {} iterations, {} evaluations, {:.1} s",
                summary.peak_tr,
                summary.baseline_peak_tr,
                summary.classic_peak_tr,
                summary.active.join(", "),
                summary.iterations,
                summary.evaluations,
                summary.seconds
            );
            println!(
                "shooting re-evaluation: peak TR {:.6}, limits {}",
                summary.shooting_check.peak_tr,
                if summary.shooting_check.satisfies_limits {
                    "met"
                } else {
                    "NOT met"
                }
            );
            let sw = &summary.sweep_check;
            for (name, r) in [("up", &sw.up), ("down", &sw.down)] {
                println!(
                    "sweep {name} over [{:.3}, {:.3}] Hz: max TR {:.4}, jumps {:?} Hz{}",
                    sw.range_hz[0],
                    sw.range_hz[1],
                    r.max_tr,
                    r.jumps_hz,
                    r.dead_point_at_hz.map_or(String::new(), |f| format!(
                        "; reached the dead-point margin at {f:.4} Hz"
                    ))
                );
            }
            for p in written {
                println!("wrote {}", p.display());
            }
        }
        Command::Loops { spec, out } => {
            let s: loops::LoopsSpec = study::read_spec(&spec)?;
            let written = loops::run(&s, &out)
                .with_context(|| format!("running the loops study {}", spec.display()))?;
            for p in written {
                println!("wrote {}", p.display());
            }
        }
        Command::Table2 { json } => {
            let t = table2::compute()?;
            if json {
                println!("{}", serde_json::to_string_pretty(&t)?);
            } else {
                print!("{}", table2::render_text(&t));
            }
        }
    }
    Ok(())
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
