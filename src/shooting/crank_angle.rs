//! Shooting in the crank angle phi ([`CrankAngleIsolator`]): periodic responses that stay on one
//! side of the dead points, pass over them, or turn the crank a whole turn per period
//! (phi(theta + 2 pi) = phi(theta) + 2 pi `turns`), with the same continuation, events and
//! outputs as the Y formulation. Nothing stops at a dead point here: phi is regular there.
//!
//! The flow and its variational equations have the structure of the Y shooting (phase theta,
//! period 2 pi); the partials of phi'' in phi and phi' are exact
//! ([`CrankAngleIsolator::acceleration_with_partials`]).

use std::f64::consts::TAU;

use faer::Mat;
use nalgebra::{allocator::Allocator, DefaultAllocator, Dim, OVector};
use ode_solvers::System;

use super::{end_multipliers, periodicity, run_flow, Full, Layout, ShootingError, ShootingOptions};
use crate::branch::{self, BranchRequest, BranchSolver, Names, Start};
use crate::continuation::{MonitorSpec, Problem};
use crate::floquet;
use crate::model::{isolator_outputs, CrankAngleIsolator};
use crate::numeric::periodic_max;
use crate::response::{ResponseBranch, ResponsePoint};

struct PhiFlow<'m> {
    model: &'m CrankAngleIsolator,
    omega: f64,
}

impl<D: Dim> System<f64, OVector<f64, D>> for PhiFlow<'_>
where
    DefaultAllocator: Allocator<D>,
{
    fn system(&self, theta: f64, z: &OVector<f64, D>, dz: &mut OVector<f64, D>) {
        let (w2, w) = (self.omega * self.omega, self.omega);
        let l = Layout { n: 1 };
        let (a, ap, av) = self.model.acceleration_with_partials(z[0], w * z[1], theta);
        dz[0] = z[1];
        dz[1] = a / w2;
        let (j10, j11) = (ap / w2, av / w);
        for c in 0..2 {
            dz[l.phi(0, c)] = z[l.phi(1, c)];
            dz[l.phi(1, c)] = j10 * z[l.phi(0, c)] + j11 * z[l.phi(1, c)];
        }
        dz[l.sens(0)] = z[l.sens(1)];
        dz[l.sens(1)] =
            j10 * z[l.sens(0)] + j11 * z[l.sens(1)] + av * z[1] / w2 - 2.0 * a / (w2 * w);
    }
}

/// Integrates state, variational matrix and Omega-sensitivity over one period; the end state
/// is that of a sparse run (zeros with dense output).
fn integrate(
    model: &CrankAngleIsolator,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
    dense: Option<usize>,
    cycle: usize,
) -> Result<(Full, Vec<f64>, Vec<Full>), ShootingError> {
    let end = TAU * cycle as f64;
    let (end, ts, zs) = run_flow(PhiFlow { model, omega }, x, omega, opts, dense, end, || {
        Ok(())
    })?;
    Ok((
        end.unwrap_or_else(|| Full::zeros(Layout { n: 1 }.len())),
        ts,
        zs,
    ))
}

/// Shooting in the crank angle for periodic responses with `turns` whole crank turns per
/// response period, which is `cycle` forcing periods (1, or 2 and more for a subharmonic
/// response).
pub struct PhiShooting<'m> {
    model: &'m CrankAngleIsolator,
    turns: f64,
    cycle: usize,
    opts: ShootingOptions,
}

impl<'m> PhiShooting<'m> {
    /// The problem; `turns` = 0 for responses that swing back, 1 for a crank that turns once per
    /// forcing period (or -1 the other way).
    pub fn new(model: &'m CrankAngleIsolator, turns: i32, opts: ShootingOptions) -> Self {
        Self {
            model,
            turns: turns as f64,
            cycle: 1,
            opts,
        }
    }

    /// Responses that repeat after `cycle` forcing periods (at least 1).
    pub fn with_cycle(mut self, cycle: usize) -> Self {
        self.cycle = cycle.max(1);
        self
    }

    /// Outputs of the periodic response starting at x = (phi(0), dphi/dtheta(0)): TR, the
    /// slider's extremes, the inerter force peak, Floquet multipliers.
    pub fn outputs(&self, x: &[f64], omega: f64) -> Result<ResponsePoint, ShootingError> {
        let k = self.cycle;
        let (end, _, _) = integrate(self.model, x, omega, &self.opts, None, k)?;
        let m = self.opts.samples * k;
        let (_, ts, zs) = integrate(self.model, x, omega, &self.opts, Some(m), k)?;
        let md = &self.model;
        let fe = md.f_e;
        let (mut ft, mut ys, mut fi) = (Vec::new(), Vec::new(), Vec::new());
        let phis: Vec<f64> = zs.iter().take(m).map(|z| z[0]).collect();
        for (theta, z) in ts.iter().zip(&zs).take(m) {
            let w = omega * z[1];
            let a = md.acceleration(z[0], w, *theta);
            let (y, yv, ya) = md.slider(z[0], w, a);
            // F_T = F cos(theta) - Y'' (eq 33 with eq 32); F_I = F_T - 2 xi Y' - Y.
            let t = fe * theta.cos() - ya;
            ft.push(t);
            fi.push((t - 2.0 * md.xi * yv - y).abs());
            ys.push(y);
        }
        let (re, im) = ft.iter().zip(&ts).fold((0.0, 0.0), |(re, im), (f, t)| {
            (re + f * t.cos(), im + f * t.sin())
        });
        let n = ft.len() as f64;
        let abs: Vec<f64> = ft.iter().map(|f| f.abs()).collect();
        let neg: Vec<f64> = ys.iter().map(|y| -y).collect();
        let (y_max, y_min) = (periodic_max(&ys), -periodic_max(&neg));
        let mult = end_multipliers(&end, 2);
        let (lo, hi) = (md.position(0.0).y, md.position(std::f64::consts::PI).y);
        Ok(ResponsePoint {
            omega,
            q_max: vec![y_max],
            q_min: vec![y_min],
            outputs: vec![
                periodic_max(&abs) / fe,
                2.0 * re.hypot(im) / n / fe,
                fi.iter().copied().fold(0.0, f64::max),
            ],
            limits: vec![(hi - y_max, y_min - lo)],
            stable: floquet::stable(&mult),
            multipliers: mult,
            harmonics: None,
            tail_share: None,
            motion: Some(CrankAngleIsolator::motion(&phis, self.turns as i32)),
            state: x.to_vec(),
        })
    }
}

impl Problem for PhiShooting<'_> {
    fn parameter_name(&self) -> &'static str {
        "Omega"
    }
    type Error = ShootingError;
    type Info = ResponsePoint;

    fn dim(&self) -> usize {
        2
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), ShootingError> {
        let (e, _, _) = integrate(self.model, x, p, &self.opts, None, self.cycle)?;
        periodicity(&e, x, TAU * self.turns, r, None);
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), ShootingError> {
        let (e, _, _) = integrate(self.model, x, p, &self.opts, None, self.cycle)?;
        periodicity(&e, x, TAU * self.turns, r, Some((jx, jp)));
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        &branch::MONITORS
    }

    fn inspect(
        &mut self,
        x: &[f64],
        p: f64,
        out: &mut [f64],
    ) -> Result<ResponsePoint, ShootingError> {
        let pt = self.outputs(x, p)?;
        // No dead-point limits: the crank angle goes over them.
        branch::fill_monitors(&pt, &[], true, out);
        Ok(pt)
    }
}

/// Shooting in the crank angle as the driver calls it: `turns` whole turns per response period
/// of `cycle` forcing periods. Starts without a guess: a crank swinging about its rest angle
/// with the linear response's amplitude (turns = 0), or turning at the forcing frequency from
/// phi = 0 (turns != 0).
pub struct PhiShootingSolver<'m> {
    model: &'m CrankAngleIsolator,
    turns: i32,
    cycle: usize,
    opts: ShootingOptions,
}

impl<'m> PhiShootingSolver<'m> {
    /// The solver (cycle in [1, 16]).
    pub fn new(
        model: &'m CrankAngleIsolator,
        turns: i32,
        cycle: usize,
        opts: ShootingOptions,
    ) -> Result<Self, ShootingError> {
        if !(1..=16).contains(&cycle) {
            return Err(ShootingError::InvalidOption {
                field: "cycle",
                value: cycle as f64,
                allowed: "[1, 16] forcing periods",
            });
        }
        opts.validate()?;
        if opts.cycle != 1 {
            // The crank angle's response period is the `cycle` argument; one source only.
            return Err(ShootingError::InvalidOption {
                field: "options.cycle",
                value: opts.cycle as f64,
                allowed: "1 in the crank angle (give the cycle to PhiShootingSolver::new)",
            });
        }
        Ok(Self {
            model,
            turns,
            cycle,
            opts,
        })
    }
}

impl BranchSolver for PhiShootingSolver<'_> {
    type Error = ShootingError;

    fn method(&self) -> String {
        let turns = self.turns;
        if self.cycle == 1 {
            format!("shooting_phi_turns_{turns}")
        } else {
            format!("shooting_phi_turns_{turns}_cycle_{}", self.cycle)
        }
    }

    fn names(&self) -> Names {
        Names {
            dofs: vec!["y".into()],
            outputs: isolator_outputs::NAMES
                .iter()
                .map(|s| s.to_string())
                .collect(),
            limits: vec!["dead_point".into()],
        }
    }

    fn starts_at_range_ends(&self) -> bool {
        self.turns == 0 && self.cycle == 1
    }

    fn branch(
        &self,
        start: &Start,
        direction: f64,
        req: &BranchRequest,
    ) -> Result<ResponseBranch, ShootingError> {
        req.validate()?;
        let (model, turns) = (self.model, self.turns);
        let mut problem = PhiShooting::new(model, turns, self.opts.clone()).with_cycle(self.cycle);
        let copts = req.continuation_options(&self.opts.continuation);
        let omega0 = start.omega();
        let x0 = match (start, turns) {
            (
                Start::Guess {
                    amplitude, sine, ..
                },
                _,
            ) => vec![*amplitude, *sine],
            (Start::State { state, .. } | Start::Switch { state, .. }, _) => {
                if state.len() < 2 {
                    return Err(ShootingError::Switch {
                        omega: omega0,
                        reason: super::SwitchFailure::StateSize {
                            len: state.len(),
                            expected: 2,
                        },
                    });
                }
                state[..2].to_vec()
            }
            (Start::Linear { .. }, 0) => {
                let (rest, a, b) = model.linear_swing(omega0);
                vec![rest + a, b]
            }
            (Start::Linear { .. }, _) => vec![0.0, turns as f64],
        };
        let b = branch::trace_start(&mut problem, start, &x0, direction, &copts)?;
        let mut out = branch::convert(&b, None);
        out.cycle = self.cycle;
        Ok(out)
    }
}
