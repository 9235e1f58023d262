//! Studies: TOML specifications in `studies/` turned into results, data files and figures.

pub mod bifurcation;
pub mod crank_check;
pub mod design;
pub mod design_space;
pub mod frc;
pub mod loops;
pub mod methods;
pub mod output;
pub mod table2;

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::model::ModelError;
use crate::plot::PlotError;

/// Errors of the study layer: reading specs, invalid parameters, writing results.
#[derive(Debug, Error)]
pub enum StudyError {
    /// The study file could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The study file is not valid TOML for this study (unknown key, wrong type, missing key).
    #[error("{path}: {message}")]
    Spec {
        /// The file.
        path: PathBuf,
        /// What the parser said, naming the key.
        message: String,
    },
    /// A parameter of the study is invalid.
    #[error("{context}: {source}")]
    Model {
        /// Where in the study the parameter sits.
        context: String,
        /// The model's complaint.
        source: ModelError,
    },
    /// A solver could not start (a failure along a branch is a result, not an error).
    #[error("{context}: {message}")]
    Solver {
        /// Which computation.
        context: String,
        /// The solver's message.
        message: String,
    },
    /// Writing a result file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Encoding a CSV or JSON result failed.
    #[error("encoding {path}: {message}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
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
    /// Two-parameter bifurcation map (with the path of its file, for messages).
    Bifurcation(bifurcation::BifurcationSpec, PathBuf),
}

/// Just the `kind` key of a study file.
#[derive(serde::Deserialize)]
struct KindOnly {
    kind: Option<String>,
}

impl StudyFile {
    /// Reads a study file: its `kind` picks the spec, which is then parsed with every key checked
    /// (so an error names the key and its line).
    pub fn read(path: &Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::Read {
            path: path.to_owned(),
            source,
        })?;
        let kind: KindOnly = parse_spec(&text, path)?;
        match kind.kind.as_deref() {
            Some("frequency_responses") => Ok(StudyFile::FrequencyResponses(parse_spec(&text, path)?)),
            Some("methods") => Ok(StudyFile::Methods(parse_spec(&text, path)?)),
            Some("work_precision") => Ok(StudyFile::WorkPrecision(parse_spec(&text, path)?)),
            Some("design") => Ok(StudyFile::Design(Box::new(parse_spec(&text, path)?))),
            Some("bifurcation_map") => Ok(StudyFile::Bifurcation(
                parse_spec(&text, path)?,
                path.to_owned(),
            )),
            Some("design_space") => Ok(StudyFile::DesignSpace(
                parse_spec(&text, path)?,
                path.to_owned(),
            )),
            other => Err(StudyError::Spec {
                path: path.to_owned(),
                message: format!(
                    "`kind` = {other:?} is not one of \"frequency_responses\", \"methods\", \"work_precision\", \"design\", \"design_space\", \"bifurcation_map\""
                ),
            }),
        }
    }

    /// Runs the study, writing into `out`; returns the files written. `tick` is called as work
    /// is done (design studies: after each SQP iteration or grid cell), for a progress bar.
    pub fn run(&self, out: &Path, tick: &(dyn Fn() + Sync)) -> Result<Vec<PathBuf>, StudyError> {
        match self {
            StudyFile::FrequencyResponses(s) => frc::run_fig15(s, out).map(|(_, w)| w),
            StudyFile::Methods(s) => methods::run_methods(s, out),
            StudyFile::WorkPrecision(s) => methods::run_work_precision(s, out),
            StudyFile::Design(s) => design::run_design(s, &out.join(&s.name), tick).map(|(_, w)| w),
            StudyFile::DesignSpace(s, path) => {
                design_space::run_design_space(s, path, out, design_space::SpaceMode::All, tick)
            }
            StudyFile::Bifurcation(s, path) => bifurcation::run(s, path, out),
        }
    }

    /// Units of work `run` reports through `tick` (0 when it reports none).
    pub fn work(&self) -> u64 {
        match self {
            StudyFile::Design(s) => (s.optimiser.starts * s.optimiser.sqp.max_iterations) as u64,
            StudyFile::DesignSpace(s, _) => (s.x.cells * s.y.cells) as u64,
            _ => 0,
        }
    }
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
