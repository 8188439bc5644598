"""Which robots are near which: the pairs of points closer than a distance, found through a
uniform grid so that the cost grows with the number of points and of close pairs, not with
its square (a thousand robots are a million pairs, and a tick looks at them three times).

The answer is exactly what the dense test gives, `np.nonzero(dx * dx + dy * dy <= d * d)` on
the full matrix, in the same order (by row, then column), with the same arithmetic on each
pair; only pairs that cannot pass are never looked at. So the world's sensors and contacts
read the same numbers at any size, and a run's truth does not depend on which way it went.
"""

from __future__ import annotations

import numpy as np

# below this many points the dense matrix is cheaper than sorting into cells
DENSE_MAX = 64


def close_pairs(x: np.ndarray, y: np.ndarray, d: float, self_pairs: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
    """(i, j): every ordered pair of points with (x_i - x_j)^2 + (y_i - y_j)^2 <= d^2, sorted
    by i then j; (i, i) included with `self_pairs`."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n <= DENSE_MAX or not d > 0 or not np.isfinite(d):
        ddx, ddy = x[:, None] - x, y[:, None] - y
        near = ddx * ddx + ddy * ddy <= d * d
        if not self_pairs:
            np.fill_diagonal(near, False)
        return np.nonzero(near)
    # cells a hair wider than d: a point's partners lie in its own cell or the eight around
    # it, also where rounding x / cell puts a partner exactly d away a cell further on
    cell = d * (1 + 1e-6)
    gx, gy = np.floor(x / cell), np.floor(y / cell)
    if not (np.isfinite(gx).all() and np.isfinite(gy).all()):
        raise ValueError("close_pairs: positions must be finite")
    gx = (gx - gx.min() + 1).astype(np.int64)
    gy = (gy - gy.min() + 1).astype(np.int64)
    width = int(gy.max()) + 2
    key = gx * width + gy
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    rows = np.arange(n)
    ii, jj = [], []
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            k = (gx + ox) * width + (gy + oy)
            lo = np.searchsorted(sorted_key, k, "left")
            count = np.searchsorted(sorted_key, k, "right") - lo
            total = int(count.sum())
            if not total:
                continue
            i = np.repeat(rows, count)
            # the j-th candidate of row i: lo[i] + its place among row i's candidates
            first = np.repeat(np.cumsum(count) - count, count)
            j = order[np.repeat(lo, count) + np.arange(total) - first]
            ii.append(i)
            jj.append(j)
    if not ii:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    i, j = np.concatenate(ii), np.concatenate(jj)
    ddx, ddy = x[i] - x[j], y[i] - y[j]
    keep = ddx * ddx + ddy * ddy <= d * d
    if not self_pairs:
        keep &= i != j
    i, j = i[keep], j[keep]
    by = np.lexsort((j, i))
    return i[by].astype(np.intp), j[by].astype(np.intp)
