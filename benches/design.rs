//! One design evaluation of studies/design.toml at its optimum (HB frequency response over the
//! band, isola guard, critical points refined), and the IFT gradients of every critical point;
//! each counting the period-one swings (the default) and every swing of period 1, 2 and 4.
//! An SQP iteration costs about one of each; `crank optimise` runs about 300 of them over
//! ten starts on two cores (BENCHMARKS.md).

use std::path::Path;

use crank_inerter::optimise::{evaluate, gradients, Design, EvalOptions, Motions};
use crank_inerter::study::design::DesignSpec;
use crank_inerter::study::read_spec;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn design(c: &mut Criterion) {
    let spec: DesignSpec = read_spec(Path::new("studies/design.toml")).expect("design study");
    let p = spec.problem().expect("valid problem");
    // The optimum as committed on 2026-12-18 (figures/design/summary.json then; today's, 7 um
    // away in l and x_B0, evaluates the same way): BENCHMARKS.md's rows are at this design.
    let optimum = Design {
        r: 0.00800000001669533,
        l: 0.1476872981337656,
        flywheel_radius: 0.13999999950293895,
        m0: 2.4999999975493163,
        x_b0: 0.14516332384027456,
    };
    let z = p.scaled(&optimum);
    let opts = EvalOptions::default();
    let swinging = EvalOptions {
        motions: Motions::Swinging,
        ..EvalOptions::default()
    };
    let e = evaluate(&p, &z, &opts).expect("evaluates");
    let es = evaluate(&p, &z, &swinging).expect("evaluates");
    for (name, e) in [("period one", &e), ("swinging", &es)] {
        eprintln!(
            "optimum, {name}: peak TR {:.6}, {} candidates, {} branches",
            e.peak_tr,
            e.candidates.len(),
            e.response.branches.len()
        );
    }
    let mut group = c.benchmark_group("design");
    group.sample_size(10);
    group.bench_function("evaluate", |b| {
        b.iter(|| evaluate(black_box(&p), &z, &opts).map(|e| e.peak_tr))
    });
    group.bench_function("gradients", |b| {
        b.iter(|| {
            let mut e = e.clone();
            gradients(black_box(&p), &mut e, &opts);
            e.candidates.len()
        })
    });
    group.bench_function("evaluate_swinging", |b| {
        b.iter(|| evaluate(black_box(&p), &z, &swinging).map(|e| e.peak_tr))
    });
    group.bench_function("gradients_swinging", |b| {
        b.iter(|| {
            let mut e = es.clone();
            gradients(black_box(&p), &mut e, &swinging);
            e.candidates.len()
        })
    });
    group.finish();
}

criterion_group!(benches, design);
criterion_main!(benches);
