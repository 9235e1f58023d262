//! The whole Fig. 15 crank response by harmonic balance: every branch over [0.1, 10] up to the
//! default dead-point margin, events located, with stability by Hill's method, by the monodromy,
//! and without; at H = 32 (every TR within 1e-6 of H = 64, tests/hb.rs) and with the default
//! harmonics chosen per segment; the last also with the two range ends traced at once, as
//! `crank frc` traces them (`StartOrder::AtOnce`, on rayon's global pool).

use crank_inerter::hb::HbSolver;
use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions, StabilityMethod};
use crank_inerter::model::NondimIsolator;
use crank_inerter::periodic::{frequency_response_of_each_ordered, harmonic_balance, StartOrder};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn fig15(c: &mut Criterion) {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).expect("Fig. 15 parameters");
    let req = FrcRequest::default();
    let mut group = c.benchmark_group("fig15_crank_hb");
    group.sample_size(20);
    let cases = [
        ("h32_hill", Harmonics::Fixed(32), StabilityMethod::Hill),
        (
            "h32_monodromy",
            Harmonics::Fixed(32),
            StabilityMethod::Monodromy,
        ),
        (
            "h32_without_stability",
            Harmonics::Fixed(32),
            StabilityMethod::None,
        ),
        (
            "auto_hill",
            HbOptions::default().harmonics,
            StabilityMethod::Hill,
        ),
    ];
    for (name, harmonics, stability) in cases {
        let opts = HbOptions {
            harmonics,
            stability,
            ..HbOptions::default()
        };
        let r = harmonic_balance(&iso, &req, &opts).expect("Fig. 15 response");
        let points: usize = r.branches.iter().map(|b| b.points.len()).sum();
        eprintln!("{name}: {} branches, {points} points", r.branches.len());
        group.bench_function(name, |b| {
            b.iter(|| harmonic_balance(black_box(&iso), &req, &opts).map(|r| r.branches.len()))
        });
    }
    let solver = HbSolver::new(&iso, HbOptions::default()).expect("default options");
    group.bench_function("auto_hill_starts_at_once", |b| {
        b.iter(|| {
            frequency_response_of_each_ordered(black_box(&solver), &req, StartOrder::AtOnce)
                .map(|r| r.0.branches.len())
        })
    });
    group.finish();
}

criterion_group!(benches, fig15);
criterion_main!(benches);
