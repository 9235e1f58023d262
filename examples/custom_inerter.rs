//! A custom inerter implemented outside the crate, through the public `Inerter` trait: a
//! stroke-dependent inerter whose inertance grows away from centre,
//! m(Y) = mu (1 + beta Y^2), c(Y) = m'(Y)/2 = mu beta Y (the velocity term of eq 16),
//! mounted in the isolator of eq 32 and traced by harmonic balance with stability.
//!
//! Checked against independent truth: with beta = 0 it is a classic inerter, whose isolator is
//! linear, so every point's transmissibility has the closed form of the linear frequency
//! response; with beta > 0 the growing inertance softens the isolator and its resonance moves
//! down.
//!
//! Run: cargo run --example custom_inerter

use crank_inerter::model::isolator_outputs::TR_PEAK;
use crank_inerter::model::InertiaTerms;
use crank_inerter::prelude::*;

/// The user's inerter: only its inertia terms and its stroke are the user's to write.
#[derive(Debug, Clone)]
struct GrowingInerter {
    /// Inertance at centre (mu_in, as a ratio to the isolated mass).
    mu: f64,
    /// Growth of the inertance with the squared displacement (units of r^-2).
    beta: f64,
}

impl Inerter for GrowingInerter {
    fn terms(&self, y: f64) -> InertiaTerms {
        InertiaTerms {
            inertance: self.mu * (1.0 + self.beta * y * y),
            velocity: self.mu * self.beta * y,
            d_inertance: 2.0 * self.mu * self.beta * y,
            d_velocity: self.mu * self.beta,
        }
    }

    fn stroke(&self) -> Option<(f64, f64)> {
        None
    }
}

/// The isolator of eq 32 (xi 0.02, F_e 0.05) with this inerter, traced over [0.3, 2].
fn response(beta: f64) -> Result<FrequencyResponse, Box<dyn std::error::Error>> {
    let inerter = GrowingInerter { mu: MU, beta };
    let iso = NondimIsolator::with_inerter(XI, 0.05, inerter)?;
    let request = FrcRequest {
        omega_min: 0.3,
        omega_max: 2.0,
        ..FrcRequest::default()
    };
    Ok(harmonic_balance(&iso, &request, &HbOptions::default())?)
}

const MU: f64 = 0.5;
const XI: f64 = 0.02;

/// The linear isolator's transmissibility in closed form: the force into the ground is
/// F - y'' (spring, damper and inerter), so with y = Y e^(i Omega tau)
/// TR^2 = ((1 - mu W^2)^2 + (2 xi W)^2) / ((1 - (1 + mu) W^2)^2 + (2 xi W)^2), W = Omega.
fn linear_tr(w: f64) -> f64 {
    let d = 2.0 * XI * w;
    let num = (1.0 - MU * w * w).powi(2) + d * d;
    let den = (1.0 - (1.0 + MU) * w * w).powi(2) + d * d;
    (num / den).sqrt()
}

/// The highest transmissibility among the response's points, and where.
fn peak(response: &FrequencyResponse) -> (f64, f64) {
    response
        .branches
        .iter()
        .filter_map(|b| b.peak_of(TR_PEAK))
        .fold((f64::NAN, 0.0), |best, p| {
            if best.1 >= p.tr {
                best
            } else {
                (p.omega, p.tr)
            }
        })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let linear = response(0.0)?;
    let errors: Vec<f64> = linear
        .branches
        .iter()
        .flat_map(|b| &b.points)
        .map(|p| (p.output(TR_PEAK) / linear_tr(p.omega) - 1.0).abs())
        .collect();
    assert!(errors.len() > 10, "a traced branch");
    // A NaN anywhere makes the check fail.
    let worst = errors.iter().fold(0.0, |m: f64, &e| {
        if e.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(e)
        }
    });
    let (w0, tr0) = peak(&linear);
    println!("beta = 0: peak TR {tr0:.6} at Omega {w0:.4}; largest relative error against the closed form {worst:.1e}");
    assert!(
        worst < 1e-9,
        "a constant-inertance inerter gives the linear closed form"
    );
    for beta in [0.01, 0.05] {
        let (w, tr) = peak(&response(beta)?);
        println!("beta = {beta}: peak TR {tr:.6} at Omega {w:.4}");
        assert!(
            w < w0,
            "a growing inertance softens the isolator: its resonance moves down"
        );
    }
    Ok(())
}

/// `cargo test` runs the example (`test = true` in Cargo.toml), so it cannot rot.
#[test]
fn the_example_runs() {
    main().unwrap();
}
