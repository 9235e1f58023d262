//! Networks: the five-storey building's whole frequency response over its first three modes
//! (H = 16, Hill stability at every point, 5 degrees of freedom, 165 unknowns), linear and with
//! studies/building.toml's crank-inerter brace, and Fig. 15's
//! isolator through the network path against the dedicated model (H = 32, Hill).

use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions};
use crank_inerter::model::network::{SystemAddition, SystemSpec};
use crank_inerter::model::NondimIsolator;
use crank_inerter::periodic::harmonic_balance;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn system(path: &str) -> crank_inerter::model::network::Network {
    let text = std::fs::read_to_string(path).expect("system file");
    let spec: SystemSpec = toml::from_str(&text).expect("valid system");
    spec.build().expect("builds")
}

/// studies/systems/building.toml with the addition of studies/building.toml's curve "crank
/// inerter brace".
fn braced_building() -> crank_inerter::model::network::Network {
    let text = std::fs::read_to_string("studies/systems/building.toml").expect("system file");
    let mut spec: SystemSpec = toml::from_str(&text).expect("valid system");
    let study: toml::Table = std::fs::read_to_string("studies/building.toml")
        .expect("building study")
        .parse()
        .expect("valid study");
    let curve = study["curves"]
        .as_array()
        .and_then(|c| {
            c.iter()
                .find(|c| c.get("label").and_then(|l| l.as_str()) == Some("crank inerter brace"))
        })
        .expect("the crank brace's curve");
    let add: SystemAddition = curve["add"].clone().try_into().expect("valid addition");
    spec.extend(&add);
    spec.build().expect("builds")
}

fn fixed(h: usize) -> HbOptions {
    HbOptions {
        harmonics: Harmonics::Fixed(h),
        ..HbOptions::default()
    }
}

fn building(c: &mut Criterion) {
    let net = system("studies/systems/building.toml");
    let req = FrcRequest {
        omega_min: 0.15,
        omega_max: 1.45,
        ..FrcRequest::default()
    };
    let opts = fixed(16);
    let r = harmonic_balance(&net, &req, &opts).expect("building response");
    let points: usize = r.branches.iter().map(|b| b.points.len()).sum();
    eprintln!("building: {points} points");
    let mut g = c.benchmark_group("network");
    g.sample_size(10);
    g.bench_function("building_h16_hill", |b| {
        b.iter(|| harmonic_balance(black_box(&net), &req, &opts).map(|r| r.branches.len()))
    });
    // The same building with studies/building.toml's crank-inerter brace (ground - floor 1).
    let braced = braced_building();
    let r = harmonic_balance(&braced, &req, &opts).expect("braced building response");
    let points: usize = r.branches.iter().map(|b| b.points.len()).sum();
    eprintln!("braced building: {points} points");
    g.bench_function("building_crank_brace_h16_hill", |b| {
        b.iter(|| harmonic_balance(black_box(&braced), &req, &opts).map(|r| r.branches.len()))
    });
    let one_node = system("studies/systems/isolator.toml");
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).expect("Fig. 15");
    let req = FrcRequest::default();
    let opts = fixed(32);
    g.bench_function("fig15_network_h32", |b| {
        b.iter(|| harmonic_balance(black_box(&one_node), &req, &opts).map(|r| r.branches.len()))
    });
    g.bench_function("fig15_dedicated_h32", |b| {
        b.iter(|| harmonic_balance(black_box(&iso), &req, &opts).map(|r| r.branches.len()))
    });
    g.finish();
}

criterion_group!(benches, building);
criterion_main!(benches);
