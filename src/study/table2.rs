//! Table 2 of the paper: inertance (eq 22) and negative stiffness (eq 23) of the prototype at the
//! largest displacement of 2 Hz tests with X = 11, 12, 13 mm, under each reading of its inertia.

use serde::Serialize;

use crate::model::{CrankDevice, CrankGeometry, ModelError};

/// The paper's Table 2: (X in mm, m_in in kg, k_in in N/mm).
pub const PAPER: [(f64, f64, f64); 3] = [
    (11.0, 199.8, -31.6),
    (12.0, 356.9, -56.4),
    (13.0, 409.8, -64.7),
];

/// One row of a reading.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Amplitude X (mm).
    pub amplitude_mm: f64,
    /// Inertance m_in at x = X (kg, eq 22).
    pub inertance_kg: f64,
    /// Negative stiffness k_in at x = X (N/mm, eq 23).
    pub negative_stiffness_n_per_mm: f64,
    /// The paper's inertance (kg).
    pub paper_inertance_kg: f64,
    /// The paper's negative stiffness (N/mm).
    pub paper_negative_stiffness_n_per_mm: f64,
    /// (ours - paper) / paper for the inertance.
    pub relative_difference: f64,
}

/// Table 2 under one reading of the stated parameters.
#[derive(Debug, Clone, Serialize)]
pub struct Reading {
    /// Short name.
    pub name: &'static str,
    /// What is assumed.
    pub assumption: &'static str,
    /// Rotational inertia used (kg m^2).
    pub rotational_inertia: f64,
    /// Which turning point: +1 for x = +X (near the inner dead point), -1 for x = -X.
    pub side: f64,
    /// The three rows.
    pub rows: Vec<Row>,
    /// m_in(12)/m_in(11) and m_in(13)/m_in(12).
    pub ratios: [f64; 2],
}

/// The whole comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Table2 {
    /// Test frequency (Hz).
    pub frequency_hz: f64,
    /// Flywheel mass m0 (kg).
    pub flywheel_mass: f64,
    /// Identified x_B0 (m).
    pub x_b0: f64,
    /// The paper's ratios m_in(12)/m_in(11) and m_in(13)/m_in(12).
    pub paper_ratios: [f64; 2],
    /// The readings, the first being the one the loops study uses.
    pub readings: Vec<Reading>,
}

/// Computes Table 2 under each reading (r = 15, l = 100, R = 130 mm, x_B0 = 99.5 mm,
/// m0 = 1.787 kg, I_m0 = 1.72e4 kg mm^2, 2 Hz).
pub fn compute() -> Result<Table2, ModelError> {
    let geometry = CrankGeometry::new(0.015, 0.100, 0.0995)?;
    let (m0, radius, measured) = (1.787, 0.130, 1.72e-2);
    let disc = 0.5 * m0 * radius * radius;
    let omega = 2.0 * std::f64::consts::PI * 2.0;
    let readings: [(&str, &str, f64, f64); 4] = [
        (
            "measured total",
            "I_m = I_m0 = 1.72e4 kg mm^2, read as the total inertia identified in this test case (flywheel + crankshaft); x = +X",
            measured,
            1.0,
        ),
        (
            "disc only",
            "I_m = m0 R^2 / 2 (eq 14 as printed, flywheel only); x = +X",
            disc,
            1.0,
        ),
        (
            "disc + I_m0",
            "I_m = m0 R^2 / 2 + I_m0 (I_m0 read as the crankshaft alone); x = +X",
            disc + measured,
            1.0,
        ),
        (
            "measured total, x = -X",
            "I_m = I_m0 = 1.72e4 kg mm^2 at the other turning point x = -X",
            measured,
            -1.0,
        ),
    ];
    let mut out = Vec::new();
    for (name, assumption, inertia, side) in readings {
        let device = CrankDevice::new(geometry, m0, radius, inertia - disc, 0.0)?;
        let rows: Vec<Row> = PAPER
            .iter()
            .map(|&(x_mm, m_paper, k_paper)| {
                let (x, amp) = (side * x_mm * 1e-3, x_mm * 1e-3);
                // At x = +-X the factor (x - X^2/x) of eq 22 vanishes: m_in = I_m a(X).
                let m = device.harmonic_inertance(x, amp).unwrap_or(f64::NAN);
                let k = device
                    .harmonic_negative_stiffness(x, amp, omega)
                    .unwrap_or(f64::NAN);
                Row {
                    amplitude_mm: x_mm,
                    inertance_kg: m,
                    negative_stiffness_n_per_mm: k * 1e-3,
                    paper_inertance_kg: m_paper,
                    paper_negative_stiffness_n_per_mm: k_paper,
                    relative_difference: (m - m_paper) / m_paper,
                }
            })
            .collect();
        let ratios = [
            rows[1].inertance_kg / rows[0].inertance_kg,
            rows[2].inertance_kg / rows[1].inertance_kg,
        ];
        out.push(Reading {
            name,
            assumption,
            rotational_inertia: inertia,
            side,
            rows,
            ratios,
        });
    }
    Ok(Table2 {
        frequency_hz: 2.0,
        flywheel_mass: m0,
        x_b0: geometry.x_b0(),
        paper_ratios: [PAPER[1].1 / PAPER[0].1, PAPER[2].1 / PAPER[1].1],
        readings: out,
    })
}

/// The comparison as a plain-text table.
pub fn render_text(t: &Table2) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Table 2: inertance (eq 22) and negative stiffness (eq 23) at x = X, {} Hz, m0 = {} kg, x_B0 = {} mm,\nr = 15 mm, l = 100 mm, R = 130 mm. At x = +-X the (x - X^2/x) term of eq 22 vanishes: m_in = I_m a(X).\n",
        t.frequency_hz,
        t.flywheel_mass,
        t.x_b0 * 1e3
    );
    let _ = writeln!(
        s,
        "{:<24} {:>6} {:>12} {:>12} {:>14} {:>14} {:>9}",
        "reading", "X [mm]", "m_in [kg]", "paper [kg]", "k_in [N/mm]", "paper [N/mm]", "diff"
    );
    for r in &t.readings {
        for row in &r.rows {
            let _ = writeln!(
                s,
                "{:<24} {:>6} {:>12.1} {:>12.1} {:>14.1} {:>14.1} {:>8.1}%",
                r.name,
                row.amplitude_mm,
                row.inertance_kg,
                row.paper_inertance_kg,
                row.negative_stiffness_n_per_mm,
                row.paper_negative_stiffness_n_per_mm,
                100.0 * row.relative_difference
            );
        }
    }
    let _ = writeln!(s, "\nAssumptions:");
    for r in &t.readings {
        let _ = writeln!(s, "  {:<24} {}", r.name, r.assumption);
    }
    let _ = writeln!(
        s,
        "\nRatios m_in(12)/m_in(11), m_in(13)/m_in(12): paper {:.3}, {:.3}",
        t.paper_ratios[0], t.paper_ratios[1]
    );
    for r in &t.readings {
        let _ = writeln!(s, "  {:<24} {:.3}, {:.3}", r.name, r.ratios[0], r.ratios[1]);
    }
    let _ = writeln!(
        s,
        "ln a(x) is convex on the stroke, so for any constant I_m and x_B0 the first ratio is below\nthe second; the paper's first ratio is above its second. No constant reading reproduces Table 2\n(see README, \"Table 2\")."
    );
    s
}
