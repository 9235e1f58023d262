//! The SQP on problems with a known KKT point.

use super::{sqp_with, SqpOptions};
use crate::optimise::space::{DesignSpace, Row};
use crate::optimise::OptimiseError;

/// A problem of one objective and one normalised limit (> 0 where broken), both in closed form
/// with their gradients: [`Closed`] makes it a design space whose evaluation is the design.
trait OneLimit: Sync {
    /// The limit's name (its group).
    const LIMIT: &'static str;
    /// Variables.
    fn dim(&self) -> usize;
    /// The objective and its gradient at z.
    fn objective(&self, z: &[f64]) -> (f64, Vec<f64>);
    /// The limit and its gradient at z.
    fn limit(&self, z: &[f64]) -> (f64, Vec<f64>);
}

/// A [`OneLimit`] problem as a design space.
struct Closed<P>(P);

impl<P: OneLimit> DesignSpace for Closed<P> {
    type Evaluation = Vec<f64>;

    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn groups(&self) -> Vec<String> {
        vec![P::LIMIT.into()]
    }
    fn evaluate(&self, z: &[f64]) -> Result<Vec<f64>, OptimiseError> {
        Ok(z.to_vec())
    }
    fn gradients(&self, _e: &mut Vec<f64>) {}
    fn point<'e>(&self, e: &'e Vec<f64>) -> &'e [f64] {
        e
    }
    fn objective(&self, e: &Vec<f64>) -> f64 {
        self.0.objective(e).0
    }
    fn max_violation(&self, e: &Vec<f64>) -> f64 {
        self.0.limit(e).0
    }
    fn rows(&self, e: &Vec<f64>, backoff: f64) -> Vec<Row> {
        let (f, df) = self.0.objective(e);
        let (g, dg) = self.0.limit(e);
        vec![
            Row {
                group: None,
                value: f,
                gradient: df,
                key: (0, 0, 0.0),
            },
            Row {
                group: Some(0),
                value: g + backoff,
                gradient: dg,
                key: (1, 0, 0.0),
            },
        ]
    }
    fn active(&self, e: &Vec<f64>, tol: f64) -> Vec<String> {
        match self.0.limit(e).0 > -tol {
            true => vec![P::LIMIT.into()],
            false => Vec::new(),
        }
    }
}

/// Minimise z0 over the disc (z - 0.5)^2 <= 0.09 scaled by 1/0.09: the KKT point is
/// (0.2, 0.5) with multiplier 0.09 / 0.6 = 0.15. The disc is curved, so steps along its edge
/// leave it by the square of their length: an exact penalty far above the multiplier turns
/// every such step down, and without a second-order correction the steps that are taken
/// creep along the edge (the Maratos effect).
struct Disc;

const CENTRE: f64 = 0.5;
const RADIUS2: f64 = 0.09;

impl OneLimit for Disc {
    const LIMIT: &'static str = "disc";

    fn dim(&self) -> usize {
        2
    }
    fn objective(&self, z: &[f64]) -> (f64, Vec<f64>) {
        (z[0], vec![1.0, 0.0])
    }
    fn limit(&self, z: &[f64]) -> (f64, Vec<f64>) {
        let grad = z.iter().map(|v| 2.0 * (v - CENTRE) / RADIUS2).collect();
        (disc(z), grad)
    }
}

/// The normalised limit: > 0 outside the disc.
fn disc(z: &[f64]) -> f64 {
    z.iter().map(|v| (v - CENTRE).powi(2)).sum::<f64>() / RADIUS2 - 1.0
}

#[test]
fn from_a_start_whose_linearised_limit_cannot_be_met_the_sqp_reaches_the_kkt_point() {
    // The start is 0.34 from the disc, the first trust region 0.1: the first QPs cannot meet
    // the linearised limit, and their slacks' multipliers sit at the penalty.
    let opts = SqpOptions {
        backoff: 0.0,
        ..SqpOptions::default()
    };
    let run = sqp_with(&Closed(Disc), &[0.95, 0.05], &opts, &|| {}).expect("runs");
    let z = &run.best;
    assert!(run.converged, "{}", run.message);
    assert!(disc(z) <= 1e-6, "infeasible end {z:?}");
    assert!(
        (z[0] - 0.2).abs() < 1e-7 && (z[1] - 0.5).abs() < 1e-3,
        "ended at {z:?} (objective {}), not at the KKT point (0.2, 0.5): {}",
        z[0],
        run.message
    );
}

#[test]
fn from_a_feasible_start_the_sqp_reaches_the_kkt_point() {
    let run = sqp_with(&Closed(Disc), &[0.6, 0.45], &SqpOptions::default(), &|| {}).expect("runs");
    let z = &run.best;
    assert!(run.converged, "{}", run.message);
    assert!(disc(z) <= 1e-6, "infeasible end {z:?}");
    // The back-off (1e-5) moves the optimum to 0.5 - 0.3 sqrt(1 - 1e-5).
    let optimum = CENTRE - (RADIUS2 * (1.0 - 1e-5)).sqrt();
    assert!(
        (z[0] - optimum).abs() < 1e-7,
        "ended at {z:?}: {}",
        run.message
    );
    assert!((z[1] - 0.5).abs() < 1e-3, "ended at {z:?}: {}", run.message);
    assert!(
        run.evaluations <= 25,
        "{} evaluations: the curvature of the limit is not corrected",
        run.evaluations
    );
}

/// Minimise 0.5 (z0 - 0.9)^2 + KINK max(0, 0.5 - z0), whose slope jumps by KINK at 0.5
/// (as an evaluation's slope does where a branch end changes kind). The first step, from
/// 0.45 to the trust region's edge at 0.55, crosses the kink, and its gradient change
/// scales B to about KINK / 0.1 = 1e6 against the true curvature 1: from 0.55 the step is
/// then 3.5e-7 long and predicts a decrease of 6e-8, below the tolerance, 0.35 from the
/// minimum at 0.9. One limit, z0 <= 1, is never active.
struct Kink;

const KINK: f64 = 1e5;

impl OneLimit for Kink {
    const LIMIT: &'static str = "upper";

    fn dim(&self) -> usize {
        1
    }
    fn objective(&self, z: &[f64]) -> (f64, Vec<f64>) {
        let f = 0.5 * (z[0] - 0.9).powi(2) + KINK * (0.5 - z[0]).max(0.0);
        let slope = (z[0] - 0.9) - if z[0] < 0.5 { KINK } else { 0.0 };
        (f, vec![slope])
    }
    fn limit(&self, z: &[f64]) -> (f64, Vec<f64>) {
        (z[0] - 1.0, vec![1.0])
    }
}

#[test]
fn a_quasi_newton_matrix_scaled_by_a_kink_does_not_stop_the_sqp_short_of_the_minimum() {
    let run = sqp_with(&Closed(Kink), &[0.45], &SqpOptions::default(), &|| {}).expect("runs");
    assert!(run.converged, "{}", run.message);
    assert!(
        (run.best[0] - 0.9).abs() < 1e-3,
        "stopped at {:?} (objective {:.3e}), not at the minimum 0.9: {}",
        run.best,
        Kink.objective(&run.best).0,
        run.message
    );
}
