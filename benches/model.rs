//! Cost of the constitutive model: a, b and slopes across the stroke (the inner loop of every
//! solver).

use crank_inerter::model::{Inerter, NondimIsolator};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn coefficients(c: &mut Criterion) {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).expect("Fig. 15 parameters");
    let ys: Vec<f64> = (0..1024)
        .map(|i| -0.99 + 1.98 * f64::from(i) / 1023.0)
        .collect();
    c.bench_function("crank_terms_1024_points", |b| {
        b.iter(|| {
            let mut s = 0.0;
            for &y in &ys {
                let t = iso.inerter.terms(black_box(y));
                s += t.inertance + t.velocity + t.d_inertance + t.d_velocity;
            }
            s
        })
    });
}

criterion_group!(benches, coefficients);
criterion_main!(benches);
