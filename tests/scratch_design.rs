use crank_inerter::optimise::*;
use std::time::Instant;

fn problem() -> DesignProblem {
    let iso = IsolatorSpec {
        m: 134.22355555555555,
        k: 21195.73431425557,
        c: None,
        xi: Some(0.02),
        f_e: 15.896800735691677,
        band_hz: [0.2, 20.0],
        crankshaft_inertia: 0.0,
    }
    .resolve()
    .unwrap();
    let bounds = Bounds {
        r: [0.008, 0.03],
        l: [0.05, 0.2],
        flywheel_radius: [0.05, 0.15],
        m0: [0.5, 3.0],
        x_b0: [0.04, 0.23],
    };
    let limits = Limits {
        stroke_max: 0.018,
        dead_point_margin: 0.0003,
        force_max: 200.0,
        flywheel_mass_max: 2.5,
        flywheel_radius_max: 0.14,
        rod_crank_ratio_min: 3.0,
    };
    DesignProblem::new(iso, bounds, limits).unwrap()
}

#[test]
fn scratch() {
    let p = problem();
    let d = Design {
        r: 0.015,
        l: 0.1,
        flywheel_radius: 0.13,
        m0: 1.787,
        x_b0: 0.1,
    };
    let z = p.scaled(&d);
    let opts = EvalOptions::default();
    let t = Instant::now();
    let mut e = evaluate(&p, &z, &opts).unwrap();
    println!("eval {:?}", t.elapsed());
    let t = Instant::now();
    gradients(&p, &mut e, &opts);
    println!("grad {:?}", t.elapsed());
    println!(
        "peak {} at {} Hz; stroke {:?} dead {:?} force {:?} unc {:?} worst {} {} guard {}",
        e.peak_tr,
        e.peak_hz,
        e.stroke,
        e.dead_point,
        e.force,
        e.uncovered_hz,
        e.worst_limit,
        e.max_violation,
        e.guard_branches
    );
    for c in &e.candidates {
        println!(
            "{:?} {:?} {:.6} {:.8} {:?}",
            c.functional, c.kind, c.omega, c.value, c.gradient
        );
    }
    // FD check on TR peak
    let h: f64 = std::env::var("H")
        .map(|v| v.parse().unwrap())
        .unwrap_or(1e-4);
    for i in 0..5 {
        let mut zp = z;
        zp[i] += h;
        let mut zm = z;
        zm[i] -= h;
        let ep = evaluate(&p, &zp, &opts).unwrap();
        let em = evaluate(&p, &zm, &opts).unwrap();
        println!(
            "var {i}: fd tr {:.6e} stroke {:.6e} dead {:.6e} force {:.6e}",
            (ep.peak_tr - em.peak_tr) / (2.0 * h),
            (ep.stroke.value - em.stroke.value) / (2.0 * h),
            -(ep.dead_point.value - em.dead_point.value) / (2.0 * h),
            (ep.force.value - em.force.value) / (2.0 * h)
        );
    }
}

#[test]
fn timing() {
    let p = problem();
    let d = Design {
        r: 0.015,
        l: 0.1,
        flywheel_radius: 0.13,
        m0: 1.787,
        x_b0: 0.1,
    };
    let model = p.nondim(&d).unwrap();
    let (lo, hi) = p.isolator.band_omega();
    let req = crank_inerter::periodic::FrcRequest {
        omega_min: lo,
        omega_max: hi,
        dead_point_margin: 0.00025 / 0.015,
        starts: vec![],
    };
    let opts = EvalOptions::default();
    let hbo = crank_inerter::hb::HbOptions {
        harmonics: opts.harmonics,
        stability_steps: 0,
        stability: true,
        continuation: opts.continuation.clone(),
    };
    let t = Instant::now();
    let r = crank_inerter::hb::frequency_response(&model, &req, &hbo).unwrap();
    println!("frc {:?}", t.elapsed());
    for b in &r.branches {
        println!(
            "branch H {} points {} end {:?} events {:?}",
            b.harmonics,
            b.points.len(),
            b.end_reason,
            b.events
                .iter()
                .map(|e| (e.kind, e.omega))
                .collect::<Vec<_>>()
        );
    }
}

#[test]
fn run_opt() {
    let p = problem();
    let opts = OptimiseOptions::default();
    let t = Instant::now();
    let o = optimise(&p, &opts, &|| {});
    println!("time {:?}", t.elapsed());
    match o {
        Ok(o) => {
            for (i, out) in o.outcomes.iter().enumerate() {
                match &out.run {
                    Ok(r) => println!("start {i} {:?}: tr {:.6} viol {:.3e} worst {} it {} ev {} conv {} {} active {:?} design {:?}", out.start, r.best.peak_tr, r.best.max_violation, r.best.worst_limit, r.iterations, r.evaluations, r.converged, r.message, r.active, r.best.design),
                    Err(e) => println!("start {i}: {e}"),
                }
            }
            let b = &o.best;
            for h in &b.history {
                println!("  {:?}", h);
            }
            for c in &b.best.candidates {
                println!(
                    "  {:?} {:?} {:.6} {:.8}",
                    c.functional, c.kind, c.omega, c.value
                );
            }
        }
        Err(e) => println!("error {e}"),
    }
}

#[test]
fn fig15_design() {
    let p = problem();
    for d in [
        Design {
            r: 0.015,
            l: 0.15,
            flywheel_radius: 0.13,
            m0: 1.787,
            x_b0: 0.15,
        },
        Design {
            r: 0.016,
            l: 0.15,
            flywheel_radius: 0.13,
            m0: 1.787,
            x_b0: 0.15,
        },
        Design {
            r: 0.017,
            l: 0.15,
            flywheel_radius: 0.13,
            m0: 1.787,
            x_b0: 0.15,
        },
        Design {
            r: 0.016,
            l: 0.15,
            flywheel_radius: 0.14,
            m0: 2.5,
            x_b0: 0.15,
        },
    ] {
        let z = p.scaled(&d);
        let e = evaluate(&p, &z, &EvalOptions::default()).unwrap();
        println!("{:?}\n peak {} at {} Hz; stroke {:?} dead {:?} force {:?} unc {:?} worst {} {} guard {}", d, e.peak_tr, e.peak_hz, e.stroke.value, e.dead_point.value, e.force.value, e.uncovered_hz, e.worst_limit, e.max_violation, e.guard_branches);
        for c in &e.candidates {
            println!(
                "  {:?} {:?} {:.6} {:.8}",
                c.functional, c.kind, c.omega, c.value
            );
        }
    }
}

#[test]
fn run_starts() {
    let p = problem();
    let opts = OptimiseOptions::default();
    let starts = start_points(&p, 8).unwrap();
    use rayon::prelude::*;
    let runs: Vec<_> = starts
        .par_iter()
        .map(|z| (z, sqp(&p, z, &opts.evaluation, &opts.sqp, &|| {})))
        .collect();
    for (z, r) in runs {
        match r {
            Ok(r) => {
                println!("start {:?}\n  -> tr {:.6} viol {:.3e} worst {} it {} ev {} conv {} {} active {:?} design {:?}", p.design(z), r.best.peak_tr, r.best.max_violation, r.best.worst_limit, r.iterations, r.evaluations, r.converged, r.message, r.active, r.best.design);
                let h0 = &r.history[0];
                println!(
                    "  first: tr {:.4} viol {:.3e}",
                    h0.peak_tr, h0.max_violation
                );
                for c in &r.best.candidates {
                    println!(
                        "    {:?} {:?} {:.6} {:.8}",
                        c.functional, c.kind, c.omega, c.value
                    );
                }
            }
            Err(e) => println!("start {:?}: {e}", p.design(z)),
        }
    }
}

#[test]
fn grid() {
    let p = problem();
    use rayon::prelude::*;
    let mut cells = vec![];
    for &ratio in &[3.0, 5.0, 8.0] {
        for i in 0..12 {
            let r = 0.012 + 0.001 * i as f64;
            cells.push((ratio, r));
        }
    }
    let res: Vec<_> = cells
        .par_iter()
        .map(|&(ratio, r)| {
            let d = Design {
                r,
                l: ratio * r,
                flywheel_radius: 0.13,
                m0: 1.787,
                x_b0: ratio * r,
            };
            let z = p.scaled(&d);
            (ratio, r, evaluate(&p, &z, &EvalOptions::default()))
        })
        .collect();
    for (ratio, r, e) in res {
        match e { Ok(e) => println!("L {ratio} r {r:.3}: tr {:.4} stroke {:.5} dead {:.5} force {:.1} deadend {} unc {:?} kinds {:?}", e.peak_tr, e.stroke.value, e.dead_point.value, e.force.value, crank_inerter::optimise::sqp::reaches_dead_point(&e), e.uncovered_hz, e.candidates.iter().filter(|c| c.functional == crank_inerter::optimise::evaluate::Functional::Tr).map(|c| (c.kind, (c.value*1000.0).round()/1000.0)).collect::<Vec<_>>()), Err(er) => println!("L {ratio} r {r}: {er}") }
    }
}
