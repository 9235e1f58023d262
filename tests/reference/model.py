"""Crank-inerter isolator model (paper eq 32), non-dimensional.

Y-formulation:  (1 + mu A(Y)) Y'' + mu B(Y) Y'^2 + 2 xi Y' + Y = Fe cos(Om tau)
phi-formulation (crank angle phi is the generalised coordinate; regular through
the dead points Y = +-1):
   Y(phi) = X0 - XB(phi),  XB(phi) = cos(phi) + sqrt(L^2 - sin^2 phi)
   (Yp^2 + mu) phi'' + Yp Ypp phi'^2 = (Fe cos(Om tau) - 2 xi Yp phi' - Y) Yp
Both are equivalent for |Y| < 1 (A = 1/Yp^2).
All functions accept complex arguments (used for complex-step derivatives).
"""
import numpy as np

MU, XI, L, X0, FE = 0.5, 0.02, 10.0, 10.0, 0.05


def D_of(x, L=L):
    return 2 * L**2 * (1 + x**2) - (1 - x**2) ** 2 - L**4


def A_of(Y, L=L, X0=X0):
    x = X0 - Y
    N = x**2 + L**2 - 1
    return N**2 / (x**2 * D_of(x, L))


def B_of(Y, L=L, X0=X0):
    # B = 1/2 dA/dY = -1/2 dA/dx
    x = X0 - Y
    N = x**2 + L**2 - 1
    D = D_of(x, L)
    A = N**2 / (x**2 * D)
    dN = 2 * x
    dD = 4 * L**2 * x + 4 * x * (1 - x**2)
    dAdx = A * (2 * dN / N - 2 / x - dD / D)
    return -0.5 * dAdx


# ---------------- Y formulation -----------------
def rhs_Y(t, s, Om, mu=MU, xi=XI, Fe=FE):
    Y, V = s[0], s[1]
    acc = (Fe * np.cos(Om * t) - 2 * xi * V - Y - mu * B_of(Y) * V**2) / (1 + mu * A_of(Y))
    return np.array([V, acc])


def FT_Y(t, Y, V, Om, mu=MU, xi=XI, Fe=FE):
    acc = (Fe * np.cos(Om * t) - 2 * xi * V - Y - mu * B_of(Y) * V**2) / (1 + mu * A_of(Y))
    return Fe * np.cos(Om * t) - acc


# ---------------- phi formulation -----------------
def Yphi(p, L=L, X0=X0):
    sn, cs = np.sin(p), np.cos(p)
    r = np.sqrt(L**2 - sn**2)
    Y = X0 - (cs + r)
    Yp = sn + sn * cs / r
    Ypp = cs + np.cos(2 * p) / r + sn**2 * cs**2 / r**3
    return Y, Yp, Ypp


def rhs_phi(t, s, Om, mu=MU, xi=XI, Fe=FE):
    p, w = s[0], s[1]
    Y, Yp, Ypp = Yphi(p)
    acc = ((Fe * np.cos(Om * t) - 2 * xi * Yp * w - Y) * Yp - Yp * Ypp * w**2) / (Yp**2 + mu)
    return np.array([w, acc])


def state_phi(t, p, w, Om, mu=MU, xi=XI, Fe=FE):
    """returns Y, Y', Y'', F_T from a phi-state"""
    Y, Yp, Ypp = Yphi(p)
    acc = ((Fe * np.cos(Om * t) - 2 * xi * Yp * w - Y) * Yp - Yp * Ypp * w**2) / (Yp**2 + mu)
    Ydd = Yp * acc + Ypp * w**2
    return Y, Yp * w, Ydd, Fe * np.cos(Om * t) - Ydd


def phi_of_Y(Y, branch=0, L=L, X0=X0):
    """crank angle in (0,pi) (branch 0) for given Y in (-1,1)"""
    x = X0 - Y
    c = (x**2 + 1 - L**2) / (2 * x)
    p = np.arccos(c)
    return p if branch == 0 else 2 * np.pi - p


def classic_TR(W, mu=MU, xi=XI):
    return np.abs(1 - mu * W**2 + 2j * xi * W) / np.abs(1 - (1 + mu) * W**2 + 2j * xi * W)


def TR0(W, xi=XI):
    return np.abs(1 + 2j * xi * W) / np.abs(1 - W**2 + 2j * xi * W)


if __name__ == "__main__":
    print("A(0) =", A_of(0.0), "expected", 39601 / 39900)
    # check B = 1/2 dA/dY by complex step
    for Y in [-0.9, -0.3, 0.0, 0.4, 0.95]:
        h = 1e-20
        print(Y, B_of(Y), 0.5 * np.imag(A_of(Y + 1j * h)) / h)
    # check A = 1/Yp^2 and Y(phi(Y)) = Y
    for Y in [-0.9, 0.0, 0.5, 0.99]:
        p = phi_of_Y(Y)
        y, yp, ypp = Yphi(p)
        print(Y, y, A_of(Y), 1 / yp**2)
    print("linear natural freq", 1 / np.sqrt(1 + MU * A_of(0.0)))
