"""Poses in the user's own frame: the transform a robot applies to the mesh it was given.

Internally every item lives in a *local frame*: its mesh scaled to metres and
moved so that the centre of mass is the origin (see
:mod:`anyorder.oracle.geometry`).  A :class:`MeshFrame` records how the file
the user gave relates to that frame::

    local point = scale * file point - offset

so a pose ``(R, t)`` of the local frame becomes, for the file's own
coordinates (scaled to metres), ``(R, t - R @ offset)``.  :func:`user_matrix`
does that, and :func:`pose_record` writes a matrix as the three forms every
output carries: the 4 x 4 matrix, the position (metres, container frame) and
the unit quaternion in **scalar-last** order ``[x, y, z, w]`` (scipy's
``Rotation.as_quat`` convention; ``w >= 0``).

Examples
--------
>>> import numpy as np
>>> frame = MeshFrame(unit="mm", scale=0.001, offset=(0.01, 0.0, 0.0))
>>> pose = np.eye(4); pose[:3, 3] = [0.1, 0.2, 0.3]
>>> user_matrix(pose, frame)[:3, 3].round(6).tolist()
[0.09, 0.2, 0.3]
>>> pose_record(pose)["quaternion_xyzw"]
[0.0, 0.0, 0.0, 1.0]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from anyorder.errors import InputError

UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}
QUATERNION_ORDER = "xyzw"


def unit_scale(unit: str) -> float:
    """Metres per ``unit`` (``"m"``, ``"cm"`` or ``"mm"``).

    Examples
    --------
    >>> unit_scale("mm")
    0.001
    """
    try:
        return UNITS[unit]
    except (KeyError, TypeError):
        raise InputError(f"unknown unit {unit!r} (expected one of {', '.join(UNITS)})") from None


@dataclass(frozen=True)
class MeshFrame:
    """How the user's mesh file relates to the item's local frame.

    Attributes
    ----------
    unit : str
        The unit of the file's numbers (``"m"``, ``"cm"``, ``"mm"``).
    scale : float
        Metres per file unit.
    offset : tuple of float
        The local origin (centre of mass) in the file's frame scaled to metres.

    Examples
    --------
    >>> MeshFrame.from_json(MeshFrame("cm", 0.01, (0.0, 0.0, 0.05)).to_json())
    MeshFrame(unit='cm', scale=0.01, offset=(0.0, 0.0, 0.05))
    """

    unit: str = "m"
    scale: float = 1.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def to_json(self) -> dict[str, Any]:
        """``{"unit", "scale", "offset"}``."""
        return {"unit": self.unit, "scale": self.scale, "offset": [float(c) for c in self.offset]}

    @staticmethod
    def from_json(data: Any) -> MeshFrame:
        """Read :meth:`to_json` output; a missing entry is the identity frame in metres."""
        if data is None:
            return MeshFrame()
        try:
            offset = tuple(float(c) for c in data["offset"])
            frame = MeshFrame(str(data["unit"]), float(data["scale"]), offset)  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError):
            raise InputError(f"a mesh frame must be {{unit, scale, offset[3]}}, got {data!r}") from None
        if len(offset) != 3 or not np.all(np.isfinite(offset)) or not (np.isfinite(frame.scale) and frame.scale > 0):
            raise InputError(f"a mesh frame must be {{unit, scale, offset[3]}}, got {data!r}")
        return frame


def user_matrix(pose: Any, frame: MeshFrame) -> np.ndarray:
    """(4, 4) float: the pose of the user's mesh file (scaled to metres) in the container.

    Parameters
    ----------
    pose : Pose or (4, 4) array
        The local frame's pose, as plans and certificates store it.
    frame : MeshFrame

    Examples
    --------
    >>> float(user_matrix(np.eye(4), MeshFrame(offset=(0.0, 0.0, 0.02)))[2, 3])
    -0.02
    """
    matrix = np.array(pose.matrix() if hasattr(pose, "matrix") else pose, dtype=float)
    matrix[:3, 3] = matrix[:3, 3] - matrix[:3, :3] @ np.asarray(frame.offset, dtype=float)
    return matrix + 0.0


def quaternion_xyzw(rotation: Sequence[Sequence[float]]) -> list[float]:
    """The unit quaternion ``[x, y, z, w]`` of a rotation matrix, ``w >= 0``.

    Examples
    --------
    >>> [round(q, 6) for q in quaternion_xyzw([[0, -1, 0], [1, 0, 0], [0, 0, 1]])]
    [0.0, 0.0, 0.707107, 0.707107]
    """
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_quat()
    if quat[3] < 0:
        quat = -quat
    return [round(float(q), 12) + 0.0 for q in quat]


def pose_record(matrix: Any) -> dict[str, Any]:
    """A pose as every output writes it: ``matrix``, ``position`` and ``quaternion_xyzw``.

    Examples
    --------
    >>> pose_record(np.eye(4))["position"]
    [0.0, 0.0, 0.0]
    """
    m = np.asarray(matrix, dtype=float)
    return {"matrix": [[float(v) + 0.0 for v in row] for row in m],
            "position": [float(v) + 0.0 for v in m[:3, 3]],
            "quaternion_xyzw": quaternion_xyzw(m[:3, :3])}


def matrix_from_record(record: Mapping[str, Any]) -> np.ndarray:
    """(4, 4) float from ``position`` and ``quaternion_xyzw`` (the inverse of :func:`pose_record`).

    Examples
    --------
    >>> matrix_from_record({"position": [1, 2, 3], "quaternion_xyzw": [0, 0, 0, 1]})[:3, 3].tolist()
    [1.0, 2.0, 3.0]
    """
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(np.asarray(record["quaternion_xyzw"], dtype=float)).as_matrix()
    m[:3, 3] = np.asarray(record["position"], dtype=float)
    return m


def placements(poses: Mapping[str, Any], frames: Mapping[str, MeshFrame]) -> dict[str, dict[str, Any]]:
    """Item id -> :func:`pose_record` of its user-frame pose (items without a frame: the local pose).

    Examples
    --------
    >>> placements({"a": np.eye(4)}, {"a": MeshFrame(offset=(0.0, 0.0, 0.01))})["a"]["position"]
    [0.0, 0.0, -0.01]
    """
    return {v: pose_record(user_matrix(p, frames.get(v, MeshFrame()))) for v, p in poses.items()}
