"""Task 1 of REFERENCES.md: the period-2 branch born at Fig. 15's period doubling.

Shooting over two forcing periods (DOP853, rtol 1e-12, atol 1e-13, exact variational
equations), pseudo-arclength continuation in Omega from the PD orbit plus eps times the
eigenvector of multiplier -1, in both directions (+v and -v).  Stops at max|y| >= 0.99, a
fold (det(M2 - I) = 0), a further period doubling (det(M2 + I) = 0) or Omega out of
[0.45, 0.8].  Events are refined by Newton on periodicity + det = 0.

    nice -n 19 python3 tests/reference/period2.py [rtol]      (about 5 min)
"""
import sys
import numpy as np
import refshoot as R
from scipy.optimize import brentq

if len(sys.argv) > 1:
    R.set_tol(float(sys.argv[1]), float(sys.argv[1]) / 10)
iso = R.Isolator()                       # Fig. 15: mu 0.5, xi 0.02, Fe 0.05, L 10, X0 10
MARGIN, OMLO, OMHI = 0.99, 0.45, 0.8


def props(x0, Om, k):
    sol, T = R.dense_orbit(iso, x0, Om, k)
    ymax, ymin = R.extrema(sol, T, 0, nsamp=4096 * k)
    tr = lambda t: iso.TR(Om * t, *sol(t))
    trmax, _ = R.extrema(sol, T, 0, nsamp=65536 * k, fun=tr)
    return ymax, ymin, trmax


def fmt(d):
    return ('Om=%.10f  TRmax=%.8f  ymax=%.10f  ymin=%.10f  mult=%s  stable=%s'
            % (d['Om'], d['TR'], d['ymax'], d['ymin'],
               np.array2string(d['mult'], precision=8), d['stable']))


# 1. the period doubling on the period-1 branch
u, Phi, r, g = R.refine_aug(iso, [-0.91467388, 0.18667443, 0.56972393], 'pd', k=1)
xpd, Ompd = u[:2], u[2]
w, V = np.linalg.eig(Phi)
v = np.real(V[:, np.argmin(np.abs(w + 1))])
v /= np.linalg.norm(v)
print('PD: Om = %.12f  x0 = %r  multipliers %s  |R| = %.1e  det(M+I) = %.1e'
      % (Ompd, xpd, w, r, g))
_, Phi2, _ = R.flow(iso, xpd, Ompd, 2)
print('    period-2 monodromy at PD: multipliers', np.linalg.eigvals(Phi2))
# which side is period-1 unstable
for dOm in (-2e-3, 2e-3):
    x1, P1 = R.newton(iso, xpd, Ompd + dOm)
    print('    period-1 at Om_PD %+g: multipliers %s' % (dOm, np.linalg.eigvals(P1)))

branches = {}
for sgn in (+1, -1):
    eps = 2e-3
    base = np.r_[xpd, Ompd]
    t0 = np.r_[sgn * v, 0.0]
    pts = []

    def cb(p):
        x, Om = p['u'][:2], p['u'][2]
        mult = np.linalg.eigvals(p['Phi'])
        ymax, ymin, trmax = props(x, Om, 2)
        d = dict(Om=Om, x=x.copy(), mult=mult, ymax=ymax, ymin=ymin, TR=trmax,
                 stable=bool(np.all(np.abs(mult) < 1)), Phi=p['Phi'], t=p['t'],
                 gf=R.test_fn(p['Phi'], 'fold'), gp=R.test_fn(p['Phi'], 'pd'))
        pts.append(d)
        print(' ', fmt(d), ' dOm/ds=%+.3f' % p['t'][2], flush=True)

    def stop(pl):
        d = pts[-1]
        if max(d['ymax'], -d['ymin']) >= MARGIN or not (OMLO <= d['Om'] <= OMHI):
            return True
        if len(pts) >= 3:
            a, b = pts[-2], pts[-1]
            if np.sign(a['gf']) != np.sign(b['gf']) or np.sign(a['gp']) != np.sign(b['gp']):
                return True
        return False
    print('direction %+d * v' % sgn)
    R.continuation(iso, base + eps * t0, t0, k=2, ds=0.002, ds_max=0.004, maxsteps=400,
                   stop=stop, callback=cb, first_base=base)
    branches[sgn] = pts

# both directions give one orbit: x(+v) after one period is the (-v) start
pp, pm = branches[1], branches[-1]
x1T, _, _ = R.flow(iso, pp[0]['x'], pp[0]['Om'], 1)
print('\nfirst point +v: Om=%.12f, its image after one period %r, first point -v: Om=%.12f x=%r'
      % (pp[0]['Om'], x1T, pm[0]['Om'], pm[0]['x']))

# 2. events along each branch, and its end
def end_point(pts):
    a, last = pts[-2], pts[-1]
    ua, ub = np.r_[a['x'], a['Om']], np.r_[last['x'], last['Om']]

    def guess(Om):
        lam = (Om - ua[2]) / (ub[2] - ua[2])
        return ua[:2] + lam * (ub[:2] - ua[:2])

    def h(Om):
        x, _ = R.newton(iso, guess(Om), Om, k=2)
        ymax, ymin, _ = props(x, Om, 2)
        return max(ymax, -ymin) - MARGIN
    Omend = brentq(h, min(ua[2], ub[2]), max(ua[2], ub[2]), xtol=1e-13)
    x, P = R.newton(iso, guess(Omend), Omend, k=2)
    ymax, ymin, trmax = props(x, Omend, 2)
    print('END max|y| = 0.99: Om = %.12f  x0 = %r  mult %s  ymax %.10f ymin %.10f TRmax %.8f'
          % (Omend, x, np.linalg.eigvals(P), ymax, ymin, trmax))
    return Omend


for sgn, pts in branches.items():
    print('\nbranch %+d v' % sgn)
    for a, b in zip(pts[1:-1], pts[2:]):
        for kind, key in (('fold', 'gf'), ('pd', 'gp')):
            if np.sign(a[key]) != np.sign(b[key]):
                ua, ub = np.r_[a['x'], a['Om']], np.r_[b['x'], b['Om']]
                u0 = ua + (ub - ua) * a[key] / (a[key] - b[key])
                u, Phi, r, g = R.refine_aug(iso, u0, kind, k=2)
                ymax, ymin, trmax = props(u[:2], u[2], 2)
                print('EVENT %s (period 2): Om = %.12f  x0 = %r  mult %s |R| = %.1e det = %.1e '
                      'ymax = %.10f ymin = %.10f TRmax = %.8f'
                      % (kind, u[2], u[:2], np.linalg.eigvals(Phi), r, g, ymax, ymin, trmax))
    print('no fold or period doubling on the branch' if all(
        np.sign(a['gf']) == np.sign(b['gf']) and np.sign(a['gp']) == np.sign(b['gp'])
        for a, b in zip(pts[1:-1], pts[2:])) else '')
    last = pts[-1]
    if max(last['ymax'], -last['ymin']) >= MARGIN:
        Omend = end_point(pts)
        branches[sgn] = (pts, Omend)

# 3. table at evenly spaced Omega from the PD to the end (+v branch)
pts, Omend = branches[1]
print('\nTABLE (period-2 orbits, +v branch; x0 = state at tau = 0)')
for j in range(11):
    Om = Ompd + j * (Omend - Ompd) / 10
    if j == 0:
        x, P = xpd, Phi2
    else:
        near = min(pts, key=lambda d: abs(d['Om'] - Om))
        x, P = R.newton(iso, near['x'], Om, k=2)
        xT, _, _ = R.flow(iso, x, Om, 1)
        assert np.linalg.norm(xT - x) > 1e-5, 'converged to the period-1 orbit'
    ymax, ymin, trmax = props(x, Om, 2)
    mult = np.linalg.eigvals(P)
    print(fmt(dict(Om=Om, TR=trmax, ymax=ymax, ymin=ymin, mult=mult,
                   stable=bool(np.all(np.abs(mult) < 1)))), ' x0=(%.10f, %.10f)' % tuple(x))
