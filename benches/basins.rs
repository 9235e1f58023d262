//! Basin censuses of the design optimum's crank-angle model (figures/design), 16 of the states
//! the rig test draws (any angle, up to 25 rad/s) at four of its frequencies: settling every
//! state fully against stopping the states that reach an attractor found before (capture), and
//! RK4 (200 steps a period) against Dopri5 (rtol 1e-11), the rig's two integrators. Before
//! timing, each census's attractors, counts and forcing periods are printed: the integrators'
//! and the capture's agreement, and the periods saved, do not depend on the machine.

use crank_inerter::basins::{census, BasinCensus, BasinOptions};
use crank_inerter::model::{CrankAngleIsolator, NondimIsolator};
use crank_inerter::study::rig::{CensusIntegrator, RigSpec};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

/// The offset design at l = 147.69 mm (figures/design/summary.json's optimum until the SQP's
/// penalty rule was mended on 2026-12-24; BENCHMARKS.md's basin rows are at this design) in the
/// non-dimensional form: mu_in, xi, L, X_B0, F_e; its natural frequency is 2 Hz, so
/// Omega = f / 2 Hz.
fn optimum() -> CrankAngleIsolator {
    let nd = NondimIsolator::crank(
        2.852051517673888,
        0.02,
        18.461206184398662,
        18.145709178682484,
        0.09374999980525749,
    )
    .expect("the optimum is a valid isolator");
    CrankAngleIsolator::new(&nd).expect("and a valid crank-angle model")
}

/// (motion, period, turns, count) of each attractor, then the unsettled and failed states.
fn counts(c: &BasinCensus) -> String {
    let b: Vec<String> = c
        .basins
        .iter()
        .map(|b| {
            let p = &b.point;
            format!(
                "{:?}/{}/{} TR {:.6} x{}",
                p.motion, p.period, p.turns, p.tr, b.count
            )
        })
        .collect();
    format!(
        "{} | unsettled {} failed {}",
        b.join(", "),
        c.unsettled,
        c.failed
    )
}

fn basins(c: &mut Criterion) {
    let model = optimum();
    let rig = RigSpec::default();
    let hz = rig.frequencies((0.2, 20.0));
    let mut group = c.benchmark_group("census");
    group.sample_size(10);
    // 0.45 Hz: one swing; 0.99 Hz: a swing and the period-2 motion over the upper dead point
    // (intertwined basins); 4.9 and 20 Hz: one swing, slow transients.
    for i in [4, 8, 16, 23] {
        let omega = hz[i] / 2.0;
        let states = rig.draw(i, hz[i], model.rest_angle())[..16].to_vec();
        let cases = [
            ("rk4_full", CensusIntegrator::Rk4, 0.0),
            ("rk4", CensusIntegrator::Rk4, 1e-4),
            ("dopri5", CensusIntegrator::Dopri5, 1e-4),
        ];
        for (name, integrator, capture_tol) in cases {
            let opts = BasinOptions {
                capture_tol,
                ..integrator.basin_options(omega)
            };
            let once = census(&model, omega, &states, &opts).expect("the census runs");
            eprintln!(
                "{:.3} Hz {name}: {} periods; {}",
                hz[i],
                once.periods,
                counts(&once)
            );
            let id = format!("{:.2}Hz/{name}", hz[i]);
            group.bench_function(id, |b| {
                b.iter(|| census(black_box(&model), omega, &states, &opts).map(|c| c.periods))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, basins);
criterion_main!(benches);
