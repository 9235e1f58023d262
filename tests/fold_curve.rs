//! Two-parameter continuation of folds in (Omega, F_e) for the Fig. 15 crank isolator: every
//! point is a one-parameter fold, and the cusp where the jump begins is located.

use crank_inerter::continuation::{ContinuationOptions, EndReason, EventKind as CEvent};
use crank_inerter::hb::fold::fold_curve;
use crank_inerter::hb::{FrcRequest, Harmonics, HbError, HbOptions};
use crank_inerter::model::NondimIsolator;
use crank_inerter::periodic::harmonic_balance as frequency_response;
use crank_inerter::response::EventKind;

const H: usize = 32;

fn model(fe: f64) -> Result<NondimIsolator, HbError> {
    NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, fe).map_err(|_| HbError::InvalidOption {
        field: "f_e",
        value: fe,
        allowed: "> 0",
    })
}

fn request() -> FrcRequest {
    FrcRequest {
        omega_min: 0.1,
        omega_max: 10.0,
        limit_margin: 0.01,
        starts: vec![],
    }
}

fn opts() -> HbOptions {
    HbOptions {
        harmonics: Harmonics::Fixed(H),
        ..HbOptions::default()
    }
}

/// The folds of the one-parameter response at F_e.
fn folds(fe: f64) -> Vec<f64> {
    let r = frequency_response(&model(fe).unwrap(), &request(), &opts()).unwrap();
    r.branches
        .iter()
        .flat_map(|b| b.events.iter())
        .filter(|e| e.kind == EventKind::Fold)
        .map(|e| e.omega)
        .collect()
}

#[test]
fn fold_curve_points_are_one_parameter_folds_and_the_cusp_is_located() {
    let r = frequency_response(&model(0.05).unwrap(), &request(), &opts()).unwrap();
    let e = r
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == EventKind::Fold)
        .expect("Fig. 15 has a fold");
    let copts = ContinuationOptions {
        max_step: 0.05,
        ..ContinuationOptions::default()
    };
    let limits = request().limits(&model(0.05).unwrap());
    let curve = fold_curve(
        model,
        H,
        &e.point.state,
        e.omega,
        0.05,
        -1.0,
        (0.002, 0.2),
        limits,
        &copts,
    )
    .expect("traces");
    // Down in F_e to the cusp, back up along the second fold, out through the dead point.
    assert!(
        matches!(curve.end, EndReason::Terminal { .. }),
        "{:?}",
        curve.end
    );
    let turns: Vec<_> = curve
        .events
        .iter()
        .filter(|e| e.kind == CEvent::Fold)
        .collect();
    let cusp = turns
        .iter()
        .min_by(|a, b| a.point.p.total_cmp(&b.point.p))
        .expect("the cusp");
    let (fe_c, w_c) = (cusp.point.p, cusp.point.info.omega);
    assert!(
        (fe_c - 0.0154502).abs() < 1e-6 && (w_c - 0.7966010).abs() < 1e-6,
        "cusp {fe_c} {w_c}"
    );
    // Below the cusp there is no fold; just above it, two.
    assert!(folds(0.98 * fe_c).is_empty(), "{:?}", folds(0.98 * fe_c));
    assert_eq!(folds(1.05 * fe_c).len(), 2);
    // Every sampled point of the curve on both folds, up to the second turning point in F_e
    // (beyond it the curve is a fold of a part the one-parameter branches cannot reach before
    // the dead-point margin), is a one-parameter fold to 1e-8.
    let second = turns
        .iter()
        .find(|e| e.point.p > fe_c)
        .map_or(curve.points.len(), |e| e.after);
    let mut checked = 0;
    for p in curve.points[..second].iter().step_by(4) {
        let f = folds(p.info.q);
        let d = f
            .iter()
            .map(|w| (w - p.info.omega).abs())
            .fold(f64::INFINITY, f64::min);
        // Near its dead-point end the second fold lies beyond the one-parameter margin.
        if p.info.y_max < 0.98 && p.info.y_min > -0.98 {
            assert!(
                d < 1e-8,
                "F_e {}: curve {} vs {:?}",
                p.info.q,
                p.info.omega,
                f
            );
            checked += 1;
        }
    }
    assert!(checked >= 8, "checked {checked} points");
}

#[test]
fn period_doubling_curve_points_are_one_parameter_period_doublings() {
    use crank_inerter::hb::augmented::{condition_curve, Condition};
    let r = frequency_response(&model(0.05).unwrap(), &request(), &opts()).unwrap();
    let e = r
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == EventKind::PeriodDoubling)
        .expect("Fig. 15 has a period doubling");
    let copts = ContinuationOptions {
        max_step: 0.05,
        ..ContinuationOptions::default()
    };
    let limits = request().limits(&model(0.05).unwrap());
    let curve = condition_curve(
        model,
        H,
        Condition::PeriodDoubling,
        &e.point.state,
        e.omega,
        0.05,
        -1.0,
        (0.03, 0.08),
        limits,
        &copts,
    )
    .expect("traces");
    assert!(curve.points.len() > 5);
    for p in curve.points.iter().step_by(5).take(4) {
        let r = frequency_response(&model(p.info.q).unwrap(), &request(), &opts()).unwrap();
        let d = r
            .branches
            .iter()
            .flat_map(|b| b.events.iter())
            .filter(|e| e.kind == EventKind::PeriodDoubling)
            .map(|e| (e.omega - p.info.omega).abs())
            .fold(f64::INFINITY, f64::min);
        assert!(
            d < 1e-8,
            "F_e {}: curve {} off by {d:e}",
            p.info.q,
            p.info.omega
        );
    }
}

/// The largest max|y| over the stable responses at F_e (HB with H harmonics, small steps): the
/// best stable point's value refined by a parabola through it and its neighbours in arclength.
fn largest_stable_amplitude(fe: f64) -> f64 {
    let o = HbOptions {
        continuation: ContinuationOptions {
            max_step: 0.004,
            initial_step: 0.004,
            ..ContinuationOptions::default()
        },
        ..opts()
    };
    let r = frequency_response(&model(fe).unwrap(), &request(), &o).unwrap();
    let mut best = f64::NEG_INFINITY;
    for b in &r.branches {
        let p = &b.points;
        let amp: Vec<f64> = p
            .iter()
            .map(|q| q.y_max().abs().max(q.y_min().abs()))
            .collect();
        // Arclength along the branch in (coefficients, Omega).
        let mut s = vec![0.0];
        for w in p.windows(2) {
            let d: f64 = w[0]
                .state
                .iter()
                .zip(&w[1].state)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                + (w[1].omega - w[0].omega).powi(2);
            s.push(s.last().unwrap() + d.sqrt());
        }
        for i in 1..p.len().saturating_sub(1) {
            if !p[i].stable || amp[i] < amp[i - 1] || amp[i] < amp[i + 1] {
                continue;
            }
            // The vertex of the parabola through the three points.
            let (x0, x1, x2) = (s[i - 1], s[i], s[i + 1]);
            let (y0, y1, y2) = (amp[i - 1], amp[i], amp[i + 1]);
            let d01 = (y1 - y0) / (x1 - x0);
            let d12 = (y2 - y1) / (x2 - x1);
            let a = (d12 - d01) / (x2 - x0);
            let xv = 0.5 * (x0 + x1) - d01 / (2.0 * a);
            let vertex = y1 + d01 * (xv - x1) + a * (xv - x0) * (xv - x1);
            best = best.max(vertex);
        }
        best = best.max(
            p.iter()
                .zip(&amp)
                .filter(|(q, _)| q.stable)
                .map(|(_, a)| *a)
                .fold(f64::NEG_INFINITY, f64::max),
        );
    }
    best
}

#[test]
fn the_stroke_threshold_is_the_lowest_forcing_at_which_a_stable_response_reaches_the_level() {
    use crank_inerter::study::bifurcation::{stroke_threshold, BifurcationSpec, ThresholdCase};
    let text = std::fs::read_to_string("studies/bifurcation_map.toml").unwrap();
    let spec: BifurcationSpec = toml::from_str(&text).unwrap();
    assert_eq!((spec.stroke_level, spec.harmonics), (0.9, H));
    let t = stroke_threshold(&spec)
        .unwrap()
        .expect("a threshold in the range");
    // An independent shooting code (tests/reference/threshold90.py): F_e* = 0.026591999882,
    // Omega* = 0.6903855027, on the lower side, an interior maximum of max|y| along the stable
    // resonant branch just above its lower fold.
    assert!((t.q - 0.026591999882).abs() < 1e-9, "{t:?}");
    assert!((t.omega - 0.6903855027).abs() < 1e-7, "{t:?}");
    assert_eq!(t.case, ThresholdCase::InteriorTurningPoint);
    assert_eq!(t.side, "lower");
    assert!(t.located);
    // Brute force: the largest stable max|Y| lies below the level just below F_e*, above it
    // just above (by about 6.3e-5 at +-1e-6).
    let below = largest_stable_amplitude(t.q - 1e-6);
    let above = largest_stable_amplitude(t.q + 1e-6);
    assert!(below < 0.9 && above > 0.9, "{below} {above}");
    assert!(
        (0.9 - below) > 3e-5 && (above - 0.9) > 3e-5,
        "{below} {above}"
    );
}
