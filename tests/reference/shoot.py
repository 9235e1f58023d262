"""Shooting + pseudo-arclength continuation of T-periodic orbits.

Time is rescaled s = Om*tau in [0, 2pi]; variational equations are integrated
alongside (Jacobian columns by complex-step differentiation of the RHS, exact
to machine precision). Works for either formulation ('phi' or 'Y').
"""
import numpy as np
from scipy.integrate import solve_ivp
import model as M

H = 1e-30
RTOL, ATOL = 1e-11, 1e-13


def _f(form, x, s, Om):
    """d x / d tau in original time, with forcing phase s."""
    if form == 'phi':
        return M.rhs_phi(s / Om, x, Om)
    return M.rhs_Y(s / Om, x, Om)


def aug_rhs(s, z, Om, form):
    x = z[:2]
    Mm = z[2:6].reshape(2, 2)
    q = z[6:8]
    f = _f(form, x, s, Om)
    J = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2, dtype=complex); e[j] = 1j * H
        J[:, j] = np.imag(_f(form, x + e, s, Om)) / H
    dx = f / Om
    dM = J @ Mm / Om
    dq = J @ q / Om - f / Om**2
    return np.concatenate([dx, dM.ravel(), dq])


def flow(x0, Om, form, rtol=RTOL, atol=ATOL):
    z0 = np.concatenate([x0, np.eye(2).ravel(), np.zeros(2)])
    sol = solve_ivp(aug_rhs, (0, 2 * np.pi), z0, args=(Om, form), method='DOP853',
                    rtol=rtol, atol=atol)
    if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
        raise RuntimeError('integration failed: ' + str(sol.message))
    z = sol.y[:, -1]
    return z[:2], z[2:6].reshape(2, 2), z[6:8]


def residual(x0, Om, form, wind=0):
    xT, Mm, q = flow(x0, Om, form)
    off = np.array([2 * np.pi * wind, 0.0]) if form == 'phi' else 0.0
    return xT - x0 - off, Mm, q


def newton_fixedOm(x0, Om, form, wind=0, tol=1e-12, maxit=30):
    x = np.array(x0, float)
    for it in range(maxit):
        R, Mm, q = residual(x, Om, form, wind)
        dx = np.linalg.solve(Mm - np.eye(2), -R)
        x = x + dx
        if np.linalg.norm(dx) < tol:
            R, Mm, q = residual(x, Om, form, wind)
            return x, Mm
    raise RuntimeError('newton did not converge')


def orbit_props(x0, Om, form, n=4096):
    """Y extrema, TR (max|F_T|/Fe and first harmonic/Fe) from a converged orbit."""
    tt = np.arange(n) * (2 * np.pi / Om) / n
    T = 2 * np.pi / Om
    rhs = M.rhs_phi if form == 'phi' else M.rhs_Y
    sol = solve_ivp(rhs, (0, T), x0, args=(Om,), method='DOP853', rtol=RTOL, atol=ATOL,
                    t_eval=tt, dense_output=False)
    a, b = sol.y
    if form == 'phi':
        Y, V, Ydd, FT = M.state_phi(tt, a, b, Om)
    else:
        Y, V = a, b
        FT = M.FT_Y(tt, Y, V, Om)
    c1 = 2 * np.abs(np.fft.rfft(FT)[1]) / n
    y1 = 2 * np.abs(np.fft.rfft(Y)[1]) / n
    # refine extrema with fine sampling already (n large); also use quadratic interp
    return dict(Ymax=Y.max(), Ymin=Y.min(), TRmax=np.abs(FT).max() / M.FE,
                TR1=c1 / M.FE, Y1=y1)


def continuation(x0, Om0, form, Om_end, ds=0.01, wind=0, maxsteps=5000, ds_max=0.02,
                 ds_min=1e-7, direction=+1, callback=None, stop=None):
    """Pseudo-arclength continuation in u = (x0[0], x0[1], Om)."""
    x, Mm = newton_fixedOm(x0, Om0, form, wind)
    u = np.array([x[0], x[1], Om0])
    # initial tangent
    R, Mm, q = residual(u[:2], u[2], form, wind)
    Jr = np.hstack([Mm - np.eye(2), q[:, None]])
    t = np.linalg.svd(Jr)[2][-1]
    if t[2] * direction < 0:
        t = -t
    out = []
    def record(u, Mm):
        mult = np.linalg.eigvals(Mm)
        d = dict(Om=u[2], x0=u[:2].copy(), mult=mult)
        try:
            d.update(orbit_props(u[:2], u[2], form))
        except Exception as e:
            d['err'] = str(e)
        out.append(d)
        if callback:
            callback(d)
    record(u, Mm)
    for step in range(maxsteps):
        ok = False
        while not ok:
            up = u + ds * t
            v = up.copy()
            try:
                for it in range(12):
                    R, Mm, q = residual(v[:2], v[2], form, wind)
                    Jr = np.hstack([Mm - np.eye(2), q[:, None]])
                    G = np.concatenate([R, [np.dot(v - u, t) - ds]])
                    JG = np.vstack([Jr, t])
                    dv = np.linalg.solve(JG, -G)
                    v = v + dv
                    if np.linalg.norm(dv) < 1e-11:
                        break
                else:
                    raise RuntimeError('no conv')
                R, Mm, q = residual(v[:2], v[2], form, wind)
                if np.linalg.norm(R) > 1e-9:
                    raise RuntimeError('residual')
                ok = True
                nit = it
            except Exception:
                ds *= 0.5
                if ds < ds_min:
                    print('ds too small; stopping at', u)
                    return out
        Jr = np.hstack([Mm - np.eye(2), q[:, None]])
        tn = np.linalg.svd(Jr)[2][-1]
        if np.dot(tn, t) < 0:
            tn = -tn
        u, t = v, tn
        record(u, Mm)
        if nit < 4:
            ds = min(ds * 1.3, ds_max)
        if (direction > 0 and u[2] > Om_end) or (direction < 0 and u[2] < Om_end):
            break
        if stop is not None and stop(out[-1]):
            break
    return out
