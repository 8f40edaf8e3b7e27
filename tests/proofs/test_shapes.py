"""The checker's own surface heights, at the edge cases its loading sweep meets."""

from __future__ import annotations

import numpy as np
import trimesh

from anyorder.proofs.shapes import surface_heights


def test_a_point_inside_a_triangles_box_but_off_the_triangle_has_no_height() -> None:
    # One triangle over the lower-left half of the unit square: (0.9, 0.9) lies in its bounding box, not on it.
    mesh = trimesh.Trimesh(np.array([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0]]), np.array([[0, 1, 2]]), process=False)
    heights, faces = surface_heights(mesh, np.array([[0.9, 0.9]]), return_faces=True)
    assert np.isnan(heights[0]) and faces[0] == -1
    both = surface_heights(mesh, np.array([[0.9, 0.9], [0.2, 0.2]]))
    assert np.isnan(both[0]) and both[1] == 1.0
