"""Roots of an analytic frequency function in a band of the real axis.

The pole-free frequency determinant is analytic in omega; with hinge offsets it is
complex and its roots sit slightly off the real axis (reading notes).  The search:

1. sample f on a grid of the band (one vectorised call);
2. candidates: sign changes of Re f or Im f, and local minima of |f| (which catch
   pairs of roots closer than the grid step, where no sign change shows);
3. refine every candidate at once with the complex secant method;
4. deflate every root found, g = f / prod(omega - r), and search again next to it, so
   that a second root of a close pair is not lost.

Poles cannot be reported: the function has none (see ``model``).
"""
from __future__ import annotations

import numpy as np


def _secant(fun, x0, x1, tol, maxiter=60, f0=None, center=None, radius=None):
    """Vectorised complex secant iteration; returns (x, converged).

    With ``center`` and ``radius`` an iterate leaving the disc is given up.
    """
    x0 = np.asarray(x0, dtype=complex).copy()
    x1 = np.asarray(x1, dtype=complex).copy()
    f0 = fun(x0) if f0 is None else np.asarray(f0, dtype=complex).copy()
    f1 = fun(x1)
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


def find_roots(fun, lo, hi, n_grid=200, tol=1e-11, max_imag=None):
    """All roots of ``fun`` with real part in [lo, hi].

    ``fun`` maps a complex array to a complex array.  ``max_imag`` bounds |Im root|
    (default: one grid step).  Returns the complex roots sorted by real part.
    """
    grid = np.linspace(lo, hi, n_grid)
    h = grid[1] - grid[0]
    if max_imag is None:
        max_imag = h
    f = fun(grid.astype(complex))
    a = np.abs(f)
    starts0, starts1, fstart = [], [], []
    for part in (f.real, f.imag):
        s = np.sign(part)
        idx = np.where((s[1:] * s[:-1] < 0))[0]
        # regula falsi point inside the bracket, secant from the nearer end
        fa, fb = part[idx], part[idx + 1]
        xr = grid[idx] - fa * h / (fb - fa)
        near = np.where(np.abs(fa) < np.abs(fb), idx, idx + 1)
        starts0.extend(grid[near])
        fstart.extend(f[near])
        starts1.extend(xr)
    idx = np.where((a[1:-1] < a[:-2]) & (a[1:-1] < a[2:]))[0] + 1
    starts0.extend(grid[idx])
    fstart.extend(f[idx])
    starts1.extend(grid[idx] + 0.25 * h)
    # an exact zero on the grid
    zero = np.where(a == 0)[0]
    starts0.extend(grid[zero])
    fstart.extend(f[zero])
    starts1.extend(grid[zero] + 1e-6 * h)
    roots = []
    if starts0:
        x, ok = _secant(fun, np.array(starts0), np.array(starts1), tol,
                        f0=np.array(fstart, dtype=complex))
        roots = _accept(x[ok], lo, hi, max_imag, [])
    # deflation: look for a partner next to every root
    for _ in range(3):
        if not roots:
            break
        known = np.array(roots)

        def deflated(z, known=known):
            out = fun(z)
            for r in known:
                out = out / (z - r)
            return out

        s0 = np.concatenate([known.real - 0.3 * h, known.real + 0.3 * h])
        s1 = np.concatenate([known.real - 0.1 * h, known.real + 0.1 * h])
        centers = np.concatenate([known, known])
        x, ok = _secant(deflated, s0.astype(complex), s1.astype(complex), tol, maxiter=20,
                        center=centers, radius=2.0 * h)
        near = np.abs(x - centers) < 2.0 * h
        new = _accept(x[ok & near], lo, hi, max_imag, roots)
        if not new:
            break
        roots = sorted(roots + new, key=lambda z: z.real)
    return np.array(sorted(roots, key=lambda z: z.real))


def _accept(cands, lo, hi, max_imag, known, rtol=1e-7):
    out = []
    for z in cands:
        if not (lo <= z.real <= hi) or abs(z.imag) > max_imag:
            continue
        if any(abs(z - k) <= rtol * max(abs(k), 1.0) for k in list(known) + out):
            continue
        out.append(complex(z))
    return out
