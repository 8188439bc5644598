"""Which robots are near which: the pairs of points closer than a distance, found through a
k-d tree so that the cost grows with the number of points and of close pairs, not with its
square (a thousand robots are a million pairs, and a tick looks at them three times).

The answer is exactly what the dense test gives, `np.nonzero(dx * dx + dy * dy <= d * d)` on
the full matrix, in the same order (by row, then column), with the same arithmetic on each
pair; only pairs that cannot pass are never looked at. So the world's sensors and contacts
read the same numbers at any size, and a run's truth does not depend on which way it went.
"""

from __future__ import annotations

import numpy as np

# up to this many points the dense matrix is cheaper than building the tree
DENSE_MAX = 128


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
    # candidates from a k-d tree (scipy's, in C) a hair beyond d, then the dense test's own
    # arithmetic on each of them: rounding in the tree cannot add or drop a pair
    from scipy.spatial import cKDTree  # only for crowds: the import costs a tenth of a second

    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("close_pairs: positions must be finite")
    both = cKDTree(np.column_stack([x, y])).query_pairs(d * (1 + 1e-9), output_type="ndarray")
    ii, jj = [both[:, 0], both[:, 1]], [both[:, 1], both[:, 0]]
    if self_pairs:
        ii.append(np.arange(n))
        jj.append(np.arange(n))
    i, j = np.concatenate(ii), np.concatenate(jj)
    ddx, ddy = x[i] - x[j], y[i] - y[j]
    keep = ddx * ddx + ddy * ddy <= d * d
    i, j = i[keep], j[keep]
    by = np.lexsort((j, i))
    return i[by].astype(np.intp), j[by].astype(np.intp)
