//! Fig. 15's crank-inerter response from the library, no TOML: the isolator of eq 32 with
//! mu_in = 0.5, xi = 0.02, L = X_B0 = 10, F_e = 0.05, traced by harmonic balance over
//! [0.1, 10] with Hill stability; prints each branch's end and events.
//!
//! Run: cargo run --example fig15

use crank_inerter::model::isolator_outputs::TR_PEAK;
use crank_inerter::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05)?;
    let request = FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        limit_margin: 0.01,
        ..FrcRequest::default()
    };
    let response = harmonic_balance(&iso, &request, &HbOptions::default())?;
    for b in &response.branches {
        println!(
            "branch of {} points, ends: {:?}",
            b.points.len(),
            b.end_reason
        );
        for e in &b.events {
            println!(
                "  {:?} at Omega = {:.9}, TR = {:.6}",
                e.kind,
                e.omega,
                e.point.output(TR_PEAK)
            );
        }
    }
    let pd = response
        .branches
        .iter()
        .flat_map(|b| &b.events)
        .find(|e| e.kind == EventKind::PeriodDoubling)
        .ok_or("no period doubling")?;
    // The independent shooting reference (tests/reference/REFERENCES.md): 0.569723929385.
    assert!((pd.omega - 0.569_723_929_385).abs() < 1e-7);
    Ok(())
}

/// `cargo test` runs the example (`test = true` in Cargo.toml), so it cannot rot.
#[test]
fn the_example_runs() {
    main().unwrap();
}
