"""Field transfer matrices of the rotating blade: A(x) of the Appendix and Magnus steps.

State (paper, Nomenclature), 0-based here::

    z = (w, v, psi, nu, phi, m_x, m_z, m_y, -v_y, -v_z),  z' = A(x) z   (eq. 16)

A(x) is the Appendix's matrix with the corrections of the reading notes
(docs/notes/paper-notes.md: A13 = A24 = A79 = A8,10 = 1, A56 = 1/GJ,
A47 = (EI1 cos^2 + EI2 sin^2)/D, A10,5 = -A61) and is linear in Omega^2 and omega^2:
``A = Ac(x) + Omega^2 AW(x) + omega^2 Aw(x)`` (the tension is Omega^2 times a function of
x, and the pendulum's steady angle does not depend on Omega).  The centrifugal tension is
eq. (18)/(19): T(x) = Omega^2 int_x^R m r ds plus M Omega^2 (x_A + l c1) for every absorber
outboard.

Each segment is advanced by the sixth-order Magnus integrator with three Gauss-Legendre
nodes (Blanes, Casas, Oteo & Ros, Phys. Rep. 470 (2009), eq. 4.28); the exponentials of
all segments and all frequencies are taken in one batched call.
"""

from __future__ import annotations

import copy
import math

import numpy as np

# Gauss-Legendre nodes on [0, 1]
_GAUSS3 = np.array([0.5 - np.sqrt(15.0) / 10.0, 0.5, 0.5 + np.sqrt(15.0) / 10.0])

W, V, PSI, NU, PHI, MX, MZ, MY, NVY, NVZ = range(10)
STATE_NAMES = ("w", "v", "psi", "nu", "phi", "m_x", "m_z", "m_y", "-v_y", "-v_z")


def _interp(blade, name, x, interval):
    """Property ``name`` at x, linear inside each point's table interval (steps respected)."""
    st = blade.stations
    vals = getattr(blade, name)
    x0, x1 = st[interval], st[interval + 1]
    t = (x - x0) / (x1 - x0)
    return vals[interval] + t * (vals[interval + 1] - vals[interval])


def section_matrices(blade, x, interval, tau):
    """Parts of A at points x lying in table intervals ``interval``: (Ac, AW, Aw), each
    (n, 10, 10), with A = Ac + Omega^2 AW + omega^2 Aw.

    ``tau`` is the tension per Omega^2 at the same points, T(x)/Omega^2 [kg m] (eq. 18, 19).
    """
    x = np.asarray(x, dtype=float)
    n = x.size

    def prop(name):
        return _interp(blade, name, x, interval)

    m = prop("mass")
    ei1 = prop("ei_flap")
    ei2 = prop("ei_chord")
    gj = prop("gj")
    damped = blade.damped
    if damped:  # hysteretic damping: complex moduli (1 + i g), tension terms untouched
        cplx = 1.0 + 1j * prop("loss_factor")
        ei1, ei2, gj = ei1 * cplx, ei2 * cplx, gj * cplx
    e = prop("cg_offset")
    mk1 = prop("mk1_sq")
    mk2 = prop("mk2_sq") + m * e * e  # about the elastic axis (notes)
    beta = blade.collective + prop("pretwist")
    r = blade.radius(x)
    sb, cb = np.sin(beta), np.cos(beta)
    D = (ei1 * cb**2 + ei2 * sb**2) * (ei1 * sb**2 + ei2 * cb**2) - (
        ei2 - ei1
    ) ** 2 * cb**2 * sb**2
    Ac = np.zeros((n, 10, 10), dtype=complex if damped else float)
    AW = np.zeros((n, 10, 10))
    Aw = np.zeros((n, 10, 10))
    Ac[:, W, PSI] = 1.0
    Ac[:, V, NU] = 1.0
    Ac[:, MZ, NVY] = 1.0
    Ac[:, MY, NVZ] = 1.0
    a37 = -(ei2 - ei1) * sb * cb / D
    Ac[:, PSI, MZ] = a37
    Ac[:, PSI, MY] = (ei1 * sb**2 + ei2 * cb**2) / D
    Ac[:, NU, MZ] = (ei1 * cb**2 + ei2 * sb**2) / D
    Ac[:, NU, MY] = a37
    Ac[:, PHI, MX] = 1.0 / gj
    # torsion row (A61..A65)
    Aw[:, MX, W] = -m * e * cb
    AW[:, MX, V] = m * e * sb
    Aw[:, MX, V] = m * e * sb
    a63 = m * r * e * cb  # A63 / Omega^2
    a64 = -m * r * e * sb  # A64 / Omega^2
    AW[:, MX, PSI] = a63
    AW[:, MX, NU] = a64
    AW[:, MX, PHI] = (mk2 - mk1) * np.cos(2.0 * beta)
    g = blade.precone
    if g:  # a coned blade (Blade.precone; tau carries its cos^2 already)
        AW[:, MX, PHI] *= math.cos(g) ** 2  # the in-section field diag(1, sin^2)
        AW[:, NVZ, W] = m * math.sin(g) ** 2  # flapwise softening, as the lag's below
    Aw[:, MX, PHI] = -(mk1 + mk2)
    # bending rows
    AW[:, MZ, NU] = tau
    AW[:, MZ, PHI] = a64
    AW[:, MY, PSI] = tau
    AW[:, MY, PHI] = a63
    # shear rows
    AW[:, NVY, V] = m
    Aw[:, NVY, V] = m
    AW[:, NVY, PHI] = -m * e * sb
    Aw[:, NVY, PHI] = -m * e * sb
    Aw[:, NVZ, W] = m
    Aw[:, NVZ, PHI] = m * e * cb
    return Ac, AW, Aw


_GAUSS3_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18.0


def _gauss_values(blade, starts, h, interval, tau_fn):
    """The values (Ac, AW, Aw) of A at each segment's three Gauss nodes, (nseg, 3, 10, 10).

    The sixth-order Magnus step sees A only through its first three Legendre moments
    over the step, B_p = int_0^1 (t - 1/2)^p A(x_0 + t h) dt (Blanes, Casas & Ros, BIT 40
    (2000) 434; Blanes et al. 2009, sec. 4.4): with the Gauss values A_1, A_2, A_3,
    B_0 = (5 A_1 + 8 A_2 + 5 A_3)/18, B_1 = sqrt(15) (A_3 - A_1)/36, B_2 = (A_1 + A_3)/24.
    A segment that crosses table breakpoints (the properties have a kink there) gets the
    values that reproduce its moments integrated piecewise, three Gauss nodes on every
    table interval inside it: A_2 = 9 B_0/4 - 15 B_2, A_1,3 = 12 B_2 -+ 18 B_1/sqrt(15).
    So segments need not end at breakpoints, and their count follows the wavenumber, not
    the length of the table.  A segment inside one interval keeps its plain Gauss values
    (``interval``: the table interval of each segment, used for those).
    """
    n = h.size
    ends = starts + h
    bp = blade.breakpoints
    tol = 1e-12 * blade.span
    first = np.searchsorted(bp, starts + tol, side="left")
    last = np.searchsorted(bp, ends - tol, side="right")  # breakpoints inside: first..last-1
    crossing = np.where(last > first)[0]
    x = starts[:, None] + h[:, None] * _GAUSS3[None, :]
    if crossing.size == 0:
        parts = section_matrices(blade, x.ravel(), np.repeat(interval, 3), tau_fn(x.ravel()))
        return tuple(M.reshape(n, 3, 10, 10) for M in parts)
    plain = np.where(last <= first)[0]
    # the sub-intervals of the crossing segments and their Gauss nodes
    seg_of, a_sub, b_sub = [], [], []
    for s in crossing:
        cuts = np.concatenate([[starts[s]], bp[first[s]: last[s]], [ends[s]]])
        seg_of.append(np.full(cuts.size - 1, s))
        a_sub.append(cuts[:-1])
        b_sub.append(cuts[1:])
    seg_of, a_sub, b_sub = (np.concatenate(v) for v in (seg_of, a_sub, b_sub))
    xc = a_sub[:, None] + (b_sub - a_sub)[:, None] * _GAUSS3[None, :]
    k_sub = blade.interval_index(0.5 * (a_sub + b_sub))
    wt = ((b_sub - a_sub) / h[seg_of])[:, None] * _GAUSS3_WEIGHTS[None, :]
    t = (xc - starts[seg_of][:, None]) / h[seg_of][:, None] - 0.5
    xp = x[plain].ravel()
    xall = np.concatenate([xp, xc.ravel()])
    kall = np.concatenate([np.repeat(interval[plain], 3), np.repeat(k_sub, 3)])
    parts = section_matrices(blade, xall, kall, tau_fn(xall))
    # where each crossing segment's nodes start in the sub-interval order
    starts_of = np.concatenate([[0], np.cumsum(np.bincount(seg_of, minlength=n)[crossing])])[:-1]
    out = []
    r15 = math.sqrt(15.0)
    for M in parts:
        G = np.empty((n, 3, 10, 10), dtype=M.dtype)
        G[plain] = M[: xp.size].reshape(plain.size, 3, 10, 10)
        C = M[xp.size:].reshape(a_sub.size, 3, 10, 10)
        B = [
            np.add.reduceat(np.einsum("si,sijk->sjk", wt * t**p, C), starts_of, axis=0)
            for p in range(3)
        ]
        G[crossing, 0] = 12.0 * B[2] - 18.0 * B[1] / r15
        G[crossing, 1] = 2.25 * B[0] - 15.0 * B[2]
        G[crossing, 2] = 12.0 * B[2] + 18.0 * B[1] / r15
        out.append(G)
    return tuple(out)


def local_wavenumber(blade, x, interval, rotor_speed, tension, omega_max, reduce=True):
    """An upper estimate of the largest spatial rate of A at omega_max [1/m] (the
    largest over ``x``, or at each x with ``reduce=False``).

    Bending (omega^2 m / EI)^(1/4), tension sqrt(T/EI), torsion omega sqrt(I/GJ).
    """
    x = np.asarray(x, dtype=float)

    def prop(name):
        return _interp(blade, name, x, interval)

    m = prop("mass")
    ei = np.minimum(prop("ei_flap"), prop("ei_chord"))
    ip = prop("mk1_sq") + prop("mk2_sq") + m * prop("cg_offset") ** 2
    gj = prop("gj")
    w2 = omega_max**2 + rotor_speed**2
    with np.errstate(over="ignore"):  # a stiffness tiny against its mass: inf, refused later
        kb = (w2 * m / ei) ** 0.25
        kt = np.sqrt(np.abs(tension) / ei)
        kq = np.sqrt(w2 * ip / gj) + np.sqrt(
            rotor_speed**2 * np.abs(prop("mk2_sq") - prop("mk1_sq")) / gj
        )
    k = np.maximum(np.maximum(kb, kt), kq)
    return np.max(k) if reduce else k


#: Chebyshev points per segment-propagator interpolant (8 already gives 1e-14 on the
#: paper's blade over 0 <= omega <= 450 rad/s; 10 leaves a margin).
PROPAGATOR_DEGREE = 10


class FieldSegments:
    """Magnus segments of one blade span.

    ``edges`` are the segment ends (contiguous segments), or pass ``starts`` and
    ``ends`` for independent intervals; ``interval`` is the table interval each segment
    lies in; ``tau_fn(x)`` returns T(x)/Omega^2 including the absorbers (eq. 19).

    The field is evaluated along a line of (Omega^2, omega^2): with the sweep variable s,
    A = B0 + s B1 where B0 = Ac + alpha AW + beta Aw and B1 = gamma AW + delta Aw
    (``line = (alpha, beta, gamma, delta)``).  At a fixed rotor speed Omega the line is
    (Omega^2, 0, 0, 1) and s = omega^2; for an excitation omega^2 = a + b Omega^2 it is
    (0, a, 1, b) and s = Omega^2.

    ``reverse``: the propagators carry the state from each segment's end back to its start,
    exp(-Omega^[6]) (the sixth-order Magnus method with symmetric Gauss nodes is
    time-symmetric, so this is exactly the inverse of the forward step).

    Propagators are in balanced coordinates z~ = D^-1 z (``scale`` = D) unless asked
    otherwise: the stabilized march orthonormalises in them.
    """

    def __init__(
        self,
        blade,
        edges,
        interval,
        tau_fn,
        line,
        kappa=None,
        starts=None,
        ends=None,
        s_ref=None,
        scale=None,
        s_range=None,
        reverse=False,
    ):
        self.blade = blade
        self.reverse = bool(reverse)
        self.s_range = None if s_range is None else (float(s_range[0]), float(s_range[1]))
        self._interpolant = None
        self._samples = None
        self.kappa = kappa
        self._scale = None if scale is None else np.asarray(scale, dtype=float)
        self.line = tuple(float(v) for v in line)
        if starts is None:
            self.edges = np.asarray(edges, dtype=float)
            starts, ends = self.edges[:-1], self.edges[1:]
        else:
            self.edges = None
        self.starts = np.asarray(starts, dtype=float)
        self.interval = np.asarray(interval, dtype=int)
        h = np.asarray(ends, dtype=float) - self.starts
        self.h = h
        xs = self.starts[:, None] + h[:, None] * _GAUSS3[None, :]  # (nseg, 3)
        self._parts = _gauss_values(blade, self.starts, h, self.interval, tau_fn)
        self._set_line(self.line)
        self.nodes = xs
        if self._scale is None and s_ref is not None:
            self._scale = _balance(self._raw_polynomial(), s_ref)

    def _set_line(self, line):
        """A = B0 + s B1 along ``line`` at the Gauss nodes (the exponent made when needed)."""
        Ac, AW, Aw = self._parts
        al, be, ga, de = self.line = tuple(float(v) for v in line)
        self.A0 = Ac + al * AW + be * Aw
        self.A2 = ga * AW + de * Aw
        self._coefficients = None

    def on_line(self, line, interpolant=None, samples=None):
        """The same segments (edges, balancing) evaluated along another ``line``, e.g. at
        another rotor speed: no section properties recomputed; ``interpolant``: the
        propagators' interpolant over ``s_range`` if the caller has it, or ``samples``:
        the propagators at :meth:`sample_points` (n_samples, nseg, 10, 10), from which
        it is made when first needed (``core.family``)."""
        new = copy.copy(self)
        new._set_line(line)
        new._interpolant = interpolant
        new._samples = samples
        return new

    def sample_points(self):
        """The s values at which one Chebyshev piece over ``s_range`` is sampled: the
        PROPAGATOR_DEGREE first-kind points and the midpoints between them."""
        from .interpolant import chebyshev_matrices, to_interval

        nodes, mids, _, _ = chebyshev_matrices(PROPAGATOR_DEGREE)
        lo, hi = self.s_range
        return to_interval(lo, hi, np.concatenate([nodes, mids]))

    def sampled(self):
        """The propagators at :meth:`sample_points`, (n_samples, nseg, 10, 10)."""
        if self._samples is None:
            self._samples = self.propagators(self.sample_points())
        return self._samples

    def inside(self, sv):
        """Which sweep values the interpolants serve (see ``_interpolated``): within 0.15
        of the range's half width of the real axis, and at most 1e-3 of it past its ends."""
        lo, hi = self.s_range
        half = 0.5 * (hi - lo)
        re = sv.real
        # a little past the range's ends too (1e-3 of its half width: a contour's corner
        # at the band's start has Re omega^2 < 0), where the series' error grows by less
        # than (1.046)^10 = 1.6
        ok = (re >= lo - 1e-3 * half) & (re <= hi + 1e-3 * half)
        if np.iscomplexobj(sv):
            ok &= np.abs(sv.imag) <= 0.15 * half
        return ok

    def _raw_polynomial(self):
        raw = np.array(self._exponent_polynomial())
        return -raw if self.reverse else raw

    @property
    def coefficients(self):
        """Balanced coefficients P_k of Omega^[6](s) = sum_k s^k P_k (a polynomial of
        degree 5 in s; made on first use)."""
        if self._coefficients is None:
            d = self.scale
            raw = self._raw_polynomial()
            self._coefficients = raw * (1.0 / d)[None, None, :, None] * d[None, None, None, :]
        return self._coefficients

    @property
    def count(self):
        return self.h.size

    def _exponent_polynomial(self):
        """Coefficients P_k (k = 0..5) with Omega^[6](s) = sum_k s^k P_k.

        Blanes, Casas, Oteo & Ros (2009), eq. (4.28): with the Gauss values A1, A2, A3,
        a1 = h A2, a2 = sqrt(15) h (A3 - A1)/3, a3 = 10 h (A3 - 2 A2 + A1)/3,
        c1 = [a1, a2], c2 = -[a1, 2 a3 + c1]/60,
        Omega = a1 + a3/12 + [-20 a1 - a3 + c1, a2 + c2]/240.
        Each a_i is linear in s (A = B0 + s B1), so the commutators are polynomials;
        they are formed once here instead of once per frequency.
        """
        h = self.h[:, None, None]

        def gauss(c):  # polynomial [const, omega^2] of sum_i c_i A(node_i)
            return [
                h * np.einsum("i,sijk->sjk", c, self.A0),
                h * np.einsum("i,sijk->sjk", c, self.A2),
            ]

        r15 = np.sqrt(15.0) / 3.0
        a1 = gauss(np.array([0.0, 1.0, 0.0]))
        a2 = gauss(np.array([-r15, 0.0, r15]))
        a3 = gauss(np.array([10.0 / 3.0, -20.0 / 3.0, 10.0 / 3.0]))

        def add(*terms):
            n = max(len(p) for _, p in terms)
            out = [np.zeros_like(a1[0]) for _ in range(n)]
            for c, p in terms:
                for k, pk in enumerate(p):
                    out[k] = out[k] + c * pk
            return out

        def comm(p, q):
            out = [np.zeros_like(a1[0]) for _ in range(len(p) + len(q) - 1)]
            for i, pi in enumerate(p):
                for j, qj in enumerate(q):
                    out[i + j] = out[i + j] + pi @ qj - qj @ pi
            return out

        c1 = comm(a1, a2)
        c2 = [-x / 60.0 for x in comm(a1, add((2.0, a3), (1.0, c1)))]
        u = add((-20.0, a1), (-1.0, a3), (1.0, c1))
        v = add((1.0, a2), (1.0, c2))
        return add((1.0, a1), (1.0 / 12.0, a3), (1.0 / 240.0, comm(u, v)))

    def exponents(self, s, balanced=False):
        """The Magnus exponents Omega^[6] of every segment at sweep values ``s`` (omega^2
        or Omega^2, see the class docstring), shape (n, nseg, 10, 10)."""
        w2 = np.atleast_1d(np.asarray(s))
        c = self.coefficients
        powers = w2[:, None] ** np.arange(c.shape[0])[None, :]
        X = (powers @ c.reshape(c.shape[0], -1)).reshape((w2.size,) + c.shape[1:])
        if balanced:
            return X
        d = self.scale
        return X * d[:, None] * (1.0 / d)[None, :]

    def propagators(self, s, exact=False, balanced=True):
        """exp(Omega^[6]) of every segment at sweep values ``s``: (n, nseg, 10, 10), in
        balanced coordinates (``balanced=False``: physical units, D P D^-1).

        Real values give real propagators (complex ones with structural damping).
        ``exact``: always the Pade exponential (no interpolant; for checks).
        """
        sv = np.atleast_1d(np.asarray(s))
        if np.iscomplexobj(sv) and not np.any(sv.imag):
            sv = sv.real
        P = self.direct(sv) if exact else self._interpolated(sv)
        if not balanced:
            d = self.scale
            P = P * d[:, None] * (1.0 / d)[None, :]
        return P

    def direct(self, sv):
        """Pade exponential of the balanced exponents: (n, nseg, 10, 10); points off the
        real axis (the sides of a damped contour, thousands of them) in pieces whose
        working copies stay within EXPM_BYTES.  (The degree and scaling are chosen per
        piece, so a real sweep stays in one piece: its results do not depend on it.)"""
        X = self.exponents(sv, balanced=True)
        per_point = EXPM_COPIES * X[0].nbytes if X.shape[0] else 1
        step = max(1, int(EXPM_BYTES // per_point))
        if X.shape[0] <= step or not np.iscomplexobj(sv):
            return expm_batched(X)
        return np.concatenate([expm_batched(X[i: i + step]) for i in range(0, X.shape[0], step)])

    def _interpolated(self, sv):
        """The propagators from the per-segment Chebyshev interpolant in s over
        ``s_range`` where it applies (s within 0.15 of the range's half width of the real
        axis -- damped roots and their contours lie off it -- and its real part at most
        1e-3 of it past the ends: the series of an entire function converges in every
        Bernstein ellipse, and this close to the segment its error grows by less than
        (1.16)^10 = 4.4 over the 1e-12 the interpolant was checked to), the Pade
        exponential elsewhere.

        Each segment's propagator exp(h A(s)) is an entire function of s with
        ||h A|| of order one (the step rule), so about ten Chebyshev terms reproduce it to
        round-off over the whole band (``core.interpolant`` checks it when building; a
        range it cannot meet is left to the exponential).  A sweep then costs one small
        matrix product per point instead of ~19 exponentials.
        """
        samples = self._samples
        if self.s_range is None or (
            sv.size < 2 and self._interpolant is None and samples is None
        ):
            return self.direct(sv)
        lo, hi = self.s_range
        inside = self.inside(sv)
        if not np.any(inside):
            return self.direct(sv)
        n = self.count
        if self._interpolant is None and samples is not None:  # from the family's samples
            from .interpolant import PiecewiseChebyshev

            self._interpolant = PiecewiseChebyshev.from_samples(
                lo, hi, (n * 10, 10), samples, PROPAGATOR_DEGREE
            )
        if self._interpolant is None:
            from .interpolant import PiecewiseChebyshev

            self._interpolant = PiecewiseChebyshev.build(
                lambda x: self.direct(x).reshape(x.size, n * 10, 10),
                lo,
                hi,
                (n * 10, 10),
                degree=PROPAGATOR_DEGREE,
                octaves=0,
                max_depth=2,
                rows=n * 10,
            )
        P = self._interpolant

        def direct(x):
            return self.direct(x).reshape(x.size, -1, 10)
        if inside.all():  # the usual case: no copy
            return P(sv, direct=direct).reshape(sv.size, self.count, 10, 10)
        cplx = np.iscomplexobj(sv) or np.iscomplexobj(self.A0)  # complex points or moduli
        out = np.empty((sv.size, self.count, 10, 10), dtype=complex if cplx else float)
        idx = np.where(inside)[0]
        vals = P(sv[idx], direct=direct)
        out[idx] = (
            vals.reshape(idx.size, self.count, 10, 10)
            if np.iscomplexobj(out)
            else vals.real.reshape(idx.size, self.count, 10, 10)
        )
        rest = np.where(~inside)[0]
        if rest.size:
            out[rest] = self.direct(sv[rest])
        return out

    @property
    def scale(self):
        """Diagonal D of the balancing z = D z~: from ``_balance`` at the top of the sweep,
        else a physical guess (w, v in 1/kappa; loads in EI kappa)."""
        if getattr(self, "_scale", None) is None:
            b = self.blade
            ei = float(np.mean(np.sqrt(b.ei_flap * b.ei_chord)))
            kap = getattr(self, "kappa", None) or 1.0 / b.span
            L = 1.0 / kap
            Mr = ei / L
            self._scale = np.array([L, L, 1.0, 1.0, 1.0, Mr, Mr, Mr, Mr / L, Mr / L])
        return self._scale


#: Copies of its input the Pade exponential (:func:`expm_batched`) holds at its peak (X,
#: its powers X^2, X^4, X^6, U, V, V - U, V + U, the solve's and the squarings'), and the
#: bytes they may take at once: the sides of a loss factor 1 contour are thousands of points
#: off the real axis in one sweep, about 600 MB of working copies in one piece.
EXPM_COPIES = 10
EXPM_BYTES = 64 * 1024 * 1024


def _balance(coefficients, s_ref):
    """Diagonal similarity that balances the exponents at the top of the sweep.

    Parlett-Reinsch balancing (:func:`balance_scale`, powers of two) of the element-wise
    largest exponent magnitude over the segments: the state mixes metres, radians, N m and
    N, and unbalanced the 1-norm is several times the spectral scale, which would cost the
    exponential a higher Pade degree and squarings.
    """
    powers = np.array([s_ref**k for k in range(coefficients.shape[0])])
    X = np.tensordot(powers, coefficients, axes=(0, 0))
    rep = np.abs(X).max(axis=0)
    return balance_scale(rep)


def balance_scale(a):
    """The scaling of LAPACK's dgebal with job 'S' (Parlett & Reinsch 1969; the 2-norm
    form of LAPACK 3.5 on): powers of two d_i such that D^-1 A D has rows and columns of
    balanced norms.  What ``scipy.linalg.matrix_balance(a, permute=False,
    separate=True)`` returns, to the bit (test), without importing scipy.linalg (0.17 s
    of every command's start) for a 10 x 10 matrix."""
    a = np.array(a, dtype=float)
    n = a.shape[0]
    scale = np.ones(n)
    radix, factor = 2.0, 0.95
    sfmin1 = np.finfo(float).tiny / np.finfo(float).eps
    sfmax1 = 1.0 / sfmin1
    sfmin2 = sfmin1 * radix
    sfmax2 = 1.0 / sfmin2
    noconv = True
    while noconv:
        noconv = False
        for i in range(n):
            c, r = np.linalg.norm(a[:, i]), np.linalg.norm(a[i, :])
            ca, ra = np.max(np.abs(a[:, i])), np.max(np.abs(a[i, :]))
            if c == 0.0 or r == 0.0:
                continue
            if not np.isfinite(c + ca + r + ra):
                raise ValueError("balance_scale: the matrix has entries that are not finite")
            g, f, s = r / radix, 1.0, c + r
            while not (c >= g or max(f, c, ca) >= sfmax2 or min(r, g, ra) <= sfmin2):
                f, c, ca = f * radix, c * radix, ca * radix
                r, g, ra = r / radix, g / radix, ra / radix
            g = c / radix
            while not (g < r or max(r, ra) >= sfmax2 or min(f, c, g, ca) <= sfmin2):
                f, c, g, ca = f / radix, c / radix, g / radix, ca / radix
                r, ra = r * radix, ra * radix
            if c + r >= factor * s:
                continue
            if f < 1.0 and scale[i] < 1.0 and f * scale[i] <= sfmin1:
                continue
            if f > 1.0 and scale[i] > 1.0 and scale[i] >= sfmax1 / f:
                continue
            scale[i] *= f
            noconv = True
            a[i, :] *= 1.0 / f
            a[:, i] *= f
    return scale


# Pade approximants of exp (Higham 2005, "The scaling and squaring method for the matrix
# exponential revisited", SIAM J. Matrix Anal. Appl. 26, 1179-1193): degree m is accurate
# to double precision for ||X||_1 <= theta_m.
_THETA = (
    (3, 1.495585217958292e-2),
    (5, 2.539398330063230e-1),
    (7, 9.504178996162932e-1),
    (9, 2.097847961257068),
    (13, 5.371920351148152),
)


def _pade_coefficients(m):
    from math import factorial

    return [
        factorial(2 * m - k) * factorial(m) / (factorial(2 * m) * factorial(k) * factorial(m - k))
        for k in range(m + 1)
    ]


_PADE = {m: _pade_coefficients(m) for m, _ in _THETA}


def expm_batched(X):
    """Matrix exponential of a stack (..., n, n): scaling and squaring with Pade.

    One batched evaluation for the whole stack (no Python loop over matrices); the
    degree and the scaling exponent are the smallest that the largest 1-norm in the
    stack needs.
    """
    X = np.asarray(X)
    n = X.shape[-1]
    nmax = float(np.max(np.sum(np.abs(X), axis=-2))) if X.size else 0.0
    s = 0
    for m, theta in _THETA:
        if nmax <= theta:
            break
    else:
        m = 13
        s = max(0, int(np.ceil(np.log2(nmax / _THETA[-1][1]))))
        X = X / (2.0**s)
    b = _PADE[m]
    ident = np.eye(n, dtype=X.dtype)
    X2 = X @ X
    if m == 13:
        X4 = X2 @ X2
        X6 = X4 @ X2
        U = X @ (
            X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2)
            + b[7] * X6
            + b[5] * X4
            + b[3] * X2
            + b[1] * ident
        )
        V = (
            X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2)
            + b[6] * X6
            + b[4] * X4
            + b[2] * X2
            + b[0] * ident
        )
    else:
        # accumulate in place (Python's sum() of arrays makes a temporary per term)
        Uo = b[3] * X2
        V = b[2] * X2
        Pk = X2
        for k in range(2, m // 2 + 1):
            Pk = Pk @ X2
            Uo += b[2 * k + 1] * Pk
            V += b[2 * k] * Pk
        idx = np.arange(n)
        Uo[..., idx, idx] += b[1]
        V[..., idx, idx] += b[0]
        U = X @ Uo
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return E
