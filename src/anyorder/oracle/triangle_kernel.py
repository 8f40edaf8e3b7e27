"""The pair loop of :meth:`~anyorder.oracle.triangle_grid.TriangleGrid.covering`, compiled with numba.

Each query point inside the grid is tested against the triangles of its bucket
(or sub-cell) in the bucket's order: first the triangle's widened xy box, then
its barycentric coordinates, with the same floating-point operations in the
same order as the array version this replaces (no fast-math, so the same bits).
:func:`covering_pairs` lists every (point, triangle, height) found, by point;
:func:`grid_envelope` finds each point's bucket itself and keeps only its
highest (or lowest) height and its triangle, the first of equal ones, without
listing the pairs; :func:`fresh_envelope` does the same for a triangle set
asked once, building the grid's numbers and bucket index in the same pass.
Settling's two per-pose loops over sample points live here too:
:func:`points_in_box` (a support's points under the item) and
:func:`facing_samples` (the item's points next to a face turned down).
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


@njit(cache=True, nogil=True)
def fresh_envelope(triangles, xs, ys, eps, highest, max_cells_per_axis):  # pragma: no cover
    """The heights :meth:`~anyorder.oracle.triangle_grid.TriangleGrid.envelope` gives on the first query of a grid
    built for ``triangles`` (T, 3, 3), in one compiled pass: the grid's numbers (origin, cell, shape, cell ranges,
    widened boxes, triangle terms) with the same floating-point operations, its bucket index by the same counting
    sort, and each point tested against its bucket's triangles in their order.  For a triangle set asked once (an
    item at one pose of many settling tries), where building the grid in arrays costs more than the query."""
    n = triangles.shape[0]
    heights = np.full(len(xs), np.nan)
    if n == 0:
        return heights
    lo = np.empty((n, 2))
    hi = np.empty((n, 2))
    extent = np.empty(n)
    for t in range(n):
        for d in range(2):
            first, second, third = triangles[t, 0, d], triangles[t, 1, d], triangles[t, 2, d]
            lo[t, d] = min(min(first, second), third)
            hi[t, d] = max(max(first, second), third)
        extent[t] = max(hi[t, 0] - lo[t, 0], hi[t, 1] - lo[t, 1])
    origin_x, origin_y = lo[0, 0], lo[0, 1]
    top_x, top_y = hi[0, 0], hi[0, 1]
    for t in range(1, n):
        origin_x = min(origin_x, lo[t, 0])
        origin_y = min(origin_y, lo[t, 1])
        top_x = max(top_x, hi[t, 0])
        top_y = max(top_y, hi[t, 1])
    span_x = max(top_x - origin_x, 1e-9)
    span_y = max(top_y - origin_y, 1e-9)
    # numba's median selects the middle value(s) and halves their sum, as numpy's does
    cell = max(np.median(extent), max(span_x, span_y) / max_cells_per_axis, 1e-6)
    shape_x = max(np.int64(np.ceil(span_x / cell)), 1)
    shape_y = max(np.int64(np.ceil(span_y / cell)), 1)
    c_lo = np.empty((n, 2), dtype=np.int64)
    c_hi = np.empty((n, 2), dtype=np.int64)
    rows = np.empty((n, 14))
    for t in range(n):
        c_lo[t, 0] = min(max(np.int64(np.floor((lo[t, 0] - origin_x) / cell)), 0), shape_x - 1)
        c_lo[t, 1] = min(max(np.int64(np.floor((lo[t, 1] - origin_y) / cell)), 0), shape_y - 1)
        c_hi[t, 0] = min(max(np.int64(np.floor((hi[t, 0] - origin_x) / cell)), 0), shape_x - 1)
        c_hi[t, 1] = min(max(np.int64(np.floor((hi[t, 1] - origin_y) / cell)), 0), shape_y - 1)
        ax, ay, az = triangles[t, 0, 0], triangles[t, 0, 1], triangles[t, 0, 2]
        v0x, v0y = triangles[t, 1, 0] - ax, triangles[t, 1, 1] - ay
        v1x, v1y = triangles[t, 2, 0] - ax, triangles[t, 2, 1] - ay
        det = v0x * v1y - v1x * v0y
        widen = 1e-6 * extent[t] + 1e-6 * cell
        if abs(det) < 1e-6 * (extent[t] * extent[t]):  # numpy's square of the extent
            rows[t, 0], rows[t, 1], rows[t, 2], rows[t, 3] = -np.inf, -np.inf, np.inf, np.inf
        else:
            rows[t, 0], rows[t, 1] = lo[t, 0] - widen, lo[t, 1] - widen
            rows[t, 2], rows[t, 3] = hi[t, 0] + widen, hi[t, 1] + widen
        rows[t, 4], rows[t, 5], rows[t, 6] = ax, ay, az
        rows[t, 7], rows[t, 8], rows[t, 9], rows[t, 10] = v0x, v0y, v1x, v1y
        rows[t, 11] = det
        rows[t, 12] = triangles[t, 1, 2] - az
        rows[t, 13] = triangles[t, 2, 2] - az
    start, members = bucket_members(c_lo, c_hi, shape_y, shape_x * shape_y)
    grid_envelope(xs, ys, origin_x, origin_y, cell, shape_x, shape_y, start, members, 0, rows, eps, highest, heights,
                  np.full(len(xs), -1, dtype=np.int64))
    return heights


@njit(cache=True, nogil=True, inline="always")
def _point_bucket(px, py, origin_x, origin_y, cell, shape_x, shape_y, sub):  # pragma: no cover
    """The bucket of a point (with ``sub`` > 0 its sub-cell of the finer index), -1 outside the grid: the
    floating-point operations of ``TriangleGrid._buckets`` and ``_sub``."""
    if not (px >= origin_x - 1e-12 and px <= origin_x + shape_x * cell + 1e-12
            and py >= origin_y - 1e-12 and py <= origin_y + shape_y * cell + 1e-12):
        return -1
    qx = (px - origin_x) / cell
    qy = (py - origin_y) / cell
    bx = min(max(np.int64(np.floor(qx)), 0), shape_x - 1)
    by = min(max(np.int64(np.floor(qy)), 0), shape_y - 1)
    b = bx * shape_y + by
    if sub > 0:
        sx = _sub_cell(px, origin_x, cell, bx, sub)
        sy = _sub_cell(py, origin_y, cell, by, sub)
        b = b * (sub * sub) + sx * sub + sy
    return b


@njit(cache=True, nogil=True)
def grid_envelope(xs, ys, origin_x, origin_y, cell, shape_x, shape_y, start, members, sub, rows, eps, highest,
                  heights, best):  # pragma: no cover
    """Each point's highest (lowest) height and its triangle, the first of its pairs (in :func:`covering_pairs`'
    order) with the greatest (least) height, a nan height losing to any other (where every pair's height is nan,
    the first pair's), with the points' buckets found here, the same floating-point operations as
    :meth:`~anyorder.oracle.triangle_grid.TriangleGrid._buckets` (and, with ``sub``, ``_sub``: the finer
    index's sub-cells, ``sub`` per side): fills ``heights`` and ``best`` and returns how many points lie inside
    the grid."""
    one_eps = 1.0 + eps
    inside = 0
    for p in range(len(xs)):
        px, py = xs[p], ys[p]
        b = _point_bucket(px, py, origin_x, origin_y, cell, shape_x, shape_y, sub)
        if b < 0:
            continue
        inside += 1
        found = -1
        value = np.nan
        for s in range(start[b], start[b + 1]):
            t = members[s]
            hit, z = _pair_height(px, py, rows[t], eps, one_eps)
            if not hit:
                continue
            if found == -1 or (z == z and (value != value or (z > value if highest else z < value))):
                value = z
                found = t
        if found != -1:
            heights[p] = value
            best[p] = found
    return inside


@njit(cache=True, nogil=True, inline="always")
def _sub_cell(value, origin, cell, index, sub):  # pragma: no cover
    """``TriangleGrid._sub`` of one coordinate: the sub-cell (0..sub - 1) of ``value`` within cell ``index``."""
    frac = min(max((value - origin) / cell - index, -1.0), 2.0)
    return min(max(np.int64(np.floor(frac * sub)), 0), sub - 1)


@njit(cache=True, nogil=True)
def _fine_pass(c_lo, c_hi, boxes, origin_x, origin_y, cell, width, sub, count, place, members):  # pragma: no cover
    """One pass over every (triangle, sub-cell) pair of the finer index, triangle by triangle: counts them
    (``members`` empty) or puts each triangle at its sub-cell's next place."""
    fill = len(members) > 0
    for t in range(len(c_lo)):
        for x in range(c_lo[t, 0], c_hi[t, 0] + 1):
            lo_x = _sub_cell(boxes[t, 0], origin_x, cell, x, sub)
            hi_x = _sub_cell(boxes[t, 2], origin_x, cell, x, sub)
            for y in range(c_lo[t, 1], c_hi[t, 1] + 1):
                lo_y = _sub_cell(boxes[t, 1], origin_y, cell, y, sub)
                hi_y = _sub_cell(boxes[t, 3], origin_y, cell, y, sub)
                base = (x * width + y) * (sub * sub)
                for sx in range(lo_x, hi_x + 1):
                    for sy in range(lo_y, hi_y + 1):
                        key = base + sx * sub + sy
                        if fill:
                            members[place[key]] = t
                            place[key] += 1
                        else:
                            count[key] += 1


@njit(cache=True, nogil=True)
def fine_members(c_lo, c_hi, boxes, origin_x, origin_y, cell, width, keys, sub):  # pragma: no cover
    """The finer index of a grid (:meth:`~anyorder.oracle.triangle_grid.TriangleGrid._fine_index`): each
    bucket ``x * width + y`` of every triangle's cell range split into ``sub`` x ``sub`` sub-cells, the triangle
    listed in those its widened box ``boxes`` (x low, y low, x high, y high) meets, with the floating-point
    operations of ``TriangleGrid._sub``.  ``start`` has ``keys + 1`` entries, and each sub-cell's triangles
    come in increasing order (a counting sort by sub-cell: the order of a stable sort).
    """
    count = np.zeros(keys, dtype=np.int64)
    _fine_pass(c_lo, c_hi, boxes, origin_x, origin_y, cell, width, sub, count, count, np.empty(0, dtype=np.int64))
    start = np.zeros(keys + 1, dtype=np.int64)
    for k in range(keys):
        start[k + 1] = start[k] + count[k]
    members = np.empty(start[keys], dtype=np.int64)
    _fine_pass(c_lo, c_hi, boxes, origin_x, origin_y, cell, width, sub, count, start[:-1].copy(), members)
    return start, members


@njit(cache=True, nogil=True)
def grid_crossings(xs, ys, zs, origin_x, origin_y, cell, shape_x, shape_y, start, members, sub, rows,
                   eps):  # pragma: no cover
    """Per point, how many of the triangles :func:`covering_pairs` pairs it with lie above it (height greater
    than ``zs``), the points' buckets (and with ``sub`` their sub-cells) found as in :func:`grid_envelope`; the
    count of a vertical ray's crossings, whatever order the pairs come in."""
    one_eps = 1.0 + eps
    counts = np.zeros(len(xs), dtype=np.int64)
    for p in range(len(xs)):
        px, py = xs[p], ys[p]
        b = _point_bucket(px, py, origin_x, origin_y, cell, shape_x, shape_y, sub)
        if b < 0:
            continue
        for s in range(start[b], start[b + 1]):
            hit, z = _pair_height(px, py, rows[members[s]], eps, one_eps)
            if hit and z > zs[p]:
                counts[p] += 1
    return counts


@njit(cache=True, nogil=True)
def points_in_box(points, by_x, xs, lo_x, lo_y, hi_x, hi_y, hi_z):  # pragma: no cover
    """The rows of ``points`` (N, 3) with ``lo_x <= x <= hi_x``, ``lo_y <= y <= hi_y`` and ``z <= hi_z``, in their
    own order (the comparisons of ``settle._upper_within``).

    ``by_x`` is the rows' order by x and ``xs`` their x in that order.  When the x bounds hold a small run of that
    order, the run is sorted back and tested; otherwise (an item over most of its support, the usual case) every row
    is tested in turn, which costs less than sorting the run and finds the same rows in the same order."""
    first = np.searchsorted(xs, lo_x, side="left")
    last = np.searchsorted(xs, hi_x, side="right")
    out = np.empty((last - first, 3))
    n = 0
    if 16 * (last - first) < len(points):
        for index in np.sort(by_x[first:last]):
            y, z = points[index, 1], points[index, 2]
            if y >= lo_y and y <= hi_y and z <= hi_z:
                out[n, 0], out[n, 1], out[n, 2] = points[index, 0], y, z
                n += 1
        return out[:n]
    for index in range(len(points)):
        x, y, z = points[index, 0], points[index, 1], points[index, 2]
        if x >= lo_x and x <= hi_x and y >= lo_y and y <= hi_y and z <= hi_z:
            out[n, 0], out[n, 1], out[n, 2] = x, y, z
            n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def facing_samples(faces, vertex_count, owner, normal_z, down, threshold):  # pragma: no cover
    """Which sample points lie next to a face turned down (``down``: some incident face's normal z below
    ``threshold``) or up (above ``-threshold``), for ``settle._facing``: each vertex's least (greatest) normal z over
    its faces, as ``np.minimum.at`` (``np.maximum.at``) finds it (a nan propagates), then each point's two owner
    vertices."""
    per_vertex = np.full(vertex_count, np.inf if down else -np.inf)
    for f in range(faces.shape[0]):
        value = normal_z[f]
        for corner in range(3):
            v = faces[f, corner]
            current = per_vertex[v]
            if current == current and (value != value or (value < current if down else value > current)):
                per_vertex[v] = value
    result = np.empty(owner.shape[0], dtype=np.bool_)
    for p in range(owner.shape[0]):
        a, b = per_vertex[owner[p, 0]], per_vertex[owner[p, 1]]
        if down:
            result[p] = a < threshold or b < threshold
        else:
            result[p] = a > -threshold or b > -threshold
    return result
