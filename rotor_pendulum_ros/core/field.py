"""Field transfer matrices of the rotating blade: A(x) of the Appendix and Magnus steps.

State (paper, Nomenclature), 0-based here::

    z = (w, v, psi, nu, phi, m_x, m_z, m_y, -v_y, -v_z),  z' = A(x) z   (eq. 16)

A(x) is the Appendix's matrix with the corrections of the reading notes
(A13 = A24 = A79 = A8,10 = 1, A56 = 1/GJ, A47 = (EI1 cos^2 + EI2 sin^2)/D,
A10,5 = -A61) and depends on the frequency only through omega^2:
``A = A0(x) + omega^2 A2(x)``.  The centrifugal tension is eq. (18)/(19):
T(x) = Omega^2 int_x^R m r ds plus M Omega^2 (x_A + l c1) for every absorber outboard.

Each segment is advanced by the sixth-order Magnus integrator with three Gauss-Legendre
nodes (Blanes, Casas, Oteo & Ros, Phys. Rep. 470 (2009), eq. 4.28); the exponentials of
all segments and all frequencies are taken in one batched call.
"""
from __future__ import annotations

import numpy as np

# Gauss-Legendre nodes on [0, 1]
_GAUSS3 = np.array([0.5 - np.sqrt(15.0) / 10.0, 0.5, 0.5 + np.sqrt(15.0) / 10.0])

W, V, PSI, NU, PHI, MX, MZ, MY, NVY, NVZ = range(10)
STATE_NAMES = ("w", "v", "psi", "nu", "phi", "m_x", "m_z", "m_y", "-v_y", "-v_z")


def section_matrices(blade, x, interval, rotor_speed, tension):
    """A0 and A2 (shape (n, 10, 10)) at points x lying in table intervals ``interval``.

    ``tension`` is T(x) [N] at the same points.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    st = blade.stations

    def prop(name):
        vals = getattr(blade, name)
        x0, x1 = st[interval], st[interval + 1]
        t = (x - x0) / (x1 - x0)
        return vals[interval] + t * (vals[interval + 1] - vals[interval])

    m = prop("mass")
    ei1 = prop("ei_flap")
    ei2 = prop("ei_chord")
    gj = prop("gj")
    e = prop("cg_offset")
    mk1 = prop("mk1_sq")
    mk2 = prop("mk2_sq") + m * e * e           # about the elastic axis (notes)
    beta = blade.collective + prop("pretwist")
    r = blade.radius(x)
    W2 = rotor_speed ** 2
    sb, cb = np.sin(beta), np.cos(beta)
    D = (ei1 * cb ** 2 + ei2 * sb ** 2) * (ei1 * sb ** 2 + ei2 * cb ** 2) \
        - (ei2 - ei1) ** 2 * cb ** 2 * sb ** 2
    A0 = np.zeros((n, 10, 10))
    A2 = np.zeros((n, 10, 10))
    A0[:, W, PSI] = 1.0
    A0[:, V, NU] = 1.0
    A0[:, MZ, NVY] = 1.0
    A0[:, MY, NVZ] = 1.0
    a37 = -(ei2 - ei1) * sb * cb / D
    A0[:, PSI, MZ] = a37
    A0[:, PSI, MY] = (ei1 * sb ** 2 + ei2 * cb ** 2) / D
    A0[:, NU, MZ] = (ei1 * cb ** 2 + ei2 * sb ** 2) / D
    A0[:, NU, MY] = a37
    A0[:, PHI, MX] = 1.0 / gj
    # torsion row (A61..A65)
    A2[:, MX, W] = -m * e * cb
    A0[:, MX, V] = W2 * m * e * sb
    A2[:, MX, V] = m * e * sb
    a63 = W2 * m * r * e * cb
    a64 = -W2 * m * r * e * sb
    A0[:, MX, PSI] = a63
    A0[:, MX, NU] = a64
    A0[:, MX, PHI] = W2 * (mk2 - mk1) * np.cos(2.0 * beta)
    A2[:, MX, PHI] = -(mk1 + mk2)
    # bending rows
    A0[:, MZ, NU] = tension
    A0[:, MZ, PHI] = a64
    A0[:, MY, PSI] = tension
    A0[:, MY, PHI] = a63
    # shear rows
    A0[:, NVY, V] = W2 * m
    A2[:, NVY, V] = m
    A0[:, NVY, PHI] = -W2 * m * e * sb
    A2[:, NVY, PHI] = -m * e * sb
    A2[:, NVZ, W] = m
    A2[:, NVZ, PHI] = m * e * cb
    return A0, A2


def local_wavenumber(blade, x, interval, rotor_speed, tension, omega_max):
    """An upper estimate of the largest spatial rate of A at omega_max [1/m].

    Bending (omega^2 m / EI)^(1/4), tension sqrt(T/EI), torsion omega sqrt(I/GJ).
    """
    x = np.asarray(x, dtype=float)
    st = blade.stations

    def prop(name):
        vals = getattr(blade, name)
        x0, x1 = st[interval], st[interval + 1]
        t = (x - x0) / (x1 - x0)
        return vals[interval] + t * (vals[interval + 1] - vals[interval])

    m = prop("mass")
    ei = np.minimum(prop("ei_flap"), prop("ei_chord"))
    ip = prop("mk1_sq") + prop("mk2_sq") + m * prop("cg_offset") ** 2
    gj = prop("gj")
    w2 = omega_max ** 2 + rotor_speed ** 2
    kb = (w2 * m / ei) ** 0.25
    kt = np.sqrt(np.abs(tension) / ei)
    kq = np.sqrt(w2 * ip / gj) + np.sqrt(rotor_speed ** 2 * np.abs(prop("mk2_sq") - prop("mk1_sq")) / gj)
    return np.max(np.maximum(np.maximum(kb, kt), kq))


class FieldSegments:
    """Magnus segments of one blade span at one rotor speed.

    ``edges`` are the segment ends; ``interval`` the table interval each segment lies in.
    ``tension_fn(x)`` returns T(x) including the absorbers' contributions.
    """

    def __init__(self, blade, rotor_speed, edges, interval, tension_fn, kappa=None):
        self.blade = blade
        self.kappa = kappa
        self.rotor_speed = float(rotor_speed)
        self.edges = np.asarray(edges, dtype=float)
        self.interval = np.asarray(interval, dtype=int)
        h = np.diff(self.edges)
        self.h = h
        xs = self.edges[:-1, None] + h[:, None] * _GAUSS3[None, :]      # (nseg, 3)
        ks = np.repeat(self.interval, 3)
        T = tension_fn(xs.ravel())
        A0, A2 = section_matrices(blade, xs.ravel(), ks, rotor_speed, T)
        self.A0 = A0.reshape(h.size, 3, 10, 10)
        self.A2 = A2.reshape(h.size, 3, 10, 10)
        self.nodes = xs

    @property
    def count(self):
        return self.h.size

    def exponents(self, omega):
        """The Magnus exponents Omega^[6] of every segment, shape (n_omega, nseg, 10, 10)."""
        om = np.atleast_1d(np.asarray(omega))
        w2 = (om ** 2)[:, None, None, None, None]
        A = self.A0[None] + w2 * self.A2[None]                 # (nw, nseg, 3, 10, 10)
        h = self.h[None, :, None, None]
        A1, Am, A3 = A[:, :, 0], A[:, :, 1], A[:, :, 2]
        a1 = h * Am
        a2 = (np.sqrt(15.0) / 3.0) * h * (A3 - A1)
        a3 = (10.0 / 3.0) * h * (A3 - 2.0 * Am + A1)
        c1 = a1 @ a2 - a2 @ a1
        t = 2.0 * a3 + c1
        c2 = -(a1 @ t - t @ a1) / 60.0
        u = -20.0 * a1 - a3 + c1
        v = a2 + c2
        return a1 + a3 / 12.0 + (u @ v - v @ u) / 240.0

    def propagators(self, omega):
        """exp(Omega^[6]) of every segment: shape (n_omega, nseg, 10, 10).

        The exponents are balanced by the fixed diagonal similarity ``self.scale``
        (lengths in units of 1/kappa, loads in EI kappa) before the exponential.
        """
        X = self.exponents(omega)
        d = self.scale
        Xs = X * (1.0 / d)[:, None] * d[None, :]
        E = expm_batched(Xs)
        return E * d[:, None] * (1.0 / d)[None, :]

    @property
    def scale(self):
        """Diagonal D of the balancing z = D z~ (w, v in 1/kappa; loads in EI kappa)."""
        if getattr(self, "_scale", None) is None:
            b = self.blade
            ei = float(np.mean(np.sqrt(b.ei_flap * b.ei_chord)))
            kap = getattr(self, "kappa", None) or 1.0 / b.span
            L = 1.0 / kap
            Mr = ei / L
            self._scale = np.array([L, L, 1.0, 1.0, 1.0, Mr, Mr, Mr, Mr / L, Mr / L])
        return self._scale


# Pade(13) coefficients (Higham 2005, "The scaling and squaring method for the matrix
# exponential revisited", SIAM J. Matrix Anal. Appl. 26, 1179-1193)
_B13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
        129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
        40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def expm_batched(X):
    """Matrix exponential of a stack (..., n, n): scaling and squaring with Pade(13).

    One batched evaluation for the whole stack (no Python loop over matrices); the
    scaling exponent is the largest the stack needs.
    """
    X = np.asarray(X)
    n = X.shape[-1]
    norm = np.max(np.sum(np.abs(X), axis=-2), axis=-1)          # 1-norms
    nmax = float(np.max(norm)) if norm.size else 0.0
    s = max(0, int(np.ceil(np.log2(nmax / _THETA13)))) if nmax > _THETA13 else 0
    if s:
        X = X / (2.0 ** s)
    b = _B13
    ident = np.eye(n, dtype=X.dtype)
    X2 = X @ X
    X4 = X2 @ X2
    X6 = X4 @ X2
    U = X @ (X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2)
             + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * ident)
    V = X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * ident
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return E
