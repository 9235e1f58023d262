"""Task 2 of REFERENCES.md: a supercritical period doubling of the Duffing oscillator
    y'' + 2 xi y' + y + alpha y^3 = F cos(Omega tau),  xi = 0.1, alpha = 1, F = 20.

The Duffing oscillator is odd-symmetric, and a symmetric period-1 orbit of a damped planar
system can not period-double (its monodromy is the square of the half-period map g, whose
determinant exp(-2 pi xi / Omega) < 1 rules out multipliers +-i of g).  The period doubling
is on an asymmetric period-1 orbit, the one a run from rest reaches at Omega = 1.5.

    nice -n 19 python3 tests/reference/duffing_pd.py [rtol]     (a few minutes)
"""
import sys
import numpy as np
import refshoot as R
from scipy.integrate import solve_ivp

if len(sys.argv) > 1:
    R.set_tol(float(sys.argv[1]), float(sys.argv[1]) / 10)
XI, ALPHA, FA = 0.1, 1.0, 20.0
duf = R.Duffing(XI, ALPHA, FA)
OMLO, OMHI = 1.0, 2.0


def poincare(x0, Om, nper, keep):
    T = 2 * np.pi / Om
    sol = solve_ivp(lambda t, x: duf.F(Om * t, x), (0, nper * T), x0, method='DOP853',
                    rtol=1e-11, atol=1e-12, t_eval=T * np.arange(nper - keep + 1, nper + 1))
    return sol.y.T


def yext(x0, Om, k):
    sol, T = R.dense_orbit(duf, x0, Om, k)
    return R.extrema(sol, T, 0, nsamp=2048 * k)


def events(pts, k, label):
    out = []
    for a, b in zip(pts[1:-1], pts[2:]):
        for kind in ('fold', 'pd'):
            ga, gb = R.test_fn(a['Phi'], kind), R.test_fn(b['Phi'], kind)
            if np.sign(ga) != np.sign(gb):
                u0 = a['u'] + (b['u'] - a['u']) * ga / (ga - gb)
                u, Phi, r, g = R.refine_aug(duf, u0, kind, k=k)
                ymax, ymin = yext(u[:2], u[2], k)
                print('%s EVENT %s: Om = %.12f  x0 = (%.10f, %.10f)  mult %s  |R| %.1e  det %.1e'
                      '  ymax %.10f  ymin %.10f'
                      % (label, kind, u[2], u[0], u[1], np.linalg.eigvals(Phi), r, g, ymax, ymin))
                out.append((kind, u, Phi))
    return out


# 1. the asymmetric period-1 orbit at Omega = 1.5 from rest
Om0 = 1.5
P = poincare([0.0, 0.0], Om0, 200, 1)
x, Phi = R.newton(duf, P[-1], Om0)
xh = R.flow(duf, x, Om0, 0.5)[0]
print('period-1 from rest at Om = 1.5: x0 = (%.10f, %.10f) multipliers %s, |x(T/2) + x(0)| = %.3f'
      % (x[0], x[1], np.linalg.eigvals(Phi), np.linalg.norm(xh + x)))

# 2. period-1 continuation downwards to Omega = 1.15 and upwards to the branch's fold
res = {}
for direction in (-1, +1):
    _, Phi, q = R.residual(duf, x, Om0)
    t = R.tangent(Phi, q)
    if np.sign(t[2]) != direction:
        t = -t
    pts = R.continuation(duf, np.r_[x, Om0], t, ds=0.01, ds_max=0.02, maxsteps=300,
                         stop=lambda pl: not (1.15 <= pl[-1]['u'][2] <= OMHI) or (
                             direction > 0 and pl[-1]['t'][2] < 0))
    res[direction] = pts
    print('period-1 %s from 1.5: Omega %.4f .. %.4f' % ('down' if direction < 0 else 'up',
          min(p['u'][2] for p in pts), max(p['u'][2] for p in pts)))
    ev1 = events(pts, 1, 'period-1')
    if direction < 0:
        pds = [e for e in ev1 if e[0] == 'pd']
        # the branch turns at its lowest Omega on the symmetric orbit: symmetry-breaking pitchfork
        pl = min(pts, key=lambda p: p['u'][2])
        ub, Phib, rb, gb = R.refine_aug(duf, pl['u'], 'fold')
        print('period-1 turning point (symmetry-breaking pitchfork): Om = %.10f x0 = (%.10f, %.10f)'
              ' mult %s |R| %.1e |x(T/2) + x(0)| = %.1e'
              % (ub[2], ub[0], ub[1], np.linalg.eigvals(Phib), rb,
                 np.linalg.norm(R.flow(duf, ub[:2], ub[2], 0.5)[0] + ub[:2])))

# the first PD (going down)
u, Phi = pds[0][1], pds[0][2]
xpd, Ompd = u[:2], u[2]
w, V = np.linalg.eig(Phi)
v = np.real(V[:, np.argmin(np.abs(w + 1))]); v /= np.linalg.norm(v)
print('\nPD: Om = %.12f  x0 = (%.12f, %.12f)  multipliers %s' % (Ompd, xpd[0], xpd[1], w))
# transversality: the critical multiplier's speed
mm = []
for dOm in (-1e-4, 1e-4):
    x1, P1 = R.newton(duf, xpd, Ompd + dOm)
    m = np.linalg.eigvals(P1)
    mm.append(m[np.argmin(np.abs(m + 1))].real)
    print('   period-1 at Om_PD %+g: multipliers %s' % (dOm, m))
print('   d mu / d Om at the PD = %.6f (transversal)' % ((mm[1] - mm[0]) / 2e-4))

# 3. the period-2 branch, until it turns back (it ends on a period-1 orbit: a second PD)
base = np.r_[xpd, Ompd]
t0 = np.r_[v, 0.0]
p2 = []


def cb(p):
    p['mult'] = np.linalg.eigvals(p['Phi'])
    p['sep'] = np.linalg.norm(R.flow(duf, p['u'][:2], p['u'][2], 1)[0] - p['u'][:2])
    p2.append(p)


R.continuation(duf, base + 1e-3 * t0, t0, k=2, ds=0.005, ds_max=0.01, maxsteps=600,
               callback=cb, first_base=base,
               stop=lambda pl: not (OMLO <= pl[-1]['u'][2] <= OMHI) or (
                   len(pl) > 5 and pl[-1]['t'][2] * pl[-2]['t'][2] < 0))
print('period-2 branch: %d points, Omega %.6f .. %.6f; min |x(T) - x(0)| at the end %.2e'
      % (len(p2), min(p['u'][2] for p in p2), max(p['u'][2] for p in p2), p2[-1]['sep']))
ev2 = events(p2[:-1], 2, 'period-2 (interior)')
print('interior events of the period-2 branch: %d' % len(ev2))
print('max |mu| along it %.4f, min Re mu %.4f' % (max(np.max(np.abs(p['mult'])) for p in p2[3:-3]),
      min(np.min(p['mult'].real) for p in p2)))
# its end: the PD of period 1 where it lands
other = [e for e in pds if abs(e[1][2] - p2[-1]['u'][2]) < 0.01]
if other:
    u = other[0][1]
    print('period-2 branch ends at the period-1 PD Om = %.12f' % u[2])
else:
    u, Phi, r, g = R.refine_aug(duf, p2[-1]['u'], 'pd', k=1)
    print('period-2 branch ends at a period-1 PD: Om = %.12f x0 = (%.10f, %.10f) mult %s |R| %.1e'
          % (u[2], u[0], u[1], np.linalg.eigvals(Phi), r))
Omend = u[2]
print('period-2 table (x0 = one of its two Poincare points):')
for Om in np.linspace(Ompd, Omend, 10):
    if Om in (Ompd, Omend):
        xx, P = (xpd if Om == Ompd else u[:2]), R.flow(duf, xpd if Om == Ompd else u[:2], Om, 2)[1]
    else:
        near = min(p2, key=lambda p: abs(p['u'][2] - Om) + 10 * (p['sep'] < 1e-2))
        xx, P = R.newton(duf, near['u'][:2], Om, k=2)
    mult = np.linalg.eigvals(P)
    ymax, ymin = yext(xx, Om, 2)
    print('  Om=%.10f  x0=(%.10f, %.10f)  ymax=%.10f  ymin=%.10f  mult=%s  stable=%s'
          % (Om, xx[0], xx[1], ymax, ymin, np.array2string(mult, precision=6),
             bool(np.all(np.abs(mult) < 1 + 1e-9))))

# 4. time-domain check at two frequencies on the period-2 side: start from the (unstable)
# period-1 orbit of the same branch, followed from the PD in steps of 0.002
for Om in (1.40, 1.30):
    x1 = xpd.copy()
    for o in np.arange(Ompd, Om, -0.002)[1:].tolist() + [Om]:
        x1, P1 = R.newton(duf, x1, o)
    P = poincare(x1 + 1e-3 * v, Om, 600, 8)
    near = min(p2, key=lambda p: abs(p['u'][2] - Om))
    x2, P2 = R.newton(duf, near['u'][:2], Om, k=2)
    x2b = R.flow(duf, x2, Om, 1)[0]
    print('\nsweep check at Om = %.2f: period-1 (%.8f, %.8f), multipliers %s; from it + 1e-3 v, '
          '600 periods; last 8 Poincare points:' % (Om, x1[0], x1[1], np.linalg.eigvals(P1)))
    for p in P:
        print('   (%.8f, %.8f)' % tuple(p))
    print('   |P_n - P_(n-2)| max = %.1e, |P_n - P_(n-1)| min = %.3f' %
          (np.max(np.abs(P[2:] - P[:-2])), np.min(np.linalg.norm(P[1:] - P[:-1], axis=1))))
    print('   shooting period-2 points: (%.8f, %.8f), (%.8f, %.8f), multipliers %s'
          % (x2[0], x2[1], x2b[0], x2b[1], np.linalg.eigvals(P2)))
