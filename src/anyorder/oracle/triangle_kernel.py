"""The pair loop of :meth:`~anyorder.oracle.triangle_grid.TriangleGrid.covering`, compiled with numba.

Each query point inside the grid is tested against the triangles of its bucket
(or sub-cell) in the bucket's order: first the triangle's widened xy box, then
its barycentric coordinates, with the same floating-point operations in the
same order as the array version this replaces (no fast-math, so the same bits).
:func:`covering_pairs` lists every (point, triangle, height) found, by point;
:func:`envelope_kernel` keeps only each point's highest (or lowest) height and
its triangle, the first of equal ones, without listing the pairs.
"""

from __future__ import annotations

import numpy as np
from numba import njit


# The test of one pair, written out in both loops (a call per pair, with its twenty arrays, costs more than
# the test): the widened xy box, x then y; a determinant too small to divide by; the barycentric coordinates.

@njit(cache=True, nogil=True)
def covering_pairs(xs, ys, near, bucket, start, members, x_low, y_low, x_high, y_high, a_x, a_y, a_z, v0x, v0y,
                   v1x, v1y, det_all, dz_b, dz_c, eps):  # pragma: no cover
    """Every (point, triangle, height) with the point in the triangle, the points in the order of ``near``."""
    total = 0
    for k in range(len(near)):
        total += start[bucket[k] + 1] - start[bucket[k]]
    out_point = np.empty(total, dtype=np.int64)
    out_tri = np.empty(total, dtype=np.int64)
    out_z = np.empty(total, dtype=np.float64)
    one_eps = 1.0 + eps
    n = 0
    for k in range(len(near)):
        p = near[k]
        px, py = xs[p], ys[p]
        for s in range(start[bucket[k]], start[bucket[k] + 1]):
            t = members[s]
            if not (px >= x_low[t] and px <= x_high[t]):
                continue
            if not (py >= y_low[t] and py <= y_high[t]):
                continue
            det = det_all[t]
            if not abs(det) > 1e-18:
                continue
            v2x = px - a_x[t]
            v2y = py - a_y[t]
            u = (v2x * v1y[t] - v1x[t] * v2y) / det
            v = (v0x[t] * v2y - v2x * v0y[t]) / det
            if not (u >= -eps and v >= -eps and u + v <= one_eps):
                continue
            z = a_z[t] + u * dz_b[t] + v * dz_c[t]
            out_point[n] = p
            out_tri[n] = t
            out_z[n] = z
            n += 1
    return out_point[:n], out_tri[:n], out_z[:n]


@njit(cache=True, nogil=True)
def envelope_kernel(xs, ys, near, bucket, start, members, x_low, y_low, x_high, y_high, a_x, a_y, a_z, v0x, v0y,
                    v1x, v1y, det_all, dz_b, dz_c, eps, highest, heights, best):  # pragma: no cover
    """Fill ``heights`` and ``best`` with each point's highest (lowest) height and its triangle: the first of
    its pairs (in :func:`covering_pairs`' order) with the greatest (least) height, a nan height losing to any
    other; where every pair's height is nan, the first pair's."""
    one_eps = 1.0 + eps
    for k in range(len(near)):
        p = near[k]
        px, py = xs[p], ys[p]
        found = -1
        value = np.nan
        for s in range(start[bucket[k]], start[bucket[k] + 1]):
            t = members[s]
            if not (px >= x_low[t] and px <= x_high[t]):
                continue
            if not (py >= y_low[t] and py <= y_high[t]):
                continue
            det = det_all[t]
            if not abs(det) > 1e-18:
                continue
            v2x = px - a_x[t]
            v2y = py - a_y[t]
            u = (v2x * v1y[t] - v1x[t] * v2y) / det
            v = (v0x[t] * v2y - v2x * v0y[t]) / det
            if not (u >= -eps and v >= -eps and u + v <= one_eps):
                continue
            z = a_z[t] + u * dz_b[t] + v * dz_c[t]
            if found == -1 or (z == z and (value != value or (z > value if highest else z < value))):
                value = z
                found = t
        if found != -1:
            heights[p] = value
            best[p] = found
