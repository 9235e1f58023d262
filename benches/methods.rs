//! The same Fig. 15 crank response by the three methods: HB continuation (H = 32), shooting
//! continuation (Dopri5, rtol 1e-11) and an upward RK4 sweep (200 steps per period) over
//! [0.1, 10]; the sweep step is 0.01 to keep the bench short (its cost scales as 1 / step).

use crank_inerter::hb::{self, FrcRequest, Harmonics, HbOptions};
use crank_inerter::model::NondimIsolator;
use crank_inerter::shooting::{self, ShootingOptions};
use crank_inerter::sweep::{sweep, SweepOptions};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn methods(c: &mut Criterion) {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).expect("Fig. 15 parameters");
    let req = FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        dead_point_margin: 0.01,
        starts: Vec::new(),
    };
    let mut g = c.benchmark_group("fig15_methods");
    g.sample_size(10);
    let hopts = HbOptions {
        harmonics: Harmonics::Fixed(32),
        ..HbOptions::default()
    };
    g.bench_function("hb_continuation", |b| {
        b.iter(|| hb::frequency_response(black_box(&iso), &req, &hopts).map(|r| r.branches.len()))
    });
    let sopts = ShootingOptions::default();
    g.bench_function("shooting_continuation", |b| {
        b.iter(|| {
            shooting::frequency_response(black_box(&iso), &req, &sopts).map(|r| r.branches.len())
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

criterion_group!(benches, methods);
criterion_main!(benches);
