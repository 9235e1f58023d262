"""Task 4 of REFERENCES.md: a 2-DOF Duffing chain
    m1 q1'' + c1 q1' + k1 q1 + alpha q1^3 - c2 (q2' - q1') - k2 (q2 - q1) = F cos(Omega t)
    m2 q2'' + c2 (q2' - q1') + k2 (q2 - q1) = 0
m1 = m2 = 1, k1 = k2 = 1, c1 = c2 = 0.02, alpha = 0.5, F given on the command line
(default 0.1).  Period-1 branch over Omega in [0.3, 2.0] by shooting (DOP853, rtol 1e-12,
exact variational equations) and pseudo-arclength; folds refined by Newton on periodicity +
det(M - I) = 0; period doublings (det(M + I)) and Neimark-Sacker (complex pair on |mu| = 1)
are watched too.

    nice -n 19 python3 tests/reference/chain2.py [F] [rtol]
"""
import sys
import numpy as np
import refshoot as R

FA = float(sys.argv[1]) if len(sys.argv) > 1 else 0.1
if len(sys.argv) > 2:
    R.set_tol(float(sys.argv[2]), float(sys.argv[2]) / 10)
sysm = R.Chain2(m1=1.0, m2=1.0, k1=1.0, k2=1.0, c1=0.02, c2=0.02, alpha=0.5, Fa=FA)
OMLO, OMHI = 0.3, 2.0


def amps(x0, Om):
    sol, T = R.dense_orbit(sysm, x0, Om)
    a1 = R.extrema(sol, T, 0, nsamp=1024)
    a2 = R.extrema(sol, T, 1, nsamp=1024)
    return max(a1[0], -a1[1]), max(a2[0], -a2[1])


x, _ = R.newton(sysm, np.zeros(4), OMLO)
_, Phi, q = R.residual(sysm, x, OMLO)
t = R.tangent(Phi, q)
if t[-1] < 0:
    t = -t
pts = []


def cb(p):
    p['mult'] = np.linalg.eigvals(p['Phi'])
    p['stable'] = bool(np.all(np.abs(p['mult']) < 1))
    pts.append(p)


R.continuation(sysm, np.r_[x, OMLO], t, ds=0.01, ds_max=0.03, maxsteps=3000, callback=cb,
               stop=lambda pl: pl[-1]['u'][-1] > OMHI or pl[-1]['u'][-1] < OMLO - 1e-9)
print('F = %g: %d continuation points, Omega %.4f .. %.4f' %
      (FA, len(pts), pts[0]['u'][-1], pts[-1]['u'][-1]))

events = []
for a, b in zip(pts[:-1], pts[1:]):
    for kind in ('fold', 'pd', 'ns'):
        ga, gb = R.test_fn(a['Phi'], kind), R.test_fn(b['Phi'], kind)
        if np.isfinite(ga) and np.isfinite(gb) and np.sign(ga) != np.sign(gb):
            if kind == 'ns':
                print('NS-type sign change between Omega %.6f and %.6f' % (a['u'][-1], b['u'][-1]))
                continue
            u0 = a['u'] + (b['u'] - a['u']) * ga / (ga - gb)
            u, Phi, r, gv = R.refine_aug(sysm, u0, kind)
            a1, a2 = amps(u[:4], u[4])
            events.append((kind, u))
            print('EVENT %s: Omega = %.12f  |R| = %.1e  det = %.1e  max|q1| = %.10f  max|q2| = %.10f'
                  % (kind, u[4], r, gv, a1, a2))
            print('      x0 = %s  multipliers %s' % (np.array2string(u[:4], precision=12),
                                                     np.array2string(np.linalg.eigvals(Phi), precision=6)))

print('\npoints (Omega, max|q1|, max|q2|, stable):')
for Om in [0.4, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5, 1.68, 1.8]:
    # every branch point at this Omega (the branch is multivalued between folds)
    for a, b in zip(pts[:-1], pts[1:]):
        if (a['u'][-1] - Om) * (b['u'][-1] - Om) <= 0 and a['u'][-1] != b['u'][-1]:
            lam = (Om - a['u'][-1]) / (b['u'][-1] - a['u'][-1])
            x, P = R.newton(sysm, a['u'][:4] + lam * (b['u'][:4] - a['u'][:4]), Om)
            a1, a2 = amps(x, Om)
            mult = np.linalg.eigvals(P)
            print('  Omega = %.2f  max|q1| = %.10f  max|q2| = %.10f  stable = %s  max|mu| = %.6f'
                  % (Om, a1, a2, bool(np.all(np.abs(mult) < 1)), np.max(np.abs(mult))))
