//! One design evaluation of studies/design.toml at its optimum (HB frequency response over the
//! band, isola guard, critical points refined), and the IFT gradients of every critical point.
//! An SQP iteration costs about one of each; `crank optimise` runs about 300 of them over
//! ten starts on two cores (BENCHMARKS.md).

use std::path::Path;

use crank_inerter::optimise::{evaluate, gradients, Design, EvalOptions};
use crank_inerter::study::design::DesignSpec;
use crank_inerter::study::read_spec;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn design(c: &mut Criterion) {
    let spec: DesignSpec = read_spec(Path::new("studies/design.toml")).expect("design study");
    let p = spec.problem().expect("valid problem");
    let optimum = Design {
        r: 0.008000000045123896,
        l: 0.14218339011729555,
        flywheel_radius: 0.13999999946305508,
        m0: 2.499999993353952,
        x_b0: 0.1396566617701321,
    };
    let z = p.scaled(&optimum);
    let opts = EvalOptions::default();
    let e = evaluate(&p, &z, &opts).expect("evaluates");
    eprintln!(
        "optimum: peak TR {:.6}, {} candidates, {} branches",
        e.peak_tr,
        e.candidates.len(),
        e.response.branches.len()
    );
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
    group.finish();
}

criterion_group!(benches, design);
criterion_main!(benches);
