//! What the SQP asks of a design problem: n scaled variables in [0, 1]^n, an evaluation at a
//! point, and that evaluation read as linearised rows (the objective's critical points and the
//! normalised nonlinear limits) plus linear limits in the scaled variables.
//!
//! The crank isolator's design ([`Evaluator`](super::Evaluator): r, l, R, m0, x_B0, nominal
//! or the worst case over tolerances) and a mechanical network's ([`SystemDesign`](super::SystemDesign):
//! any named parameters) are two implementations; [`sqp_with`](super::sqp_with) and
//! [`multi_start`](super::multi_start) are generic over it.

use super::OptimiseError;

/// One linearised row of an evaluation: a critical point of the objective (`group` None: its
/// value bounds the epigraph variable t) or a normalised limit c <= 0 in a slack group.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// None for the objective; the limit group otherwise (an index into
    /// [`DesignSpace::groups`]).
    pub group: Option<usize>,
    /// The objective's value, or the normalised limit c (<= 0 holds).
    pub value: f64,
    /// Its gradient in the scaled variables (zeros where it could not be computed: the row
    /// then enters with its value only).
    pub gradient: Vec<f64>,
    /// What identifies the row from one iterate to the next: (which quantity, which kind of
    /// point, its frequency), matched on the first two and the nearest frequency.
    pub key: (usize, usize, f64),
}

/// A linear limit a . z <= b in the scaled variables, with its name.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearRow {
    /// The coefficients a.
    pub a: Vec<f64>,
    /// The bound b.
    pub b: f64,
    /// Its name in messages and the active set.
    pub name: String,
}

/// A design problem the SQP can solve.
pub trait DesignSpace: Sync {
    /// What one evaluation holds (the frequency response, critical points, limits).
    type Evaluation: Clone + Send + Sync;

    /// Number of scaled variables n.
    fn dim(&self) -> usize;
    /// Names of the limit groups, each with its own elastic slack in the QP.
    fn groups(&self) -> Vec<String>;
    /// The evaluation at scaled variables z (the critical points' gradients not yet taken).
    fn evaluate(&self, z: &[f64]) -> Result<Self::Evaluation, OptimiseError>;
    /// Takes the gradients of an evaluation's critical points.
    fn gradients(&self, e: &mut Self::Evaluation);
    /// The scaled variables of an evaluation.
    fn point<'e>(&self, e: &'e Self::Evaluation) -> &'e [f64];
    /// The objective: the largest value of the objective over the band.
    fn objective(&self, e: &Self::Evaluation) -> f64;
    /// The largest normalised violation of any limit (<= 0 when feasible).
    fn max_violation(&self, e: &Self::Evaluation) -> f64;
    /// The evaluation as rows, its limits tightened by the relative back-off.
    fn rows(&self, e: &Self::Evaluation, backoff: f64) -> Vec<Row>;
    /// The linear limits in the scaled variables (none by default).
    fn linear(&self) -> Vec<LinearRow> {
        Vec::new()
    }
    /// True where the evaluation sits against a barrier the rows cannot see past (a stable
    /// response stopped at a dead point's margin): a step into it is refused unless the
    /// current iterate is there too.
    fn barrier(&self, _e: &Self::Evaluation) -> bool {
        false
    }
    /// Moves a start that sits against the barrier off it, if the problem knows how; returns
    /// the evaluations spent.
    fn restore(&self, _z0: &[f64], _e: &mut Self::Evaluation) -> usize {
        0
    }
    /// Names of the limits and bounds active at an evaluation (within `tol`).
    fn active(&self, e: &Self::Evaluation, tol: f64) -> Vec<String>;
}
