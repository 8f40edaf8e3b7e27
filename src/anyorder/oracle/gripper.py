"""The robot's gripper: its shape while holding an item, and where it can grasp.

Two kinds, all dimensions in metres and configurable:

* ``"suction"``: a vertical cylinder of radius ``cup_radius`` rising ``length``
  above the grasp point, which lies on a near-horizontal patch of the item's top
  surface;
* ``"parallel-jaw"``: two box fingers (``finger_width`` x ``finger_thickness``
  x ``finger_length``) closing horizontally on the item across its narrowest
  horizontal width (at most ``max_opening``), a palm box of height
  ``palm_height`` above them and a wrist cylinder (``wrist_radius``, ``length``)
  above the palm.

A grasp is an array: ``(3,)`` -- the grasp point -- for suction; ``(4,)`` --
the point and the yaw of the closing direction -- for the parallel jaw.  The
parallel jaw's grasp point is midway between the fingertips' lower ends.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from anyorder.errors import InputError
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.geometry import surface_heights

KINDS = ("suction", "parallel-jaw")
_SECTIONS = 24


@dataclass(frozen=True)
class Gripper:
    """A gripper's kind and dimensions (metres).

    Attributes
    ----------
    kind : {"suction", "parallel-jaw"}
    cup_radius : float
        Suction: radius of the cup and of the cylinder above it.
    length : float
        Suction: height of the cylinder above the grasp point; parallel jaw:
        height of the wrist above the palm.
    max_tilt_degrees : float
        Suction: largest angle between the surface normal and the vertical.
    seal_tolerance : float
        Suction: the surface under the cup rim must lie within this height band.
    finger_width, finger_thickness, finger_length : float
        Parallel jaw: each finger's size across, along the closing direction,
        and vertically.
    max_opening : float
        Parallel jaw: widest item it can close on.
    palm_height : float
        Parallel jaw: height of the palm box above the fingers.
    wrist_radius : float
        Parallel jaw: radius of the wrist cylinder above the palm.

    Examples
    --------
    >>> Gripper().kind
    'suction'
    >>> Gripper("parallel-jaw", max_opening=0.08).max_opening
    0.08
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

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"unknown gripper kind {self.kind!r}; expected one of: {', '.join(KINDS)}")
        for name, value in asdict(self).items():
            if name == "kind":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"gripper {name} must be a number, got {value!r}")
            if value <= 0 and name != "max_tilt_degrees":
                raise InputError(f"gripper {name} must be positive, got {value!r}")
        if not 0 <= self.max_tilt_degrees < 90:
            raise InputError(f"gripper max_tilt_degrees must be in [0, 90), got {self.max_tilt_degrees!r}")

    def to_json(self) -> dict[str, Any]:
        """All fields as a JSON object."""
        return asdict(self)

    @staticmethod
    def from_json(data: Any) -> Gripper:
        """Inverse of :meth:`to_json`; missing fields take their defaults.

        Examples
        --------
        >>> Gripper.from_json({"kind": "parallel-jaw", "finger_length": 0.04}).finger_length
        0.04
        """
        if not isinstance(data, dict):
            raise InputError("a gripper must be a JSON object")
        known = set(Gripper.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"unknown gripper key {unknown[0]!r} (allowed: {', '.join(sorted(known))})")
        return Gripper(**data)


# --- shapes ---------------------------------------------------------------------


def _vertical_cylinder(radius: float, z0: float, z1: float, x: float, y: float) -> trimesh.Trimesh:
    cyl = trimesh.creation.cylinder(radius=radius, height=z1 - z0, sections=_SECTIONS)
    cyl.apply_translation([x, y, (z0 + z1) / 2])
    return cyl


def _oriented_box(extents: tuple[float, float, float], centre: np.ndarray, yaw: float) -> trimesh.Trimesh:
    transform = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
    transform[:3, 3] = centre
    return trimesh.creation.box(extents=extents, transform=transform)


def _span(points_xy: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    proj = points_xy @ direction
    return float(proj.min()), float(proj.max())


def _narrowest_yaws(body: PlacedBody) -> list[tuple[float, float]]:
    """(width, yaw) of closing directions normal to the footprint hull's edges, narrowest first."""
    xy = np.asarray(body.mesh.vertices)[:, :2]
    try:
        hull = ConvexHull(xy)
        corners = xy[hull.vertices]
    except QhullError:
        corners = xy
    edges = np.roll(corners, -1, axis=0) - corners
    out: dict[float, float] = {}
    for edge in edges:
        if np.hypot(*edge) < 1e-12:
            continue
        yaw = (math.atan2(edge[1], edge[0]) + math.pi / 2) % math.pi
        lo, hi = _span(corners, np.array([math.cos(yaw), math.sin(yaw)]))
        out[round(yaw, 9)] = hi - lo
    return sorted(((w, y) for y, w in out.items()), key=lambda wy: (round(wy[0], 9), wy[1]))


def _jaw_frame(body: PlacedBody, yaw: float) -> tuple[float, float, float]:
    """Opening width and the centre, along and across the closing direction."""
    xy = np.asarray(body.mesh.vertices)[:, :2]
    d = np.array([math.cos(yaw), math.sin(yaw)])
    lo, hi = _span(xy, d)
    across = np.array([-d[1], d[0]])
    a_lo, a_hi = _span(xy, across)
    centre_across = float(np.clip(np.asarray(body.com)[:2] @ across, a_lo, a_hi))
    return hi - lo, (lo + hi) / 2, centre_across


def gripper_mesh(gripper: Gripper, body: PlacedBody, grasp_point: np.ndarray) -> trimesh.Trimesh:
    """The gripper holding ``body`` at a grasp, in the container frame.

    Parameters
    ----------
    gripper : Gripper
    body : PlacedBody
        The held item at its placement.
    grasp_point : (3,) or (4,) float
        Suction: the point where the cup touches the item.  Parallel jaw:
        ``(x, y, z, yaw)``; the fingers close along ``yaw`` on the body's full
        width in that direction, their lower ends at height ``z``; with only
        ``(x, y, z)`` the narrowest direction is used.  For the jaw ``x, y``
        are recomputed from the body (midway between the fingers).

    Returns
    -------
    trimesh.Trimesh
        Closed pieces (cup; or fingers, palm and wrist) in one mesh.

    Raises
    ------
    InputError
        A grasp of the wrong shape, or an item wider than the jaw opens.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from anyorder.oracle.bodies import PlacedBody
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    >>> body = PlacedBody("b", box, 1.0, np.array([0.05, 0.05, 0.05]))
    >>> cup = gripper_mesh(Gripper(cup_radius=0.02, length=0.2), body, np.array([0.05, 0.05, 0.1]))
    >>> cup.bounds.round(6).tolist()
    [[0.03, 0.03, 0.1], [0.07, 0.07, 0.3]]
    """
    grasp = np.asarray(grasp_point, dtype=float).ravel()
    if not np.all(np.isfinite(grasp)):
        raise InputError("a grasp must be finite")
    if gripper.kind == "suction":
        if grasp.shape != (3,):
            raise InputError(f"a suction grasp is a (3,) point, got shape {grasp.shape}")
        x, y, z = grasp
        return _vertical_cylinder(gripper.cup_radius, z, z + gripper.length, x, y)
    if grasp.shape == (3,):
        narrowest = _narrowest_yaws(body)
        yaw = narrowest[0][1] if narrowest else 0.0
    elif grasp.shape == (4,):
        yaw = float(grasp[3])
    else:
        raise InputError(f"a parallel-jaw grasp is (x, y, z, yaw), got shape {grasp.shape}")
    z = float(grasp[2])
    opening, along, across = _jaw_frame(body, yaw)
    if opening > gripper.max_opening + 1e-9:
        raise InputError(f"{body.id} is {opening:.4f} m wide across the grasp; the jaw opens {gripper.max_opening} m")
    d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    a = np.array([-d[1], d[0], 0.0])
    centre = along * d + across * a
    t, w, fl = gripper.finger_thickness, gripper.finger_width, gripper.finger_length
    pieces = []
    for sign in (-1.0, 1.0):
        c = centre + sign * (opening / 2 + t / 2) * d + np.array([0.0, 0.0, z + fl / 2])
        pieces.append(_oriented_box((t, w, fl), c, yaw))
    palm_z = z + fl
    palm_centre = centre + np.array([0.0, 0.0, palm_z + gripper.palm_height / 2])
    pieces.append(_oriented_box((opening + 2 * t, w, gripper.palm_height), palm_centre, yaw))
    top = palm_z + gripper.palm_height
    pieces.append(_vertical_cylinder(gripper.wrist_radius, top, top + gripper.length, centre[0], centre[1]))
    return trimesh.util.concatenate(pieces)


# --- grasps ---------------------------------------------------------------------


_RIMS_PER_QUERY = 8  # suction: the rims of this many candidate points are asked in one height query


def grasp_candidates(gripper: Gripper, body: PlacedBody, limit: int = 8) -> list[np.ndarray]:
    """Grasps of ``body`` for this gripper, best first.

    Suction: points of the top surface (found by casting vertical rays from
    above) whose normal is within ``max_tilt_degrees`` of vertical and where the
    surface under the whole cup rim lies within ``seal_tolerance``; ordered by
    horizontal distance from the centre of mass, the cup raised to the highest
    point under its rim.  Parallel jaw: one vertical grasp per closing
    direction narrower than ``max_opening``, narrowest first.

    Parameters
    ----------
    gripper : Gripper
    body : PlacedBody
    limit : int
        At most this many.

    Returns
    -------
    list of (3,) or (4,) float
        Empty when the item cannot be grasped.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from anyorder.oracle.bodies import PlacedBody
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.06, 0.04]])
    >>> body = PlacedBody("b", box, 1.0, np.array([0.05, 0.03, 0.02]))
    >>> grasp_candidates(Gripper(), body)[0].round(6).tolist()
    [0.05, 0.03, 0.04]
    >>> g = grasp_candidates(Gripper("parallel-jaw"), body)[0]
    >>> round(float(g[2]), 6), round(float(np.degrees(g[3])), 3)
    (0.01, 90.0)
    """
    if gripper.kind == "suction":
        return _suction_candidates(gripper, body, limit)
    return _jaw_candidates(gripper, body, limit)


def suction_points(gripper: Gripper, body: PlacedBody) -> np.ndarray:
    """The (x, y) points a suction cup is tried at on a body: a half-radius grid and the centre of mass, nearest first.

    Examples
    --------
    >>> import trimesh
    >>> from anyorder.oracle.bodies import PlacedBody
    >>> body = PlacedBody("b", trimesh.creation.box((0.1, 0.1, 0.1)), 1.0, np.zeros(3))
    >>> suction_points(Gripper(), body)[0].tolist()
    [0.0, 0.0]
    """
    lo, hi = np.asarray(body.mesh.bounds)[:, :2]
    centre = np.asarray(body.com, dtype=float)[:2]
    step = gripper.cup_radius / 2
    xs = np.arange(lo[0] + gripper.cup_radius, hi[0] - gripper.cup_radius + 1e-12, step)
    ys = np.arange(lo[1] + gripper.cup_radius, hi[1] - gripper.cup_radius + 1e-12, step)
    grid = np.array([[x, y] for x in xs for y in ys] + [list(centre)])
    return grid[np.argsort(np.hypot(*(grid - centre).T), kind="stable")]


def _suction_candidates(gripper: Gripper, body: PlacedBody, limit: int) -> list[np.ndarray]:
    mesh = body.mesh
    grid = suction_points(gripper, body)
    heights, faces = surface_heights(mesh, grid, side="top", return_faces=True)
    normals = np.asarray(mesh.face_normals)
    min_nz = math.cos(math.radians(gripper.max_tilt_degrees))
    angles = np.linspace(0, 2 * math.pi, 12, endpoint=False)
    rim = gripper.cup_radius * np.c_[np.cos(angles), np.sin(angles)]
    tried: list[tuple[np.ndarray, float]] = []
    seen: set[tuple[float, float]] = set()
    # the points on a face within the tilt (the same comparisons, on every point at once), then the first of each
    # position to 1e-9 (Python's round of the same floats)
    upright = np.nonzero((faces >= 0) & ~(normals[np.maximum(faces, 0), 2] < min_nz))[0]
    for k, (x, y), height in zip(upright.tolist(), grid[upright].tolist(), heights[upright].tolist()):
        key = (round(x, 9), round(y, 9))
        if key not in seen:
            seen.add(key)
            tried.append((grid[k], height))
    out: list[np.ndarray] = []
    for first in range(0, len(tried), _RIMS_PER_QUERY):
        # the rims of a few points in one query (each point's heights are its own, whatever is asked with it)
        chunk = tried[first : first + _RIMS_PER_QUERY]
        unders = surface_heights(mesh, np.concatenate([point + rim for point, _ in chunk]), side="top")
        for (point, height), under in zip(chunk, unders.reshape(len(chunk), len(rim))):
            if np.any(np.isnan(under)):
                continue
            band = np.r_[under, height]
            if band.max() - band.min() > gripper.seal_tolerance:
                continue
            out.append(np.array([point[0], point[1], float(band.max())]))
            if len(out) >= limit:
                return out
    return out


def _jaw_candidates(gripper: Gripper, body: PlacedBody, limit: int) -> list[np.ndarray]:
    bounds = np.asarray(body.mesh.bounds)
    z = max(float(bounds[0, 2]), float(bounds[1, 2]) - gripper.finger_length / 2)
    out = []
    for width, yaw in _narrowest_yaws(body):
        if width > gripper.max_opening + 1e-9:
            break
        _, along, across = _jaw_frame(body, yaw)
        d = np.array([math.cos(yaw), math.sin(yaw)])
        centre = along * d + across * np.array([-d[1], d[0]])
        out.append(np.array([centre[0], centre[1], z, yaw]))
        if len(out) >= limit:
            break
    return out
