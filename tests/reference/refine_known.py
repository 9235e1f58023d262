"""Re-derives the reference fold and period-doubling points of Fig. 15 used by tests/hb.rs.
Starts from shooting states near each bifurcation (from a pseudo-arclength run) and solves
periodicity + det(M - s I) = 0 with Newton; then re-checks in the crank-angle form.
Needs numpy and scipy:  python3 tests/reference/refine_known.py"""
import numpy as np
import bif as B, shoot as S

for name, s, u0 in [("fold", 1.0, [0.46786991, 0.1040382, 0.75850541]),
                    ("period doubling", -1.0, [-0.91680925, 0.18350461, 0.56487753])]:
    u, mult, r = B.refine(np.array(u0), 'Y', s)
    print('%s (Y form): Omega = %.10f, multipliers %s, |R| = %.1e' % (name, u[2], mult, r))
    print('   ', S.orbit_props(u[:2], u[2], 'Y'))
    v = B.y_to_phi(u)
    u2, mult2, r2 = B.refine(v, 'phi', s)
    print('%s (phi form): Omega = %.10f, |R| = %.1e' % (name, u2[2], r2))
