"""Bodies in the container's frame: what collision, loading and stability checks share.

Frame convention: the container's inner space is ``[0, L] x [0, W] x [0, H]``
(metres), the floor at ``z = 0``, gravity along ``-z``.  The top is open.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

GRAVITY = 9.81


@dataclass(frozen=True, eq=False)
class PlacedBody:
    """One item at its pose, in the container frame.

    Attributes
    ----------
    id : str
        The item id; reports name items by it.
    mesh : trimesh.Trimesh
        The item's surface in the container frame.
    mass : float
        Kilograms (positive).
    com : (3,) float
        Centre of mass in the container frame.
    local_mesh : trimesh.Trimesh or None
        The item's mesh in its own frame when the body was placed from one
        (``mesh`` is it moved by ``transform``): geometry that depends only on
        the mesh (collision hierarchies) is built once for it and moved.
    transform : (4, 4) float or None
        Local frame -> container frame, with ``local_mesh``.
    """

    id: str
    mesh: trimesh.Trimesh
    mass: float
    com: np.ndarray
    local_mesh: trimesh.Trimesh | None = None
    transform: np.ndarray | None = None

    @property
    def weight(self) -> np.ndarray:
        """(3,) float, the gravity force on the body in newtons."""
        return np.array([0.0, 0.0, -self.mass * GRAVITY])
