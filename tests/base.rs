//! Base excitation: the isolator under harmonic ground motion, by the same solvers. Checked
//! against the exact displacement transmissibility of the classic inerter, and HB against
//! shooting on the crank isolator.

use crank_inerter::hb::aft::HarmonicBalance;
use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions};
use crank_inerter::model::{classic_transmissibility, BaseExcited, NondimIsolator};
use crank_inerter::periodic::harmonic_balance as frequency_response;
use crank_inerter::response::EventKind;
use crank_inerter::shooting::ShootingOptions;
use faer::Mat;

fn request() -> FrcRequest {
    FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        limit_margin: 0.01,
        starts: vec![],
    }
}

fn hb_opts() -> HbOptions {
    HbOptions {
        harmonics: Harmonics::Fixed(32),
        ..HbOptions::default()
    }
}

#[test]
fn classic_base_transmissibility_is_the_exact_one() {
    // Linear: |X / X_g| = |1 - mu W^2 + 2 i xi W| / |1 - (1 + mu) W^2 + 2 i xi W|.
    let iso = NondimIsolator::classic(0.5, 0.02, 1.0).unwrap();
    let base = BaseExcited::new(&iso, 0.05).unwrap();
    let r = frequency_response(&base, &request(), &hb_opts()).unwrap();
    let mut n = 0;
    for p in r.branches.iter().flat_map(|b| b.points.iter()) {
        let exact = classic_transmissibility(0.5, 0.02, p.omega);
        assert!(
            (p.output(crank_inerter::model::isolator_outputs::TR_PEAK) - exact).abs()
                < 1e-9 * exact,
            "{} {} {exact}",
            p.omega,
            p.output(crank_inerter::model::isolator_outputs::TR_PEAK)
        );
        assert!(
            (p.output(crank_inerter::model::isolator_outputs::TR_H1) - exact).abs() < 1e-9 * exact
        );
        n += 1;
    }
    assert!(n > 20);
}

#[test]
fn base_forcing_derivative_is_in_the_jacobian() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let base = BaseExcited::new(&iso, 0.05).unwrap();
    let mut hb = HarmonicBalance::new(&base, 8).unwrap();
    let n = hb.dim();
    let x: Vec<f64> = (0..n).map(|i| 0.2 / (1.0 + i as f64)).collect();
    let (mut r, mut jx, mut jw) = (vec![0.0; n], Mat::zeros(n, n), vec![0.0; n]);
    hb.jacobian(&x, 0.8, &mut r, &mut jx, &mut jw).unwrap();
    let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
    let h = 1e-6;
    hb.residual(&x, 0.8 + h, &mut rp).unwrap();
    hb.residual(&x, 0.8 - h, &mut rm).unwrap();
    for i in 0..n {
        let fd = (rp[i] - rm[i]) / (2.0 * h);
        assert!(
            (fd - jw[i]).abs() < 1e-7 * (1.0 + fd.abs()),
            "{i}: {fd} vs {}",
            jw[i]
        );
    }
}

#[test]
fn base_excited_crank_hb_agrees_with_shooting() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let base = BaseExcited::new(&iso, 0.05).unwrap();
    let hb = frequency_response(&base, &request(), &hb_opts()).unwrap();
    let sh =
        crank_inerter::periodic::shooting(&base, &request(), &ShootingOptions::default()).unwrap();
    let events = |r: &crank_inerter::response::FrequencyResponse| {
        let mut e: Vec<(EventKind, f64, f64)> = r
            .branches
            .iter()
            .flat_map(|b| b.events.iter())
            .filter(|e| e.kind == EventKind::Fold)
            .map(|e| {
                (
                    e.kind,
                    e.omega,
                    e.point
                        .output(crank_inerter::model::isolator_outputs::TR_PEAK),
                )
            })
            .collect();
        e.sort_by(|a, b| a.1.total_cmp(&b.1));
        e
    };
    let (a, b) = (events(&hb), events(&sh));
    // Two folds: an S-shaped response with a jump each way.
    assert_eq!(a.len(), 2, "{a:?}");
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x.1 - y.1).abs() < 1e-6, "fold {} vs {}", x.1, y.1);
        assert!((x.2 - y.2).abs() < 1e-6 * x.2, "TR {} vs {}", x.2, y.2);
    }
}
