//! Studies: TOML specifications in `studies/` turned into results, data files and figures.
//!
//! ```
//! use crank_inerter::study::frc::FrcSpec;
//! use crank_inerter::study::{error_chain, parse_spec};
//!
//! // A frequency-response study as a TOML table; a key out of range is refused before any work,
//! // with the key and the allowed range named.
//! let bad: FrcSpec = parse_spec("xi = -1.0", "example.toml".as_ref()).unwrap();
//! let err = error_chain(&bad.validate().unwrap_err());
//! assert!(err.contains("xi"));
//! ```

pub mod bifurcation;
pub mod crank_check;
pub mod design;
pub mod design_figure;
pub mod design_space;
pub mod draw;
pub mod families;
pub mod frc;
pub mod frc_figure;
pub mod loops;
pub mod methods;
pub mod output;
pub mod peers;
mod phi_check;
pub mod reachability;
pub mod rig;
pub mod sweep;
pub mod system_design;
pub mod systems;
pub mod table;
pub mod table2;
pub mod tolerance;

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::model::ModelError;
use crate::plot::PlotError;

/// Errors of the study layer: reading specs, invalid parameters, solvers that could not start,
/// writing results. Each variant's message names where; a wrapped error's own message follows
/// it in the chain (`{:#}` in the binary), so no text is said twice.
#[derive(Debug, Error)]
pub enum StudyError {
    /// The study file could not be read.
    #[error("reading {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The study file is not valid TOML for this study (unknown key, wrong type, missing key).
    #[error("{path}: {message}")]
    Spec {
        /// The file.
        path: PathBuf,
        /// What the parser said, naming the key and its line.
        message: String,
    },
    /// A key's value is outside what can give a meaningful answer.
    #[error("`{key}` = {value} is outside the allowed range: {allowed}")]
    Invalid {
        /// The key, with its place (`curves[1].fe`).
        key: String,
        /// Its value as written.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A file that a key names could not be read or is not what the key takes.
    #[error("the file that `{key}` names")]
    KeyFile {
        /// The key, with its place (`curves[1].system`).
        key: String,
        /// Why (reading or parsing it).
        #[source]
        source: Box<StudyError>,
    },
    /// An error in a study file (the file named, the error after it).
    #[error("{path}")]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong in it.
        #[source]
        source: Box<StudyError>,
    },
    /// A model parameter is invalid.
    #[error("{context}")]
    Model {
        /// Where in the study the parameter sits.
        context: String,
        /// The model's complaint.
        #[source]
        source: ModelError,
    },
    /// A solver could not start (a failure along a branch is a result, not an error).
    #[error("{context}")]
    Solver {
        /// Which computation.
        context: String,
        /// The solver's error.
        #[source]
        source: SolverError,
    },
    /// A result file would land outside the output folder.
    #[error("the result file {path:?} would lie outside the output folder")]
    OutsideOutput {
        /// The offending relative path.
        path: PathBuf,
    },
    /// A result would hold a non-finite number (the inputs overflow the model).
    #[error("the result {path} would hold a non-finite value (column `{column}`, row {row}): the inputs overflow the model; give smaller values")]
    NonFinite {
        /// The file, relative to the output folder.
        path: PathBuf,
        /// The column's name.
        column: String,
        /// The data row (1 = the first after the header).
        row: usize,
    },
    /// Two results of one command would be written to the same file.
    #[error("two results would be written to {path} (give them different names or labels)")]
    DuplicateOutput {
        /// The file.
        path: PathBuf,
    },
    /// Writing a result file failed.
    #[error("writing {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Encoding a CSV or JSON result failed.
    #[error("encoding {path}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// The encoder's error.
        #[source]
        source: Box<output::EncodeError>,
    },
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// The solver errors a study passes on.
#[derive(Debug, Error)]
pub enum SolverError {
    /// Harmonic balance.
    #[error(transparent)]
    Hb(#[from] crate::hb::HbError),
    /// Shooting.
    #[error(transparent)]
    Shooting(#[from] crate::shooting::ShootingError),
    /// Time-integration sweeps.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
    /// The design optimiser.
    #[error(transparent)]
    Optimise(#[from] crate::optimise::OptimiseError),
    /// Identification.
    #[error(transparent)]
    Identify(#[from] crate::identify::IdentifyError),
    /// A model built along the way.
    #[error(transparent)]
    Model(#[from] ModelError),
}

impl StudyError {
    /// The message with every cause after it ("a: b: c").
    pub fn chain(&self) -> String {
        error_chain(self)
    }

    /// A solver error with its context.
    pub fn solver(context: impl Into<String>, source: impl Into<SolverError>) -> Self {
        StudyError::Solver {
            context: context.into(),
            source: source.into(),
        }
    }

    /// A model error with its context.
    pub fn model(context: impl Into<String>, source: ModelError) -> Self {
        StudyError::Model {
            context: context.into(),
            source,
        }
    }

    /// A key out of range.
    pub fn invalid(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: impl Into<String>,
    ) -> Self {
        StudyError::Invalid {
            key: key.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// This error, placed at `prefix` in the study (`curves[1]`): a key gains the prefix, any
    /// other error names it as context.
    pub fn at(self, prefix: &str) -> Self {
        match self {
            StudyError::Invalid {
                key,
                value,
                allowed,
            } => StudyError::Invalid {
                key: format!("{prefix}.{key}"),
                value,
                allowed,
            },
            StudyError::Model { context, source } => StudyError::Model {
                context: format!("{prefix} ({context})"),
                source,
            },
            StudyError::KeyFile { key, source } => StudyError::KeyFile {
                key: format!("{prefix}.{key}"),
                source,
            },
            StudyError::Solver { context, source } => StudyError::Solver {
                context: format!("{prefix} ({context})"),
                source,
            },
            e => e,
        }
    }

    /// This error, said to be in the file `path`.
    pub fn in_file(self, path: &Path) -> Self {
        match self {
            e @ (StudyError::Spec { .. } | StudyError::Read { .. } | StudyError::InFile { .. }) => {
                e
            }
            e => StudyError::InFile {
                path: path.to_owned(),
                source: Box::new(e),
            },
        }
    }
}

/// A study file for `crank study`, chosen by its `kind` key.
#[derive(Debug, Clone)]
pub enum StudyFile {
    /// Frequency responses of several isolators in one figure (Fig. 15).
    FrequencyResponses(frc::Fig15Spec),
    /// One response by HB, shooting and sweeps in one figure.
    Methods(methods::MethodsSpec),
    /// Work-precision comparison of the solvers.
    WorkPrecision(methods::WorkPrecisionSpec),
    /// Design optimisation (written into `<out>/<name>/`).
    Design(Box<design::DesignSpec>),
    /// Design-space map (with the path of its file, against which `problem` is resolved).
    DesignSpace(design_space::DesignSpaceSpec, PathBuf),
    /// Two-parameter bifurcation map.
    Bifurcation(bifurcation::BifurcationSpec),
    /// Frequency responses of mechanical networks, one panel per quantity.
    Systems(systems::SystemsSpec),
    /// The design of a mechanical network's parameters.
    SystemDesign(Box<system_design::SystemDesignSpec>),
}

/// Just the `kind` key of a study file.
#[derive(serde::Deserialize)]
struct KindOnly {
    kind: Option<toml::Value>,
}

/// The kinds `crank study` runs.
pub const KINDS: [&str; 8] = [
    "frequency_responses",
    "methods",
    "work_precision",
    "design",
    "design_space",
    "bifurcation_map",
    "system_responses",
    "system_design",
];

/// The `kind` of a study file's text (None if it has none).
fn kind_of(text: &str, path: &Path) -> Result<Option<String>, StudyError> {
    let kind: KindOnly = parse_spec(text, path)?;
    match kind.kind {
        None => Ok(None),
        Some(toml::Value::String(k)) => Ok(Some(k)),
        Some(other) => Err(StudyError::Invalid {
            key: "kind".into(),
            value: other.to_string(),
            allowed: format!("one of the words {KINDS:?}"),
        }
        .in_file(path)),
    }
}

/// A path written in a study file, taken relative to that file's folder.
fn relative_to(study: &Path, p: PathBuf) -> PathBuf {
    if p.is_absolute() {
        p
    } else {
        study.parent().unwrap_or(Path::new(".")).join(p)
    }
}

fn read_text(path: &Path) -> Result<String, StudyError> {
    std::fs::read_to_string(path).map_err(|source| StudyError::Read {
        path: path.to_owned(),
        source,
    })
}

impl StudyFile {
    /// Reads a study file: its `kind` picks the spec, which is then parsed with every key checked
    /// (so an error names the key and its line) and validated as a whole before any work.
    pub fn read(path: &Path) -> Result<Self, StudyError> {
        let text = read_text(path)?;
        let kind = kind_of(&text, path)?;
        let study = match kind.as_deref() {
            Some("frequency_responses") => StudyFile::FrequencyResponses(parse_spec(&text, path)?),
            Some("methods") => StudyFile::Methods(parse_spec(&text, path)?),
            Some("work_precision") => {
                let mut s: methods::WorkPrecisionSpec = parse_spec(&text, path)?;
                s.peers = s.peers.map(|p| relative_to(path, p));
                StudyFile::WorkPrecision(s)
            }
            Some("design") => StudyFile::Design(Box::new(parse_spec(&text, path)?)),
            Some("bifurcation_map") => StudyFile::Bifurcation(parse_spec(&text, path)?),
            Some("system_responses") => StudyFile::Systems(parse_spec(&text, path)?),
            Some("system_design") => StudyFile::SystemDesign(Box::new(parse_spec(&text, path)?)),
            Some("design_space") => {
                StudyFile::DesignSpace(parse_spec(&text, path)?, path.to_owned())
            }
            other => {
                let loops = other.is_none() && text.contains("samples_per_cycle");
                return Err(StudyError::Invalid {
                    key: "kind".into(),
                    value: other.map_or("(missing)".into(), |k| format!("{k:?}")),
                    allowed: if loops {
                        format!("one of {KINDS:?} (this file looks like a loops study: run it with `crank loops --spec FILE`)")
                    } else {
                        format!("one of {KINDS:?}")
                    },
                }
                .in_file(path));
            }
        };
        study.validate().map_err(|e| e.in_file(path))?;
        Ok(study)
    }

    /// Reads a design study for `crank optimise`: a file of another kind is named as such.
    pub fn read_design(path: &Path) -> Result<design::DesignSpec, StudyError> {
        let text = read_text(path)?;
        match kind_of(&text, path)?.as_deref() {
            None | Some("design") => {}
            Some(other) => {
                return Err(StudyError::Invalid {
                    key: "kind".into(),
                    value: format!("{other:?}"),
                    allowed: "\"design\": `crank optimise` takes a design study (run this file with `crank study`)".into(),
                }
                .in_file(path))
            }
        }
        let spec: design::DesignSpec = parse_spec(&text, path)?;
        spec.validate().map_err(|e| e.in_file(path))?;
        Ok(spec)
    }

    /// Checks every key of the study before any work.
    pub fn validate(&self) -> Result<(), StudyError> {
        match self {
            StudyFile::FrequencyResponses(s) => s.validate(),
            StudyFile::Methods(s) => s.validate(),
            StudyFile::WorkPrecision(s) => s.validate(),
            StudyFile::Design(s) => s.validate(),
            StudyFile::DesignSpace(s, path) => s.resolve(path).map(|_| ()),
            StudyFile::Bifurcation(s) => s.validate(),
            StudyFile::Systems(s) => s.validate(),
            StudyFile::SystemDesign(s) => s.validate(),
        }
    }

    /// Runs the study, writing into `out`; returns the files written. `tick` is called as work
    /// is done (design studies: after each SQP iteration or grid cell), for a progress bar.
    pub fn run(&self, out: &Path, tick: &(dyn Fn() + Sync)) -> Result<Vec<PathBuf>, StudyError> {
        match self {
            StudyFile::FrequencyResponses(s) => frc::run_fig15(s, out).map(|(_, w)| w),
            StudyFile::Methods(s) => methods::run_methods(s, out),
            StudyFile::WorkPrecision(s) => methods::run_work_precision(s, out),
            StudyFile::Design(s) => design::run_design(s, &s.study_dir(out), tick).map(|(_, w)| w),
            StudyFile::DesignSpace(s, path) => {
                design_space::run_design_space(s, path, out, design_space::SpaceMode::All, tick)
            }
            StudyFile::Bifurcation(s) => bifurcation::run(s, out),
            StudyFile::Systems(s) => systems::run(s, out),
            StudyFile::SystemDesign(s) => system_design::run(s, out, tick),
        }
    }

    /// Units of work `run` reports through `tick` (0 when it reports none).
    pub fn work(&self) -> u64 {
        match self {
            StudyFile::Design(s) => (s.optimiser.starts * s.optimiser.sqp.max_iterations) as u64,
            StudyFile::DesignSpace(s, _) => (s.x.cells * s.y.cells) as u64,
            StudyFile::SystemDesign(s) => {
                (s.optimiser.starts * s.optimiser.sqp.max_iterations) as u64
            }
            _ => 0,
        }
    }
}

/// An error's message with every cause after it ("a: b: c"), for data files and messages.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}

/// Reads and parses a TOML study file, rejecting unknown keys and wrong types.
pub fn read_spec<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, StudyError> {
    let text = std::fs::read_to_string(path).map_err(|source| StudyError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_spec(&text, path)
}

/// Parses TOML text as a study spec; `path` is used in messages only.
pub fn parse_spec<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
) -> Result<T, StudyError> {
    toml::from_str(text).map_err(|e| StudyError::Spec {
        path: path.to_owned(),
        message: e.to_string(),
    })
}
