//! The same Fig. 15 crank response by the three methods: HB continuation (H = 32), shooting
//! continuation (Dopri5, rtol 1e-11) and an upward RK4 sweep (200 steps per period) over
//! [0.1, 10]; the sweep step is 0.01 to keep the bench short (its cost scales as 1 / step).
//! Then HB and shooting in the crank angle on the same branches.

use crank_inerter::continuation::ContinuationOptions;
use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions, StartPoint};
use crank_inerter::model::{CrankAngleIsolator, NondimIsolator};
use crank_inerter::periodic;
use crank_inerter::shooting::ShootingOptions;
use crank_inerter::sweep::{sweep, SweepOptions};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn methods(c: &mut Criterion) {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).expect("Fig. 15 parameters");
    let req = FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        limit_margin: 0.01,
        starts: Vec::new(),
    };
    let mut g = c.benchmark_group("fig15_methods");
    g.sample_size(10);
    let hopts = HbOptions {
        harmonics: Harmonics::Fixed(32),
        ..HbOptions::default()
    };
    g.bench_function("hb_continuation", |b| {
        b.iter(|| {
            crank_inerter::periodic::harmonic_balance(black_box(&iso), &req, &hopts)
                .map(|r| r.branches.len())
        })
    });
    let sopts = ShootingOptions::default();
    g.bench_function("shooting_continuation", |b| {
        b.iter(|| {
            crank_inerter::periodic::shooting(black_box(&iso), &req, &sopts)
                .map(|r| r.branches.len())
        })
    });
    let wopts = SweepOptions {
        omega_step: 0.01,
        ..SweepOptions::default()
    };
    g.bench_function("rk4_sweep_up_step_0.01", |b| {
        b.iter(|| sweep(black_box(&iso), &wopts).map(|r| r.points.len()))
    });
    g.finish();
}

/// HB and shooting in the crank angle on the same branches: Fig. 15's two swinging branches
/// over [0.55, 1.25] (both methods reach the ends there), the turning branch through its fold
/// over [0.65, 1.3], and the design optimum's period-2 family; H = 32, shooting with 1024
/// output samples, max step 0.05 for both.
fn crank_angle(c: &mut Criterion) {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).expect("Fig. 15 parameters");
    let ca = CrankAngleIsolator::new(&iso).expect("a crank with a flywheel");
    let continuation = ContinuationOptions {
        max_step: 0.05,
        ..ContinuationOptions::default()
    };
    let hopts = HbOptions {
        harmonics: Harmonics::Fixed(32),
        continuation: continuation.clone(),
        ..HbOptions::default()
    };
    let sopts = ShootingOptions {
        samples: 1024,
        continuation,
        ..ShootingOptions::default()
    };
    let swing = FrcRequest {
        omega_min: 0.55,
        omega_max: 1.25,
        limit_margin: 0.01,
        starts: Vec::new(),
    };
    let turn = FrcRequest {
        omega_min: 0.65,
        omega_max: 1.3,
        limit_margin: 0.01,
        starts: vec![StartPoint {
            omega: 0.7,
            amplitude: 2.6214,
            sine: 0.974,
        }],
    };
    let mut g = c.benchmark_group("crank_angle");
    g.sample_size(10);
    for (name, req, turns) in [("swinging", &swing, 0), ("turning", &turn, 1)] {
        g.bench_function(format!("hb_phi_{name}"), |b| {
            b.iter(|| {
                periodic::phi_harmonic_balance(black_box(&ca), req, &hopts, turns, 1)
                    .map(|r| r.branches.len())
            })
        });
        g.bench_function(format!("shooting_phi_{name}"), |b| {
            b.iter(|| {
                periodic::phi_shooting(black_box(&ca), req, &sopts, turns, 1)
                    .map(|r| r.branches.len())
            })
        });
    }
    // The design optimum's period-2 motion over the dead point, both ways over two periods, over
    // [0.3, 0.6] from a state on it (tests/subharmonic.rs).
    let opt = NondimIsolator::crank(
        2.8520514908350894,
        0.02,
        17.772923664413998,
        17.457082622800066,
        0.09374999947120435,
    )
    .expect("the design optimum");
    let opt = CrankAngleIsolator::new(&opt).expect("a crank with a flywheel");
    let two = FrcRequest {
        omega_min: 0.3,
        omega_max: 0.6,
        limit_margin: 0.01,
        starts: vec![StartPoint {
            omega: 0.5,
            amplitude: 2.9856936211087612,
            sine: 0.8442100431414927,
        }],
    };
    g.bench_function("hb_phi_period_two", |b| {
        b.iter(|| {
            periodic::phi_harmonic_balance(black_box(&opt), &two, &hopts, 0, 2)
                .map(|r| r.branches.len())
        })
    });
    g.bench_function("shooting_phi_period_two", |b| {
        b.iter(|| {
            periodic::phi_shooting(black_box(&opt), &two, &sopts, 0, 2).map(|r| r.branches.len())
        })
    });
    g.finish();
}

criterion_group!(benches, methods, crank_angle);
criterion_main!(benches);
