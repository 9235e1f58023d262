//! Mechanical networks: nodes with masses, elements between two nodes or a node and the ground
//! (linear and cubic springs, viscous dampers, classic inerters, crank inerters with optional
//! regularised Coulomb friction), a harmonic force on any nodes or harmonic motion of the
//! ground, and the outputs a study asks for. A [`Network`] is a [`ForcedSystem`], so every
//! solver takes it; the single-degree-of-freedom isolator of eq 27 is one node with a spring, a
//! damper and a crank inerter to ground (`studies/systems/isolator.toml`).
//!
//! Each element acts on the relative displacement u = x_a - x_b of the two nodes it joins
//! (`between = [a, b]`, b may be "ground"): it pulls a with -f(u, u', u'') and b with
//! +f(u, u', u''). Under base excitation the coordinates are the displacements relative to the
//! ground, y = x - x_g, so every element sees the same u and each node's mass is forced by
//! -m x_g'' (the ground's inertia force); outputs of absolute displacement add x_g back.
//!
//! Units: `units = "nondimensional"` takes the numbers as they are; `units = "si"` scales them
//! internally (mass by the largest node mass M0, time by 1 / omega0 with omega0^2 the largest
//! diagonal stiffness over M0, length by the smallest crank radius, or the base amplitude, or the
//! static deflection F / (M0 omega0^2)) so that the solvers' tolerances mean the same; frequencies
//! are then in units of omega0 ([`Scales`]) and outputs in SI.
//!
//! A node whose total inertia (its mass plus the inertance of the inerters at it) is zero would
//! make the mass matrix singular: it is rejected, naming the node.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::error::ModelError;
use super::geometry::CrankGeometry;
use super::inerter::{CrankInerter, Inerter};
use super::system::{
    ForcedSystem, Forcing, LimitSpec, LinearPart, NonlinearTerms, OutputSpec, Signal, Statistic,
};

/// A number in a system file: a value, the name of one of the system's parameters, or a
/// parameter times a factor.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Value {
    /// A number.
    Number(f64),
    /// A parameter by name.
    Parameter(String),
    /// A parameter times a factor.
    Scaled {
        /// The parameter.
        parameter: String,
        /// The factor.
        factor: f64,
    },
}

/// The `{ parameter, factor }` form of a [`Value`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaledValue {
    parameter: String,
    factor: f64,
}

impl<'de> Deserialize<'de> for Value {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Value;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a number, a parameter's name or { parameter = \"name\", factor = number }",
                )
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Value, E> {
                Ok(Value::Number(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Value, E> {
                Ok(Value::Number(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Value, E> {
                Ok(Value::Number(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Value, E> {
                Ok(Value::Parameter(v.to_owned()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Value, A::Error> {
                let s =
                    ScaledValue::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(Value::Scaled {
                    parameter: s.parameter,
                    factor: s.factor,
                })
            }
        }
        d.deserialize_any(Visit)
    }
}

/// Units of a system file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Units {
    /// The numbers as they are (as eq 32 is written).
    #[default]
    Nondimensional,
    /// SI (kg, N/m, N s/m, m, N), scaled internally.
    Si,
}

/// A node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Name (referred to by elements, forces and outputs; "ground" is the ground).
    pub name: String,
    /// Mass (>= 0; zero only if an inerter gives the node inertia).
    #[serde(default = "zero")]
    pub mass: Value,
}

fn zero() -> Value {
    Value::Number(0.0)
}

/// An element between two nodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ElementSpec {
    /// A linear spring, f = k u.
    Spring {
        /// Name (for outputs; default: its kind and index).
        #[serde(default)]
        name: Option<String>,
        /// The two nodes [a, b] (b may be "ground").
        between: [String; 2],
        /// Stiffness k.
        k: Value,
    },
    /// A cubic spring, f = k3 u^3.
    CubicSpring {
        /// Name.
        #[serde(default)]
        name: Option<String>,
        /// The two nodes.
        between: [String; 2],
        /// Coefficient k3.
        k3: Value,
    },
    /// A viscous damper, f = c u'.
    Damper {
        /// Name.
        #[serde(default)]
        name: Option<String>,
        /// The two nodes.
        between: [String; 2],
        /// Damping c.
        c: Value,
    },
    /// A classic inerter, f = b u''.
    Inerter {
        /// Name.
        #[serde(default)]
        name: Option<String>,
        /// The two nodes.
        between: [String; 2],
        /// Inertance b.
        b: Value,
    },
    /// A crank inerter (see [`CrankSpec`]).
    CrankInerter(Box<CrankSpec>),
}

/// A crank inerter, f = I (a(u) u'' + b(u) u'^2) + f_c tanh(u' / eps) (eqs 16, 24), with u
/// the slider's displacement from its rest position x_B0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrankSpec {
    /// Name.
    #[serde(default)]
    pub name: Option<String>,
    /// The two nodes.
    pub between: [String; 2],
    /// Crank radius r.
    pub r: Value,
    /// Rod length l.
    pub l: Value,
    /// Rest distance x_B0 of the slider from the crank axis.
    pub x_b0: Value,
    /// Rotational inertia I about the crank axis (or give the flywheel).
    #[serde(default)]
    pub inertia: Option<Value>,
    /// Flywheel mass m0 (I = m0 R^2 / 2 + crankshaft_inertia).
    #[serde(default)]
    pub flywheel_mass: Option<Value>,
    /// Flywheel radius R.
    #[serde(default)]
    pub flywheel_radius: Option<Value>,
    /// The crankshaft's own inertia (default 0).
    #[serde(default)]
    pub crankshaft_inertia: Option<Value>,
    /// Coulomb friction f_c (default 0).
    #[serde(default)]
    pub friction: Option<Value>,
    /// Velocity scale eps of the friction's tanh regularisation (required with friction).
    #[serde(default)]
    pub friction_smoothing: Option<Value>,
}

/// A harmonic force on one node: amplitude cos(theta + phase).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeForce {
    /// The node.
    pub node: String,
    /// Amplitude.
    pub amplitude: Value,
    /// Phase (degrees, default 0).
    #[serde(default = "zero")]
    pub phase_deg: Value,
}

/// What drives the system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ExcitationSpec {
    /// Harmonic forces on nodes.
    Force {
        /// The forces.
        forces: Vec<NodeForce>,
    },
    /// Harmonic motion of the ground, x_g = amplitude cos(theta + phase).
    Base {
        /// Amplitude.
        amplitude: Value,
        /// Phase (degrees, default 0).
        #[serde(default = "zero")]
        phase_deg: Value,
    },
}

/// An output a study wants, as its peak over a period (or its first harmonic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OutputRequest {
    /// A node's absolute displacement.
    Displacement {
        /// Name in results.
        name: String,
        /// The node.
        node: String,
        /// "peak" (default) or "first_harmonic".
        #[serde(default)]
        statistic: StatisticChoice,
    },
    /// x_a - x_b.
    RelativeDisplacement {
        /// Name in results.
        name: String,
        /// [a, b].
        nodes: [String; 2],
        /// "peak" or "first_harmonic".
        #[serde(default)]
        statistic: StatisticChoice,
    },
    /// The force through an element.
    ElementForce {
        /// Name in results.
        name: String,
        /// The element's name.
        element: String,
        /// "peak" or "first_harmonic".
        #[serde(default)]
        statistic: StatisticChoice,
    },
    /// The force into the ground (the base shear): the sum over the elements at the ground.
    GroundForce {
        /// Name in results.
        name: String,
        /// "peak" or "first_harmonic".
        #[serde(default)]
        statistic: StatisticChoice,
    },
    /// Transmissibility: the force into the ground over the force amplitude (force
    /// excitation), or a node's absolute displacement over the ground's (base excitation).
    Transmissibility {
        /// Name in results.
        name: String,
        /// Base excitation: the node whose displacement is compared.
        #[serde(default)]
        node: Option<String>,
        /// "peak" or "first_harmonic".
        #[serde(default)]
        statistic: StatisticChoice,
    },
}

/// Which statistic of a signal an output reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StatisticChoice {
    /// The largest |value| over a period.
    #[default]
    Peak,
    /// The first harmonic's amplitude.
    FirstHarmonic,
}

/// A system as written in a `[system]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    /// Units (default non-dimensional).
    #[serde(default)]
    pub units: Units,
    /// Named numbers the other values may refer to (overridable from the command line).
    #[serde(default)]
    pub parameters: BTreeMap<String, f64>,
    /// The moving nodes.
    pub nodes: Vec<NodeSpec>,
    /// The elements.
    pub elements: Vec<ElementSpec>,
    /// What drives the system.
    pub excitation: ExcitationSpec,
    /// The outputs (default: the transmissibility).
    #[serde(default)]
    pub outputs: Vec<OutputRequest>,
}

/// Nodes, elements and outputs added to a system: a device on a structure, so that one
/// structure's file serves the variants of a study (with a crank inerter, a classic one, none).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SystemAddition {
    /// Parameters added to the system's (a device's numbers, which its elements may name);
    /// one the system already has takes the added value.
    pub parameters: BTreeMap<String, f64>,
    /// Nodes added after the system's own.
    pub nodes: Vec<NodeSpec>,
    /// Elements added after the system's own.
    pub elements: Vec<ElementSpec>,
    /// Outputs added after the system's own (the default transmissibility, if the system
    /// declares none, is kept first).
    pub outputs: Vec<OutputRequest>,
}

impl SystemAddition {
    /// Whether it adds nothing.
    pub fn is_empty(&self) -> bool {
        self.parameters.is_empty()
            && self.nodes.is_empty()
            && self.elements.is_empty()
            && self.outputs.is_empty()
    }
}

/// The scales of a system's internal units: mass, frequency (rad/s per unit of Omega) and
/// length; 1 for a non-dimensional system.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scales {
    /// Mass M0.
    pub mass: f64,
    /// Frequency omega0 (rad/s): Omega = omega / omega0.
    pub omega: f64,
    /// Length L0.
    pub length: f64,
}

impl Scales {
    /// Force M0 omega0^2 L0.
    pub fn force(&self) -> f64 {
        self.mass * self.omega * self.omega * self.length
    }
}

/// Most nodes and elements of one system.
pub const MAX_NODES: usize = 200;

/// The law of a nonlinear element.
#[derive(Debug, Clone, PartialEq)]
enum Law {
    Cubic {
        k3: f64,
    },
    Crank {
        inerter: CrankInerter,
        friction: f64,
        smoothing: f64,
    },
}

/// A nonlinear element: its incidence (node, +-1) and law.
#[derive(Debug, Clone, PartialEq)]
struct Nonlinear {
    nodes: Vec<(usize, f64)>,
    law: Law,
}

impl Nonlinear {
    /// u, u', u'' of the element.
    fn relative(&self, q: &[f64], v: &[f64], a: &[f64]) -> (f64, f64, f64) {
        self.nodes
            .iter()
            .fold((0.0, 0.0, 0.0), |(x, y, z), (i, s)| {
                (x + s * q[*i], y + s * v[*i], z + s * a[*i])
            })
    }

    /// f and its partials in u, u', u''.
    fn force(&self, u: f64, du: f64, ddu: f64) -> [f64; 4] {
        match &self.law {
            Law::Cubic { k3 } => [k3 * u * u * u, 3.0 * k3 * u * u, 0.0, 0.0],
            Law::Crank {
                inerter,
                friction,
                smoothing,
            } => {
                let t = inerter.terms(u);
                let (th, dth) = if *friction > 0.0 {
                    let th = (du / smoothing).tanh();
                    (friction * th, friction * (1.0 - th * th) / smoothing)
                } else {
                    (0.0, 0.0)
                };
                [
                    t.inertance * ddu + t.velocity * du * du + th,
                    t.d_inertance * ddu + t.d_velocity * du * du,
                    2.0 * t.velocity * du + dth,
                    t.inertance,
                ]
            }
        }
    }
}

/// A mechanical network as a [`ForcedSystem`].
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    node_names: Vec<String>,
    linear: LinearPart,
    nonlinear: Vec<Nonlinear>,
    couplings: Vec<(usize, usize)>,
    force_cos: Vec<f64>,
    force_sin: Vec<f64>,
    /// Base excitation: the ground's amplitude (cos, sin parts); the nodes are forced by
    /// m x_g Omega^2.
    base: Option<(f64, f64)>,
    /// The node masses (internal units), without the inerters.
    masses: Vec<f64>,
    outputs: Vec<OutputSpec>,
    limits: Vec<LimitSpec>,
    /// The scales of the internal units.
    pub scales: Scales,
}

/// A named element in a built network: its incidence and how it enters outputs.
#[derive(Debug, Clone)]
struct Built {
    name: String,
    nodes: Vec<(usize, f64)>,
    at_ground: bool,
    /// Linear force f = k u + c u' + b u'' (internal units) ...
    kcb: [f64; 3],
    /// ... or nonlinear element index.
    nonlinear: Option<usize>,
}

/// Largest size of a value in a system file (SI: 1e15 kg, N/m or N s/m is beyond any structure).
pub const MAX_VALUE: f64 = 1e15;

fn bad(field: &str, value: f64, allowed: &str) -> ModelError {
    ModelError::System {
        key: field.to_owned(),
        value: crate::numeric::Num(value).to_string(),
        allowed: allowed.to_owned(),
    }
}

/// A node's, element's or output's name: it becomes a CSV column and part of messages, so it is
/// a plain identifier (a letter or `_`, then letters, digits or `_`; at most 64 characters).
fn check_identifier(key: &str, name: &str) -> Result<(), ModelError> {
    let mut chars = name.chars();
    let first_ok = chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_');
    let rest_ok = chars.all(|c| c.is_ascii_alphanumeric() || c == '_');
    if first_ok && rest_ok && name.len() <= 64 {
        Ok(())
    } else {
        Err(bad_name(
            key,
            name,
            "a name of letters, digits and `_`, starting with a letter or `_`, at most 64 characters",
        ))
    }
}

fn bad_name(field: &str, value: &str, allowed: &str) -> ModelError {
    ModelError::System {
        key: field.to_owned(),
        value: format!("{value:?}"),
        allowed: allowed.to_owned(),
    }
}

impl SystemSpec {
    /// The value of a number in this system.
    fn value(&self, key: &str, v: &Value) -> Result<f64, ModelError> {
        let x = match v {
            Value::Number(x) => *x,
            Value::Parameter(p) => *self.parameters.get(p).ok_or_else(|| {
                bad_name(
                    key,
                    p,
                    "a number or the name of a parameter under [parameters]",
                )
            })?,
            Value::Scaled { parameter, factor } => {
                factor
                    * self.parameters.get(parameter).ok_or_else(|| {
                        bad_name(key, parameter, "the name of a parameter under [parameters]")
                    })?
            }
        };
        if x.is_finite() && x.abs() <= MAX_VALUE {
            Ok(x)
        } else {
            Err(bad(
                key,
                x,
                "a finite number of size at most 1e15 (beyond, the system's rates are too far apart for any solver)",
            ))
        }
    }

    /// Sets named parameters (e.g. from the command line); each must exist.
    pub fn set_parameters(&mut self, values: &BTreeMap<String, f64>) -> Result<(), ModelError> {
        for (k, v) in values {
            match self.parameters.get_mut(k) {
                Some(slot) => *slot = *v,
                None => {
                    return Err(bad_name(
                        "parameters",
                        k,
                        &format!(
                            "one of the system's parameters {:?}",
                            self.parameters.keys().collect::<Vec<_>>()
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Builds the network, checking every key.
    pub fn build(&self) -> Result<Network, ModelError> {
        Builder::new(self)?.build()
    }

    /// The system with `add`'s nodes, elements and outputs appended.
    pub fn extend(&mut self, add: &SystemAddition) {
        if self.outputs.is_empty() && !add.outputs.is_empty() {
            self.outputs.push(self.default_output());
        }
        self.parameters.extend(add.parameters.clone());
        self.nodes.extend(add.nodes.iter().cloned());
        self.elements.extend(add.elements.iter().cloned());
        self.outputs.extend(add.outputs.iter().cloned());
    }

    /// The output of a system that declares none: its transmissibility (of the first node's
    /// displacement under base excitation).
    fn default_output(&self) -> OutputRequest {
        OutputRequest::Transmissibility {
            name: "tr_peak".into(),
            node: match &self.excitation {
                ExcitationSpec::Base { .. } => self.nodes.first().map(|n| n.name.clone()),
                ExcitationSpec::Force { .. } => None,
            },
            statistic: StatisticChoice::Peak,
        }
    }
}

/// Builds a [`Network`] from a [`SystemSpec`] in named steps.
struct Builder<'s> {
    spec: &'s SystemSpec,
    names: Vec<String>,
    masses: Vec<f64>,
    scales: Scales,
}

impl<'s> Builder<'s> {
    fn new(spec: &'s SystemSpec) -> Result<Self, ModelError> {
        let n = spec.nodes.len();
        if !(1..=MAX_NODES).contains(&n) {
            return Err(bad("nodes", n as f64, "1 to 200 nodes"));
        }
        if spec.elements.len() > 10 * MAX_NODES {
            return Err(bad(
                "elements",
                spec.elements.len() as f64,
                "at most 2000 elements",
            ));
        }
        let mut names = Vec::new();
        let mut masses = Vec::new();
        for (i, node) in spec.nodes.iter().enumerate() {
            let key = format!("nodes[{i}]");
            check_identifier(&format!("{key}.name"), &node.name)?;
            if node.name == "ground" || node.name.is_empty() || names.contains(&node.name) {
                return Err(bad_name(
                    &format!("{key}.name"),
                    &node.name,
                    "a name of its own, not \"ground\" or another node's",
                ));
            }
            let m = spec.value(&format!("{key}.mass"), &node.mass)?;
            if m < 0.0 {
                return Err(bad(&format!("{key}.mass"), m, ">= 0"));
            }
            names.push(node.name.clone());
            masses.push(m);
        }
        let mut b = Self {
            spec,
            names,
            masses,
            scales: Scales {
                mass: 1.0,
                omega: 1.0,
                length: 1.0,
            },
        };
        if spec.units == Units::Si {
            b.scales = b.si_scales()?;
        }
        Ok(b)
    }

    /// The index of a node (None for the ground).
    fn node(&self, key: &str, name: &str) -> Result<Option<usize>, ModelError> {
        if name == "ground" {
            return Ok(None);
        }
        self.names
            .iter()
            .position(|n| n == name)
            .map(Some)
            .ok_or_else(|| {
                bad_name(
                    key,
                    name,
                    &format!("\"ground\" or a node: {:?}", self.names),
                )
            })
    }

    /// The incidence of `between = [a, b]`: u = x_a - x_b.
    fn incidence(
        &self,
        key: &str,
        between: &[String; 2],
    ) -> Result<(Vec<(usize, f64)>, bool), ModelError> {
        let (a, b) = (
            self.node(&format!("{key}.between[0]"), &between[0])?,
            self.node(&format!("{key}.between[1]"), &between[1])?,
        );
        if a == b {
            return Err(bad_name(
                &format!("{key}.between"),
                &between[1],
                "two different nodes",
            ));
        }
        let mut nodes = Vec::new();
        if let Some(i) = a {
            nodes.push((i, 1.0));
        }
        if let Some(j) = b {
            nodes.push((j, -1.0));
        }
        Ok((nodes, a.is_none() || b.is_none()))
    }

    /// SI scales: the largest node mass, omega0 from the largest diagonal stiffness, and a
    /// length from the cranks, the base amplitude or the static deflection.
    fn si_scales(&self) -> Result<Scales, ModelError> {
        let s = self.spec;
        let mass = self.masses.iter().copied().fold(0.0, f64::max);
        let mut kdiag = vec![0.0; self.names.len()];
        let mut r_min = f64::INFINITY;
        for (e, el) in s.elements.iter().enumerate() {
            let key = format!("elements[{e}]");
            match el {
                ElementSpec::Spring { between, k, .. } => {
                    let k = s.value(&format!("{key}.k"), k)?;
                    for (i, _) in self.incidence(&key, between)?.0 {
                        kdiag[i] += k.abs();
                    }
                }
                ElementSpec::CrankInerter(c) => {
                    r_min = r_min.min(s.value(&format!("{key}.r"), &c.r)?);
                }
                _ => {}
            }
        }
        let kmax = kdiag.iter().copied().fold(0.0, f64::max);
        if !(mass > 0.0 && kmax > 0.0) {
            return Err(bad(
                "units",
                mass,
                "\"si\" needs a node with mass and a spring (they set the scales); or use units = \"nondimensional\"",
            ));
        }
        let omega = (kmax / mass).sqrt();
        let length = if r_min.is_finite() {
            r_min
        } else {
            match &s.excitation {
                ExcitationSpec::Base { amplitude, .. } => {
                    s.value("excitation.amplitude", amplitude)?.abs()
                }
                ExcitationSpec::Force { forces } => {
                    let f = forces
                        .iter()
                        .map(|f| {
                            s.value("excitation.forces.amplitude", &f.amplitude)
                                .map(f64::abs)
                        })
                        .collect::<Result<Vec<_>, _>>()?
                        .into_iter()
                        .fold(0.0, f64::max);
                    f / (mass * omega * omega)
                }
            }
        };
        if !(length > 0.0 && length.is_finite()) {
            return Err(bad(
                "excitation.amplitude",
                length,
                "> 0 (it sets the length scale)",
            ));
        }
        Ok(Scales {
            mass,
            omega,
            length,
        })
    }

    fn build(self) -> Result<Network, ModelError> {
        let n = self.names.len();
        let sc = self.scales;
        let mut lin = LinearPart::zeros(n);
        for (i, m) in self.masses.iter().enumerate() {
            lin.mass[i * n + i] = m / sc.mass;
        }
        let mut nonlinear = Vec::new();
        let mut built: Vec<Built> = Vec::new();
        let mut limits = Vec::new();
        for (e, el) in self.spec.elements.iter().enumerate() {
            let b = self.element(e, el, &mut lin, &mut nonlinear, &mut limits)?;
            if built.iter().any(|x| x.name == b.name) {
                return Err(bad_name(
                    &format!("elements[{e}].name"),
                    &b.name,
                    "a name no other element has",
                ));
            }
            built.push(b);
        }
        let couplings = couplings(&nonlinear, n);
        let mut net = Network {
            node_names: self.names.clone(),
            linear: lin,
            nonlinear,
            couplings,
            force_cos: vec![0.0; n],
            force_sin: vec![0.0; n],
            base: None,
            masses: self.masses.iter().map(|m| m / sc.mass).collect(),
            outputs: Vec::new(),
            limits,
            scales: sc,
        };
        self.excitation(&mut net)?;
        net.check_inertia()?;
        net.outputs = self.outputs(&net, &built)?;
        Ok(net)
    }

    /// One element: its linear part into `lin`, or its nonlinear law; a crank's dead points
    /// into `limits`.
    fn element(
        &self,
        e: usize,
        el: &ElementSpec,
        lin: &mut LinearPart,
        nonlinear: &mut Vec<Nonlinear>,
        limits: &mut Vec<LimitSpec>,
    ) -> Result<Built, ModelError> {
        let (s, sc) = (self.spec, self.scales);
        let key = format!("elements[{e}]");
        let get = |f: &str, v: &Value| s.value(&format!("{key}.{f}"), v);
        let (name, between) = match el {
            ElementSpec::Spring { name, between, .. }
            | ElementSpec::CubicSpring { name, between, .. }
            | ElementSpec::Damper { name, between, .. }
            | ElementSpec::Inerter { name, between, .. } => (name, between),
            ElementSpec::CrankInerter(c) => (&c.name, &c.between),
        };
        let kind = match el {
            ElementSpec::Spring { .. } => "spring",
            ElementSpec::CubicSpring { .. } => "cubic_spring",
            ElementSpec::Damper { .. } => "damper",
            ElementSpec::Inerter { .. } => "inerter",
            ElementSpec::CrankInerter(_) => "crank_inerter",
        };
        if let Some(n) = name {
            check_identifier(&format!("{key}.name"), n)?;
        }
        let name = name.clone().unwrap_or_else(|| format!("{kind}{e}"));
        let (nodes, at_ground) = self.incidence(&key, between)?;
        let mut kcb = [0.0; 3];
        let mut nl = None;
        let non_negative = |f: &str, v: f64| {
            if v >= 0.0 {
                Ok(v)
            } else {
                Err(bad(&format!("{key}.{f}"), v, ">= 0"))
            }
        };
        match el {
            ElementSpec::Spring { k, .. } => kcb[0] = get("k", k)? / (sc.mass * sc.omega.powi(2)),
            ElementSpec::Damper { c, .. } => {
                kcb[1] = non_negative("c", get("c", c)?)? / (sc.mass * sc.omega)
            }
            ElementSpec::Inerter { b, .. } => kcb[2] = non_negative("b", get("b", b)?)? / sc.mass,
            ElementSpec::CubicSpring { k3, .. } => {
                let k3 = get("k3", k3)? * sc.length.powi(2) / (sc.mass * sc.omega.powi(2));
                nl = Some(nonlinear.len());
                nonlinear.push(Nonlinear {
                    nodes: nodes.clone(),
                    law: Law::Cubic { k3 },
                });
            }
            ElementSpec::CrankInerter(c) => {
                let law = self.crank(&key, c)?;
                if let Law::Crank { inerter, .. } = &law {
                    let (lower, upper) = inerter.geometry.stroke();
                    limits.push(LimitSpec {
                        name: format!("{name}_dead_point"),
                        signal: Signal {
                            q: nodes.clone(),
                            ..Signal::default()
                        },
                        lower,
                        upper,
                    });
                }
                nl = Some(nonlinear.len());
                nonlinear.push(Nonlinear {
                    nodes: nodes.clone(),
                    law,
                });
            }
        }
        for (i, si) in &nodes {
            for (j, sj) in &nodes {
                let e = i * lin.n + j;
                lin.stiffness[e] += si * sj * kcb[0];
                lin.damping[e] += si * sj * kcb[1];
                lin.mass[e] += si * sj * kcb[2];
            }
        }
        Ok(Built {
            name,
            nodes,
            at_ground,
            kcb,
            nonlinear: nl,
        })
    }

    /// A crank inerter's law in internal units.
    fn crank(&self, key: &str, c: &CrankSpec) -> Result<Law, ModelError> {
        let CrankSpec {
            r,
            l,
            x_b0,
            inertia,
            flywheel_mass,
            flywheel_radius,
            crankshaft_inertia,
            friction,
            friction_smoothing,
            ..
        } = c;
        let s = self.spec;
        let sc = self.scales;
        let get = |f: &str, v: &Value| s.value(&format!("{key}.{f}"), v);
        let opt = |f: &str, v: &Option<Value>| v.as_ref().map(|v| get(f, v)).transpose();
        let (r, l, x_b0) = (get("r", r)?, get("l", l)?, get("x_b0", x_b0)?);
        let geometry = CrankGeometry::new(r / sc.length, l / sc.length, x_b0 / sc.length)?;
        let extra = opt("crankshaft_inertia", crankshaft_inertia)?.unwrap_or(0.0);
        let i = match (
            opt("inertia", inertia)?,
            opt("flywheel_mass", flywheel_mass)?,
            opt("flywheel_radius", flywheel_radius)?,
        ) {
            (Some(i), None, None) => i + extra,
            (None, Some(m0), Some(rf)) => 0.5 * m0 * rf * rf + extra,
            _ => {
                return Err(bad_name(
                    &format!("{key}.inertia"),
                    "(missing or doubled)",
                    "either `inertia` or both `flywheel_mass` and `flywheel_radius`",
                ))
            }
        };
        if i.is_nan() || i < 0.0 {
            return Err(bad(&format!("{key}.inertia"), i, ">= 0"));
        }
        let inerter = CrankInerter::new(geometry, i / (sc.mass * sc.length * sc.length))?;
        let fc = opt("friction", friction)?.unwrap_or(0.0);
        if fc < 0.0 {
            return Err(bad(&format!("{key}.friction"), fc, ">= 0"));
        }
        let smoothing = match (fc > 0.0, opt("friction_smoothing", friction_smoothing)?) {
            (false, _) => 1.0,
            (true, Some(eps)) if eps > 0.0 => eps / (sc.length * sc.omega),
            (true, other) => return Err(bad(
                &format!("{key}.friction_smoothing"),
                other.unwrap_or(f64::NAN),
                "> 0, a velocity (required with friction: the smooth solvers need the tanh law)",
            )),
        };
        Ok(Law::Crank {
            inerter,
            friction: fc / sc.force(),
            smoothing,
        })
    }

    /// The forcing (or the ground's motion) in internal units.
    fn excitation(&self, net: &mut Network) -> Result<(), ModelError> {
        let (s, sc) = (self.spec, self.scales);
        match &s.excitation {
            ExcitationSpec::Force { forces } => {
                if forces.is_empty() {
                    return Err(bad("excitation.forces", 0.0, "at least one force"));
                }
                for (k, f) in forces.iter().enumerate() {
                    let key = format!("excitation.forces[{k}]");
                    let i = self.node(&format!("{key}.node"), &f.node)?.ok_or_else(|| {
                        bad_name(&format!("{key}.node"), &f.node, "a moving node")
                    })?;
                    let a = s.value(&format!("{key}.amplitude"), &f.amplitude)? / sc.force();
                    let ph = s
                        .value(&format!("{key}.phase_deg"), &f.phase_deg)?
                        .to_radians();
                    // a cos(theta + ph) = a cos(ph) cos(theta) - a sin(ph) sin(theta).
                    net.force_cos[i] += a * ph.cos();
                    net.force_sin[i] -= a * ph.sin();
                }
                // The transmissibility is taken over the largest force: one must not vanish.
                let largest = net.largest_force();
                if largest.is_nan() || largest <= 0.0 {
                    return Err(bad(
                        "excitation.forces",
                        largest,
                        "a non-zero amplitude on at least one node",
                    ));
                }
            }
            ExcitationSpec::Base {
                amplitude,
                phase_deg,
            } => {
                let u = s.value("excitation.amplitude", amplitude)? / sc.length;
                if u.is_nan() || u <= 0.0 {
                    return Err(bad("excitation.amplitude", u, "> 0"));
                }
                let ph = s.value("excitation.phase_deg", phase_deg)?.to_radians();
                net.base = Some((u * ph.cos(), -u * ph.sin()));
            }
        }
        Ok(())
    }

    /// The requested outputs as signals (default: the transmissibility), in SI for an SI system.
    fn outputs(&self, net: &Network, built: &[Built]) -> Result<Vec<OutputSpec>, ModelError> {
        let requests = if self.spec.outputs.is_empty() {
            vec![self.spec.default_output()]
        } else {
            self.spec.outputs.clone()
        };
        let mut out = Vec::new();
        for (k, r) in requests.iter().enumerate() {
            let spec = self.output(net, built, &format!("outputs[{k}]"), r)?;
            if out.iter().any(|o: &OutputSpec| o.name == spec.name) {
                return Err(bad_name(
                    &format!("outputs[{k}].name"),
                    &spec.name,
                    "a name no other output has",
                ));
            }
            out.push(spec);
        }
        Ok(out)
    }

    fn output(
        &self,
        net: &Network,
        built: &[Built],
        key: &str,
        r: &OutputRequest,
    ) -> Result<OutputSpec, ModelError> {
        let sc = self.scales;
        let stat = |s: &StatisticChoice| match s {
            StatisticChoice::Peak => Statistic::PeakAbs,
            StatisticChoice::FirstHarmonic => Statistic::FirstHarmonic,
        };
        let (name, signal, statistic, scale) = match r {
            OutputRequest::Displacement {
                name,
                node,
                statistic,
            } => {
                let i = self.moving_node(key, node)?;
                (name, net.absolute(i), stat(statistic), sc.length)
            }
            OutputRequest::RelativeDisplacement {
                name,
                nodes,
                statistic,
            } => {
                let (inc, _) = self.incidence(key, nodes)?;
                let signal = Signal {
                    q: inc,
                    ..Signal::default()
                };
                (name, signal, stat(statistic), sc.length)
            }
            OutputRequest::ElementForce {
                name,
                element,
                statistic,
            } => {
                let signal = element_force(built, key, element)?;
                (name, signal, stat(statistic), sc.force())
            }
            OutputRequest::GroundForce { name, statistic } => {
                (name, net.ground_force(built), stat(statistic), sc.force())
            }
            OutputRequest::Transmissibility {
                name,
                node,
                statistic,
            } => {
                let (signal, scale) = self.transmissibility(net, built, key, node.as_deref())?;
                (name, signal, stat(statistic), scale)
            }
        };
        check_identifier(&format!("{key}.name"), name)?;
        Ok(OutputSpec {
            name: name.clone(),
            signal,
            statistic,
            scale,
        })
    }

    /// The index of the moving node `node` named at `{key}.node`.
    fn moving_node(&self, key: &str, node: &str) -> Result<usize, ModelError> {
        self.node(&format!("{key}.node"), node)?
            .ok_or_else(|| bad_name(&format!("{key}.node"), node, "a moving node"))
    }

    /// The transmissibility's signal and scale: under force excitation the force into the
    /// ground over the largest force amplitude (no node); under base motion a node's absolute
    /// displacement over the base amplitude.
    fn transmissibility(
        &self,
        net: &Network,
        built: &[Built],
        key: &str,
        node: Option<&str>,
    ) -> Result<(Signal, f64), ModelError> {
        match (net.base, node) {
            (None, None) => Ok((net.ground_force(built), 1.0 / net.largest_force())),
            (Some((c, s)), Some(node)) => {
                let i = self.moving_node(key, node)?;
                Ok((net.absolute(i), 1.0 / c.hypot(s)))
            }
            (Some(_), None) => Err(bad_name(
                &format!("{key}.node"),
                "(missing)",
                "a node whose displacement over the ground's is the transmissibility",
            )),
            (None, Some(node)) => Err(bad_name(
                &format!("{key}.node"),
                node,
                "none under force excitation (the force into the ground over the force)",
            )),
        }
    }
}

/// The force through the element named `element` (at `{key}.element`).
fn element_force(built: &[Built], key: &str, element: &str) -> Result<Signal, ModelError> {
    let b = built.iter().find(|b| b.name == element).ok_or_else(|| {
        bad_name(
            &format!("{key}.element"),
            element,
            &format!(
                "an element's name: {:?}",
                built.iter().map(|b| &b.name).collect::<Vec<_>>()
            ),
        )
    })?;
    Ok(element_signal(b, 1.0))
}

/// The force an element exerts on the ground side (+f for u = x_a - x_b), times `sign`.
fn element_signal(b: &Built, sign: f64) -> Signal {
    let lin = |c: f64| -> Vec<(usize, f64)> {
        if c == 0.0 {
            Vec::new()
        } else {
            b.nodes.iter().map(|(i, s)| (*i, sign * s * c)).collect()
        }
    };
    Signal {
        q: lin(b.kcb[0]),
        v: lin(b.kcb[1]),
        a: lin(b.kcb[2]),
        nonlinear: b.nonlinear.map(|k| vec![(k, sign)]).unwrap_or_default(),
        ..Signal::default()
    }
}

/// The force into the ground: every element at the ground, signed so that it is the force the
/// moving side transmits.
fn ground_signal(built: &[Built]) -> Signal {
    let mut s = Signal::default();
    for b in built.iter().filter(|b| b.at_ground) {
        // u = x_a - x_b with the node first (+1) or second (-1): the force on the ground is
        // f for u = x_node - x_ground.
        let sign = b.nodes.first().map_or(1.0, |(_, s)| *s);
        let e = element_signal(b, sign);
        s.q.extend(e.q);
        s.v.extend(e.v);
        s.a.extend(e.a);
        s.nonlinear.extend(e.nonlinear);
    }
    s
}

/// Every pair of degrees of freedom a nonlinear element couples.
fn couplings(nonlinear: &[Nonlinear], n: usize) -> Vec<(usize, usize)> {
    let mut pairs: Vec<(usize, usize)> = nonlinear
        .iter()
        .flat_map(|e| {
            e.nodes
                .iter()
                .flat_map(move |(i, _)| e.nodes.iter().map(move |(j, _)| (*i, *j)))
        })
        .filter(|(i, j)| *i < n && *j < n)
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

impl Network {
    /// The largest force amplitude on a node (0 under base motion).
    fn largest_force(&self) -> f64 {
        self.force_cos
            .iter()
            .zip(&self.force_sin)
            .map(|(c, s)| c.hypot(*s))
            .fold(0.0, f64::max)
    }

    /// The names of the nodes.
    pub fn node_names(&self) -> &[String] {
        &self.node_names
    }

    /// The absolute displacement of node i (relative plus the ground's under base excitation).
    fn absolute(&self, i: usize) -> Signal {
        let (cos, sin) = self.base.unwrap_or((0.0, 0.0));
        Signal {
            q: vec![(i, 1.0)],
            cos,
            sin,
            ..Signal::default()
        }
    }

    /// The force into the ground. Under force excitation by the momentum balance of the whole
    /// system, sum F_i - sum m_i q_i'' (linear in the motion, so HB evaluates it exactly; eq 33
    /// for one node); under base excitation as the sum of the elements at the ground.
    fn ground_force(&self, built: &[Built]) -> Signal {
        match self.base {
            None => Signal {
                a: self
                    .masses
                    .iter()
                    .enumerate()
                    .filter(|(_, m)| **m != 0.0)
                    .map(|(i, m)| (i, -m))
                    .collect(),
                cos: self.force_cos.iter().sum(),
                sin: self.force_sin.iter().sum(),
                ..Signal::default()
            },
            Some(_) => ground_signal(built),
        }
    }

    /// Every node needs inertia at rest: its mass or an inerter's.
    fn check_inertia(&self) -> Result<(), ModelError> {
        let n = self.node_names.len();
        let zero = vec![0.0; n];
        let mut t = NonlinearTerms::new(n);
        self.nonlinear(&zero, &zero, &zero, &mut t);
        let mut m: Vec<f64> = (0..n * n).map(|e| self.linear.mass[e] + t.da[e]).collect();
        for i in 0..n {
            if m[i * n + i].is_nan() || m[i * n + i] <= 0.0 {
                return Err(ModelError::SingularMass {
                    node: self.node_names[i].clone(),
                });
            }
        }
        let mut b = vec![1.0; n];
        if !super::system::solve_dense(n, &mut m, &mut b) {
            return Err(ModelError::SingularMass {
                node: self.node_names.join(", "),
            });
        }
        Ok(())
    }
}

impl ForcedSystem for Network {
    fn dofs(&self) -> usize {
        self.node_names.len()
    }

    fn linear(&self) -> LinearPart {
        self.linear.clone()
    }

    fn nonlinear(&self, q: &[f64], v: &[f64], a: &[f64], out: &mut NonlinearTerms) {
        out.clear();
        let n = self.node_names.len();
        for e in &self.nonlinear {
            let (u, du, ddu) = e.relative(q, v, a);
            let [f, fu, fv, fa] = e.force(u, du, ddu);
            for (i, si) in &e.nodes {
                out.g[*i] += si * f;
                for (j, sj) in &e.nodes {
                    let k = i * n + j;
                    out.dq[k] += si * sj * fu;
                    out.dv[k] += si * sj * fv;
                    out.da[k] += si * sj * fa;
                }
            }
        }
    }

    fn couplings(&self) -> Vec<(usize, usize)> {
        self.couplings.clone()
    }

    fn forcing(&self, omega: f64, out: &mut Forcing) {
        let n = self.node_names.len();
        match self.base {
            None => {
                out.cos.copy_from_slice(&self.force_cos);
                out.sin.copy_from_slice(&self.force_sin);
            }
            // -m x_g'' = m Omega^2 x_g for each node's mass (the relative coordinates).
            Some((c, s)) => {
                for i in 0..n {
                    let m = self.masses[i];
                    out.cos[i] = m * omega * omega * c;
                    out.sin[i] = m * omega * omega * s;
                }
            }
        }
    }

    fn forcing_slope(&self, omega: f64, out: &mut Forcing) {
        let n = self.node_names.len();
        match self.base {
            None => {
                out.cos.iter_mut().for_each(|x| *x = 0.0);
                out.sin.iter_mut().for_each(|x| *x = 0.0);
            }
            Some((c, s)) => {
                for i in 0..n {
                    let m = self.masses[i];
                    out.cos[i] = 2.0 * m * omega * c;
                    out.sin[i] = 2.0 * m * omega * s;
                }
            }
        }
    }

    fn outputs(&self) -> Vec<OutputSpec> {
        self.outputs.clone()
    }

    fn limits(&self) -> Vec<LimitSpec> {
        self.limits.clone()
    }

    fn nonlinear_signal(&self, k: usize, q: &[f64], v: &[f64], a: &[f64]) -> f64 {
        let e = &self.nonlinear[k];
        let (u, du, ddu) = e.relative(q, v, a);
        e.force(u, du, ddu)[0]
    }

    fn dof_names(&self) -> Vec<String> {
        if self.node_names.len() == 1 {
            // One node reads as the isolator's y.
            return vec!["y".into()];
        }
        self.node_names.clone()
    }
}
