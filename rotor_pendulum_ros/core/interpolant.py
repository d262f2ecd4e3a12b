"""Piecewise Chebyshev interpolation of a matrix-valued function of one real variable.

Used for the segment propagators over omega^2 (entire functions) and for the node's and
replay's forced-response problem swept over rotor speed: the final arrays of the
stabilized march (``BladeSystem.sweep_matrices``) are smooth in Omega, so a few Chebyshev
pieces reproduce them to their round-off and every later rotor speed costs a small matrix
product instead of a march.

Construction (chebfun-style, but with an explicit check instead of a coefficient-tail
rule): the interval is cut geometrically towards its low end (entries that scale like
Omega^2 keep their relative accuracy at low speed), each piece is sampled at ``degree``
Chebyshev points of the first kind (no sample at the ends, so a removable singularity
at Omega = 0 is harmless) and accepted when the interpolant matches the function at the
``degree - 1`` midpoints between those nodes to ``tol`` relative to each entry's
magnitude on the piece (floored at 1e-3 of its row's largest entry, so that round-off
noise in near-zero entries does not count).  A piece that
fails is halved, up to ``max_depth`` times; a piece that still fails is marked
``direct`` and callers evaluate the function itself there.  Accepted pieces are refitted
on all 2 degree - 1 samples (more accurate than the checked interpolant).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
import math

import numpy as np


@dataclass
class Piece:
    lo: float
    hi: float
    coeffs: np.ndarray | None  # (degree, n_entries) complex, or None (direct)
    error: float  # measured relative error at the check points

    @property
    def direct(self):
        return self.coeffs is None


@dataclass
class PiecewiseChebyshev:
    """Interpolant of ``f: (n,) -> (n, *shape)`` on [lo, hi]; see module docstring."""

    lo: float
    hi: float
    shape: tuple
    pieces: list = field(default_factory=list)
    evaluations: int = 0
    tol: float = 1e-12

    def __post_init__(self):
        self._edges = np.array([p.lo for p in self.pieces[1:]])

    @classmethod
    def from_samples(cls, lo, hi, shape, values, degree, error=0.0):
        """One piece over [lo, hi] from ``values`` (2 degree - 1, *shape) at the piece's
        nodes and mids (``chebyshev_matrices``), refitted on all of them as ``build``
        does; ``error``: its measured check error, if known."""
        refit = chebyshev_matrices(degree)[3]
        coeffs = refit @ np.asarray(values).reshape(refit.shape[1], -1)
        return cls(lo, hi, tuple(shape), [Piece(lo, hi, coeffs, error)])

    @classmethod
    def build(cls, f, lo, hi, shape, degree=16, tol=1e-12, octaves=12, max_depth=6, rows=None,
              trim=None):
        """Sample ``f`` and build the pieces.

        Args:
            f: function of a 1-D float array returning (n, *shape) complex.
            lo, hi: interval (lo >= 0).
            shape: shape of one value of f, e.g. (k, k + p).
            degree: Chebyshev points per piece.
            tol: acceptance tolerance (relative, see module docstring).
            octaves: geometric cuts hi/2, hi/4, ... down to hi/2**octaves (above lo).
            max_depth: halvings of a failing piece before it is left to ``f`` itself.
            rows: axis-0 size of one value used for the row-scaled floor (default shape[0]).
            trim: drop each piece's trailing coefficients whose absolute values sum to at
                most this relative to the entries' magnitudes (the measure of ``tol``):
                on the real interval |T_j| <= 1, so the values move by no more (an
                interpolant evaluated off the real axis must not be trimmed so).
        """
        self = cls(float(lo), float(hi), tuple(shape), tol=tol)
        cuts = [hi]
        for _ in range(octaves):
            c = cuts[-1] / 2.0
            if c <= lo or c <= 0.0:
                break
            cuts.append(c)
        cuts.append(lo)
        work = [(a, b, 0) for a, b in zip(cuts[-1:0:-1], cuts[-2::-1])]
        nodes, mids, fit, refit = chebyshev_matrices(degree)
        E = int(np.prod(shape))
        while work:
            # evaluate every pending piece in one batch
            xs = np.concatenate(
                [to_interval(a, b, np.concatenate([nodes, mids])) for a, b, _ in work]
            )
            vals = np.asarray(f(xs)).reshape(xs.size, E)
            self.evaluations += xs.size
            nxt = []
            for j, (a, b, depth) in enumerate(work):
                v = vals[j * (2 * degree - 1): (j + 1) * (2 * degree - 1)]
                vn, vm = v[:degree], v[degree:]
                c = fit @ vn
                pm = _chebval(mids, c)
                err = _relative_error(pm, vm, v, shape, rows)
                if err <= tol:
                    c = refit @ v
                    if trim is not None:
                        c = _trimmed(c, _scale(v, shape, rows), trim)
                    self.pieces.append(Piece(a, b, c, err))
                elif depth < max_depth:
                    m = 0.5 * (a + b)
                    nxt += [(a, m, depth + 1), (m, b, depth + 1)]
                else:
                    self.pieces.append(Piece(a, b, None, err))
            work = nxt
        self.pieces.sort(key=lambda p: p.lo)
        self._edges = np.array([p.lo for p in self.pieces[1:]])
        return self

    @property
    def covered(self):
        """True if no piece needs the function itself."""
        return not any(p.direct for p in self.pieces)

    def piece_index(self, x):
        return np.searchsorted(self._edges, np.asarray(x, dtype=float), side="right")

    def __call__(self, x, direct=None):
        """Values at ``x`` (n,) -> (n, *shape); ``direct(x_sub)`` is called for points in
        pieces left to the function (required if any).  Complex ``x`` near the real axis
        is allowed (the series is entire; the piece is chosen by the real part)."""
        x = np.atleast_1d(np.asarray(x))
        if not np.iscomplexobj(x):
            x = x.astype(float)
        # one piece serves every point (a one-piece interpolant, or one point -- the
        # node's estimates): no bookkeeping
        if len(self.pieces) == 1:
            p = self.pieces[0]
        elif x.size == 1:
            p = self.pieces[int(self.piece_index(x.real)[0])]
        else:
            p = None
        if p is not None and not p.direct:
            t = (2.0 * x - (p.lo + p.hi)) / (p.hi - p.lo)
            return _chebval(t, p.coeffs).reshape((x.size,) + self.shape)
        kinds = [p.coeffs.dtype for p in self.pieces if not p.direct] + [x.dtype]
        out = np.empty((x.size, int(np.prod(self.shape))), dtype=np.result_type(*kinds))
        idx = self.piece_index(x.real)
        for i in np.unique(idx):
            sel = np.where(idx == i)[0]
            p = self.pieces[i]
            if p.direct:
                if direct is None:
                    raise ValueError(f"x in [{p.lo:g}, {p.hi:g}] needs the direct function")
                out[sel] = np.asarray(direct(x[sel])).reshape(sel.size, -1)
            else:
                t = (2.0 * x[sel] - (p.lo + p.hi)) / (p.hi - p.lo)
                out[sel] = _chebval(t, p.coeffs)
        return out.reshape((x.size,) + self.shape)

    def summary(self):
        ok = [p for p in self.pieces if not p.direct]
        return {
            "pieces": len(self.pieces),
            "direct_pieces": len(self.pieces) - len(ok),
            "evaluations": self.evaluations,
            "max_check_error": max((p.error for p in ok), default=math.nan),
        }


@functools.lru_cache(maxsize=None)
def chebyshev_matrices(degree):
    """(nodes, mids, fit, refit) of a piece on [-1, 1]: the ``degree`` first-kind
    Chebyshev points, the ``degree - 1`` midpoints between them, the matrix giving the
    interpolant's coefficients from the values at the nodes (discrete orthogonality) and
    the one giving the degree 2 degree - 2 interpolant's from the values at nodes + mids."""
    nodes = np.cos(np.pi * (np.arange(degree) + 0.5) / degree)[::-1]
    mids = np.cos(np.pi * np.arange(1, degree) / degree)[::-1]
    fit = np.polynomial.chebyshev.chebvander(nodes, degree - 1).T * (2.0 / degree)
    fit[0] *= 0.5
    allx = np.concatenate([nodes, mids])
    refit = np.linalg.inv(np.polynomial.chebyshev.chebvander(allx, 2 * degree - 2))
    return nodes, mids, fit, refit


def check_error(values, degree, shape, rows=None):
    """The acceptance measure of a piece from its values at nodes + mids (2 degree - 1,
    flattened entries): the ``degree``-point interpolant against the mids."""
    nodes, mids, fit, _ = chebyshev_matrices(degree)
    c = fit @ values[:degree]
    return _relative_error(_chebval(mids, c), values[degree:], values, shape, rows)


def to_interval(a, b, t):
    """Points t of [-1, 1] mapped onto [a, b]."""
    return 0.5 * (a + b) + 0.5 * (b - a) * t


def _chebval(t, c):
    """sum_j c_j T_j(t) for t (n,) and c (m, E): the basis matrix times the coefficients."""
    t = np.asarray(t)
    m = c.shape[0]
    if not np.iscomplexobj(t) and t.size and np.max(np.abs(t)) <= 1.0:
        # T_j(cos theta) = cos(j theta) in one call (error below j^2 1e-16 near the ends)
        B = np.cos(np.arccos(t)[:, None] * np.arange(m)[None, :])
    else:
        B = np.empty((t.size, m), dtype=t.dtype if np.iscomplexobj(t) else float)
        B[:, 0] = 1.0
        if m > 1:
            B[:, 1] = t
        for j in range(2, m):
            B[:, j] = 2.0 * t * B[:, j - 1] - B[:, j - 2]
    if np.iscomplexobj(c) and not np.iscomplexobj(B):
        cr = np.ascontiguousarray(c).view(float)  # (m, 2E) interleaved re/im
        return (B @ cr).view(complex)
    if np.iscomplexobj(B) and not np.iscomplexobj(c):  # two real products, no upcast copy of c
        out = np.empty((B.shape[0], c.shape[1]), dtype=complex)
        out.real = B.real @ c
        out.imag = B.imag @ c
        return out
    return B @ c


def _scale(allv, shape, rows):
    """Each entry's magnitude on a piece (its max over the samples ``allv``), floored at
    1e-3 of the largest entry of its row there; 1 where all are zero."""
    mag = np.abs(allv).max(axis=0)  # (E,)
    r = shape[0] if rows is None else rows
    rowmax = mag.reshape(r, -1).max(axis=1, keepdims=True)
    scale = np.maximum(mag.reshape(r, -1), 1e-3 * rowmax).ravel()
    return np.where(scale > 0.0, scale, 1.0)


def _relative_error(p, v, allv, shape, rows):
    """max over entries of |p - v| / scale (:func:`_scale`)."""
    return float((np.abs(p - v) / _scale(allv, shape, rows)).max())


def _trimmed(c, scale, trim):
    """``c`` (m, E) without its trailing rows whose absolute values sum, entry by entry, to
    at most ``trim`` times ``scale`` (at least one row kept)."""
    tail = np.cumsum((np.abs(c) / scale).max(axis=1)[::-1])[::-1]  # bound from row j on
    keep = int(np.argmax(np.append(tail, 0.0) <= trim))
    return np.ascontiguousarray(c[: max(keep, 1)])
