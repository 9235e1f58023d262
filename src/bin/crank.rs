//! The `crank` command: reproduce the paper's figures and tables, trace frequency responses.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use crank_inerter::study::{self, loops, table2};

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
    /// Table 2: inertance and negative stiffness at X = 11, 12, 13 mm beside the paper's values.
    Table2 {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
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
