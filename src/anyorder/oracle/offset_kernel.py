"""The near-triangle test of a sweep's one-off hierarchies (:meth:`~anyorder.oracle.offset.OffsetShape.model_near`),
compiled with numba.

Two triangles meet only where their boxes do.  :func:`boxes_near` keeps each of a shape's triangle boxes that comes
within a slack of some box of the other shape's triangles: the other shape's boxes, widened by the slack, mark the
cells of a coarse grid over the region both shapes' boxes share, and a triangle is kept when a cell under its box is
marked.  Two boxes that overlap share a point, and the point's cell lies under both (the cell of a coordinate is
monotone in it, so every point of a box falls in the cells between those of its corners), so no triangle near the
other shape is left out; a kept triangle may still be far (a cell is coarser than a box).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Cells per axis of the grid the other shape's boxes mark.
GRID_CELLS = 24


@njit(cache=True, nogil=True, inline="always")
def _cell(value, origin, size, cells):  # pragma: no cover
    """The cell (0 .. cells - 1) of a coordinate, clipped at the grid's ends."""
    index = np.int64(np.floor((value - origin) / size))
    return min(max(index, 0), cells - 1)


@njit(cache=True, nogil=True)
def boxes_near(low, high, other_low, other_high, slack, cells):  # pragma: no cover
    """Which boxes ``[low[k], high[k]]`` (K, 3) come within ``slack`` of some box of ``other_low`` / ``other_high``
    (M, 3) in every coordinate: a superset of them (see the module docstring), as a boolean mask."""
    k_count, m_count = low.shape[0], other_low.shape[0]
    keep = np.zeros(k_count, dtype=np.bool_)
    if k_count == 0 or m_count == 0:
        return keep
    # the region both sets of boxes share, the other's widened by the slack
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        a_lo, a_hi = low[0, d], high[0, d]
        for k in range(1, k_count):
            a_lo = min(a_lo, low[k, d])
            a_hi = max(a_hi, high[k, d])
        b_lo, b_hi = other_low[0, d], other_high[0, d]
        for m in range(1, m_count):
            b_lo = min(b_lo, other_low[m, d])
            b_hi = max(b_hi, other_high[m, d])
        lo[d] = max(a_lo, b_lo - slack)
        hi[d] = min(a_hi, b_hi + slack)
        if lo[d] > hi[d]:
            return keep
    size = np.empty(3)
    for d in range(3):
        size[d] = max((hi[d] - lo[d]) / cells, 1e-12)
    marked = np.zeros((cells, cells, cells), dtype=np.bool_)
    for m in range(m_count):
        outside = False
        for d in range(3):
            if other_low[m, d] - slack > hi[d] or other_high[m, d] + slack < lo[d]:
                outside = True
        if outside:
            continue
        x0, x1 = _cell(other_low[m, 0] - slack, lo[0], size[0], cells), _cell(other_high[m, 0] + slack, lo[0], size[0], cells)
        y0, y1 = _cell(other_low[m, 1] - slack, lo[1], size[1], cells), _cell(other_high[m, 1] + slack, lo[1], size[1], cells)
        z0, z1 = _cell(other_low[m, 2] - slack, lo[2], size[2], cells), _cell(other_high[m, 2] + slack, lo[2], size[2], cells)
        for x in range(x0, x1 + 1):
            for y in range(y0, y1 + 1):
                for z in range(z0, z1 + 1):
                    marked[x, y, z] = True
    for k in range(k_count):
        outside = False
        for d in range(3):
            if low[k, d] > hi[d] or high[k, d] < lo[d]:
                outside = True
        if outside:
            continue
        x0, x1 = _cell(low[k, 0], lo[0], size[0], cells), _cell(high[k, 0], lo[0], size[0], cells)
        y0, y1 = _cell(low[k, 1], lo[1], size[1], cells), _cell(high[k, 1], lo[1], size[1], cells)
        z0, z1 = _cell(low[k, 2], lo[2], size[2], cells), _cell(high[k, 2], lo[2], size[2], cells)
        found = False
        for x in range(x0, x1 + 1):
            for y in range(y0, y1 + 1):
                for z in range(z0, z1 + 1):
                    if marked[x, y, z]:
                        found = True
                        break
                if found:
                    break
            if found:
                break
        keep[k] = found
    return keep
