"""The crank-inerter isolator of Fig. 15 (paper eq 32), shared by the peer drivers.

(1 + mu A(y)) y'' + mu B(y) y'^2 + 2 xi y' + y = F_e cos(Omega tau), r = 1.
A, B and their slopes follow src/model/geometry.rs (`coefficients`, factored radicand), which is
also what tests/reference/model.py computes. Only numpy here.
"""
import json
import os
import sys

import numpy as np

MU, XI, FE, L, X0 = 0.5, 0.02, 0.05, 10.0, 10.0
OMEGA_MIN, OMEGA_MAX = 0.1, 10.0
Y_STOP = 0.99  # 1 % of r before a dead point

# Reference values (issue #17): our HB (H = 32) and shooting agree to 1e-10 on these, and so
# does the independent scipy shooting in tests/reference/.
REF_FOLD = 0.7585186564
REF_PD = 0.5697239294
REF_PEAK_TR = 10.85343620


def coefficients(y, l=L, x0=X0):
    """a(y), b(y) = a'/2 and their slopes da = 2b, db (numpy arrays or floats)."""
    u = x0 - y
    u2 = u * u
    l2 = l * l
    n = u2 + l2 - 1.0
    d = (l + 1.0 - u) * (l - 1.0 + u) * (u + 1.0 - l) * (u + 1.0 + l)
    s = 1.0 + l2 - u2
    a = n * n / (u2 * d)
    g = 1.0 / u + 2.0 * u * s / d - 2.0 * u / n
    dg = (-1.0 / u2 + (2.0 * (1.0 + l2) - 6.0 * u2) / d - 8.0 * u2 * s * s / (d * d) - 2.0 / n
          + 4.0 * u2 / (n * n))
    b = a * g
    return a, b, 2.0 * b, a * (2.0 * g * g - dg)


def accel(y, v, cos_theta):
    """y'' from eq 32."""
    a, b, _, _ = coefficients(y)
    return (FE * cos_theta - 2.0 * XI * v - y - MU * b * v * v) / (1.0 + MU * a)


def linear_amplitude(omega):
    """Complex amplitude of the linear response (A frozen at y = 0)."""
    a0 = coefficients(0.0)[0]
    return FE / (1.0 - (1.0 + MU * a0) * omega ** 2 + 2j * XI * omega)


def fourier_eval(c0, cos, sin, theta):
    """y(theta) = c0 + sum_k cos_k cos(k theta) + sin_k sin(k theta), with y' and y'' in theta."""
    k = np.arange(1, len(cos) + 1)
    ct = np.cos(np.outer(theta, k))
    st = np.sin(np.outer(theta, k))
    y = c0 + ct @ cos + st @ sin
    dy = st @ (-k * cos) + ct @ (k * sin)
    ddy = ct @ (-k * k * cos) + st @ (-k * k * sin)
    return y, dy, ddy


def tr_of_fourier(omega, c0, cos, sin, samples=4096, refine=True):
    """Peak TR = max |F_e cos(theta) - y''| / F_e of a Fourier-series response (theta = Omega tau),
    with y'' = Omega^2 d2y/dtheta2 (the series' own derivative), and max |y|."""
    theta = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    y, _, ddy = fourier_eval(c0, cos, sin, theta)
    tr = np.abs(FE * np.cos(theta) - omega ** 2 * ddy) / FE
    peak = float(tr.max())
    if refine:
        i = int(tr.argmax())
        h = 2.0 * np.pi / samples
        fine = np.linspace(theta[i] - h, theta[i] + h, 257)
        _, _, ddf = fourier_eval(c0, cos, sin, fine)
        peak = max(peak, float(np.max(np.abs(FE * np.cos(fine) - omega ** 2 * ddf) / FE)))
    return peak, float(np.max(np.abs(y)))


def emit(rows, path=None):
    """Prints the result rows as JSON lines (run.sh collects them into results.csv)."""
    out = open(path, "a") if path else sys.stdout
    for r in rows:
        out.write(json.dumps(r) + "\n")
    if path:
        out.close()


def row(tool, setting, wall, points, fold, pd, peak, stability, notes):
    def num(v):
        return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else v
    return dict(tool=tool, setting=setting, wall_time_s=round(wall, 4), points=points,
                fold_omega=num(fold), pd_omega=num(pd), peak_stable_tr=num(peak),
                reports_stability=bool(stability), notes=notes)


def results_path():
    return os.environ.get("PEERS_ROWS")
