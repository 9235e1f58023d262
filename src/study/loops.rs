//! Device tests in simulation (paper sections 3.2, 4 and 5): the theoretical curves of Fig. 5 and
//! Figs 7-13 from `studies/loops.toml`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::output::{check_name, OutputSet};
use super::StudyError;
use crate::model::device::simulate_test;
use crate::model::{CrankDevice, FrictionLaw, HarmonicMotion, TestRecord};
use crate::numeric::Num;
use crate::plot::{Axis, Figure, HeatMap, LegendPosition, LineStyle, Panel};

/// The loops study as read from TOML (SI units: m, kg, kg m^2, N, Hz).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopsSpec {
    /// Samples per cycle of each simulated test.
    pub samples_per_cycle: usize,
    /// Friction law used for the total force.
    #[serde(default)]
    pub friction_law: FrictionLaw,
    /// Named devices.
    pub devices: BTreeMap<String, CrankDevice>,
    /// The figures to draw.
    pub figures: Vec<FigureSpec>,
}

/// One figure of the loops study.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FigureSpec {
    /// Force against time, displacement and acceleration: total, inertia and friction (Figs 7, 11).
    Test {
        /// File stem.
        name: String,
        /// Device key.
        device: String,
        /// Amplitude X (m).
        amplitude: f64,
        /// Frequency (Hz).
        frequency: f64,
    },
    /// The inertia force and its parts f_I1, f_I2 against time, displacement, acceleration
    /// (Figs 8, 12).
    Composition {
        /// File stem.
        name: String,
        /// Device key.
        device: String,
        /// Amplitude X (m).
        amplitude: f64,
        /// Frequency (Hz).
        frequency: f64,
    },
    /// Force-displacement loops of one device at several amplitudes (Fig. 9).
    Amplitudes {
        /// File stem.
        name: String,
        /// Device key.
        device: String,
        /// Amplitudes X (m).
        amplitudes: Vec<f64>,
        /// Frequency (Hz).
        frequency: f64,
    },
    /// Force-displacement loops of several devices at one motion (Fig. 10).
    Devices {
        /// File stem.
        name: String,
        /// Device keys.
        devices: Vec<String>,
        /// Amplitude X (m).
        amplitude: f64,
        /// Frequency (Hz).
        frequency: f64,
    },
    /// Force-displacement loops of one device at several frequencies (Fig. 13).
    Frequencies {
        /// File stem.
        name: String,
        /// Device key.
        device: String,
        /// Amplitude X (m).
        amplitude: f64,
        /// Frequencies (Hz).
        frequencies: Vec<f64>,
    },
    /// f_I1 over (x, x'') and f_I2 over (x, x') as maps (Fig. 5).
    Maps {
        /// File stem.
        name: String,
        /// Device key.
        device: String,
        /// Largest |x''| of the map (m/s^2).
        max_acceleration: f64,
        /// Largest |x'| of the map (m/s).
        max_velocity: f64,
        /// Grid cells per axis.
        cells: usize,
    },
}

/// One CSV row of a simulated test (mm for displacement, N for forces).
#[derive(Debug, Clone, Serialize)]
struct Row {
    t_s: f64,
    x_mm: f64,
    v_m_s: f64,
    acc_m_s2: f64,
    f_i1_n: f64,
    f_i2_n: f64,
    inertia_n: f64,
    friction_n: f64,
    total_n: f64,
}

/// Most samples per cycle of a simulated test.
pub const MAX_SAMPLES_PER_CYCLE: usize = 100_000;
/// Most curves (amplitudes, devices, frequencies) of one figure.
pub const MAX_CURVES: usize = 16;

impl FigureSpec {
    /// The figure's file stem.
    pub fn name(&self) -> &str {
        match self {
            FigureSpec::Test { name, .. }
            | FigureSpec::Composition { name, .. }
            | FigureSpec::Amplitudes { name, .. }
            | FigureSpec::Devices { name, .. }
            | FigureSpec::Frequencies { name, .. }
            | FigureSpec::Maps { name, .. } => name,
        }
    }

    /// How many curves the figure draws.
    fn curves(&self) -> usize {
        match self {
            FigureSpec::Amplitudes { amplitudes, .. } => amplitudes.len(),
            FigureSpec::Devices { devices, .. } => devices.len(),
            FigureSpec::Frequencies { frequencies, .. } => frequencies.len(),
            _ => 1,
        }
    }
}

impl LoopsSpec {
    /// Checks the counts and names of the study (each figure's numbers are checked as it is
    /// built, before anything is written).
    pub fn validate(&self) -> Result<(), StudyError> {
        if !(16..=MAX_SAMPLES_PER_CYCLE).contains(&self.samples_per_cycle) {
            return Err(StudyError::invalid(
                "samples_per_cycle",
                self.samples_per_cycle,
                "[16, 100000]",
            ));
        }
        for (i, f) in self.figures.iter().enumerate() {
            check_name(&format!("figures[{i}].name"), f.name())?;
            if !(1..=MAX_CURVES).contains(&f.curves()) {
                return Err(StudyError::invalid(
                    format!("figures[{i}]"),
                    format!("{} curves", f.curves()),
                    "1 to 16 amplitudes, devices or frequencies",
                ));
            }
        }
        Ok(())
    }
}

/// Runs the loops study: writes `<out>/<name>.png|.svg` and the CSV data of every figure, as
/// one set.
pub fn run(spec: &LoopsSpec, out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    spec.validate()?;
    // Build every figure first so that a bad entry anywhere leaves no output at all.
    let built = spec
        .figures
        .iter()
        .enumerate()
        .map(|(i, f)| build(spec, f).map_err(|e| e.at(&format!("figures[{i}]"))))
        .collect::<Result<Vec<_>, _>>()?;
    let mut set = OutputSet::new(out);
    for (name, figure, records) in built {
        for (label, rec) in &records {
            set.csv(format!("data/{name}_{label}.csv"), &rows(rec))?;
        }
        set.figure(&name, &figure)?;
    }
    set.commit()
}

fn rows(rec: &TestRecord) -> Vec<Row> {
    (0..rec.t.len())
        .map(|i| {
            let f = rec.force[i];
            Row {
                t_s: rec.t[i],
                x_mm: rec.x[i] * 1e3,
                v_m_s: rec.v[i],
                acc_m_s2: rec.acc[i],
                f_i1_n: f.f_i1,
                f_i2_n: f.f_i2,
                inertia_n: f.inertia,
                friction_n: f.friction,
                total_n: f.total,
            }
        })
        .collect()
}

type Built = (String, Figure, Vec<(String, TestRecord)>);

/// One line of a test figure: label, colour, style and the force part it shows.
type PartLine = (
    &'static str,
    usize,
    LineStyle,
    fn(&crate::model::ForceParts) -> f64,
);

fn device<'a>(spec: &'a LoopsSpec, key: &str) -> Result<&'a CrankDevice, StudyError> {
    spec.devices.get(key).ok_or_else(|| {
        StudyError::invalid(
            "device",
            format!("{key:?}"),
            format!(
                "a device defined under [devices]: {:?}",
                spec.devices.keys().collect::<Vec<_>>()
            ),
        )
    })
}

fn test<'a>(
    spec: &'a LoopsSpec,
    key: &str,
    amplitude: f64,
    frequency: f64,
) -> Result<(&'a CrankDevice, TestRecord), StudyError> {
    let d = device(spec, key)?;
    let motion =
        HarmonicMotion::new(amplitude, frequency, d).map_err(|source| StudyError::Model {
            context: format!("the test of device `{key}`"),
            source,
        })?;
    Ok((
        d,
        simulate_test(d, &motion, 1, spec.samples_per_cycle, spec.friction_law),
    ))
}

fn mm(v: f64) -> String {
    format!("{}", (v * 1e4).round() / 10.0)
}

fn build(spec: &LoopsSpec, f: &FigureSpec) -> Result<Built, StudyError> {
    match f {
        FigureSpec::Test {
            name,
            device,
            amplitude,
            frequency,
        } => test_figure(spec, name, device, (*amplitude, *frequency), &TEST_PARTS),
        FigureSpec::Composition {
            name,
            device,
            amplitude,
            frequency,
        } => test_figure(spec, name, device, (*amplitude, *frequency), &INERTIA_PARTS),
        FigureSpec::Amplitudes {
            name,
            device,
            amplitudes,
            frequency,
        } => {
            let mut recs = Vec::new();
            for &a in amplitudes {
                let rec = test(spec, device, a, *frequency)?.1;
                recs.push((format!("X{}mm", mm(a)), format!("X = {} mm", mm(a)), rec));
            }
            let d = self::device(spec, device)?;
            let title = format!(
                "Force-displacement loops at {frequency} Hz, m0 = {} kg, x_B0 = {} mm",
                d.flywheel_mass,
                mm(d.geometry.x_b0())
            );
            loops_figure(name, title, recs)
        }
        FigureSpec::Devices {
            name,
            devices,
            amplitude,
            frequency,
        } => {
            let mut recs = Vec::new();
            for key in devices {
                let (d, rec) = test(spec, key, *amplitude, *frequency)?;
                let label = format!(
                    "m0 = {} kg, x_B0 = {} mm",
                    d.flywheel_mass,
                    mm(d.geometry.x_b0())
                );
                recs.push((key.clone(), label, rec));
            }
            let title = format!(
                "Force-displacement loops of three flywheels, X = {} mm, {frequency} Hz",
                mm(*amplitude)
            );
            loops_figure(name, title, recs)
        }
        FigureSpec::Frequencies {
            name,
            device,
            amplitude,
            frequencies,
        } => {
            let mut recs = Vec::new();
            for &fr in frequencies {
                let rec = test(spec, device, *amplitude, fr)?.1;
                recs.push((format!("{fr}Hz"), format!("{fr} Hz"), rec));
            }
            let d = self::device(spec, device)?;
            let title = format!(
                "Force-displacement loops, X = {} mm, m0 = {} kg",
                mm(*amplitude),
                d.flywheel_mass
            );
            loops_figure(name, title, recs)
        }
        FigureSpec::Maps {
            name,
            device,
            max_acceleration,
            max_velocity,
            cells,
        } => maps(spec, name, device, *max_acceleration, *max_velocity, *cells),
    }
}

/// The force parts of a device test (Figs 7 and 11).
const TEST_PARTS: [PartLine; 3] = [
    ("total F (eq 26)", 0, LineStyle::Solid, |p| p.total),
    ("inertia F_I (eq 16)", 1, LineStyle::Solid, |p| p.inertia),
    ("friction F_f (eq 24)", 2, LineStyle::Dashed, |p| p.friction),
];

/// The inertia force's composition (Figs 8 and 12).
const INERTIA_PARTS: [PartLine; 3] = [
    ("inertia F_I", 0, LineStyle::Solid, |p| p.inertia),
    ("f_I1 = I_m a x''", 1, LineStyle::Dashed, |p| p.f_i1),
    ("f_I2 = I_m b x'²", 2, LineStyle::Dotted, |p| p.f_i2),
];

/// One simulated test at (amplitude, frequency): the force `parts` against time, displacement
/// and acceleration, three panels sharing one force axis.
fn test_figure(
    spec: &LoopsSpec,
    name: &str,
    device: &str,
    (amplitude, frequency): (f64, f64),
    parts: &[PartLine],
) -> Result<Built, StudyError> {
    let (d, rec) = test(spec, device, amplitude, frequency)?;
    let all = parts
        .iter()
        .flat_map(|(_, _, _, g)| rec.force.iter().map(g))
        .collect::<Vec<_>>();
    let faxis = Axis::fit("force [N]", all);
    let abscissae: [(&str, &str, Vec<f64>); 3] = [
        ("(a) force against time", "time [s]", rec.t.clone()),
        (
            "(b) force against displacement",
            "displacement x [mm]",
            rec.x.iter().map(|x| x * 1e3).collect(),
        ),
        (
            "(c) force against acceleration",
            "acceleration [m/s²]",
            rec.acc.clone(),
        ),
    ];
    let panels = abscissae
        .into_iter()
        .map(|(title, xl, xs)| {
            let mut p = Panel::new(title, Axis::fit(xl, xs.iter().copied()), faxis.clone());
            p.legend = LegendPosition::UpperLeft;
            for (label, c, style, g) in parts {
                let pts = xs
                    .iter()
                    .zip(&rec.force)
                    .map(|(&x, fp)| (x, g(fp)))
                    .collect();
                p = p.line(Some(label), *c, *style, pts);
            }
            p
        })
        .collect();
    let title = format!(
        "Crank inerter, m0 = {} kg, x_B0 = {} mm, X = {} mm, {} Hz (I_m = {:.4e} kg m²)",
        d.flywheel_mass,
        mm(d.geometry.x_b0()),
        mm(amplitude),
        frequency,
        d.rotational_inertia()
    );
    let figure = Figure {
        title,
        panels,
        grid: (1, 3),
        size: (2100, 720),
    };
    Ok((name.to_owned(), figure, vec![("record".into(), rec)]))
}

/// Two panels, inertia force and total force against displacement, one line per record.
fn loops_figure(
    name: &str,
    title: String,
    recs: impl IntoIterator<Item = (String, String, TestRecord)>,
) -> Result<Built, StudyError> {
    let recs: Vec<_> = recs.into_iter().collect();
    let xs = || {
        recs.iter()
            .flat_map(|(_, _, r)| r.x.iter().map(|x| x * 1e3))
    };
    let fs = recs
        .iter()
        .flat_map(|(_, _, r)| r.force.iter().flat_map(|f| [f.inertia, f.total]));
    let faxis = Axis::fit("force [N]", fs);
    let xaxis = Axis::fit("displacement x [mm]", xs());
    let mut a = Panel::new("(a) inertia force F_I", xaxis.clone(), faxis.clone());
    let mut b = Panel::new("(b) total force F = F_I + F_f", xaxis, faxis);
    a.legend = LegendPosition::UpperLeft;
    b.legend = LegendPosition::UpperLeft;
    for (i, (_, label, r)) in recs.iter().enumerate() {
        let pts = |g: fn(&crate::model::ForceParts) -> f64| {
            r.x.iter()
                .zip(&r.force)
                .map(|(x, f)| (x * 1e3, g(f)))
                .collect()
        };
        a = a.line(Some(label), i, LineStyle::Solid, pts(|f| f.inertia));
        b = b.line(Some(label), i, LineStyle::Solid, pts(|f| f.total));
    }
    let figure = Figure {
        title,
        panels: vec![a, b],
        grid: (1, 2),
        size: (1600, 720),
    };
    Ok((
        name.to_owned(),
        figure,
        recs.into_iter().map(|(k, _, r)| (k, r)).collect(),
    ))
}

/// Fig. 5: f_I1 over (x, x'') and f_I2 over (x, x') as heat maps over 95 % of the stroke.
fn maps(
    spec: &LoopsSpec,
    name: &str,
    key: &str,
    max_acc: f64,
    max_vel: f64,
    cells: usize,
) -> Result<Built, StudyError> {
    if !(2..=1000).contains(&cells) {
        return Err(StudyError::invalid("cells", cells, "[2, 1000]"));
    }
    if !(max_acc.is_finite() && max_acc > 0.0) {
        return Err(StudyError::invalid("max_acceleration", Num(max_acc), "> 0"));
    }
    if !(max_vel.is_finite() && max_vel > 0.0) {
        return Err(StudyError::invalid("max_velocity", Num(max_vel), "> 0"));
    }
    let d = device(spec, key)?;
    let (lo, hi) = d.geometry.usable_stroke(0.05);
    let edges = |a: f64, b: f64| {
        (0..=cells)
            .map(|i| a + (b - a) * i as f64 / cells as f64)
            .collect::<Vec<_>>()
    };
    let centre = |e: &[f64], i: usize| 0.5 * (e[i] + e[i + 1]);
    let xe = edges(lo, hi);
    let xe_mm: Vec<f64> = xe.iter().map(|x| x * 1e3).collect();
    let ae = edges(-max_acc, max_acc);
    let ve = edges(-max_vel, max_vel);
    let law = spec.friction_law;
    let field = |ye: &[f64], g: &dyn Fn(f64, f64) -> f64| {
        (0..cells)
            .map(|j| {
                (0..cells)
                    .map(|i| g(centre(&xe, i), centre(ye, j)))
                    .collect()
            })
            .collect::<Vec<Vec<f64>>>()
    };
    let f1 = field(&ae, &|x, a| d.force(x, 0.0, a, law).f_i1);
    let f2 = field(&ve, &|x, v| d.force(x, v, 0.0, law).f_i2);
    let mut pa = Panel::new(
        "(a) f_I1 = I_m a(x) x''",
        Axis::linear("displacement x [mm]", xe_mm[0], xe_mm[cells]),
        Axis::linear("acceleration x'' [m/s²]", -max_acc, max_acc),
    );
    pa.heat_map = Some(HeatMap {
        x_edges: xe_mm.clone(),
        y_edges: ae,
        values: f1,
        label: "f_I1 [N]".into(),
    });
    let mut pb = Panel::new(
        "(b) f_I2 = I_m b(x) x'²",
        Axis::linear("displacement x [mm]", xe_mm[0], xe_mm[cells]),
        Axis::linear("velocity x' [m/s]", -max_vel, max_vel),
    );
    pb.heat_map = Some(HeatMap {
        x_edges: xe_mm,
        y_edges: ve,
        values: f2,
        label: "f_I2 [N]".into(),
    });
    let title = format!(
        "Inertia force parts, r = {} mm, l = {} mm, x_B0 = {} mm, R = {} mm, m0 = {} kg (95 % of the stroke)",
        mm(d.geometry.r()),
        mm(d.geometry.l()),
        mm(d.geometry.x_b0()),
        mm(d.flywheel_radius),
        d.flywheel_mass
    );
    Ok((
        name.to_owned(),
        Figure {
            title,
            panels: vec![pa, pb],
            grid: (1, 2),
            size: (1800, 760),
        },
        Vec::new(),
    ))
}
