"""The gripper as the checker reads it from a certificate: its shape while holding an item, and grasp validity.

The certificate's ``gripper`` object names a kind and its dimensions (metres):

* ``"suction"``: a vertical cylinder of radius ``cup_radius`` rising ``length``
  above the grasp point ``(x, y, z)``.  Valid iff the item's top surface under
  the cup centre has its normal within ``max_tilt_degrees`` of vertical, and
  the top surface under the centre and under twelve points of the rim lies in
  the band ``[z - seal_tolerance, z]`` (the cup touches the surface and seals
  on it), within :data:`GRASP_TOLERANCE`.
* ``"parallel-jaw"``: two fingers (``finger_thickness`` along the closing
  direction, ``finger_width`` across, ``finger_length`` high) closing along
  yaw on the item's full width in that direction (at most ``max_opening``),
  their lower ends at ``z``; a palm box (``palm_height``) above them and a
  wrist cylinder (``wrist_radius``, ``length``) above the palm.  The grasp is
  ``(x, y, z, yaw)`` with ``(x, y)`` midway between the fingers.  Valid iff the
  point is that midpoint, the item is no wider than the opening, and on both
  sides the item's surface between the fingertips' heights reaches the finger,
  under the finger's width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import trimesh

from anyorder.errors import InputError
from anyorder.proofs.shapes import Body, surface_heights, surface_samples

GRASP_TOLERANCE = 0.001
FINGER_SAMPLING = 0.002
_SECTIONS = 24
KINDS = ("suction", "parallel-jaw")


@dataclass(frozen=True)
class GripperModel:
    """A gripper's kind and dimensions, as a certificate states them (metres, degrees).

    Examples
    --------
    >>> GripperModel.from_json({"kind": "suction", "cup_radius": 0.02}).cup_radius
    0.02
    """

    kind: str = "suction"
    cup_radius: float = 0.01
    length: float = 0.3
    max_tilt_degrees: float = 20.0
    seal_tolerance: float = 0.006
    finger_width: float = 0.02
    finger_thickness: float = 0.01
    finger_length: float = 0.06
    max_opening: float = 0.12
    palm_height: float = 0.03
    wrist_radius: float = 0.02

    @staticmethod
    def from_json(data: Any) -> GripperModel:
        """Read and validate; unknown keys, a bad kind or non-positive sizes raise :class:`InputError`."""
        if not isinstance(data, dict):
            raise InputError("a gripper must be a JSON object")
        known = {f.name for f in fields(GripperModel)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"unknown gripper key {unknown[0]!r}")
        if data.get("kind", "suction") not in KINDS:
            raise InputError(f"unknown gripper kind {data.get('kind')!r}")
        for name, value in data.items():
            if name == "kind":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"gripper {name} must be a number, got {value!r}")
            if value <= 0 and name != "max_tilt_degrees":
                raise InputError(f"gripper {name} must be positive, got {value!r}")
        if not 0 <= float(data.get("max_tilt_degrees", 20.0)) < 90:
            raise InputError("gripper max_tilt_degrees must be in [0, 90)")
        return GripperModel(**data)


def _cylinder(radius: float, z0: float, z1: float, x: float, y: float) -> trimesh.Trimesh:
    cyl = trimesh.creation.cylinder(radius=radius, height=z1 - z0, sections=_SECTIONS)
    cyl.apply_translation([x, y, (z0 + z1) / 2])
    return cyl


def _box(extents: tuple[float, float, float], centre: np.ndarray, yaw: float) -> trimesh.Trimesh:
    transform = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
    transform[:3, 3] = centre
    return trimesh.creation.box(extents=extents, transform=transform)


def _jaw_frame(body: Body, yaw: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    d = np.array([math.cos(yaw), math.sin(yaw)])
    proj = np.asarray(body.mesh.vertices)[:, :2] @ d
    return d, np.array([-d[1], d[0]]), float(proj.min()), float(proj.max())


def _grasp_array(gripper: GripperModel, grasp: Any) -> np.ndarray:
    try:
        g = np.asarray(grasp, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError("it is not a list of numbers") from None
    if not np.all(np.isfinite(g)):
        raise InputError("it is not finite")
    want = (3,) if gripper.kind == "suction" else (4,)
    if g.shape != want:
        raise InputError(f"a {gripper.kind} grasp has {want[0]} numbers, this one {g.size}")
    return g


def grasp_problem(gripper: GripperModel, body: Body, grasp: Any) -> str | None:
    """Why the gripper cannot hold ``body`` by this grasp, or None.

    Examples
    --------
    >>> box = Body("b", trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.06, 0.04]]), 1.0)
    >>> grasp_problem(GripperModel(), box, [0.05, 0.03, 0.04]) is None
    True
    >>> grasp_problem(GripperModel(), box, [0.05, 0.03, 0.24])
    'the cup at height 0.24 is not on the surface under it (at 0.04)'
    >>> grasp_problem(GripperModel("parallel-jaw"), box, [0.05, 0.03, 0.01, np.pi / 2]) is None
    True
    """
    try:
        g = _grasp_array(gripper, grasp)
    except InputError as exc:
        return f"the grasp is unusable: {exc}"
    tol = GRASP_TOLERANCE
    if gripper.kind == "suction":
        x, y, z = g
        centre = surface_heights(body.mesh, np.array([[x, y]]), "top", return_faces=True)
        height, face = float(centre[0][0]), int(centre[1][0])
        if face < 0:
            return f"the cup at ({x:.4f}, {y:.4f}) is not over the item"
        nz = float(np.asarray(body.mesh.face_normals)[face, 2])
        if nz < math.cos(math.radians(gripper.max_tilt_degrees)) - 1e-9:
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, nz))))
            return f"the surface under the cup is tilted {tilt:.1f} degrees (limit {gripper.max_tilt_degrees:g})"
        if not height - tol <= z <= height + gripper.seal_tolerance + tol:
            return f"the cup at height {z:.4g} is not on the surface under it (at {height:.4g})"
        angles = np.linspace(0, 2 * math.pi, 12, endpoint=False)
        rim = np.c_[x + gripper.cup_radius * np.cos(angles), y + gripper.cup_radius * np.sin(angles)]
        under = surface_heights(body.mesh, rim, "top")
        if np.any(np.isnan(under)) or np.any(under > z + tol) or np.any(under < z - gripper.seal_tolerance - tol):
            return "the cup rim does not seal on the surface"
        return None
    x, y, z, yaw = g
    d, across, lo, hi = _jaw_frame(body, yaw)
    if hi - lo > gripper.max_opening + 1e-9:
        return f"the item is {hi - lo:.4f} m wide across the grasp; the jaw opens {gripper.max_opening} m"
    if abs(float(np.array([x, y]) @ d) - (lo + hi) / 2) > tol:
        return "the grasp point is not midway between the fingers"
    c_across = float(np.array([x, y]) @ across)
    # The item's surface in the frame (along, across, up), sampled under the fingers' width and height.
    v = np.asarray(body.mesh.vertices)
    frame = np.c_[v[:, :2] @ d, v[:, :2] @ across, v[:, 2]]
    local = trimesh.Trimesh(frame, np.asarray(body.mesh.faces), process=False)
    half = gripper.finger_width / 2
    box_lo = np.array([lo - 1.0, c_across - half, z])
    box_hi = np.array([hi + 1.0, c_across + half, z + gripper.finger_length])
    points, _ = surface_samples(local, box_lo, box_hi, FINGER_SAMPLING)
    if len(points) == 0:
        return f"the fingers (heights {z:.4g} to {z + gripper.finger_length:.4g}) are beside no part of the item"
    for name, reach in (("near", points[:, 0] <= lo + tol), ("far", points[:, 0] >= hi - tol)):
        if not np.any(reach):
            return f"the {name} finger does not touch the item"
    return None


def gripper_shape(gripper: GripperModel, body: Body, grasp: Any) -> trimesh.Trimesh:
    """The gripper holding ``body`` at a (valid) grasp, in the container frame.

    Examples
    --------
    >>> box = Body("b", trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]), 1.0)
    >>> gripper_shape(GripperModel(cup_radius=0.02, length=0.2), box, [0.05, 0.05, 0.1]).bounds.round(6).tolist()
    [[0.03, 0.03, 0.1], [0.07, 0.07, 0.3]]
    """
    g = _grasp_array(gripper, grasp)
    if gripper.kind == "suction":
        return _cylinder(gripper.cup_radius, g[2], g[2] + gripper.length, g[0], g[1])
    x, y, z, yaw = g
    d, across, lo, hi = _jaw_frame(body, yaw)
    opening = hi - lo
    centre = np.r_[(lo + hi) / 2 * d + float(np.array([x, y]) @ across) * across, 0.0]
    d3 = np.r_[d, 0.0]
    t, w, fl = gripper.finger_thickness, gripper.finger_width, gripper.finger_length
    pieces = [_box((t, w, fl), centre + s * (opening / 2 + t / 2) * d3 + [0, 0, z + fl / 2], yaw) for s in (-1, 1)]
    palm = z + fl
    pieces.append(_box((opening + 2 * t, w, gripper.palm_height), centre + [0, 0, palm + gripper.palm_height / 2],
                       yaw))
    top = palm + gripper.palm_height
    pieces.append(_cylinder(gripper.wrist_radius, top, top + gripper.length, centre[0], centre[1]))
    return trimesh.util.concatenate(pieces)
