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


# The test of one pair, inlined into both loops by numba (a call per pair would cost more than the test): the
# widened xy box, x then y; a determinant too small to divide by; the barycentric coordinates.  ``rows`` holds one
# triangle per row (:meth:`~anyorder.oracle.triangle_grid.TriangleGrid._rows`), so a pair reads one place in
# memory: its box (x low, y low, x high, y high), a's x, y, z, the edges b - a and c - a in x and y, their
# determinant, and b's and c's z minus a's.

@njit(cache=True, nogil=True, inline="always")
def _pair_height(px, py, r, eps, one_eps):  # pragma: no cover
    """(True, the triangle's height at the point) if the point is in the widened triangle ``r``, else (False, 0)."""
    if not (px >= r[0] and px <= r[2]):
        return False, 0.0
    if not (py >= r[1] and py <= r[3]):
        return False, 0.0
    det = r[11]
    if not abs(det) > 1e-18:
        return False, 0.0
    v2x = px - r[4]
    v2y = py - r[5]
    u = (v2x * r[10] - r[9] * v2y) / det
    v = (r[7] * v2y - v2x * r[8]) / det
    if not (u >= -eps and v >= -eps and u + v <= one_eps):
        return False, 0.0
    return True, r[6] + u * r[12] + v * r[13]


@njit(cache=True, nogil=True)
def covering_pairs(xs, ys, near, bucket, start, members, rows, eps):  # pragma: no cover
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
            r = rows[t]
            hit, z = _pair_height(px, py, r, eps, one_eps)
            if not hit:
                continue
            out_point[n] = p
            out_tri[n] = t
            out_z[n] = z
            n += 1
    return out_point[:n], out_tri[:n], out_z[:n]


@njit(cache=True, nogil=True)
def envelope_kernel(xs, ys, near, bucket, start, members, rows, eps, highest, heights, best):  # pragma: no cover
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
            r = rows[t]
            hit, z = _pair_height(px, py, r, eps, one_eps)
            if not hit:
                continue
            if found == -1 or (z == z and (value != value or (z > value if highest else z < value))):
                value = z
                found = t
        if found != -1:
            heights[p] = value
            best[p] = found


@njit(cache=True, nogil=True)
def bucket_members(c_lo, c_hi, width, cells):  # pragma: no cover
    """The bucket index of a grid: ``start`` (cells + 1) and ``members``, each triangle listed in every bucket
    (x * width + y) of its cell range ``c_lo``..``c_hi``, each bucket's triangles in increasing order.

    A counting sort of the (triangle, bucket) pairs by bucket, pairs taken triangle by triangle: the order a
    stable sort of those pairs by bucket gives.
    """
    count = np.zeros(cells, dtype=np.int64)
    for t in range(len(c_lo)):
        for x in range(c_lo[t, 0], c_hi[t, 0] + 1):
            for y in range(c_lo[t, 1], c_hi[t, 1] + 1):
                count[x * width + y] += 1
    start = np.zeros(cells + 1, dtype=np.int64)
    for b in range(cells):
        start[b + 1] = start[b] + count[b]
    place = start[:-1].copy()
    members = np.empty(start[cells], dtype=np.int64)
    for t in range(len(c_lo)):
        for x in range(c_lo[t, 0], c_hi[t, 0] + 1):
            for y in range(c_lo[t, 1], c_hi[t, 1] + 1):
                b = x * width + y
                members[place[b]] = t
                place[b] += 1
    return start, members
