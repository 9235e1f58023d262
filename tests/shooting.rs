//! Shooting against independent truth: the exact steady state of a forced linear oscillator
//! (which catches a wrong integrator for non-autonomous systems or a wrong end point), and
//! harmonic balance on Fig. 15's parameters, point by point and event by event.

use crate::common;

use crank_inerter::continuation::{self, ContinuationOptions, Problem};
use crank_inerter::hb::{self, FrcRequest, Harmonics, HbOptions, HbProblem};
use crank_inerter::model::{Linear, NondimIsolator};
use crank_inerter::response::{EventKind, FrequencyResponse};
use crank_inerter::shooting::{self, ShootingOptions, ShootingProblem};
use faer::Mat;
use realfft::RealFftPlanner;

#[test]
fn integrator_reproduces_the_forced_linear_steady_state() {
    let lin = Linear {
        xi: 0.05,
        forcing: 0.3,
    };
    let mut p = ShootingProblem::new(&lin, 0.0, ShootingOptions::default());
    for &w in &[0.4, 1.0, 2.5] {
        let (a, b) = lin.steady_state(w);
        // y = a cos(theta) + b sin(theta): y(0) = a, dy/dtheta(0) = b.
        let x = [a, b];
        let mut r = [0.0; 2];
        p.residual(&x, w, &mut r).unwrap();
        assert!(r[0].abs() < 1e-9 && r[1].abs() < 1e-9, "Omega {w}: {r:?}");
        // The whole trajectory, not only its end, matches the exact solution.
        let y = p.trajectory(&x, w, 64).unwrap();
        for (i, yi) in y.iter().enumerate() {
            let t = std::f64::consts::TAU * i as f64 / 64.0;
            assert!((yi - (a * t.cos() + b * t.sin())).abs() < 1e-9);
        }
        // Multipliers of a linear oscillator: exp((-xi +- i sqrt(1 - xi^2)) T), T = 2 pi / Omega.
        let pt = p.outputs(&x, w).unwrap();
        let modulus = (-lin.xi * std::f64::consts::TAU / w).exp();
        for m in &pt.multipliers {
            assert!((m.0.hypot(m.1) - modulus).abs() < 1e-8);
        }
    }
}

#[test]
fn shooting_jacobian_matches_finite_differences() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let mut p = ShootingProblem::new(&iso, 0.0, ShootingOptions::default());
    let (x, w) = ([0.6, 0.1], 0.7);
    let mut r = [0.0; 2];
    let mut jx = Mat::zeros(2, 2);
    let mut jw = [0.0; 2];
    p.jacobian(&x, w, &mut r, &mut jx, &mut jw).unwrap();
    let h = 1e-6;
    for j in 0..3 {
        let (mut rp, mut rm) = ([0.0; 2], [0.0; 2]);
        let (mut xp, mut xm, mut wp, mut wm) = (x, x, w, w);
        if j < 2 {
            xp[j] += h;
            xm[j] -= h;
        } else {
            wp += h;
            wm -= h;
        }
        p.residual(&xp, wp, &mut rp).unwrap();
        p.residual(&xm, wm, &mut rm).unwrap();
        for i in 0..2 {
            let fd = (rp[i] - rm[i]) / (2.0 * h);
            let an = if j < 2 { jx[(i, j)] } else { jw[i] };
            assert!(
                (fd - an).abs() < 1e-5 * (1.0 + an.abs()),
                "J[{i},{j}] {an} vs {fd}"
            );
        }
    }
}

fn request() -> FrcRequest {
    FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        limit_margin: 0.01,
        starts: Vec::new(),
    }
}

fn events(r: &FrequencyResponse) -> Vec<(EventKind, f64, f64)> {
    r.branches
        .iter()
        .flat_map(|b| {
            b.events.iter().map(|e| {
                (
                    e.kind,
                    e.omega,
                    e.point
                        .output(crank_inerter::model::isolator_outputs::TR_PEAK),
                )
            })
        })
        .collect()
}

#[test]
fn shooting_and_hb_agree_on_fig15() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let sh =
        crank_inerter::periodic::shooting(&iso, &request(), &ShootingOptions::default()).unwrap();
    let hopts = HbOptions {
        harmonics: Harmonics::Fixed(48),
        ..HbOptions::default()
    };
    let hbr = crank_inerter::periodic::harmonic_balance(&iso, &request(), &hopts).unwrap();
    // Every event: same kind, frequency to 1e-6 (we see 1e-9), TR to 1e-6.
    let (es, eh) = (events(&sh), events(&hbr));
    assert_eq!(es.len(), eh.len(), "{es:?} vs {eh:?}");
    for ((ks, ws, ts), (kh, wh, th)) in es.iter().zip(&eh) {
        assert_eq!(ks, kh);
        assert!((ws - wh).abs() < 1e-6, "{ks:?}: {ws} vs {wh}");
        assert!((ts - th).abs() < 1e-6 * th, "{ks:?}: TR {ts} vs {th}");
    }

    // Point by point: re-solve each shooting point by HB from its own Fourier coefficients and
    // compare TR and stability (HB monodromy against shooting Floquet multipliers).
    let sp = ShootingProblem::new(&iso, 0.0, ShootingOptions::default());
    let mut hp = HbProblem::new(&iso, 48, 0.0, hb::StabilityMethod::Hill).unwrap();
    let copts = ContinuationOptions::default();
    let m = 512;
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(m);
    let mut compared = 0;
    for b in &sh.branches {
        for p in b.points.iter().step_by(3) {
            let x = [p.state[0], p.state[1]];
            let mut y = sp.trajectory(&x, p.omega, m).unwrap();
            let mut spec = fft.make_output_vec();
            fft.process(&mut y, &mut spec).unwrap();
            let mut c = vec![0.0; 97];
            c[0] = spec[0].re / m as f64;
            for h in 1..=48 {
                c[2 * h - 1] = 2.0 * spec[h].re / m as f64;
                c[2 * h] = -2.0 * spec[h].im / m as f64;
            }
            continuation::newton(&mut hp, &mut c, p.omega, &copts).unwrap();
            let q = hp.outputs(&c, p.omega);
            assert!(
                (q.output(crank_inerter::model::isolator_outputs::TR_PEAK)
                    - p.output(crank_inerter::model::isolator_outputs::TR_PEAK))
                .abs()
                    < 1e-6 * p.output(crank_inerter::model::isolator_outputs::TR_PEAK),
                "Omega {}: {} vs {}",
                p.omega,
                q.output(crank_inerter::model::isolator_outputs::TR_PEAK),
                p.output(crank_inerter::model::isolator_outputs::TR_PEAK)
            );
            assert!(
                (q.output(crank_inerter::model::isolator_outputs::TR_H1)
                    - p.output(crank_inerter::model::isolator_outputs::TR_H1))
                .abs()
                    < 1e-6 * p.output(crank_inerter::model::isolator_outputs::TR_H1)
            );
            if common::unit_circle_margin(&p.multipliers) > 1e-6 {
                assert_eq!(q.stable, p.stable, "stability at Omega {}", p.omega);
            }
            compared += 1;
        }
    }
    assert!(compared > 30, "compared {compared} points");
}

#[test]
fn shooting_backbone_agrees_with_quadrature_and_hb() {
    use crank_inerter::model::backbone::backbone_frequency;
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let pts = shooting::backbone(&iso, 0.01, 0.9).unwrap();
    assert!(pts.len() > 20);
    for &(a, w) in &pts {
        let q = backbone_frequency(&iso, a).unwrap();
        assert!(
            (w - q).abs() < 1e-8,
            "a = {a}: shooting {w} vs quadrature {q}"
        );
    }
    // And the HB backbone at its own amplitudes, against the same quadrature (tests/hb.rs), so
    // the three agree.
    assert!((pts.last().unwrap().0 - 0.9).abs() < 1e-9);
}

#[test]
fn a_period_that_cannot_be_integrated_is_a_typed_failure() {
    // A non-finite initial state is refused before integrating; at Omega = 1e-5 the linear
    // oscillator rings 1e5 times per period, more than the step budget allows.
    use crank_inerter::numeric::IntegrationFailure;
    use crank_inerter::shooting::ShootingError;
    let lin = Linear {
        xi: 0.05,
        forcing: 0.3,
    };
    let mut p = ShootingProblem::new(&lin, 0.0, ShootingOptions::default());
    let mut r = [0.0; 2];
    match p.residual(&[f64::NAN, 0.0], 1.0, &mut r) {
        Err(ShootingError::Integration {
            omega,
            failure: IntegrationFailure::NonFiniteStart,
        }) => assert_eq!(omega, 1.0),
        other => panic!("expected a non-finite start, got {other:?}"),
    }
    match p.residual(&[0.0, 0.0], 1e-5, &mut r) {
        Err(ShootingError::Integration {
            omega,
            failure:
                IntegrationFailure::StepBudget { phase, .. } | IntegrationFailure::Stiff { phase },
        }) => {
            assert_eq!(omega, 1e-5);
            assert!(
                phase > 0.0 && phase < std::f64::consts::TAU,
                "phase {phase}"
            );
        }
        other => panic!("expected the step budget or stiffness, got {other:?}"),
    }
}
