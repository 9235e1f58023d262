"""Task 3 of REFERENCES.md (issue 18): the smallest F_e at which a STABLE period-1 response of
the Fig. 15 isolator (mu_in 0.5, xi 0.02, L 10, X_B0 10) reaches max|y| = 0.9 for some Omega in
[0.1, 10].

M(F_e) = sup of max_tau |y| over the stable parts of the period-1 branch (Omega in [0.1, 10]).
Near F_e = 0.0266 the branch is one S-curve: stable low part, fold (upper, ~0.78), unstable
middle, fold (lower, ~0.69), stable resonant part whose max|y| decreases with Omega.  The
supremum sits on the stable part just past the lower fold, where d(max|y|)/ds = 0.

Method (nested): points u(s) = (y0, v0, Omega) of the branch solve periodicity plus
t_ref . (u - u_ref) = s (a fixed plane through a reference point near the fold: a smooth
parametrisation through the fold);  g(s; F_e) = max|y| of the orbit;  G(F_e) = max_s g
(bounded Brent);  F_e* solves G(F_e*) = 0.9 (Brent).  Then brute force: the whole branch over
[0.1, 10] at F_e* -+ 1e-6 with every stable part's local maxima and ends, and a grid of
fixed-Omega orbits around the maximum.

    nice -n 19 python3 tests/reference/threshold90.py [rtol]      (about 15 min)
"""
import sys
import numpy as np
import refshoot as R
from scipy.optimize import brentq, minimize_scalar

if len(sys.argv) > 1:
    R.set_tol(float(sys.argv[1]), float(sys.argv[1]) / 10)
LEVEL = 0.9
iso = R.Isolator(Fe=0.0266)


def maxabs(x0, Om, nsamp=4096):
    sol, T = R.dense_orbit(iso, x0, Om)
    ymax, ymin = R.extrema(sol, T, 0, nsamp=nsamp)
    return max(ymax, -ymin), ymax, ymin


MEAS = dict(abs=lambda m, a, b: m, ymax=lambda m, a, b: a, ymin=lambda m, a, b: -b)


def full_branch(Fe, verbose=False):
    """period-1 branch from Omega = 0.1 to 10 (pseudo-arclength)."""
    iso.Fe = Fe
    Om0 = 0.1
    x, _ = R.newton(iso, np.array([Fe, 0.0]), Om0)
    _, Phi, q = R.residual(iso, x, Om0)
    t = R.tangent(Phi, q)
    if t[2] < 0:
        t = -t
    pts = []

    def cb(p):
        p['m'], p['ymax'], p['ymin'] = maxabs(p['u'][:2], p['u'][2], 1024)
        p['stable'] = bool(np.all(np.abs(np.linalg.eigvals(p['Phi'])) < 1))
        pts.append(p)
    R.continuation(iso, np.r_[x, Om0], t, ds=0.01, ds_max=0.05, maxsteps=3000, callback=cb,
                   stop=lambda pl: pl[-1]['u'][2] > 10 or pl[-1]['m'] > 0.98)
    return pts


# reference plane near the lower fold at F_e = 0.0266
pts = full_branch(0.0266)
turn = [i for i in range(1, len(pts)) if pts[i]['t'][2] * pts[i - 1]['t'][2] < 0]
print('F_e = 0.0266: %d points, turning points near Omega %s' %
      (len(pts), [round(pts[i]['u'][2], 5) for i in turn]))
ilow = min(turn, key=lambda i: pts[i]['u'][2])
ufold, _, _, _ = R.refine_aug(iso, pts[ilow]['u'], 'fold')
_, Phi, q = R.residual(iso, ufold[:2], ufold[2])
tref = R.tangent(Phi, q, pts[ilow]['t'])
uref = ufold.copy()
print('lower fold at F_e = 0.0266: Omega = %.10f, max|y| = %.10f' %
      (ufold[2], maxabs(ufold[:2], ufold[2])[0]))
state = dict(u=uref.copy())


def point(s):
    v, Phi, q, _ = R.corrector(iso, state['u'], uref, tref, s)
    state['u'] = v
    return v, Phi


def g(s, kind):
    v, _ = point(s)
    return MEAS[kind](*maxabs(v[:2], v[2]))


def fold_now(u0):
    u, Phi, r, gv = R.refine_aug(iso, u0, 'fold')
    return u, np.dot(tref, u - uref)


def G(Fe, kind, full=False):
    """max over the stable side s >= s_fold of the measure."""
    iso.Fe = Fe
    uf, sf = fold_now(state['u'])
    r = minimize_scalar(lambda s: -g(s, kind), bounds=(sf, 0.02), method='bounded',
                        options=dict(xatol=1e-10))
    if full:
        v, Phi = point(r.x)
        return -r.fun, r.x, v, Phi, uf, sf
    return -r.fun


results = {}
QUICK = len(sys.argv) > 2 and sys.argv[2] == 'quick'
for kind in (('abs', 'ymax') if QUICK else ('abs', 'ymax', 'ymin')):
    state['u'] = uref.copy()
    Fe_star = brentq(lambda Fe: G(Fe, kind) - LEVEL, 0.02655, 0.02665, xtol=1e-13, rtol=1e-14)
    m, s_star, u_star, Phi_star, uf, sf = G(Fe_star, kind, full=True)
    mult = np.linalg.eigvals(Phi_star)
    mm, ymax, ymin = maxabs(u_star[:2], u_star[2])
    results[kind] = (Fe_star, u_star, s_star, uf, sf)
    print('\n[%s] F_e* = %.12f  Omega* = %.12f  measure = %.12f (max|y| %.12f, ymax %.12f, ymin %.12f)'
          % (kind, Fe_star, u_star[2], m, mm, ymax, ymin))
    print('  x0 = (%.12f, %.12f)  multipliers %s  s* - s_fold = %.3e' %
          (u_star[0], u_star[1], mult, s_star - sf))
    print('  lower fold at this F_e: Omega = %.12f, max|y| %.12f ymax %.12f ymin %.12f'
          % ((uf[2],) + maxabs(uf[:2], uf[2])))
    print('  Omega* - Omega_fold = %.3e  -> %s' % (u_star[2] - uf[2], 'interior maximum'
          if s_star - sf > 1e-6 else 'end of the stable part (fold)'))
    # the crate's construction: where the fold itself reaches the level

    def fold_level(Fe):
        iso.Fe = Fe
        u, _ = fold_now(uf)
        return MEAS[kind](*maxabs(u[:2], u[2])) - LEVEL, u
    Fe_f = brentq(lambda Fe: fold_level(Fe)[0], Fe_star, Fe_star + 1e-4, xtol=1e-13)
    _, uff = fold_level(Fe_f)
    print('  for comparison: the lower fold reaches the level at F_e = %.12f, Omega = %.12f'
          % (Fe_f, uff[2]))
    iso.Fe = Fe_star
    state['u'] = u_star.copy()
    print('  along the branch near the maximum (s - s_fold, Omega, ymax, -ymin, stable):')
    for sg in sf + (s_star - sf) * np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0]):
        v, P = point(sg)
        _, a, b = maxabs(v[:2], v[2])
        print('    %.4e  %.12f  %.12f  %.12f  %s' % (sg - sf, v[2], a, -b,
              bool(np.all(np.abs(np.linalg.eigvals(P)) < 1))))

# brute force at F_e* -+ 1e-6 for M = sup max|y|
Fe_star, u_star, s_star, uf, sf = results['abs']
for dF in (() if QUICK else (-1e-6, 1e-6)):
    Fe = Fe_star + dF
    br = full_branch(Fe)
    cands = []
    for i in range(len(br)):
        if not br[i]['stable']:
            continue
        lo = br[i - 1]['m'] if i > 0 else -1
        hi = br[i + 1]['m'] if i + 1 < len(br) else -1
        if br[i]['m'] >= lo and br[i]['m'] >= hi:
            cands.append((br[i]['m'], br[i]['u'][2], 'local max or end'))
        if (i > 0 and not br[i - 1]['stable']) or (i + 1 < len(br) and not br[i + 1]['stable']):
            cands.append((br[i]['m'], br[i]['u'][2], 'next to a stability change'))
    cands.sort(reverse=True)
    state['u'] = u_star.copy()
    Gv, s_, v_, P_, uf_, sf_ = G(Fe, 'abs', full=True)
    # brute grid along the stable side of the branch
    grid = []
    for sg in sf_ + (s_star - sf) * np.linspace(0, 3, 61):
        v, P = point(sg)
        if np.all(np.abs(np.linalg.eigvals(P)) < 1):
            grid.append((maxabs(v[:2], v[2])[0], v[2]))
    gmax = max(grid)
    print('\nF_e* %+.0e = %.12f: branch %d points, Omega %.3f..%.3f; stable parts: top candidates'
          % (dF, Fe, len(br), br[0]['u'][2], br[-1]['u'][2]))
    for c in cands[:6]:
        print('   max|y| = %.6f at Omega = %.5f (%s)' % c)
    print('   refined maximum near the lower fold: M = %.12f at Omega = %.12f  (M - 0.9 = %+.3e)'
          % (Gv, v_[2], Gv - LEVEL))
    print('   grid of %d stable orbits along the branch past the fold: max = %.12f at Omega = %.10f'
          ' (M - 0.9 = %+.3e)' % (len(grid), gmax[0], gmax[1], gmax[0] - LEVEL))
