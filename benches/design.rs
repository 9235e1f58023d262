//! One design evaluation of studies/design.toml at an optimum (HB frequency response over the
//! band, isola guard, critical points refined), and the IFT gradients of every critical point;
//! each counting the period-one swings (the default) and every swing of period 1, 2 and 4;
//! and one evaluation counting the turning crank too (`motions = "all"`).
//! An SQP iteration costs about one of each; `crank optimise` runs about 300 of them over
//! ten starts on two cores (BENCHMARKS.md). Then the same for a network's design: the crank
//! TID of studies/tid_design.toml at its design as given.

use std::path::Path;

use crank_inerter::optimise::{evaluate, gradients, Design, EvalOptions, Motions};
use crank_inerter::study::design::DesignSpec;
use crank_inerter::study::read_spec;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn design(c: &mut Criterion) {
    let spec: DesignSpec = read_spec(Path::new("studies/design.toml")).expect("design study");
    let p = spec.problem().expect("valid problem");
    // The offset optimum as committed on 2026-12-18 (figures/design/summary.json then; the
    // committed one is now the centred design at l = 126.6 mm, docs/design.md): BENCHMARKS.md's
    // rows are at this design.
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
    let all = EvalOptions {
        motions: Motions::All,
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
    group.bench_function("evaluate_all", |b| {
        b.iter(|| evaluate(black_box(&p), &z, &all).map(|e| e.peak_tr))
    });
    group.finish();
}

/// One evaluation of the crank TID's design (its band by HB at H = 16, the critical points
/// refined) and the IFT gradients of its critical points.
fn tid_design(c: &mut Criterion) {
    use crank_inerter::optimise::DesignSpace;
    use crank_inerter::study::StudyFile;
    let Ok(StudyFile::SystemDesign(spec)) = StudyFile::read(Path::new("studies/tid_design.toml"))
    else {
        panic!("studies/tid_design.toml is a system design study");
    };
    let p = spec.problem().expect("valid problem");
    let z = p.scaled(&[0.0826446, 0.0305191, 0.10308204914618908]);
    let e = p.evaluate(&z).expect("evaluates");
    eprintln!(
        "crank TID as given: peak {:.6}, {} candidates, {} points",
        e.peak,
        e.candidates.len(),
        e.response
            .branches
            .iter()
            .map(|b| b.points.len())
            .sum::<usize>()
    );
    let mut group = c.benchmark_group("tid_design");
    group.sample_size(10);
    group.bench_function("evaluate", |b| {
        b.iter(|| p.evaluate(black_box(&z)).map(|e| e.peak))
    });
    group.bench_function("gradients", |b| {
        b.iter(|| {
            let mut e = e.clone();
            p.gradients(&mut e);
            e.candidates.len()
        })
    });
    group.finish();
}

criterion_group!(benches, design, tid_design);
criterion_main!(benches);
