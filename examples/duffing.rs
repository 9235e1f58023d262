//! A user-defined oscillator through the public trait: a softening-hardening Duffing
//! oscillator y'' + 2 xi y' + y + alpha y^3 = F cos(Omega tau), its frequency response by
//! harmonic balance with stability, and its folds printed.
//!
//! Run: cargo run --example duffing

use crank_inerter::prelude::*;

/// The oscillator: only the nonlinear force and its partials are the user's to write.
struct MyDuffing {
    xi: f64,
    alpha: f64,
    force: f64,
}

impl ForcedOscillator for MyDuffing {
    fn xi(&self) -> f64 {
        self.xi
    }
    fn forcing(&self) -> f64 {
        self.force
    }
    fn nonlinear(&self, y: f64, _v: f64, _a: f64) -> Partials {
        Partials {
            g: self.alpha * y * y * y,
            dy: 3.0 * self.alpha * y * y,
            dv: 0.0,
            da: 0.0,
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = MyDuffing {
        xi: 0.025,
        alpha: 0.1,
        force: 0.18,
    };
    let request = FrcRequest {
        omega_min: 0.5,
        omega_max: 1.6,
        ..FrcRequest::default()
    };
    let response = harmonic_balance(&model, &request, &HbOptions::default())?;
    for (i, branch) in response.branches.iter().enumerate() {
        let stable = branch.points.iter().filter(|p| p.stable).count();
        println!(
            "branch {i}: {} points ({stable} stable), ends: {:?}",
            branch.points.len(),
            branch.end_reason
        );
        for e in &branch.events {
            println!(
                "  {:?} at Omega = {:.7}, max|y| = {:.5}",
                e.kind,
                e.omega,
                e.point.y_max()
            );
        }
    }
    let folds = response
        .branches
        .iter()
        .flat_map(|b| &b.events)
        .filter(|e| e.kind == EventKind::Fold)
        .count();
    assert_eq!(folds, 2, "a hardening Duffing curve has two folds");
    Ok(())
}

/// `cargo test` runs the example (`test = true` in Cargo.toml), so it cannot rot.
#[test]
fn the_example_runs() {
    main().unwrap();
}
