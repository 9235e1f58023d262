"""pyHarm-os (HB with AFT, arc-length continuation) on the Fig. 15 crank isolator.

The isolator in pyHarm's own input form: one substructure with one dof, the linear part by
pyHarm's own elements (GOElement dto=2 for y'', LinearDamper 2 xi, LinearSpring 1), the forcing by
CosinusForcing (F_e), and the crank inertance mu (A(y) y'' + B(y) y'^2) as a user element plugged in
through pyHarm's plugin mechanism (AFT on pyHarm's own DFT operators, analytic Jacobian). The
dead-point stop is a user StopCriterion plugin (max |y| of the accepted solution >= 0.99).

pyHarm has no stability (no Floquet or Hill analysis): it flags a fold at the computed point where
det(J_x) changes sign (not located), and has no period-doubling test.

Usage: python pyharm_isolator.py --harmonics 16 --ds 0.05 [--ds 0.02 ...]
"""
import argparse
import contextlib
import io
import logging
import time

import numpy as np

import isolator_model as m

import pyHarm
from pyHarm.Elements.NodeToNodeElements.NodeToNodeElement import NodeToNodeElement
from pyHarm.StopCriterion.StopCriterionBounds import StopCriterionBounds


class CrankInertance(NodeToNodeElement):
    """mu (A(y) y'' + B(y) y'^2) by AFT: y, y', y'' on pyHarm's time grid, back by its DTF."""

    factory_keyword = "CrankInertance"

    def __post_init__(self):
        self.mu = self.data["mu"]
        self.nab1 = self.nabla
        self.nab2 = self.nabla @ self.nabla

    def __flag_update__(self):
        self.flag_nonlinear = True
        self.flag_AFT = True

    def adim(self, lc, wc):
        self.flag_adim = True

    def _parts(self, x, om):
        P = self.Pdir[0] @ (self.Pslave - self.Pmaster)
        q = P @ x
        ft, tf = self.D["ft"], self.D["tf"]
        y = q @ ft
        v = (om * self.nab1 @ q) @ ft
        acc = (om * om * self.nab2 @ q) @ ft
        return P, q, ft, tf, y, v, acc

    def evalResidual(self, xg, om):
        x = xg[self.indices]
        P, q, ft, tf, y, v, acc = self._parts(x, om)
        a, b, _, _ = m.coefficients(y)
        f = self.mu * (a * acc + b * v * v)
        self.R = P.T @ (f @ tf)
        return self.R

    def evalJacobian(self, xg, om):
        x = xg[self.indices]
        P, q, ft, tf, y, v, acc = self._parts(x, om)
        a, b, da, db = m.coefficients(y)
        gy = self.mu * (da * acc + db * v * v)
        gv = self.mu * 2.0 * b * v
        ga = self.mu * a
        # dF_t/dq_j for the three time signals (y = q ft, v = om nab1 q ft, acc = om^2 nab2 q ft)
        X = ft * gy + om * (self.nab1.T @ ft) * gv + om * om * (self.nab2.T @ ft) * ga
        dJdq = (X @ tf).T
        dFdom = gv * ((self.nab1 @ q) @ ft) + ga * (2.0 * om * (self.nab2 @ q) @ ft)
        self.J = P.T @ dJdq @ P
        self.dJdom = P.T @ (dFdom @ tf)
        return self.J, self.dJdom


def max_abs_y(xq, nh):
    """max |y| of the solution vector (c0, c1, s1, c2, s2, ...) of the single dof."""
    c0, cos, sin = xq[0], xq[1:2 * nh + 1:2], xq[2:2 * nh + 1:2]
    _, ymax = m.tr_of_fourier(1.0, c0, cos, sin, samples=1024, refine=False)
    return ymax


class DeadPointStop(StopCriterionBounds):
    """Bounds in Omega, plus a stop at the first accepted solution with max |y| >= 0.99."""

    factory_keyword = "deadpoint"
    nh = 1

    def getStopCriterionStatus(self, sol, sollist, **kwargs):
        if super().getStopCriterionStatus(sol, sollist, **kwargs):
            return True
        if sol.flag_accepted and max_abs_y(sol.x[:-1], self.nh) >= m.Y_STOP:
            return True
        return False


def input_dict(nh, nti, ds, sign_ds):
    return {
        "plugin": [CrankInertance, DeadPointStop],
        "system": {"type": "Base", "nh": nh, "nti": nti},
        "substructures": {"mass": {"type": "onlydofs", "ndofs": 1, "nnodes": 1, "matrix": {}}},
        "connectors": {
            "inertia": {"type": "GOElement", "connect": {"mass": [0], "GROUND": [0]}, "dirs": [0],
                        "dto": 2, "xo": 1, "k": 1.0},
            "damper": {"type": "LinearDamper", "connect": {"mass": [0], "GROUND": [0]}, "dirs": [0],
                       "k": 2.0 * m.XI},
            "spring": {"type": "LinearSpring", "connect": {"mass": [0], "GROUND": [0]}, "dirs": [0],
                       "k": 1.0},
            "crank": {"type": "CrankInertance", "connect": {"mass": [0], "GROUND": [0]}, "dirs": [0],
                      "mu": m.MU},
            "force": {"type": "CosinusForcing", "connect": {"mass": [0]}, "dirs": [0], "amp": m.FE},
        },
        "analysis": {
            "frf": {"study": "frf", "solver": "NewtonRaphson", "predictor": "tangent",
                    "corrector": "arc_length", "stepsizer": "acceptance", "stopper": "deadpoint",
                    "puls_inf": m.OMEGA_MIN, "puls_sup": m.OMEGA_MAX, "sign_ds": sign_ds,
                    "ds0": ds, "ds_min": 1e-8, "ds_max": ds, "verbose": True,
                    "predictor_options": {"verbose": True}},
        },
    }


def run_branch(nh, nti, ds, sign_ds):
    DeadPointStop.nh = nh
    log = io.StringIO()
    with contextlib.redirect_stdout(log):
        maestro = pyHarm.Maestro(input_dict(nh, nti, ds, sign_ds))
        # pyHarm logs every step at INFO: route it to a buffer to keep the run quiet.
        for name in list(logging.root.manager.loggerDict):
            lg = logging.getLogger(name)
            if name.startswith("pyHarm"):
                for h in list(lg.handlers):
                    lg.removeHandler(h)
                lg.addHandler(logging.StreamHandler(log))
        maestro.operate()
    ana = maestro.nls["frf"]
    acc = [s for s in ana.SolList if s.flag_accepted]
    return acc, len(ana.SolList) - len(acc)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--harmonics", type=int, action="append", required=True)
    ap.add_argument("--ds", type=float, action="append", required=True)
    args = ap.parse_args()
    rows = []
    for nh in args.harmonics:
        for ds in args.ds:
            nti = max(128, 8 * nh)
            t0 = time.perf_counter()
            err = ""
            try:
                low, rej_low = run_branch(nh, nti, ds, +1)
                high, rej_high = run_branch(nh, nti, ds, -1)
            except Exception as e:  # record the failure in the table
                low, high, err = [], [], f"{type(e).__name__}: {e}"
                rej_low = rej_high = 0
            wall = time.perf_counter() - t0
            points = len(low) + len(high)
            folds = [s.x[-1] for s in low + high if getattr(s, "flag_bifurcation", False)]
            fold = min(folds, key=lambda w: abs(w - m.REF_FOLD)) if folds else None
            ends = []
            trs_high = []
            for br in (low, high):
                if br:
                    last = br[-1]
                    ends.append(f"{last.x[-1]:.6f}(max|y|={max_abs_y(last.x[:-1], nh):.4f})")
            for s in high:
                xq = s.x[:-1]
                tr, _ = m.tr_of_fourier(s.x[-1], xq[0], xq[1:2 * nh + 1:2], xq[2:2 * nh + 1:2],
                                        samples=2048)
                trs_high.append((s.x[-1], tr))
            # TR at the reference PD frequency on the upper branch (interpolated), for the
            # accuracy of the response alone; pyHarm itself cannot say where stability ends.
            tr_ref = None
            for (w1, t1), (w2, t2) in zip(trs_high, trs_high[1:]):
                if (w1 - m.REF_PD) * (w2 - m.REF_PD) <= 0 and w1 != w2:
                    tr_ref = t1 + (t2 - t1) * (m.REF_PD - w1) / (w2 - w1)
                    break
            notes = (f"nti={nti}; rejected steps={rej_low + rej_high}; fold flagged at a computed point (det J_x sign change), not located; "
                     f"flags={['%.6f' % f for f in folds]}; no stability, no PD test; "
                     f"dead-point stop = user StopCriterion plugin at first point past 0.99 (not located), "
                     f"branch ends={ends}; "
                     f"tr_at_ref_pd={'' if tr_ref is None else '%.8f' % tr_ref} (interpolated, not a stable peak)")
            if err:
                notes = "FAILED: " + err + "; " + notes
            rows.append(m.row("pyHarm-os 1.2.2", f"H={nh} ds_max={ds}", wall, points, fold, None,
                              None, False, notes))
            print(rows[-1], flush=True)
    m.emit(rows, m.results_path())


if __name__ == "__main__":
    main()
