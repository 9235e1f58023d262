"""Task 5 of REFERENCES.md: Neimark-Sacker bifurcations of a linear primary with a nonlinear
energy sink (purely cubic coupling), forced on the primary:
    q1'' + c1 q1' + k1 q1 + c2 (q1' - q2') + knl (q1 - q2)^3 = F cos(Omega t)
    m2 q2'' + c2 (q2' - q1') + knl (q2 - q1)^3 = 0
k1 = 1, c1 = 0.02, m2 = 0.05, c2 = 0.01, knl = 1, F = 0.005 (m1 = 1).
Period-1 branch over Omega in [0.8, 1.2] by shooting (DOP853 rtol 1e-12, exact variational
equations) and pseudo-arclength; a complex pair of multipliers crosses |mu| = 1 twice; each
crossing is refined by Brent on Omega of g(Omega) = |mu_pair| - 1 (the branch has no fold
there: a graph over Omega), with Newton for the orbit at each Omega.  Then a time simulation
just inside the unstable interval shows an invariant closed curve in the Poincare section.

    nice -n 19 python3 tests/reference/ns.py [rtol]       (about 10 min)
"""
import sys
import numpy as np
import refshoot as R
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

if len(sys.argv) > 1:
    R.set_tol(float(sys.argv[1]), float(sys.argv[1]) / 10)
PAR = dict(k1=1.0, c1=0.02, m2=0.05, c2=0.01, ka=0.0, knl=1.0, Fa=0.005)
sysm = R.Absorber(**PAR)
OMLO, OMHI = 0.8, 1.2


def pair(Phi):
    mu = np.linalg.eigvals(Phi)
    c = mu[mu.imag > 1e-12]
    return c[np.argmax(np.abs(c))] if len(c) else np.nan


def amps(x0, Om):
    sol, T = R.dense_orbit(sysm, x0, Om)
    a1 = R.extrema(sol, T, 0, nsamp=1024)
    a2 = R.extrema(sol, T, 1, nsamp=1024)
    return max(a1[0], -a1[1]), max(a2[0], -a2[1])


print('parameters', PAR)
x, _ = R.newton(sysm, np.zeros(4), OMLO)
_, Phi, q = R.residual(sysm, x, OMLO)
t = R.tangent(Phi, q)
if t[-1] < 0:
    t = -t
pts = []


def cb(p):
    p['mult'] = np.linalg.eigvals(p['Phi'])
    pts.append(p)


R.continuation(sysm, np.r_[x, OMLO], t, ds=0.005, ds_max=0.01, maxsteps=2000, callback=cb,
               stop=lambda pl: pl[-1]['u'][-1] > OMHI)
print('%d points; Omega monotone along the branch: %s' %
      (len(pts), bool(np.all(np.diff([p['u'][-1] for p in pts]) > 0))))
for a, b in zip(pts[:-1], pts[1:]):
    for kind in ('fold', 'pd'):
        if np.sign(R.test_fn(a['Phi'], kind)) != np.sign(R.test_fn(b['Phi'], kind)):
            print('  %s sign change near Omega %.5f' % (kind, b['u'][-1]))

ns = []
for a, b in zip(pts[:-1], pts[1:]):
    ga, gb = R.test_fn(a['Phi'], 'ns'), R.test_fn(b['Phi'], 'ns')
    if np.isfinite(ga) and np.isfinite(gb) and np.sign(ga) != np.sign(gb):
        cache = {}

        def g(Om):
            lam = (Om - a['u'][-1]) / (b['u'][-1] - a['u'][-1])
            xx, P = R.newton(sysm, a['u'][:4] + lam * (b['u'][:4] - a['u'][:4]), Om)
            cache[Om] = (xx, P)
            return np.abs(pair(P)) - 1
        Om = brentq(g, a['u'][-1], b['u'][-1], xtol=1e-13, rtol=1e-15)
        xx, P = R.newton(sysm, cache[min(cache, key=lambda o: abs(o - Om))][0], Om)
        mu = pair(P)
        a1, a2 = amps(xx, Om)
        ns.append((Om, xx, P))
        print('\nNS: Omega = %.12f  |mu| - 1 = %.1e  mu = %.10f %+.10fi  arg(mu)/(2 pi) = %.10f'
              % (Om, abs(mu) - 1, mu.real, mu.imag, np.angle(mu) / (2 * np.pi)))
        print('    all multipliers %s' % np.array2string(np.linalg.eigvals(P), precision=8))
        print('    x0 = %s  max|q1| = %.10f  max|q2| = %.10f' %
              (np.array2string(xx, precision=12), a1, a2))
        # crossing speed
        d = [np.abs(pair(R.newton(sysm, xx, Om + h)[1])) for h in (-1e-5, 1e-5)]
        print('    d|mu|/dOmega = %.6f' % ((d[1] - d[0]) / 2e-5))

print('\npoints (Omega, max|q1|, max|q2|, max|mu|, stable):')
for Om in [0.9, 0.98, 1.0, 1.01, 1.03, 1.1]:
    p = min(pts, key=lambda p: abs(p['u'][-1] - Om))
    xx, P = R.newton(sysm, p['u'][:4], Om)
    a1, a2 = amps(xx, Om)
    m = np.max(np.abs(np.linalg.eigvals(P)))
    print('  %.3f  %.10f  %.10f  %.8f  %s' % (Om, a1, a2, m, m < 1))

# time simulation just beyond the first NS (inside the unstable interval)
Om1, x1, P1 = ns[0]
Om2 = ns[1][0] if len(ns) > 1 else Om1 + 0.02
for frac in (0.01, 0.05, 0.2):
    Om = Om1 + frac * (Om2 - Om1)
    xf, Pf = R.newton(sysm, x1, Om)
    w, V = np.linalg.eig(Pf)
    k = np.argmax(np.abs(w))
    vr = np.real(V[:, k]); vi = np.imag(V[:, k])
    T = 2 * np.pi / Om
    N, keep = 6000, 2000
    sol = solve_ivp(lambda tt, z: sysm.F(Om * tt, z), (0, N * T), xf + 1e-4 * vr, method='DOP853',
                    rtol=1e-10, atol=1e-12, t_eval=T * np.arange(N - keep + 1, N + 1))
    Pts = sol.y.T
    # coordinates in the critical eigenplane (least squares in the basis vr, vi) about the fixed point
    B = np.vstack([vr, vi]).T
    cf, *_ = np.linalg.lstsq(B, (Pts - xf).T, rcond=None)
    ang = np.sort(np.mod(np.arctan2(cf[1], cf[0]), 2 * np.pi))
    gap = np.max(np.diff(np.r_[ang, ang[0] + 2 * np.pi]))
    dist = np.linalg.norm(Pts - xf, axis=1)
    # Is it a closed curve and not a periodic orbit: distinct points, rotation
    rot = np.mod(np.diff(np.unwrap(np.arctan2(cf[1], cf[0]))), 2 * np.pi).mean() / (2 * np.pi)
    rot = min(rot, 1 - rot)
    # closed curve: consecutive points in angle order are close compared with the curve's size
    order = np.argsort(np.mod(np.arctan2(cf[1], cf[0]), 2 * np.pi))
    Q = Pts[order]
    step = np.linalg.norm(np.diff(np.vstack([Q, Q[:1]]), axis=0), axis=1)
    mu = w[k]
    print('\nsimulation at Omega = %.8f (NS + %.3g of the unstable interval), |mu| = %.6f, '
          '%d periods, last %d Poincare points (tau = 2 pi n / Omega):' % (Om, frac, abs(mu), N, keep))
    print('   distance from the unstable fixed point: min %.6e max %.6e (ratio %.3f)'
          % (dist.min(), dist.max(), dist.min() / dist.max()))
    print('   q1 range [%.8f, %.8f] (width %.6e), q2 range [%.8f, %.8f] (width %.6e)'
          % (Pts[:, 0].min(), Pts[:, 0].max(), np.ptp(Pts[:, 0]), Pts[:, 1].min(), Pts[:, 1].max(),
             np.ptp(Pts[:, 1])))
    print('   closed curve: points ordered by angle, largest step %.3e = %.4f of the max distance'
          % (step.max(), step.max() / dist.max()))
    print('   angular coverage around the fixed point: largest gap %.4f rad over %d points; '
          'mean rotation per period %.6f turns (arg(mu)/2pi at the orbit %.6f)'
          % (gap, keep, rot, np.angle(mu) / (2 * np.pi)))
    # no period-p repetition
    rep = min(np.max(np.linalg.norm(Pts[p:] - Pts[:-p], axis=1)) for p in range(1, 30))
    print('   min over p < 30 of max |P_(n+p) - P_n| = %.3e (not periodic)' % rep)
    np.savetxt('/tmp/ns_poincare_%.2f.txt' % frac, Pts)
