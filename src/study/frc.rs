//! Frequency-response studies: one isolator's response by a chosen method (`crank frc`), and the
//! Fig. 15 comparison of several isolators (`crank study studies/fig15.toml`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::output::{check_name, OutputSet};
use super::sweep::SweepSpec;
use super::StudyError;
use crate::hb::{self, FrcRequest, Harmonics, HbOptions, StartPoint};
use crate::model::network::{Network, SystemAddition, SystemSpec};
use crate::model::{classic_transmissibility, NondimIsolator};
use crate::numeric::Num;
use crate::response::FrequencyResponse;
use crate::sweep::{Direction, SweepResult};
use std::collections::BTreeMap;

/// Which inerter the isolator has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InerterChoice {
    /// The crank inerter (eq 32).
    #[default]
    Crank,
    /// A classic inerter of constant inertance mu_in.
    Classic,
    /// No inerter.
    None,
}

/// Which periodic solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Harmonic balance with AFT and pseudo-arclength continuation.
    #[default]
    Hb,
    /// Single shooting with Dopri5 and Floquet multipliers, same continuation.
    Shooting,
}

/// Harmonics as written in a study or on the command line: a number or "auto".
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum HarmonicsChoice {
    /// A fixed number.
    Fixed(usize),
    /// "auto".
    Auto(AutoWord),
}

/// The word "auto".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoWord {
    /// Choose H for the tolerance.
    Auto,
}

impl<'de> Deserialize<'de> for HarmonicsChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        const EXPECTED: &str = "a whole number in [1, 1024] or \"auto\"";
        impl serde::de::Visitor<'_> for Visitor {
            type Value = HarmonicsChoice;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(EXPECTED)
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Self::Value, E> {
                usize::try_from(v)
                    .map(HarmonicsChoice::Fixed)
                    .map_err(|_| E::custom(format!("{v} is outside the allowed range: {EXPECTED}")))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Self::Value, E> {
                match u64::try_from(v) {
                    Ok(u) => self.visit_u64(u),
                    Err(_) => Err(E::custom(format!(
                        "{v} is outside the allowed range: {EXPECTED}"
                    ))),
                }
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                if v == "auto" {
                    Ok(HarmonicsChoice::Auto(AutoWord::Auto))
                } else {
                    Err(E::custom(format!(
                        "{v:?} is outside the allowed range: {EXPECTED}"
                    )))
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

impl Default for HarmonicsChoice {
    fn default() -> Self {
        HarmonicsChoice::Auto(AutoWord::Auto)
    }
}

/// The coordinate of the equation of motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coordinate {
    /// The slider displacement Y (eq 32), singular at the dead points.
    #[default]
    Y,
    /// The crank angle phi ([`crate::model::CrankAngleIsolator`]), regular there.
    Phi,
}

/// What drives the isolator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Excitation {
    /// A harmonic force on the mass (eq 32).
    #[default]
    Force,
    /// Harmonic motion of the base ([`crate::model::BaseExcited`]).
    Base,
}

/// One frequency-response computation, non-dimensional (eq 32), with defaults from Fig. 15.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrcSpec {
    /// Legend label.
    pub label: String,
    /// The inerter.
    pub inerter: InerterChoice,
    /// Nominal inertance-to-mass ratio mu_in.
    pub mu_in: f64,
    /// Damping ratio xi.
    pub xi: f64,
    /// L = l / r.
    pub l_ratio: f64,
    /// X_B0 = x_B0 / r.
    pub xb0_ratio: f64,
    /// F_e = f_e / (k r); for base excitation the base amplitude U = u_g / r.
    pub fe: f64,
    /// Force on the mass (eq 32) or harmonic base motion (TR is then the absolute displacement
    /// transmissibility).
    pub excitation: Excitation,
    /// Coordinate: the slider displacement Y (eq 32) or the crank angle phi (goes over the dead
    /// points; force excitation).
    pub coordinate: Coordinate,
    /// Crank-angle responses only: whole crank turns per forcing period (0 swings back; 1 turns
    /// once, traced from `starts` with amplitude = phi(0) and sine = dphi/dtheta(0)).
    pub turns: i32,
    /// Crank-angle responses only: forcing periods per response period (1; 2 or more for a
    /// subharmonic response, traced from `starts` such as a sweep's q0, dq0).
    pub cycle: usize,
    /// Lower end of the Omega range.
    pub omega_min: f64,
    /// Upper end of the Omega range.
    pub omega_max: f64,
    /// Solver.
    pub method: Method,
    /// Harmonics for HB.
    pub harmonics: HarmonicsChoice,
    /// HB only: stability by Hill's method ("hill", the default) or by the monodromy along the
    /// orbit ("monodromy").
    pub stability: hb::StabilityMethod,
    /// Tolerance of the automatic choice of H (share of the top half of the harmonics).
    pub harmonics_tol: f64,
    /// Dead-point margin as a fraction of the crank radius.
    pub dead_point_margin: f64,
    /// Largest continuation step (arclength in coefficients and Omega); smaller draws smoother.
    pub max_step: f64,
    /// Extra starting points, e.g. `[{ omega = 0.7, amplitude = 1.0 }]` for an upper branch.
    pub starts: Vec<StartPoint>,
    /// Switch branches (default false): at every located branch point, the other branch
    /// through it (and at theirs, at most 16; in Y and in the crank angle); then, in Y, at every
    /// located period doubling the branch of twice the period, and at theirs (to period 4),
    /// each traced until it comes back onto the orbit it doubled. By HB or shooting.
    pub switch: bool,
    /// A mechanical network instead of the isolator above: a system file's path (relative to
    /// the working directory) or an inline `[system]` table ([`crate::model::network`]). The
    /// isolator's own keys are then not used.
    pub system: Option<SystemSource>,
    /// Values for the system's named parameters (e.g. from `--mu-in`).
    pub parameters: BTreeMap<String, f64>,
    /// Nodes, elements and outputs added to the system (a device on a structure).
    pub add: SystemAddition,
    /// Trace the starts at once ([`crate::periodic::StartOrder::AtOnce`]; default false, in
    /// turn): set by `crank frc`, where someone waits for one response. Not a study key: a
    /// study's curves run in parallel already.
    #[serde(skip)]
    pub starts_at_once: bool,
}

/// Where a system comes from: a path (a string) or an inline table.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum SystemSource {
    /// A system file.
    Path(PathBuf),
    /// An inline table.
    Inline(Box<SystemSpec>),
}

impl<'de> Deserialize<'de> for SystemSource {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = SystemSource;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a system file's path (a string) or a system table")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<SystemSource, E> {
                Ok(SystemSource::Path(PathBuf::from(v)))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<SystemSource, A::Error> {
                let spec =
                    SystemSpec::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(SystemSource::Inline(Box::new(spec)))
            }
        }
        d.deserialize_any(Visit)
    }
}

impl SystemSource {
    /// The system's spec.
    pub fn spec(&self) -> Result<SystemSpec, StudyError> {
        match self {
            SystemSource::Path(p) => super::read_spec(p),
            SystemSource::Inline(s) => Ok((**s).clone()),
        }
    }
}

impl Default for FrcSpec {
    fn default() -> Self {
        Self {
            label: String::new(),
            inerter: InerterChoice::Crank,
            mu_in: 0.5,
            xi: 0.02,
            l_ratio: 10.0,
            xb0_ratio: 10.0,
            fe: 0.05,
            excitation: Excitation::Force,
            coordinate: Coordinate::Y,
            turns: 0,
            cycle: 1,
            omega_min: 0.1,
            omega_max: 10.0,
            method: Method::Hb,
            harmonics: HarmonicsChoice::default(),
            stability: hb::StabilityMethod::Hill,
            harmonics_tol: crate::hb::DEFAULT_TAIL_TOL,
            dead_point_margin: 0.01,
            max_step: 0.2,
            starts: Vec::new(),
            switch: false,
            system: None,
            parameters: BTreeMap::new(),
            add: SystemAddition::default(),
            starts_at_once: false,
        }
    }
}

/// The Omega range every command accepts: below it a period spans more than 6000 time units
/// (integrations and monodromies grow without use), above it the inerter's inertia alone acts.
pub const OMEGA_RANGE: (f64, f64) = (1e-3, 1e3);

/// Checks a frequency range `[lo, hi]` given as the keys `lo_key`, `hi_key`.
pub fn check_omega_range(lo_key: &str, lo: f64, hi_key: &str, hi: f64) -> Result<(), StudyError> {
    let (a, b) = OMEGA_RANGE;
    if !(lo.is_finite() && (a..b).contains(&lo)) {
        return Err(StudyError::invalid(lo_key, Num(lo), "[1e-3, 1e3)"));
    }
    if !(hi.is_finite() && hi > lo && hi <= b) {
        return Err(StudyError::invalid(
            hi_key,
            Num(hi),
            format!("({}, 1e3], above `{lo_key}`", Num(lo)),
        ));
    }
    Ok(())
}

/// Most extra starting points of one response.
pub const MAX_STARTS: usize = 100;

impl FrcSpec {
    /// How messages name this response.
    fn context(&self) -> String {
        if self.label.is_empty() {
            "the frequency response".into()
        } else {
            format!("the frequency response `{}`", self.label)
        }
    }

    /// The isolator, validated (each error names its field).
    pub fn isolator(&self) -> Result<NondimIsolator, StudyError> {
        match self.inerter {
            InerterChoice::Crank => {
                NondimIsolator::crank(self.mu_in, self.xi, self.l_ratio, self.xb0_ratio, self.fe)
            }
            InerterChoice::Classic => NondimIsolator::classic(self.mu_in, self.xi, self.fe),
            InerterChoice::None => NondimIsolator::uncontrolled(self.xi, self.fe),
        }
        .map_err(|source| StudyError::model(self.context(), source))
    }

    /// The system of `system` with `add` appended and its parameters set (None for the
    /// isolator).
    pub fn system_spec(&self) -> Result<Option<SystemSpec>, StudyError> {
        let Some(src) = &self.system else {
            if let Some(k) = self.parameters.keys().next() {
                return Err(StudyError::invalid(
                    "parameters",
                    format!("{{ {k} = ... }}"),
                    "none without a `system` (parameters name a system's numbers)",
                ));
            }
            if !self.add.is_empty() {
                return Err(StudyError::invalid(
                    "add",
                    "{ ... }",
                    "none without a `system` (it adds to a system's nodes and elements)",
                ));
            }
            return Ok(None);
        };
        let mut spec = src.spec().map_err(|e| StudyError::KeyFile {
            key: "system".into(),
            source: Box::new(e),
        })?;
        spec.extend(&self.add);
        spec.set_parameters(&self.parameters)
            .map_err(|e| StudyError::model(format!("{} (its system)", self.context()), e))?;
        Ok(Some(spec))
    }

    /// The network of `system`, its parameters set (None for the isolator).
    pub fn network(&self) -> Result<Option<Network>, StudyError> {
        let Some(spec) = self.system_spec()? else {
            return Ok(None);
        };
        spec.build()
            .map(Some)
            .map_err(|e| StudyError::model(format!("{} (its system)", self.context()), e))
    }

    /// The band, the margin and the starts as a solver's request.
    pub fn request(&self) -> FrcRequest {
        FrcRequest {
            omega_min: self.omega_min,
            omega_max: self.omega_max,
            limit_margin: self.dead_point_margin,
            starts: self.starts.clone(),
        }
    }

    /// Checks every key against what can give a meaningful answer, before any work.
    pub fn validate(&self) -> Result<(), StudyError> {
        check_label("label", &self.label)?;
        if self.network()?.is_some() {
            check_omega_range("omega_min", self.omega_min, "omega_max", self.omega_max)?;
            self.check_system_keys()?;
            self.check_method_keys()?;
            self.hb_options()?;
            return self.check_starts();
        }
        let iso = self.isolator()?;
        check_omega_range("omega_min", self.omega_min, "omega_max", self.omega_max)?;
        check_damped(self.xi)?;
        self.check_applicable()?;
        if !(self.dead_point_margin >= 0.0 && self.dead_point_margin < 0.5) {
            return Err(StudyError::invalid(
                "dead_point_margin",
                Num(self.dead_point_margin),
                "[0, 0.5) (a fraction of the crank radius)",
            ));
        }
        self.hb_options()?;
        self.check_coordinate()?;
        self.check_starts()?;
        self.check_rest(&iso)
    }

    /// The keys of the method and its harmonics: each applies only where it is used.
    fn check_method_keys(&self) -> Result<(), StudyError> {
        let d = Self::default();
        let refuse =
            |key: &str, value: String, why: &str| Err(StudyError::invalid(key, value, why));
        if self.method == Method::Shooting {
            if let HarmonicsChoice::Fixed(h) = self.harmonics {
                return refuse(
                    "harmonics",
                    h.to_string(),
                    "not given with method = \"shooting\" (harmonics are HB's)",
                );
            }
            if self.stability != d.stability {
                return refuse(
                    "stability",
                    "\"monodromy\"".into(),
                    "not given with method = \"shooting\" (its multipliers are the monodromy's)",
                );
            }
        }
        let fixed = matches!(self.harmonics, HarmonicsChoice::Fixed(_));
        if (fixed || self.method == Method::Shooting) && self.harmonics_tol != d.harmonics_tol {
            return refuse("harmonics_tol", Num(self.harmonics_tol).to_string(), "not given with a fixed number of harmonics or with shooting (it steers the automatic choice of H)");
        }
        Ok(())
    }

    /// With a system, the isolator's keys and the crank-angle form do not apply (the system
    /// holds the model: its numbers are set under `parameters`), and the dead-point margin is a
    /// share of each crank inerter's half-stroke.
    fn check_system_keys(&self) -> Result<(), StudyError> {
        let d = Self::default();
        let refuse =
            |key: &str, value: String, why: &str| Err(StudyError::invalid(key, value, why));
        let not_here = "not given with a `system` (the system holds the model: set its numbers under `parameters`)";
        if self.inerter != d.inerter {
            return refuse(
                "inerter",
                format!("{:?}", self.inerter).to_lowercase(),
                not_here,
            );
        }
        if self.excitation != d.excitation {
            return refuse("excitation", "\"base\"".into(), not_here);
        }
        for (key, v, dv) in [
            ("mu_in", self.mu_in, d.mu_in),
            ("xi", self.xi, d.xi),
            ("l_ratio", self.l_ratio, d.l_ratio),
            ("xb0_ratio", self.xb0_ratio, d.xb0_ratio),
            ("fe", self.fe, d.fe),
        ] {
            if v != dv {
                return refuse(key, Num(v).to_string(), not_here);
            }
        }
        if self.coordinate != Coordinate::Y {
            return refuse(
                "coordinate",
                "\"phi\"".into(),
                "\"y\" with a system (the crank angle is a one-node isolator's form)",
            );
        }
        if self.turns != 0 {
            return refuse(
                "turns",
                self.turns.to_string(),
                "0 with a system (whole turns are a crank-angle notion)",
            );
        }
        if self.cycle != 1 {
            return refuse(
                "cycle",
                self.cycle.to_string(),
                "1 with a system (several forcing periods: a one-node isolator in coordinate = \"phi\")",
            );
        }
        if !(self.dead_point_margin >= 0.0 && self.dead_point_margin < 0.5) {
            return refuse(
                "dead_point_margin",
                Num(self.dead_point_margin).to_string(),
                "[0, 0.5) (with a system: a share of each crank inerter's half-stroke)",
            );
        }
        Ok(())
    }

    /// A key that does not apply to the method, the harmonics, the inerter or the coordinate
    /// chosen is an error, not silently ignored. (A key is taken as given when it differs from
    /// its default; a default written out changes nothing and passes.)
    fn check_applicable(&self) -> Result<(), StudyError> {
        self.check_method_keys()?;
        let d = Self::default();
        let refuse =
            |key: &str, value: String, why: &str| Err(StudyError::invalid(key, value, why));
        if self.inerter == InerterChoice::None && !(self.mu_in == d.mu_in || self.mu_in == 0.0) {
            return refuse(
                "mu_in",
                Num(self.mu_in).to_string(),
                "not given with inerter = \"none\" (there is no inertance)",
            );
        }
        if self.inerter != InerterChoice::Crank {
            for (key, v, dv) in [
                ("l_ratio", self.l_ratio, d.l_ratio),
                ("xb0_ratio", self.xb0_ratio, d.xb0_ratio),
            ] {
                if v != dv {
                    return refuse(
                        key,
                        Num(v).to_string(),
                        "not given without a crank inerter (it is the crank's geometry)",
                    );
                }
            }
        }
        if self.coordinate == Coordinate::Phi && self.dead_point_margin != d.dead_point_margin {
            return refuse(
                "dead_point_margin",
                Num(self.dead_point_margin).to_string(),
                "not given with coordinate = \"phi\" (the crank angle goes over the dead points)",
            );
        }
        Ok(())
    }

    /// The coordinate, the turns and the cycle go together.
    fn check_coordinate(&self) -> Result<(), StudyError> {
        let phi = self.coordinate == Coordinate::Phi;
        if phi && self.inerter != InerterChoice::Crank {
            return Err(StudyError::invalid(
                "coordinate",
                "\"phi\"",
                "\"y\" for a classic inerter or none (the crank angle needs a crank inerter)",
            ));
        }
        if phi && self.excitation != Excitation::Force {
            return Err(StudyError::invalid(
                "coordinate",
                "\"phi\"",
                "\"y\" with base excitation (the crank angle takes force excitation)",
            ));
        }
        if phi && self.mu_in <= 0.0 {
            return Err(StudyError::invalid(
                "mu_in",
                Num(self.mu_in),
                "> 0 with coordinate = \"phi\" (the flywheel carries the crank over its dead points)",
            ));
        }
        if !phi && self.turns != 0 {
            return Err(StudyError::invalid(
                "turns",
                self.turns,
                "0 with coordinate = \"y\" (whole turns are a crank-angle notion)",
            ));
        }
        if !(-4..=4).contains(&self.turns) {
            return Err(StudyError::invalid("turns", self.turns, "[-4, 4]"));
        }
        if !phi && self.cycle != 1 {
            return Err(StudyError::invalid(
                "cycle",
                self.cycle,
                "1 with coordinate = \"y\" (several periods: coordinate = \"phi\")",
            ));
        }
        if !(1..=8).contains(&self.cycle) {
            return Err(StudyError::invalid("cycle", self.cycle, "[1, 8]"));
        }
        if phi && (self.turns != 0 || self.cycle != 1) && self.starts.is_empty() {
            return Err(StudyError::invalid(
                "starts",
                "[]",
                "at least one start (omega, amplitude = phi(0), sine = dphi/dtheta(0)) for a turning crank or a subharmonic response",
            ));
        }
        Ok(())
    }

    /// Each start inside the range with a finite guess.
    fn check_starts(&self) -> Result<(), StudyError> {
        if self.starts.len() > MAX_STARTS {
            return Err(StudyError::invalid(
                "starts",
                format!("{} entries", self.starts.len()),
                "at most 100 starts",
            ));
        }
        for (i, st) in self.starts.iter().enumerate() {
            if !(st.omega > self.omega_min && st.omega < self.omega_max) {
                return Err(StudyError::invalid(
                    format!("starts[{i}].omega"),
                    Num(st.omega),
                    format!(
                        "({}, {}), inside the Omega range",
                        Num(self.omega_min),
                        Num(self.omega_max)
                    ),
                ));
            }
            for (key, v) in [("amplitude", st.amplitude), ("sine", st.sine)] {
                if !v.is_finite() || v.abs() > 1e6 {
                    return Err(StudyError::invalid(
                        format!("starts[{i}].{key}"),
                        Num(v),
                        "a finite number of size at most 1e6",
                    ));
                }
            }
        }
        Ok(())
    }

    /// In Y, the rest position must lie clear of the dead-point margin (a branch starts there).
    fn check_rest(&self, iso: &NondimIsolator) -> Result<(), StudyError> {
        if self.coordinate == Coordinate::Phi {
            return Ok(());
        }
        let Some((lo, hi)) = iso.stroke() else {
            return Ok(());
        };
        let m = self.dead_point_margin * 0.5 * (hi - lo);
        if lo + m < 0.0 && 0.0 < hi - m {
            return Ok(());
        }
        let l = self.l_ratio;
        Err(StudyError::invalid(
            "xb0_ratio",
            Num(self.xb0_ratio),
            format!(
                "({}, {}): the rest position Y = 0 lies within dead_point_margin = {} of a dead point",
                Num(l - 1.0 + self.dead_point_margin),
                Num(l + 1.0 - self.dead_point_margin),
                Num(self.dead_point_margin)
            ),
        ))
    }

    /// The harmonic-balance options of the keys (harmonics, stability, max_step), checked.
    pub fn hb_options(&self) -> Result<HbOptions, StudyError> {
        let harmonics = match self.harmonics {
            HarmonicsChoice::Fixed(h) if !(1..=1024).contains(&h) => {
                return Err(StudyError::invalid(
                    "harmonics",
                    h,
                    "a whole number in [1, 1024] or \"auto\"",
                ))
            }
            HarmonicsChoice::Fixed(h) => Harmonics::Fixed(h),
            HarmonicsChoice::Auto(_) => {
                if !(self.harmonics_tol > 0.0 && self.harmonics_tol < 1.0) {
                    return Err(StudyError::invalid(
                        "harmonics_tol",
                        Num(self.harmonics_tol),
                        "(0, 1)",
                    ));
                }
                Harmonics::Auto {
                    tol: self.harmonics_tol,
                    start: 8,
                    max: 256,
                }
            }
        };
        let mut continuation = crate::continuation::ContinuationOptions::default();
        if !(self.max_step.is_finite() && self.max_step >= 1e-6 && self.max_step <= 1.0) {
            return Err(StudyError::invalid(
                "max_step",
                Num(self.max_step),
                "[1e-6, 1]",
            ));
        }
        continuation.max_step = self.max_step;
        continuation.initial_step = continuation.initial_step.min(self.max_step);
        Ok(HbOptions {
            harmonics,
            stability: self.stability,
            continuation,
            ..HbOptions::default()
        })
    }

    /// Computes the frequency response (after [`FrcSpec::validate`]).
    pub fn run(&self) -> Result<FrequencyResponse, StudyError> {
        self.validate()?;
        let req = self.request();
        let opts = self.hb_options()?;
        if let Some(net) = self.network()? {
            return self.solve(&net, &req, opts);
        }
        let iso = self.isolator()?;
        let ctx = self.context();
        if self.coordinate == Coordinate::Phi {
            let ca = crate::model::CrankAngleIsolator::new(&iso)
                .map_err(|source| StudyError::model(ctx.clone(), source))?;
            return self.solve_phi(&ca, &req, opts);
        }
        match self.excitation {
            Excitation::Force => self.solve(&iso, &req, opts),
            Excitation::Base => {
                let base = crate::model::BaseExcited::new(&iso, self.fe)
                    .map_err(|source| StudyError::model(ctx, source))?;
                self.solve(&base, &req, opts)
            }
        }
    }

    /// The crank-angle response by the chosen method, switched at its branch points if asked.
    fn solve_phi(
        &self,
        ca: &crate::model::CrankAngleIsolator,
        req: &FrcRequest,
        opts: HbOptions,
    ) -> Result<FrequencyResponse, StudyError> {
        let ctx = self.context();
        let (turns, cycle) = (self.turns, self.cycle);
        match self.method {
            Method::Hb => {
                let solver = crate::hb::phi::PhiSolver::new(ca, turns, cycle, opts)
                    .map_err(|e| StudyError::solver(ctx, e))?;
                self.phi_response(&solver, req)
            }
            Method::Shooting => {
                let sopts = crate::shooting::ShootingOptions {
                    continuation: opts.continuation,
                    samples: 1024,
                    ..Default::default()
                };
                let solver =
                    crate::shooting::crank_angle::PhiShootingSolver::new(ca, turns, cycle, sopts)
                        .map_err(|e| StudyError::solver(ctx, e))?;
                self.phi_response(&solver, req)
            }
        }
    }

    /// A crank-angle solver's response (no dead-point margin: phi goes over the dead points),
    /// switched at its branch points if asked.
    fn phi_response<S: crate::branch::BranchSolver>(
        &self,
        solver: &S,
        req: &FrcRequest,
    ) -> Result<FrequencyResponse, StudyError>
    where
        S::Error: Into<crate::study::SolverError>,
    {
        let mut resp = crate::periodic::frequency_response(solver, req)
            .map_err(|e| StudyError::solver(self.context(), e))?;
        resp.limit_margin = 0.0;
        self.switch_branch_points(solver, req, &mut resp);
        Ok(resp)
    }

    /// With `switch`, the branches switched onto at the response's located branch points
    /// (and theirs, at most [`MAX_BRANCH_SWITCHES`]), appended.
    fn switch_branch_points<S: crate::branch::BranchSolver>(
        &self,
        solver: &S,
        req: &FrcRequest,
        resp: &mut FrequencyResponse,
    ) {
        if self.switch {
            let switched = crate::periodic::switch_at_branch_points(
                solver,
                &resp.branches,
                &req.branch_request(),
                MAX_BRANCH_SWITCHES,
            );
            // The primary branches' period: the crank angle's own cycle, one in Y.
            let cycle = match self.coordinate {
                Coordinate::Phi => self.cycle,
                Coordinate::Y => 1,
            };
            let unlocated = switched.unlocated.iter().map(|&omega| {
                let why = format!(
                    "the branch point near Omega = {} was not switched at: its location did not \
                     converge",
                    crate::numeric::Num(omega)
                );
                failure_branch(cycle, why)
            });
            resp.branches.extend(unlocated.collect::<Vec<_>>());
            add_switched((switched.branches, switched.failed), resp);
        }
    }

    /// Computes the frequency response of any model (one built outside the crate, say) with
    /// this spec's range, method and options; the isolator's own keys are not used.
    pub fn run_on<O: crate::model::ForcedSystem>(
        &self,
        model: &O,
    ) -> Result<FrequencyResponse, StudyError> {
        check_omega_range("omega_min", self.omega_min, "omega_max", self.omega_max)?;
        let req = self.request();
        req.validate()
            .map_err(|e| StudyError::solver(self.context(), crate::hb::HbError::from(e)))?;
        let opts = self.hb_options()?;
        self.solve(model, &req, opts)
    }

    /// Runs the chosen method on any model.
    fn solve<O: crate::model::ForcedSystem>(
        &self,
        model: &O,
        req: &FrcRequest,
        opts: HbOptions,
    ) -> Result<FrequencyResponse, StudyError> {
        let ctx = self.context();
        let order = if self.starts_at_once {
            crate::periodic::StartOrder::AtOnce
        } else {
            crate::periodic::StartOrder::InTurn
        };
        match self.method {
            Method::Hb => {
                let solver = crate::hb::HbSolver::new(model, opts.clone())
                    .map_err(|e| StudyError::solver(ctx.clone(), e))?;
                let (mut resp, failed) =
                    crate::periodic::frequency_response_of_each_ordered(&solver, req, order)
                        .map_err(|e| StudyError::solver(ctx, e))?;
                add_failed_starts(failed, &mut resp);
                self.switch_branch_points(&solver, req, &mut resp);
                if self.switch {
                    let switched = crate::hb::switch::switch_period_doublings(
                        model,
                        &req.branch_request(),
                        &opts,
                        &resp.branches,
                        2,
                    );
                    add_switched(switched, &mut resp);
                }
                Ok(resp)
            }
            Method::Shooting => {
                let sopts = crate::shooting::ShootingOptions {
                    continuation: opts.continuation,
                    ..Default::default()
                };
                let solver = crate::shooting::ShootingSolver::new(model, sopts.clone())
                    .map_err(|e| StudyError::solver(ctx.clone(), e))?;
                let (mut resp, failed) =
                    crate::periodic::frequency_response_of_each_ordered(&solver, req, order)
                        .map_err(|e| StudyError::solver(ctx, e))?;
                add_failed_starts(failed, &mut resp);
                self.switch_branch_points(&solver, req, &mut resp);
                if self.switch {
                    let switched = crate::shooting::switch::switch_period_doublings(
                        model,
                        &req.branch_request(),
                        &sopts,
                        &resp.branches,
                        2,
                    );
                    add_switched(switched, &mut resp);
                }
                Ok(resp)
            }
        }
    }
}

/// At most this many branch points switched at in one response (`switch`).
const MAX_BRANCH_SWITCHES: usize = 16;

/// The branches switched onto (at period doublings, to period 4, or at branch points),
/// appended; an event that could not be switched at is kept as an empty branch that says why.
fn add_switched<E: std::fmt::Display>(
    (found, failed): (
        Vec<crate::response::ResponseBranch>,
        Vec<crate::branch::Unswitched<E>>,
    ),
    resp: &mut FrequencyResponse,
) {
    resp.branches.extend(found);
    resp.branches.extend(failed.into_iter().map(|u| {
        let why = format!(
            "the period-{} branch from the {} at Omega = {}: {}",
            u.period,
            u.kind,
            crate::numeric::Num(u.omega),
            u.error
        );
        failure_branch(u.period, why)
    }));
}

/// Each start that traced nothing, kept as an empty branch that says where and why (the other
/// starts' branches are kept).
fn add_failed_starts<E: std::fmt::Display>(
    failed: Vec<crate::periodic::FailedStart<E>>,
    resp: &mut FrequencyResponse,
) {
    resp.branches.extend(failed.into_iter().map(|f| {
        let why = format!(
            "no branch from the start at Omega = {}: {}",
            crate::numeric::Num(f.omega),
            f.error
        );
        failure_branch(1, why)
    }));
}

/// An empty branch of period `cycle` that ended in failure, saying why.
fn failure_branch(cycle: usize, why: String) -> crate::response::ResponseBranch {
    crate::response::ResponseBranch {
        end_reason: crate::response::EndReason::Failure,
        end_message: why,
        harmonics: None,
        points: Vec::new(),
        events: Vec::new(),
        cycle,
    }
}

/// Adds `<dir>/<stem>.csv` (every point) and `<dir>/<stem>_summary.json` to a set.
pub fn add_response(
    set: &mut OutputSet,
    dir: &str,
    stem: &str,
    resp: &FrequencyResponse,
) -> Result<(), StudyError> {
    let join = |f: String| {
        if dir.is_empty() {
            f
        } else {
            format!("{dir}/{f}")
        }
    };
    set.table(
        join(format!("{stem}.csv")),
        &super::table::response_table(resp),
    )?;
    set.json(join(format!("{stem}_summary.json")), &resp.summary())
}

/// The Fig. 15 study: several isolators over one range, a full and a zoomed panel.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fig15Spec {
    /// The study's kind (read first to choose this spec).
    pub kind: String,
    /// Output file stem.
    pub name: String,
    /// Omega range of the zoomed panel.
    #[serde(deserialize_with = "crate::numeric::exact_pair")]
    pub zoom: [f64; 2],
    /// The curves.
    pub curves: Vec<FrcSpec>,
    /// Time-domain sweeps of the curves' isolators, drawn over them (default none).
    #[serde(default)]
    pub sweeps: Vec<SweepCurve>,
    /// Figure title (default: Fig. 15's).
    #[serde(default = "fig15_title")]
    pub title: String,
}

fn fig15_title() -> String {
    "Force transmissibility of isolators with mu_in = 0.5, xi = 0.02, F_e = 0.05 (Fig. 15)".into()
}

/// A frequency sweep by time integration (RK4, 200 steps per period) of one curve's isolator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepCurve {
    /// Legend label.
    pub label: String,
    /// The label of the curve whose isolator is swept.
    pub curve: String,
    /// The coordinate: y stops at the dead-point margin, phi goes over the dead points.
    pub coordinate: Coordinate,
    /// Up or down.
    pub direction: Direction,
    /// Lower end of the range.
    pub omega_min: f64,
    /// Upper end of the range.
    pub omega_max: f64,
    /// Frequency step.
    pub omega_step: f64,
}

impl Default for SweepCurve {
    fn default() -> Self {
        Self {
            label: String::new(),
            curve: String::new(),
            coordinate: Coordinate::Y,
            direction: Direction::Down,
            omega_min: 0.45,
            omega_max: 1.25,
            omega_step: 0.002,
        }
    }
}

impl SweepCurve {
    /// The sweep as a [`SweepSpec`] (RK4 with the paper's 200 steps per period, continued).
    pub fn spec(&self) -> SweepSpec {
        SweepSpec {
            label: self.label.clone(),
            coordinate: self.coordinate,
            direction: self.direction,
            omega_min: self.omega_min,
            omega_max: self.omega_max,
            omega_step: self.omega_step,
            ..SweepSpec::default()
        }
    }

    /// The curve whose isolator is swept.
    fn curve<'a>(&self, curves: &'a [FrcSpec]) -> Result<&'a FrcSpec, StudyError> {
        curves
            .iter()
            .find(|c| c.label == self.curve)
            .ok_or_else(|| {
                let labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
                StudyError::invalid(
                    "curve",
                    format!("{:?}", self.curve),
                    format!("the label of a curve: {labels:?}"),
                )
            })
    }

    /// Checks the sweep against the curves.
    pub fn validate(&self, curves: &[FrcSpec]) -> Result<(), StudyError> {
        self.spec().validate(self.curve(curves)?)
    }

    /// Runs the sweep of the named curve's isolator.
    pub fn run(&self, curves: &[FrcSpec]) -> Result<SweepResult, StudyError> {
        self.spec().run(self.curve(curves)?)
    }
}

impl Fig15Spec {
    /// Checks every key of the study (curves, sweeps, names) before any work.
    pub fn validate(&self) -> Result<(), StudyError> {
        check_name("name", &self.name)?;
        if !(self.zoom[0] > 0.0 && self.zoom[1] > self.zoom[0] && self.zoom[1].is_finite()) {
            return Err(StudyError::invalid(
                "zoom",
                format!("[{}, {}]", Num(self.zoom[0]), Num(self.zoom[1])),
                "[lo, hi] with 0 < lo < hi",
            ));
        }
        if self.curves.is_empty() {
            return Err(StudyError::invalid("curves", "[]", "at least one curve"));
        }
        let mut stems: Vec<String> = Vec::new();
        for (i, c) in self.curves.iter().enumerate() {
            c.validate().map_err(|e| e.at(&format!("curves[{i}]")))?;
            unique_stem(&mut stems, &c.label, &format!("curves[{i}].label"))?;
        }
        for (i, s) in self.sweeps.iter().enumerate() {
            s.validate(&self.curves)
                .map_err(|e| e.at(&format!("sweeps[{i}]")))?;
            unique_stem(
                &mut stems,
                &format!("sweep_{}", s.label),
                &format!("sweeps[{i}].label"),
            )?;
        }
        Ok(())
    }
}

/// A forced response needs damping: without it the Floquet multipliers lie on the unit circle
/// (stability has no meaning), transients never die out, and the linear resonance is unbounded.
pub(crate) fn check_damped(xi: f64) -> Result<(), StudyError> {
    if xi == 0.0 {
        return Err(StudyError::invalid(
            "xi",
            0,
            "(0, 100] for a forced response (undamped, stability has no meaning and the resonance no bound; backbones are the undamped curves)",
        ));
    }
    Ok(())
}

/// Most characters of a label (a legend entry, and part of a data file's name).
pub const MAX_LABEL: usize = 100;

/// A label names a legend entry and a data file: at most [`MAX_LABEL`] characters.
pub(crate) fn check_label(key: &str, label: &str) -> Result<(), StudyError> {
    let n = label.chars().count();
    if n > MAX_LABEL {
        return Err(StudyError::invalid(
            key,
            format!("{n} characters"),
            "at most 100 characters (it names a legend entry and a data file)",
        ));
    }
    Ok(())
}

/// Labels become file names: two that give the same file are an error naming the second.
fn unique_stem(stems: &mut Vec<String>, label: &str, key: &str) -> Result<(), StudyError> {
    let stem = slug(label);
    if stems.contains(&stem) {
        return Err(StudyError::invalid(
            key,
            format!("{label:?}"),
            "a label whose file name differs from the others' (labels name the data files)",
        ));
    }
    stems.push(stem);
    Ok(())
}

/// Runs the Fig. 15 study: responses, CSV and JSON data, and the figure, written as one set.
pub fn run_fig15(
    spec: &Fig15Spec,
    out: &Path,
) -> Result<(Vec<FrequencyResponse>, Vec<PathBuf>), StudyError> {
    spec.validate()?;
    let responses: Vec<FrequencyResponse> = spec
        .curves
        .iter()
        .map(FrcSpec::run)
        .collect::<Result<_, _>>()?;
    let sweeps: Vec<SweepResult> = spec
        .sweeps
        .iter()
        .map(|s| s.run(&spec.curves))
        .collect::<Result<_, _>>()?;
    let mut set = OutputSet::new(out);
    for (c, r) in spec.curves.iter().zip(&responses) {
        let stem = format!("{}_{}", spec.name, slug(&c.label));
        add_response(&mut set, "data", &stem, r)?;
    }
    for (s, r) in spec.sweeps.iter().zip(&sweeps) {
        let stem = format!("{}_sweep_{}", spec.name, slug(&s.label));
        set.csv(format!("data/{stem}.csv"), &r.points)?;
        set.json(format!("data/{stem}.json"), r)?;
    }
    let summary = fig15_summary(spec, &responses);
    set.json(format!("data/{}_summary.json", spec.name), &summary)?;
    for (stem, figure) in super::frc_figure::figures(spec, &responses, &sweeps) {
        set.figure(&stem, &figure)?;
    }
    Ok((responses, set.commit()?))
}

pub(crate) fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect()
}

/// Where an HB response's TR (tr_peak) crosses a reference curve: bracketed between
/// neighbouring points, then located by a secant in Omega, re-solving the HB equations of `iso`
/// in Y at each trial frequency from the interpolated coefficients (to 1e-12 in Omega). Falls
/// back to linear interpolation (and says so) where the re-solution fails, and always without
/// `iso` (a response whose states are not this isolator's coefficients in Y: in the crank
/// angle, under base excitation, of a system).
pub fn crossings(
    iso: Option<&NondimIsolator>,
    resp: &FrequencyResponse,
    reference: impl Fn(f64) -> f64,
) -> Vec<Crossing> {
    let mut out = Vec::new();
    let copts = crate::continuation::ContinuationOptions::default();
    for (bi, b) in resp.branches.iter().enumerate() {
        for w in b.points.windows(2) {
            let (d0, d1) = (
                w[0].output(crate::model::isolator_outputs::TR_PEAK) - reference(w[0].omega),
                w[1].output(crate::model::isolator_outputs::TR_PEAK) - reference(w[1].omega),
            );
            // (A point without a TR, NaN, brackets nothing.)
            let brackets = d0 * d1 < 0.0;
            if !brackets {
                continue;
            }
            let linear = w[0].omega + d0 / (d0 - d1) * (w[1].omega - w[0].omega);
            let h = w[0].harmonics.unwrap_or(0);
            let same = h > 0 && w[1].harmonics == Some(h) && w[0].state.len() == 2 * h + 1;
            let refined = iso
                .filter(|_| same)
                .and_then(|iso| hb::HbProblem::new(iso, h, 0.0, hb::StabilityMethod::None).ok())
                .and_then(|mut problem| {
                    let mut solve = |t: f64| -> Option<(f64, f64)> {
                        let omega = w[0].omega + t * (w[1].omega - w[0].omega);
                        let mut x: Vec<f64> = w[0]
                            .state
                            .iter()
                            .zip(&w[1].state)
                            .map(|(a, b)| a + t * (b - a))
                            .collect();
                        crate::continuation::newton(&mut problem, &mut x, omega, &copts).ok()?;
                        Some((
                            omega,
                            problem
                                .outputs(&x, omega)
                                .output(crate::model::isolator_outputs::TR_PEAK)
                                - reference(omega),
                        ))
                    };
                    let (mut t0, mut f0, mut t1, mut f1) = (0.0, d0, 1.0, d1);
                    let mut best = None;
                    for _ in 0..40 {
                        let t = t1 - f1 * (t1 - t0) / (f1 - f0);
                        let (omega, f) = solve(t)?;
                        best = Some(omega);
                        if (t - t1).abs() * (w[1].omega - w[0].omega).abs() < 1e-12 || f == 0.0 {
                            break;
                        }
                        (t0, f0, t1, f1) = (t1, f1, t, f);
                    }
                    best
                });
            let omega = refined.unwrap_or(linear);
            out.push(Crossing {
                branch: bi,
                omega,
                tr: reference(omega),
                stable: w[0].stable && w[1].stable,
                refined: refined.is_some(),
            });
        }
    }
    out
}

/// A crossing of two transmissibility curves.
#[derive(Debug, Clone, Serialize)]
pub struct Crossing {
    /// Branch of the response.
    pub branch: usize,
    /// Frequency.
    pub omega: f64,
    /// TR there.
    pub tr: f64,
    /// Whether the response is stable there.
    pub stable: bool,
    /// True if located by re-solving (to 1e-12), false if linearly interpolated.
    pub refined: bool,
}

/// Per-curve digest of the Fig. 15 study.
#[derive(Debug, Clone, Serialize)]
pub struct CurveDigest {
    /// The curve's label.
    pub label: String,
    /// Highest TR over stable responses (all branches).
    pub peak_stable: Option<crate::response::Peak>,
    /// Largest |y| reached by a stable response.
    pub y_max_stable: f64,
    /// Crossings with the uncontrolled isolator's analytic TR.
    pub crossings_with_uncontrolled: Vec<Crossing>,
    /// The branch summaries.
    pub summary: crate::response::Summary,
}

fn fig15_summary(spec: &Fig15Spec, responses: &[FrequencyResponse]) -> Vec<CurveDigest> {
    spec.curves
        .iter()
        .zip(responses)
        .map(|(c, r)| {
            let peak_stable = r
                .branches
                .iter()
                .filter_map(|b| b.peak())
                .max_by(|a, b| a.tr.total_cmp(&b.tr));
            let y_max_stable = r
                .branches
                .iter()
                .map(|b| b.y_max_stable())
                .fold(0.0, f64::max);
            let xi = c.xi;
            CurveDigest {
                label: c.label.clone(),
                peak_stable,
                y_max_stable,
                crossings_with_uncontrolled: if c.inerter == InerterChoice::None {
                    Vec::new()
                } else {
                    match c.isolator() {
                        Ok(iso) => {
                            // Refined only where the states are this isolator's in Y.
                            let own = c.coordinate == Coordinate::Y
                                && c.excitation == Excitation::Force
                                && c.system.is_none();
                            let in_y = own.then_some(&iso);
                            crossings(in_y, r, |w| classic_transmissibility(0.0, xi, w))
                        }
                        Err(_) => Vec::new(),
                    }
                },
                summary: r.summary(),
            }
        })
        .collect()
}
