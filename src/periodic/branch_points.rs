//! Branch switching at branch points, by any solver: the other branch through each located
//! branch point of a response, and through those of the branches so found.

use crate::branch::{trace_switch, BranchRequest, BranchSolver, Unswitched};
use crate::response::{EventKind, ResponseBranch, ResponseEvent};

/// Branch points this close in Omega (relative) are one: a located one is good to about 1e-10.
const SAME_BRANCH_POINT: f64 = 1e-7;

/// The located branch points of `b` that have a switch direction.
fn located(b: &ResponseBranch) -> impl Iterator<Item = &ResponseEvent> {
    b.events
        .iter()
        .filter(|e| e.kind == EventKind::BranchPoint && e.located && e.direction.is_some())
}

/// The Omega of the branch points of `b` whose location did not converge.
fn unlocated(b: &ResponseBranch) -> impl Iterator<Item = f64> + '_ {
    b.events
        .iter()
        .filter(|e| e.kind == EventKind::BranchPoint && !e.located)
        .map(|e| e.omega)
}

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= SAME_BRANCH_POINT * (1.0 + a.abs())
}

/// How many of `known` have a located branch point at `omega`.
fn branches_through(known: &[&ResponseBranch], omega: f64) -> usize {
    known
        .iter()
        .filter(|b| {
            b.events
                .iter()
                .any(|e| e.kind == EventKind::BranchPoint && same(e.omega, omega))
        })
        .count()
}

/// What [`switch_at_branch_points`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Switched<E> {
    /// The branches switched onto, each passing its branch point.
    pub branches: Vec<ResponseBranch>,
    /// The switches whose tracing failed, with the error.
    pub failed: Vec<Unswitched<E>>,
    /// The Omega of each branch point whose location did not converge (no direction to switch
    /// along: not switched at; the event's `location_failure` or unlocated state says more).
    pub unlocated: Vec<f64>,
}

/// The branches switched onto at the located branch points of `branches` (all traced by
/// `solver`: its period and coordinate), and at those of the branches so found, at most
/// `max_switches` switches. A branch point is switched at once, and only where one branch known
/// passes it (two known through it leave nothing to switch to, as where the driver traced both
/// branches of a pitchfork, or after a switch, whose branch passes its branch point); the other
/// branch is traced both ways from it along the event's direction and joined
/// ([`trace_switch`]: a symmetry-breaking branch point's two mirror-image halves are one
/// branch). Branches of other periods (the doubled branches of a period doubling) are the
/// caller's to leave out: their solver is another.
pub fn switch_at_branch_points<S: BranchSolver>(
    solver: &S,
    branches: &[ResponseBranch],
    request: &BranchRequest,
    max_switches: usize,
) -> Switched<S::Error> {
    let mut out = Switched {
        branches: Vec::new(),
        failed: Vec::new(),
        unlocated: Vec::new(),
    };
    let mut switched: Vec<f64> = Vec::new();
    let mut k = 0;
    while k < branches.len() + out.branches.len() && switched.len() < max_switches {
        let b = match branches.get(k) {
            Some(b) => b.clone(),
            None => out.branches[k - branches.len()].clone(),
        };
        k += 1;
        out.unlocated.extend(unlocated(&b));
        for e in located(&b) {
            let known: Vec<&ResponseBranch> = branches.iter().chain(&out.branches).collect();
            if switched.iter().any(|&w| same(w, e.omega))
                || branches_through(&known, e.omega) > 1
                || switched.len() >= max_switches
            {
                continue;
            }
            let Some(traced) = trace_switch(solver, e, request) else {
                continue;
            };
            switched.push(e.omega);
            match traced {
                Ok(mut other) => {
                    other.cycle = b.cycle;
                    out.branches.push(other);
                }
                Err(error) => out.failed.push(Unswitched {
                    kind: EventKind::BranchPoint,
                    period: b.cycle,
                    omega: e.omega,
                    error,
                }),
            }
        }
    }
    out
}
