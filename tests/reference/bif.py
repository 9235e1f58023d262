"""Refine bifurcation points: fold (Floquet multiplier +1) and flip (-1).
Unknowns u=(x0_1,x0_2,Om); equations: periodicity R(u)=0 and det(M(u)-s I)=0, s=+1/-1.
Newton with a finite-difference Jacobian (the residual itself is computed with
DOP853 rtol 1e-11 and exact variational equations)."""
import numpy as np, pickle, sys, model as M, shoot as S
from scipy.optimize import fsolve

def G(u, form, s):
    R, Mm, q = S.residual(u[:2], u[2], form)
    return np.concatenate([R, [np.linalg.det(Mm - s*np.eye(2))]])

def refine(u0, form, s):
    u = np.array(u0, float)
    for it in range(20):
        g = G(u, form, s)
        J = np.empty((3,3)); h = 1e-7
        for j in range(3):
            e = np.zeros(3); e[j] = h
            J[:, j] = (G(u+e, form, s) - G(u-e, form, s))/(2*h)
        du = np.linalg.solve(J, -g)
        u = u + du
        if np.linalg.norm(du) < 1e-12: break
    R, Mm, q = S.residual(u[:2], u[2], form)
    return u, np.linalg.eigvals(Mm), np.linalg.norm(R)

def y_to_phi(u):
    # convert a Y-form state to phi-form state (branch 0)
    p = M.phi_of_Y(u[0]); _, Yp, _ = M.Yphi(p)
    return np.array([p, u[1]/Yp, u[2]])

if __name__ == '__main__':
    pkl, s = sys.argv[1], float(sys.argv[2])
    form = 'phi' if 'phi' in pkl else 'Y'
    out = pickle.load(open(pkl, 'rb'))
    # pick the point where the multiplier closest to s
    k = np.argmin([np.min(np.abs(d['mult'] - s)) if np.all(np.abs(np.imag(d['mult']))<1e-12) else 1e9 for d in out])
    d = out[k]
    u0 = np.array([d['x0'][0], d['x0'][1], d['Om']])
    print('start', u0, d['mult'])
    u, mult, r = refine(u0, form, s)
    print('refined (%s): Om=%.10f x0=%s mult=%s |R|=%.2e' % (form, u[2], u[:2], mult, r))
    print(S.orbit_props(u[:2], u[2], form))
    if form == 'Y':
        v = y_to_phi(u)
        u2, mult2, r2 = refine(v, 'phi', s)
        print('phi-form check: Om=%.10f mult=%s |R|=%.2e' % (u2[2], mult2, r2))
        print(S.orbit_props(u2[:2], u2[2], 'phi'))
