"""The linear assignment problem, for the few rows and columns of mode pairing.

``scipy.optimize.linear_sum_assignment`` solves it, but importing scipy.optimize takes
0.3-0.35 s -- a third of ``rotor-pendulum modes --json`` -- for matrices of a few tens of
rows (pendulum angles against modes, the modes of one rotor speed against the next).
This is the shortest-augmenting-path form of the Hungarian method (Kuhn 1955, Munkres
1957; with potentials as in Jonker & Volgenant 1987): O(n^2 m) for n rows <= m columns.
"""

from __future__ import annotations

import numpy as np

__all__ = ["linear_sum_assignment"]


def linear_sum_assignment(cost) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of a minimum-cost assignment of a finite (n, m) cost matrix:
    min(n, m) pairs, each row and each column used at most once; the rows ascending,
    as ``scipy.optimize.linear_sum_assignment`` returns them."""
    c = np.asarray(cost, dtype=float)
    if c.ndim != 2:
        raise ValueError(f"cost must be a matrix, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("cost has entries that are not finite")
    n, m = c.shape
    if n == 0 or m == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    if n > m:  # assign the columns to rows, then read it back
        cols, rows = linear_sum_assignment(c.T)
        order = np.argsort(rows)
        return rows[order], cols[order]
    # 1-based arrays: index 0 is the virtual column the augmenting path starts from
    u = np.zeros(n + 1)  # row potentials
    v = np.zeros(m + 1)  # column potentials
    p = np.zeros(m + 1, dtype=int)  # p[j]: the row assigned to column j (0: none)
    way = np.zeros(m + 1, dtype=int)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            free = ~used[1:]
            cur = c[i0 - 1, :] - u[i0] - v[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], np.inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            u[p[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:  # flip the augmenting path
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    cols = np.zeros(n, dtype=int)
    for j in range(1, m + 1):
        if p[j]:
            cols[p[j] - 1] = j - 1
    return np.arange(n), cols
