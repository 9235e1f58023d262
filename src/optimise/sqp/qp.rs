//! The QP subproblem of the SQP: its rows, solved by clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};

use crate::optimise::space::{DesignSpace, Row};

/// The solution of one QP: the step, its model value and the multipliers of the rows.
pub(super) struct QpStep {
    /// The step in the scaled variables.
    pub d: Vec<f64>,
    /// The model's value at the step.
    pub model: f64,
    /// Multipliers of the rows, in their order.
    pub multipliers: Vec<f64>,
    /// Sum of the elastic slacks (0 when the linearised limits hold).
    pub slack: f64,
    /// Largest multiplier sum of a limit group.
    pub group_multiplier: f64,
}

/// The QP's data at one iterate: rows of A w <= rhs over w = (d, t, sigma), P and q.
struct QpData {
    a_rows: Vec<Vec<f64>>,
    rhs: Vec<f64>,
    p: Vec<Vec<f64>>,
    q: Vec<f64>,
}

/// Builds the QP at evaluation e: the linearised rows, sigma >= 0, the linear limits, the trust
/// region within [0, 1]^n, and the objective t + rho sum sigma + d^T B d / 2.
#[allow(clippy::too_many_arguments)]
fn qp_data<P: DesignSpace>(
    problem: &P,
    z: &[f64],
    lin_rows: &[Row],
    ng: usize,
    b: &[Vec<f64>],
    radius: f64,
    rho: f64,
) -> QpData {
    let n = z.len();
    let nv = n + 1 + ng;
    let mut a_rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs = Vec::new();
    for r in lin_rows {
        let mut row = vec![0.0; nv];
        row[..n].copy_from_slice(&r.gradient);
        match r.group {
            None => row[n] = -1.0,
            Some(k) => row[n + 1 + k] = -1.0,
        }
        a_rows.push(row);
        rhs.push(-r.value);
    }
    for k in 0..ng {
        let mut row = vec![0.0; nv];
        row[n + 1 + k] = -1.0;
        a_rows.push(row);
        rhs.push(0.0);
    }
    for lin in problem.linear() {
        let mut row = vec![0.0; nv];
        row[..n].copy_from_slice(&lin.a);
        a_rows.push(row);
        rhs.push(lin.b - (0..n).map(|i| lin.a[i] * z[i]).sum::<f64>());
    }
    for k in 0..n {
        let mut up = vec![0.0; nv];
        up[k] = 1.0;
        a_rows.push(up);
        rhs.push(radius.min(1.0 - z[k]).max(0.0));
        let mut down = vec![0.0; nv];
        down[k] = -1.0;
        a_rows.push(down);
        rhs.push(radius.min(z[k]).max(0.0));
    }
    let mut p = vec![vec![0.0; nv]; nv];
    for i in 0..n {
        for j in i..n {
            p[i][j] = b[i][j];
        }
    }
    let mut q = vec![0.0; nv];
    q[n] = 1.0;
    for k in 0..ng {
        q[n + 1 + k] = rho;
    }
    QpData { a_rows, rhs, p, q }
}

/// One iterate's QP: its point, rows, Hessian and trust region; the penalty is the solve's.
pub(super) struct Subproblem<'a, P> {
    pub problem: &'a P,
    pub z: &'a [f64],
    pub rows: &'a [Row],
    pub b: &'a [Vec<f64>],
    pub radius: f64,
}

impl<P: DesignSpace> Subproblem<'_, P> {
    /// The QP with penalty rho.
    pub fn solve(&self, rho: f64) -> Option<QpStep> {
        solve_qp(self.problem, self.z, self.rows, self.b, self.radius, rho)
    }

    /// The linearised violation at d = 0: each limit group's largest value above zero, summed
    /// (the QP's slack sum for a step that changes nothing).
    pub fn violation(&self) -> f64 {
        let groups = self
            .rows
            .iter()
            .filter_map(|r| r.group)
            .max()
            .map_or(0, |g| g + 1);
        (0..groups)
            .map(|k| {
                self.rows
                    .iter()
                    .filter(|r| r.group == Some(k))
                    .fold(0.0f64, |a, r| a.max(r.value))
            })
            .sum()
    }

    /// The rows of the second-order correction for step d: each row's value taken at the
    /// trial point z + d (`trial`, matched as in [`matching_row`]) less its linear change
    /// g . d, its gradient kept. Solved with these rows, the QP's step d' meets the
    /// limits to second order at z + d' where the step d met them to first (Fletcher's SOC).
    /// A row with no match keeps its value.
    pub fn corrected(&self, trial: &[Row], d: &[f64]) -> Vec<Row> {
        self.rows
            .iter()
            .map(|r| {
                let value = matching_row(trial, r).map_or(r.value, |t| {
                    t.value - r.gradient.iter().zip(d).map(|(g, v)| g * v).sum::<f64>()
                });
                Row { value, ..r.clone() }
            })
            .collect()
    }
}

/// The row of `rows` that is `r` at another iterate: same group and quantity, nearest
/// frequency.
pub(super) fn matching_row<'r>(rows: &'r [Row], r: &Row) -> Option<&'r Row> {
    rows.iter()
        .filter(|n| n.group == r.group && n.key.0 == r.key.0 && n.key.1 == r.key.1)
        .min_by(|a, b| {
            (a.key.2 - r.key.2)
                .abs()
                .total_cmp(&(b.key.2 - r.key.2).abs())
        })
}

/// Builds and solves the QP at the scaled variables z with the rows `lin_rows`.
fn solve_qp<P: DesignSpace>(
    problem: &P,
    z: &[f64],
    lin_rows: &[Row],
    b: &[Vec<f64>],
    radius: f64,
    rho: f64,
) -> Option<QpStep> {
    let ng = problem.groups().len();
    let n = z.len();
    let data = qp_data(problem, z, lin_rows, ng, b, radius, rho);
    let pm = CscMatrix::from(&data.p);
    let am = CscMatrix::from(&data.a_rows);
    let cones = [NonnegativeConeT(data.a_rows.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&pm, &data.q, &am, &data.rhs, &cones, settings).ok()?;
    solver.solve();
    if !matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let w = &solver.solution.x;
    let d: Vec<f64> = w[..n].to_vec();
    let quad: f64 = (0..n)
        .map(|i| (0..n).map(|j| d[i] * b[i][j] * d[j]).sum::<f64>())
        .sum::<f64>();
    let model = w[n] + rho * w[n + 1..n + 1 + ng].iter().sum::<f64>() + 0.5 * quad;
    let multipliers = solver.solution.z[..lin_rows.len()].to_vec();
    let group_multiplier = (0..ng)
        .map(|k| {
            lin_rows
                .iter()
                .zip(&multipliers)
                .filter(|(r, _)| r.group == Some(k))
                .map(|(_, m)| m)
                .sum::<f64>()
        })
        .fold(0.0, f64::max);
    Some(QpStep {
        d,
        model,
        multipliers,
        slack: w[n + 1..n + 1 + ng].iter().sum(),
        group_multiplier,
    })
}
