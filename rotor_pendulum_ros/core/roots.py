"""Roots of an analytic frequency function in a band of the real axis, counted.

``fun`` is the pole-free frequency function of ``model`` (det M of the stabilized march):
the analytic frequency determinant divided by a positive function, so its zeros are the
natural frequencies and its phase is the determinant's.  The argument principle then
counts its zeros inside any closed contour: (1/2 pi) times the change of arg f around it.

The search (``search_band``):

1. cover the band [lo, hi] with cells [x_i, x_i+1] x [-delta, delta] and sample f at
   x_i and along the lines +- i delta (one vectorised call), on the lines at least
   ``line_pieces`` samples per cell: a cluster of roots under a long piece turns the
   phase by a full turn or more along it, which the subdivision below cannot see;
2. each cell's winding number, the sum of the phase increments along its four edges, is
   the number of roots it holds; an edge where the phase moves by more than pi/3 between
   samples is subdivided until it does not, so the increments are exact;
3. starting points, in the cells that hold roots only: the caller's seeds (the uncoupled
   pendulum roots), sign changes of Re f and Im f on the real line, minima of |f| along
   the three lines, the cell's centre; refined by the complex secant method, all at once;
4. every cell whose count exceeds the roots found in it (a close pair: no sign change
   shows between grid points) is searched again from points inside it with the known
   roots divided out; a cell that still disagrees makes the search report the mismatch
   (``BandSearch.complete`` False).

Roots with |Im| > delta are outside the contour and neither counted nor reported: delta
bounds the imaginary parts the caller accepts (hinge offsets give about 1e-4 to 3e-2
rad/s; structural damping more).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

#: largest phase step between two samples of a contour edge (subdivided beyond it)
MAX_PHASE_STEP = math.pi / 3
MAX_SUBDIVISIONS = 14
#: largest phase turn that a cluster of roots may make along one initial piece of a
#: contour line: the subdivision reads a step modulo 2 pi, so a piece turning by nearly a
#: full turn or more reads as a small step and its cell is miscounted by whole roots
MAX_CLUSTER_TURN = 4 * math.pi / 3


def line_pieces(delta, width, cluster=None):
    """Initial pieces per cell of width ``width`` on the contour lines at +- i delta.

    ``cluster``: how many roots may lie together on the real axis (several pendulums
    tuned alike, their modes and one or two blade modes).  A root at the foot of a piece
    of length s turns the phase along it by at most 2 atan(s / (2 delta)), so pieces of
    at most 2 delta tan(MAX_CLUSTER_TURN / (2 cluster)) keep the cluster's turn below
    MAX_CLUSTER_TURN and the subdivision exact (three pendulums 0.05 m apart at 0.3 of
    the design speed put 15 roots in the band: with one piece per cell 11 are counted).
    None or fewer than two: one piece (a lone root turns the phase by less than pi)."""
    if cluster is None or cluster < 2 or not delta > 0.0:
        return 1
    s = 2.0 * delta * math.tan(0.5 * MAX_CLUSTER_TURN / cluster)
    return max(1, int(math.ceil(width / s - 1e-9)))


def _line_grid(lo, hi, n, delta, cluster):
    """(cell edges x (n,), line abscissae xf ((n - 1) r + 1,), r): the lines' samples are
    r per cell (``line_pieces``), the cell edges among them."""
    x = np.linspace(lo, hi, n)
    r = line_pieces(delta, x[1] - x[0], cluster) if n > 1 else 1
    if r == 1:
        return x, x, 1
    xf = np.linspace(lo, hi, (n - 1) * r + 1)
    return xf[::r], xf, r


def secant(fun, x0, x1, tol, maxiter=60, f0=None, center=None, radius=None, f1=None):
    """Vectorised complex secant iteration; returns (x, converged).

    ``f0``, ``f1``: fun at x0 and x1 when the caller has them (evaluated with other
    points in one call).  With ``center`` and ``radius`` an iterate leaving the disc is
    given up.
    """
    x0 = np.asarray(x0, dtype=complex).copy()
    x1 = np.asarray(x1, dtype=complex).copy()
    f0 = fun(x0) if f0 is None else np.asarray(f0, dtype=complex).copy()
    f1 = fun(x1) if f1 is None else np.asarray(f1, dtype=complex).copy()
    done = np.zeros(x0.shape, dtype=bool)
    ok = np.zeros(x0.shape, dtype=bool)
    prev = np.full(x0.shape, np.inf)
    for _ in range(maxiter):
        if done.all():
            break
        df = f1 - f0
        bad = (df == 0) | ~np.isfinite(df) | ~np.isfinite(f1)
        step = np.where(bad, 0.0, f1 * (x1 - x0) / np.where(bad, 1.0, df))
        # keep steps bounded: at most ten times the last separation
        lim = 10.0 * np.abs(x1 - x0) + 1e-300
        mag = np.abs(step)
        big = mag > lim
        step = np.where(big, step * (lim / np.where(big, mag, 1.0)), step)
        # converged: a step below tol, or steps that stopped shrinking below 1e-9
        # relative (the function's round-off floor: an ill-conditioned determinant
        # cannot give tol)
        mag = np.abs(step)
        scale_x = np.maximum(np.abs(x1), 1.0)
        stalled = (mag <= 1e-9 * scale_x) & (mag >= 0.5 * prev)
        conv = ~bad & ((mag <= tol * scale_x) | stalled) | (f1 == 0)
        prev = np.where(bad, prev, mag)
        if center is not None:
            bad = bad | (~conv & (np.abs(x1 - center) > radius))
        was = done
        ok = ok | (conv & ~was)
        done = was | conv | bad
        x2 = np.where(was | bad, x1, x1 - step)
        x0 = np.where(done, x0, x1)
        f0 = np.where(done, f0, f1)
        x1 = x2
        idx = np.where(~done)[0]
        if idx.size:
            f1[idx] = fun(x1[idx])
    return x1, ok & np.isfinite(x1)


def phase_increments(fun, za, zb, fa, fb):
    """arg f(zb) - arg f(za) along the straight segments za -> zb (arrays), exact as long
    as f has no zero on them: segments whose phase step exceeds MAX_PHASE_STEP are halved
    (all of them at once, level by level).  Returns (increments, reliable)."""
    za, zb = np.asarray(za, dtype=complex), np.asarray(zb, dtype=complex)
    fa, fb = np.asarray(fa, dtype=complex), np.asarray(fb, dtype=complex)
    total = np.zeros(za.size)
    reliable = np.ones(za.size, dtype=bool)
    owner = np.arange(za.size)
    for level in range(MAX_SUBDIVISIONS + 1):
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.angle(fb / fa)
        zero = (fa == 0) | (fb == 0) | ~np.isfinite(d)
        big = (np.abs(d) > MAX_PHASE_STEP) & ~zero
        done = ~big
        np.add.at(total, owner[done & ~zero], d[done & ~zero])
        reliable[owner[zero]] = False
        if not np.any(big) or level == MAX_SUBDIVISIONS:
            if np.any(big):
                np.add.at(total, owner[big], d[big])
                reliable[owner[big]] = False
            break
        a, b, A, B, o = za[big], zb[big], fa[big], fb[big], owner[big]
        zm = 0.5 * (a + b)
        fm = fun(zm)
        za, zb = np.concatenate([a, zm]), np.concatenate([zm, b])
        fa, fb = np.concatenate([A, fm]), np.concatenate([fm, B])
        owner = np.concatenate([o, o])
    return total, reliable


def _vertical_pieces(delta, width):
    """Pieces per half of a vertical contour edge: a full turn of the phase between two
    samples is invisible to the subdivision, so tall contours (damped roots) start with
    samples no further apart than half a cell's width."""
    return max(1, int(math.ceil(delta / (0.5 * max(width, 1e-300)))))


def _vertical_inner(xv, delta, nv):
    """The samples of the vertical edges at ``xv`` (``nv`` pieces a half) other than their
    ends and middles: (points (m, 2 nv - 2), their column indices)."""
    ys = np.linspace(-delta, delta, 2 * nv + 1)
    inner = [k for k in range(1, 2 * nv) if k != nv]
    return np.asarray(xv)[:, None] + 1j * ys[None, inner], inner


def _vertical_edges(fun, xv, delta, nv, fb, fm, ft, inner_values=None):
    """(za, zz, fa, fz, owner) of the vertical edges at ``xv`` from -i delta to +i delta,
    each half cut into ``nv`` pieces (bottom, middle and top values given; the others too
    as ``inner_values`` at :func:`_vertical_inner`'s points, else evaluated); ``owner``:
    the index into ``xv`` of each piece."""
    m = xv.size
    ys = np.linspace(-delta, delta, 2 * nv + 1)
    Z = xv[:, None] + 1j * ys[None, :]
    V = np.empty(Z.shape, dtype=complex)
    V[:, 0], V[:, nv], V[:, -1] = fb, fm, ft
    zi, inner = _vertical_inner(xv, delta, nv)
    if inner:
        vals = fun(zi.ravel()) if inner_values is None else inner_values
        V[:, inner] = np.asarray(vals).reshape(m, len(inner))
    owner = np.repeat(np.arange(m), 2 * nv)
    return Z[:, :-1].ravel(), Z[:, 1:].ravel(), V[:, :-1].ravel(), V[:, 1:].ravel(), owner


#: Pieces per half of an inner vertical edge (between two cells) of a tall contour in a
#: first, quick search (``search_band(inner=...)``).  An inner edge is shared by two
#: cells: a phase turn it hid would add to one cell's count what it takes from the
#: other's, so the outer contour's count -- always sampled in full
#: (``_vertical_pieces``) -- stays right and the two cells disagree with the roots found
#: in them: the search is reported incomplete and made again in full, never wrong.
#: Sampled at half a cell's width, the inner edges of a contour 30 cells tall are 96 % of
#: a damped search's evaluations (each a Pade exponential, so far off the real axis).
INNER_VERTICAL_PIECES = 12


def vertical_samples(n_grid, width, delta, inner=None):
    """Evaluations of the vertical edges of a contour of ``n_grid`` grid points ``width``
    apart and half height ``delta`` (the two ends in full, the inner ones in at most
    ``inner`` pieces a half; None: in full), beyond the three lines' samples: none for a
    contour half a cell tall (``_vertical_edges`` reuses the lines' values)."""
    nv = _vertical_pieces(delta, width)
    nin = nv if inner is None else min(nv, max(1, int(inner)))
    return 2 * (2 * nv - 2) + max(n_grid - 2, 0) * (2 * nin - 2)


def _inner_and_outer_edges(fun, x, delta, nv, inner, fb, fm, ft):
    """:func:`_vertical_edges` at every cell edge ``x``: the band's two ends in ``nv``
    pieces per half, the inner ones in at most ``inner`` (None: ``nv``)."""
    nin = nv if inner is None else min(nv, max(1, int(inner)))
    if nin == nv or x.size <= 2:
        return _vertical_edges(fun, x, delta, nv, fb, fm, ft)
    ends = np.array([0, x.size - 1])
    mid = np.arange(1, x.size - 1)
    a = _vertical_edges(fun, x[ends], delta, nv, fb[ends], fm[ends], ft[ends])
    b = _vertical_edges(fun, x[mid], delta, nin, fb[mid], fm[mid], ft[mid])
    owner = np.concatenate([ends[a[4]], mid[b[4]]])
    return tuple(np.concatenate([u, v]) for u, v in zip(a[:4], b[:4])) + (owner,)


def contour_points(lo, hi, n_grid, delta, cluster=None):
    """The samples of :func:`count_roots`' contour (for evaluating them with other points
    in one call and passing the values back)."""
    x, xf, _ = _line_grid(lo, hi, max(int(n_grid), 2), delta, cluster)
    zi, _ = _vertical_inner(x[[0, -1]], delta, _vertical_pieces(delta, x[1] - x[0]))
    return np.concatenate(
        [xf - 1j * delta, xf + 1j * delta, x[[0, -1]].astype(complex), zi.ravel()]
    )


def count_roots(fun, lo, hi, n_grid, delta, values=None, cluster=None):
    """(count, reliable): the zeros of ``fun`` inside [lo, hi] x [-delta, delta] by the
    argument principle alone (``search_band``'s contour, without looking for them).
    ``values``: fun at :func:`contour_points` (same arguments) if already evaluated;
    ``cluster``: see :func:`line_pieces`."""
    x, xf, _ = _line_grid(lo, hi, max(int(n_grid), 2), delta, cluster)
    n = xf.size
    zb, zt = xf - 1j * delta, xf + 1j * delta
    if values is None:
        F = fun(contour_points(lo, hi, n_grid, delta, cluster))
    else:
        F = np.asarray(values, dtype=complex)
    fb, ft, fm = F[:n], F[n: 2 * n], F[2 * n: 2 * n + 2]
    # the outer contour only: bottom and top lines, the two vertical ends
    nv = _vertical_pieces(delta, x[1] - x[0])
    va, vz, vfa, vfz, owner = _vertical_edges(
        fun, x[[0, -1]], delta, nv, fb[[0, -1]], fm, ft[[0, -1]],
        inner_values=F[2 * n + 2:],
    )
    za = np.concatenate([zb[:-1], zt[:-1], va])
    zz = np.concatenate([zb[1:], zt[1:], vz])
    fa = np.concatenate([fb[:-1], ft[:-1], vfa])
    fz = np.concatenate([fb[1:], ft[1:], vfz])
    inc, rel = phase_increments(fun, za, zz, fa, fz)
    m = n - 1
    bottom, top = inc[:m].sum(), inc[m: 2 * m].sum()
    vert = np.bincount(owner, weights=inc[2 * m:], minlength=2)
    left, right = vert[0], vert[1]
    wind = (bottom + right - top - left) / (2 * math.pi)
    count = int(round(wind))
    return count, bool(np.all(rel)) and abs(wind - count) < 0.1


@dataclass
class BandSearch:
    """Roots of a band and their count."""

    roots: np.ndarray
    counted: int  # zeros inside the contour (argument principle)
    complete: bool  # every cell's count matched by roots found in it
    cells: np.ndarray = field(repr=False, default=None)  # cell edges x_0 .. x_n
    windings: np.ndarray = field(repr=False, default=None)


def search_band(
    fun, lo, hi, n_grid=200, tol=1e-11, delta=None, cluster=None, seeds=None, inner=None
):
    """All roots of ``fun`` in [lo, hi] x [-delta, delta], counted (module docstring).
    ``delta`` defaults to half a cell; ``cluster``: see :func:`line_pieces`; ``seeds``:
    points near which roots are expected (the uncoupled pendulum roots), tried first in
    the cells that hold them, beside the cell's own starting points; ``inner``: at most
    this many pieces per half of an inner vertical edge (INNER_VERTICAL_PIECES; None: as
    many as the outer ones)."""
    n = max(int(n_grid), 2)
    h = (hi - lo) / (n - 1)
    delta = 0.5 * h if delta is None else float(delta)
    x, xf, r = _line_grid(lo, hi, n, delta, cluster)
    nf = xf.size
    zb, zm, zt = xf - 1j * delta, x.astype(complex), xf + 1j * delta
    F = fun(np.concatenate([zb, zm, zt]))
    fbl, fm, ftl = F[:nf], F[nf: nf + n], F[nf + n:]
    fb, ft = fbl[::r], ftl[::r]  # at the cell edges
    # edges: bottom pieces (zb_i -> zb_i+1, r per cell), top pieces, vertical j from
    # bottom to top in pieces (more than two when the contour is tall); the inner
    # vertical edges in at most INNER_VERTICAL_PIECES (see there)
    nv = _vertical_pieces(delta, h)
    va, vz, vfa, vfz, owner = _inner_and_outer_edges(fun, x, delta, nv, inner, fb, fm, ft)
    inc, rel = phase_increments(
        fun,
        np.concatenate([zb[:-1], zt[:-1], va]),
        np.concatenate([zb[1:], zt[1:], vz]),
        np.concatenate([fbl[:-1], ftl[:-1], vfa]),
        np.concatenate([fbl[1:], ftl[1:], vfz]),
    )
    m = nf - 1
    bottom = inc[:m].reshape(n - 1, r).sum(axis=1)
    top = inc[m: 2 * m].reshape(n - 1, r).sum(axis=1)
    vert = np.bincount(owner, weights=inc[2 * m:], minlength=n)
    wind = (bottom + vert[1:] - top - vert[:-1]) / (2 * math.pi)
    windings = np.round(wind).astype(int)
    counted = int(windings.sum())
    reliable = bool(np.all(rel)) and bool(np.all(np.abs(wind - windings) < 0.1))
    # starting points, only in the cells that hold roots: each sign change of Re f or Im f
    # on the real line (its regula-falsi point), each minimum of |f| on the three lines,
    # the cell's centre; at most the cell's count plus one per cell, best first
    cand = {}

    def add(k, z0, f0, rank):
        if 0 <= k < n - 1 and windings[k] > 0:
            cand.setdefault(k, []).append((rank, complex(z0), complex(f0)))

    for part in (fm.real, fm.imag):
        sg = np.sign(part)
        for i in np.where(sg[1:] * sg[:-1] < 0)[0]:
            xr = x[i] - part[i] * h / (part[i + 1] - part[i])
            add(i, xr, np.nan, 0)
    for line, fl, step in ((zm, fm, 1), (zb, fbl, r), (zt, ftl, r)):
        a = np.abs(fl)
        for i in np.where((a[1:-1] < a[:-2]) & (a[1:-1] < a[2:]))[0] + 1:
            k = i // step  # the cell the point starts, or the one it ends at the band's top
            add(min(k, n - 2) if line[i].real >= x[min(k, n - 2)] else k - 1, line[i], fl[i], 1)
    for k in np.where(windings > 0)[0]:
        add(int(k), 0.5 * (x[k] + x[k + 1]), np.nan, 2)
    seeds = np.zeros(0, complex) if seeds is None else np.asarray(seeds, dtype=complex)
    seeds = seeds[(seeds.real >= lo) & (seeds.real <= hi) & (np.abs(seeds.imag) <= delta)]
    seed_cell = np.clip(np.searchsorted(x, seeds.real, side="right") - 1, 0, n - 2)
    for k, z in zip(seed_cell, seeds):
        add(int(k), z, np.nan, -1)
    starts = []
    for k, lst in cand.items():
        lst.sort(key=lambda t: t[0])
        own = [t for t in lst if t[0] >= 0]
        starts.extend(z for rank, z, _ in lst if rank < 0)
        starts.extend(z for _, z, _ in own[: windings[k] + 1])
    roots = []
    if starts:
        st = np.array(starts, dtype=complex)
        xs, ok = secant(fun, st, st + 0.05 * h, tol)
        roots = accept_roots(xs[ok], lo, hi, delta, [])
    # cells that hold more roots than found (a close pair, a root the secant left): search
    # them again from points inside, the known roots divided out
    for _ in range(4):
        found = (
            np.histogram(np.array([r.real for r in roots]), bins=x)[0]
            if roots
            else np.zeros(n - 1, int)
        )
        short = np.where(windings > found)[0]
        if short.size == 0:
            break
        deflated = deflate(fun, roots)
        frac = np.array([0.2, 0.5, 0.8])
        s0 = (x[short, None] + h * frac[None, :]).ravel().astype(complex)
        # points at heights up to the contour's in a tall one (a damped pendulum's root
        # far above the line is no secant's from near it), and every seed: a seed's
        # root may lie in a neighbouring cell when the blade couples it
        heights = (0.3, 0.6, 0.9) if delta > h else (0.3,)
        s0 = np.concatenate(
            [s0 + sgn * 1j * y * delta for y in heights for sgn in (1, -1)] + [seeds]
        )
        xs, ok = secant(deflated, s0, s0 + 0.05 * h, tol, maxiter=40)
        new = accept_roots(xs[ok], lo, hi, delta, roots)
        if not new:
            break
        roots = sorted(roots + new, key=lambda z: z.real)
    roots = _repeated(fun, roots, x, windings, h)
    roots = np.array(sorted(roots, key=lambda z: z.real))
    found = np.histogram(roots.real, bins=x)[0] if roots.size else np.zeros(n - 1, int)
    complete = reliable and bool(np.all(found == windings))
    return BandSearch(roots=roots, counted=counted, complete=complete, cells=x, windings=windings)


def multiplicity(fun, z0, radius, n=64):
    """The number of roots of ``fun`` inside the circle |z - z0| = ``radius`` (the
    argument principle on ``n`` points, subdivided where the phase moves fast), or None
    if the count is not reliable."""
    th = 2 * math.pi * np.arange(n + 1) / n
    z = z0 + radius * np.exp(1j * th)
    f = fun(z)
    inc, rel = phase_increments(fun, z[:-1], z[1:], f[:-1], f[1:])
    w = inc.sum() / (2 * math.pi)
    if not np.all(rel) or abs(w - round(w)) > 0.1:
        return None
    return int(round(w))


def _repeated(fun, roots, x, windings, h):
    """``roots`` with each root of a cell short of its count repeated as often as it is
    a root (the argument principle on a small circle around it): an exactly repeated
    root (a flap and a lag mode of equal stiffness at rest) is one point to every
    starting point, and deflation cannot tell it from the root already found."""
    if not roots:
        return roots
    found = np.histogram(np.array([r.real for r in roots]), bins=x)[0]
    short = set(np.where(windings > found)[0].tolist())
    if not short:
        return roots
    arr = np.array(roots)
    out = []
    for r in roots:
        k = int(np.clip(np.searchsorted(x, r.real, side="right") - 1, 0, len(x) - 2))
        if k not in short:
            out.append(r)
            continue
        others = np.abs(arr - r)
        others = others[others > 0]
        radius = 0.25 * min(h, float(others.min()) if others.size else h)
        m = multiplicity(fun, r, radius)
        out.extend([r] * max(m or 1, 1))
    return out


def deflate(fun, known, scale=1.0):
    """``fun`` divided by (omega - r) / ``scale`` for each root r of ``known``: the same
    roots but those, so that a secant started near one converges to another
    (``scale``, a window's width, keeps the quotient's size near ``fun``'s)."""
    known = [complex(r) for r in known]

    def deflated(z):
        out = fun(z)
        for r in known:
            out = out / ((z - r) / scale)
        return out

    return deflated


def find_roots(fun, lo, hi, n_grid=200, tol=1e-11, max_imag=None):
    """All roots of ``fun`` with real part in [lo, hi] and |Im| <= ``max_imag`` (default
    half a grid step), sorted by real part (``search_band`` without its report)."""
    return search_band(fun, lo, hi, n_grid, tol, max_imag).roots


def accept_roots(cands, lo, hi, max_imag, known, rtol=1e-7):
    """The candidates inside [lo, hi] x [-max_imag, max_imag], each once and none of
    ``known`` (within ``rtol``)."""
    out = []
    for z in cands:
        if not (lo <= z.real <= hi) or abs(z.imag) > max_imag:
            continue
        if any(abs(z - k) <= rtol * max(abs(k), 1.0) for k in list(known) + out):
            continue
        out.append(complex(z))
    return out
