"""Generic shooting toolkit for the independent references (REFERENCES.md).

Written outside the crate, shares no code with it.  A system is an object with
  n            state dimension
  F(s, X)      d x / d t at forcing phase s = Omega t, for X of shape (n,) or (n, m);
               must accept complex X (complex-step Jacobians) and, for parameter
               derivatives, a complex parameter attribute.
Time is rescaled to the forcing phase s in [0, 2 pi k] for a k-period orbit, so
  dx/ds = F(s, x) / Om,  dPhi/ds = J Phi / Om,  dq/ds = J q / Om - F / Om^2
with q = dx/dOm at fixed s.  Jacobians J are exact (complex step, h = 1e-30).
Integrator: scipy solve_ivp DOP853.
"""
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

H = 1e-30
TOL = dict(rtol=1e-12, atol=1e-13)


def set_tol(rtol, atol):
    TOL['rtol'], TOL['atol'] = rtol, atol


def fJ(sys, s, x):
    n = sys.n
    X = x[:, None] + 1j * H * np.eye(n)
    FX = sys.F(s, X)
    return np.real(FX[:, 0]), np.imag(FX) / H


def aug_rhs(s, z, sys, Om, npar):
    n = sys.n
    x = z[:n]
    Phi = z[n:n + n * n].reshape(n, n)
    f, J = fJ(sys, s, x)
    out = [f / Om, (J @ Phi / Om).ravel()]
    q = z[n + n * n:n + n * n + n]
    out.append(J @ q / Om - f / Om**2)
    if npar:
        P = z[n + n * n + n:].reshape(n, npar)
        dFp = np.empty((n, npar))
        for j, name in enumerate(sys.pnames):
            v = getattr(sys, name)
            setattr(sys, name, v + 1j * H)
            dFp[:, j] = np.imag(sys.F(s, x.astype(complex))) / H
            setattr(sys, name, v)
        out.append((J @ P / Om + dFp / Om).ravel())
    return np.concatenate(out)


def flow(sys, x0, Om, k=1, par=False):
    """state after k forcing periods, monodromy, d/dOm (and d/dparams if par)."""
    n = sys.n
    npar = len(sys.pnames) if par else 0
    z0 = np.concatenate([x0, np.eye(n).ravel(), np.zeros(n), np.zeros(n * npar)])
    sol = solve_ivp(aug_rhs, (0, 2 * np.pi * k), z0, args=(sys, Om, npar), method='DOP853',
                    rtol=TOL['rtol'], atol=TOL['atol'])
    z = sol.y[:, -1]
    if not sol.success or not np.all(np.isfinite(z)):
        raise RuntimeError('integration failed: ' + str(sol.message))
    xT = z[:n]
    Phi = z[n:n + n * n].reshape(n, n)
    q = z[n + n * n:n + n * n + n]
    if npar:
        return xT, Phi, q, z[n + n * n + n:].reshape(n, npar)
    return xT, Phi, q


def residual(sys, x0, Om, k=1):
    xT, Phi, q = flow(sys, x0, Om, k)
    return xT - x0, Phi, q


def newton(sys, x0, Om, k=1, tol=1e-12, maxit=40):
    x = np.array(x0, float)
    n = sys.n
    for it in range(maxit):
        R, Phi, q = residual(sys, x, Om, k)
        dx = np.linalg.solve(Phi - np.eye(n), -R)
        x = x + dx
        if np.linalg.norm(dx) < tol * max(1.0, np.linalg.norm(x)):
            R, Phi, q = residual(sys, x, Om, k)
            return x, Phi
    raise RuntimeError('newton did not converge (|dx| = %g)' % np.linalg.norm(dx))


def tangent(Phi, q, tprev=None):
    n = len(q)
    Jr = np.hstack([Phi - np.eye(n), q[:, None]])
    t = np.linalg.svd(Jr)[2][-1]
    if tprev is not None and np.dot(t, tprev) < 0:
        t = -t
    return t


def corrector(sys, u_pred, u_base, t, ds, k=1, tol=1e-11, maxit=12):
    """Newton on R(u) = 0, t . (u - u_base) = ds."""
    n = sys.n
    v = u_pred.copy()
    for it in range(maxit):
        R, Phi, q = residual(sys, v[:n], v[n], k)
        G = np.concatenate([R, [np.dot(v - u_base, t) - ds]])
        JG = np.vstack([np.hstack([Phi - np.eye(n), q[:, None]]), t])
        dv = np.linalg.solve(JG, -G)
        v = v + dv
        if np.linalg.norm(dv) < tol:
            R, Phi, q = residual(sys, v[:n], v[n], k)
            if np.linalg.norm(R) > 1e-9:
                raise RuntimeError('residual too large')
            return v, Phi, q, it
    raise RuntimeError('corrector did not converge')


def continuation(sys, u0, t0, k=1, ds=0.01, ds_max=0.02, ds_min=1e-8, maxsteps=2000,
                 stop=None, callback=None, first_base=None):
    """pseudo-arclength in u = (x0, Om) from a point u0 (assumed converged unless
    first_base is given: then the first step is corrected with base first_base)."""
    n = sys.n
    u = np.array(u0, float)
    t = np.array(t0, float) / np.linalg.norm(t0)
    pts = []
    if first_base is not None:
        # first step: predictor u0, base first_base, constraint t.(v - base) = t.(u0 - base)
        d0 = np.dot(u - first_base, t)
        u, Phi, q, _ = corrector(sys, u, first_base, t, d0, k)
        t = tangent(Phi, q, t)
    else:
        R, Phi, q = residual(sys, u[:n], u[n], k)
        t = tangent(Phi, q, t)
    pts.append(dict(u=u.copy(), Phi=Phi, t=t.copy()))
    if callback:
        callback(pts[-1])
    for step in range(maxsteps):
        while True:
            try:
                v, Phi, q, nit = corrector(sys, u + ds * t, u, t, ds, k)
                break
            except (RuntimeError, np.linalg.LinAlgError):
                ds *= 0.5
                if ds < ds_min:
                    print('ds too small at', u)
                    return pts
        tn = tangent(Phi, q, t)
        u, t = v, tn
        pts.append(dict(u=u.copy(), Phi=Phi, t=t.copy()))
        if callback:
            callback(pts[-1])
        if stop is not None and stop(pts):
            break
        if nit < 4:
            ds = min(ds * 1.3, ds_max)
    return pts


# ----------------------------------------------------------------- bifurcations
def test_fn(Phi, kind):
    n = Phi.shape[0]
    if kind == 'fold':
        return np.linalg.det(Phi - np.eye(n))
    if kind == 'pd':
        return np.linalg.det(Phi + np.eye(n))
    if kind == 'ns':
        mu = np.linalg.eigvals(Phi)
        c = mu[np.abs(mu.imag) > 1e-12]
        if len(c) == 0:
            return np.nan
        return np.max(np.abs(c)) - 1.0
    raise ValueError(kind)


def refine_aug(sys, u0, kind, k=1, h=1e-7, tol=1e-12, maxit=25):
    """Newton on periodicity + test function = 0 in (x0, Om).  Rows of periodicity are
    exact ([Phi - I, q]); the test-function row by central differences."""
    n = sys.n
    u = np.array(u0, float)

    def g(v):
        _, Phi, _ = flow(sys, v[:n], v[n], k)
        return test_fn(Phi, kind)
    for it in range(maxit):
        R, Phi, q = residual(sys, u[:n], u[n], k)
        gv = test_fn(Phi, kind)
        row = np.empty(n + 1)
        for j in range(n + 1):
            e = np.zeros(n + 1); e[j] = h
            row[j] = (g(u + e) - g(u - e)) / (2 * h)
        JG = np.vstack([np.hstack([Phi - np.eye(n), q[:, None]]), row])
        du = np.linalg.solve(JG, -np.concatenate([R, [gv]]))
        u = u + du
        if np.linalg.norm(du) < tol:
            break
    R, Phi, q = residual(sys, u[:n], u[n], k)
    return u, Phi, np.linalg.norm(R), test_fn(Phi, kind)


# ----------------------------------------------------------------- orbit properties
def dense_orbit(sys, x0, Om, k=1):
    T = 2 * np.pi * k / Om
    sol = solve_ivp(lambda t, x: np.real(sys.F(Om * t, x)), (0, T), x0, method='DOP853',
                    rtol=TOL['rtol'], atol=TOL['atol'], dense_output=True)
    return sol.sol, T


def refine_extremum(fun, t0, dt):
    """max of fun near t0 (bracket +- dt) by bounded Brent."""
    r = minimize_scalar(lambda t: -fun(t), bounds=(t0 - dt, t0 + dt), method='bounded',
                        options=dict(xatol=1e-13))
    return -r.fun, r.x


def extrema(sol, T, comp, nsamp=4096, fun=None):
    """(max, min) of fun(t) (default x[comp]) over [0, T], samples + Brent refinement."""
    tt = np.linspace(0, T, nsamp + 1)
    if fun is None:
        fun = lambda t: sol(t)[comp]
    vals = np.asarray(fun(tt))
    dt = T / nsamp
    imax, imin = np.argmax(vals), np.argmin(vals)
    tmax, tmin = tt[imax], tt[imin]
    wrap = lambda t: fun(np.mod(t, T))
    mx, _ = refine_extremum(wrap, tmax, 1.5 * dt)
    mn, _ = refine_extremum(lambda t: -wrap(t), tmin, 1.5 * dt)
    return max(mx, vals.max()), min(-mn, vals.min())


# ----------------------------------------------------------------- systems
class Isolator:
    """eq 32 in the Y form: (1 + mu A) y'' + mu B y'^2 + 2 xi y' + y = Fe cos(s)."""
    n = 2
    pnames = ['Fe']

    def __init__(self, mu=0.5, xi=0.02, Fe=0.05, L=10.0, X0=10.0):
        self.mu, self.xi, self.Fe, self.L, self.X0 = mu, xi, Fe, L, X0

    def AB(self, Y):
        L = self.L
        x = self.X0 - Y
        N = x**2 + L**2 - 1
        D = 2 * L**2 * (1 + x**2) - (1 - x**2)**2 - L**4
        A = N**2 / (x**2 * D)
        dAdx = A * (4 * x / N - 2 / x - (4 * L**2 * x + 4 * x * (1 - x**2)) / D)
        return A, -0.5 * dAdx

    def acc(self, s, Y, V):
        A, B = self.AB(Y)
        return (self.Fe * np.cos(s) - 2 * self.xi * V - Y - self.mu * B * V**2) / (1 + self.mu * A)

    def F(self, s, X):
        Y, V = X[0], X[1]
        return np.array([V, self.acc(s, Y, V)])

    def TR(self, s, Y, V):
        return np.abs(self.Fe * np.cos(s) - self.acc(s, Y, V)) / self.Fe


class Duffing:
    """y'' + 2 xi y' + y + alpha y^3 = F cos(s)."""
    n = 2
    pnames = ['Fa']

    def __init__(self, xi, alpha, Fa):
        self.xi, self.alpha, self.Fa = xi, alpha, Fa

    def F(self, s, X):
        y, v = X[0], X[1]
        return np.array([v, self.Fa * np.cos(s) - 2 * self.xi * v - y - self.alpha * y**3])


class Chain2:
    """2-DOF chain: M q'' + C q' + K q + g(q) = f cos(s), state (q1, q2, q1', q2')."""
    n = 4
    pnames = ['Fa']

    def __init__(self, m1=1.0, m2=1.0, k1=1.0, k2=1.0, c1=0.02, c2=0.02, alpha=0.5, Fa=0.1):
        self.m1, self.m2, self.k1, self.k2 = m1, m2, k1, k2
        self.c1, self.c2, self.alpha, self.Fa = c1, c2, alpha, Fa

    def F(self, s, X):
        q1, q2, v1, v2 = X
        f12 = self.k2 * (q2 - q1) + self.c2 * (v2 - v1)
        a1 = (self.Fa * np.cos(s) - self.k1 * q1 - self.c1 * v1 - self.alpha * q1**3 + f12) / self.m1
        a2 = -f12 / self.m2
        return np.array([v1, v2, a1, a2])


class Absorber:
    """linear primary + (nonlinear) absorber, state (q1, q2, q1', q2'):
       q1'' + c1 q1' + k1 q1 + c2 (q1' - q2') + ka (q1 - q2) + knl (q1 - q2)^3 = F cos(s)
       m2 q2'' + c2 (q2' - q1') + ka (q2 - q1) + knl (q2 - q1)^3 = 0      (m1 = 1)"""
    n = 4
    pnames = ['Fa']

    def __init__(self, k1=1.0, c1=0.02, m2=0.05, c2=0.01, ka=0.0, knl=1.0, Fa=0.01):
        self.k1, self.c1, self.m2, self.c2, self.ka, self.knl, self.Fa = k1, c1, m2, c2, ka, knl, Fa

    def F(self, s, X):
        q1, q2, v1, v2 = X
        w, dw = q1 - q2, v1 - v2
        fc = self.c2 * dw + self.ka * w + self.knl * w**3
        a1 = self.Fa * np.cos(s) - self.c1 * v1 - self.k1 * q1 - fc
        a2 = fc / self.m2
        return np.array([v1, v2, a1, a2])
