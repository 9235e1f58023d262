//! The whole Fig. 15 crank response by harmonic balance: every branch over [0.1, 10] up to the
//! default dead-point margin, events located, with and without Floquet stability at every point.
//! H = 32 keeps every TR within 1e-6 of the H = 64 result (tests/hb.rs).

use crank_inerter::hb::{frequency_response, FrcRequest, Harmonics, HbOptions};
use crank_inerter::model::NondimIsolator;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn fig15(c: &mut Criterion) {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).expect("Fig. 15 parameters");
    let req = FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        dead_point_margin: 0.01,
        starts: Vec::new(),
    };
    let mut group = c.benchmark_group("fig15_crank_hb");
    group.sample_size(20);
    for stability in [true, false] {
        let opts = HbOptions {
            harmonics: Harmonics::Fixed(32),
            stability,
            ..HbOptions::default()
        };
        let r = frequency_response(&iso, &req, &opts).expect("Fig. 15 response");
        let points: usize = r.branches.iter().map(|b| b.points.len()).sum();
        let name = if stability {
            "with_stability"
        } else {
            "without_stability"
        };
        eprintln!("{name}: {} branches, {points} points", r.branches.len());
        group.bench_function(name, |b| {
            b.iter(|| frequency_response(black_box(&iso), &req, &opts).map(|r| r.branches.len()))
        });
    }
    group.finish();
}

criterion_group!(benches, fig15);
criterion_main!(benches);
