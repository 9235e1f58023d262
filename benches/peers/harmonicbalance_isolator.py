"""harmonicbalance 0.2.0 (Milan Rother's AFT harmonic balance) on the Fig. 15 crank isolator.

The isolator in the package's own form: a residual on its `Fourier` objects,
    r(Y) = (1 + mu A(Y)) Y'' + mu B(Y) Y'^2 + 2 xi Y' + Y - F_e cos(Omega tau),
with A and B applied in the time domain by `Fourier.nonlinearity` (AFT, 4x oversampling as the
package does), solved by its `fouriersolve` / `fouriersolve_arclength` (scipy.optimize.root,
MINPACK hybr, with the package's own central-difference Jacobian, use_jac=True as its default) along the path with its secant "hypersphere" predictor and a FIXED arclength step
(over all Fourier coefficients and Omega).

The package's own PredictorCorrectorSolver loops until Omega leaves [start, end], with no other
stop and no failure check, so here the same calls are made in the same order by a driver loop
that also stops at the first point with max |y| >= 0.99 (the dead-point margin) or when root()
fails. The package has no stability, no fold or period-doubling detection.

Usage: python harmonicbalance_isolator.py --harmonics 16 --ds 0.02 [...]
"""
import argparse
import contextlib
import io
import time

import numpy as np

import isolator_model as m

from harmonicbalance.fourier import Fourier
from harmonicbalance.solvers import fouriersolve, fouriersolve_arclength


RES_TOL = 1e-7  # max |residual| (force units, F_e = 0.05) for a step to count as converged


def residual(X):
    U = Fourier(omega=X.omega, n=X.n)
    U[1] = 1.0
    A = X.nonlinearity(lambda y: m.coefficients(y)[0])
    B = X.nonlinearity(lambda y: m.coefficients(y)[1])
    V = X.dt()
    return (1.0 + m.MU * A) * V.dt() + m.MU * B * V * V + 2.0 * m.XI * V + X - m.FE * U


def measures(X):
    tr, ymax = m.tr_of_fourier(X.omega, X.coeff_dc, X.coeffs_cos, X.coeffs_sin, samples=2048)
    return tr, ymax


def branch(nh, ds, omega0, direction, max_steps=4000):
    amp = m.linear_amplitude(omega0)
    X0 = Fourier(omega=omega0, n=nh)
    X0[1] = amp.real
    X0[nh + 1] = -amp.imag
    sink = io.StringIO()  # the package prints a timing line for every solve
    with contextlib.redirect_stdout(sink):
        X, sol = fouriersolve(residual, X0, use_jac=True)
        sols = [X.copy()]
        Xp = Fourier.from_coeffs(X.coeffs(), omega0 + 0.5 * ds * direction)
        X, sol = fouriersolve_arclength(residual, Xp, X.copy(), ds, use_jac=True)
        sols.append(X.copy())
        end = "max_steps"
        flagged = 0
        for _ in range(max_steps):
            X1, X2 = sols[-1], sols[-2]
            dX = X1.params() - X2.params()
            Xp = Fourier.from_params(X1.params() + ds * dX / np.linalg.norm(dX))
            X, sol = fouriersolve_arclength(residual, Xp, X1.copy(), ds, use_jac=True)
            # The package's own loop ignores root()'s success flag; here a step counts if root()
            # converged, or if MINPACK gave up ("not making good progress") with the residual
            # already below RES_TOL. Anything else ends the branch.
            res = float(np.max(np.abs(sol.fun))) if np.all(np.isfinite(sol.fun)) else np.inf
            if not np.all(np.isfinite(sol.x)) or (not sol.success and res > RES_TOL):
                end = (f"root failed at Omega={X1.omega:.6f} (residual {res:.1e}): "
                       + " ".join(str(sol.message).split()))
                break
            flagged += 0 if sol.success else 1
            sols.append(X.copy())
            _, ymax = measures(X)
            if ymax >= m.Y_STOP:
                end = f"max|y|={ymax:.4f} at Omega={X.omega:.6f}"
                break
            if X.omega > m.OMEGA_MAX or X.omega < m.OMEGA_MIN:
                end = f"left the range at Omega={X.omega:.6f}"
                break
    return sols, end + (f" [{flagged} steps accepted although root() reported no success]" if flagged else "")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--harmonics", type=int, action="append", required=True)
    ap.add_argument("--ds", type=float, action="append", required=True)
    args = ap.parse_args()
    rows = []
    for nh in args.harmonics:
        for ds in args.ds:
            t0 = time.perf_counter()
            low, end_low = branch(nh, ds, m.OMEGA_MIN, +1)
            high, end_high = branch(nh, ds, m.OMEGA_MAX, -1)
            # TR of every point (part of the work, as for the other tools)
            tr_high = [(X.omega, measures(X)[0]) for X in high]
            tr_low = [(X.omega, measures(X)[0]) for X in low]
            wall = time.perf_counter() - t0
            turn = max(X.omega for X in low)
            tr_ref = None
            for (w1, t1), (w2, t2) in zip(tr_high, tr_high[1:]):
                if (w1 - m.REF_PD) * (w2 - m.REF_PD) <= 0 and w1 != w2:
                    tr_ref = t1 + (t2 - t1) * (m.REF_PD - w1) / (w2 - w1)
                    break
            notes = (f"fixed arclength step; no stability, no fold or PD detection; "
                     f"low branch turns at a computed point Omega={turn:.8f} (largest Omega of the path, "
                     f"not a located fold); dead-point stop added by the driver (first point past 0.99, "
                     f"not located); low end: {end_low}; high end: {end_high}; "
                     f"tr_at_ref_pd={'' if tr_ref is None else '%.8f' % tr_ref} (interpolated, not a stable peak)")
            rows.append(m.row("harmonicbalance 0.2.0", f"H={nh} ds={ds}", wall, len(low) + len(high),
                              None, None, None, False, notes))
            print(rows[-1], flush=True)
    m.emit(rows, m.results_path())


if __name__ == "__main__":
    main()
