"""Run a certificate: arrivals in, placements out (what ``anyorder pack`` and :func:`anyorder.pack` use).

A :class:`CertificateRunner` reads a certificate's plans, policy tree and item
frames once; :meth:`~CertificateRunner.schedule` answers a whole NDOP order,
:meth:`~CertificateRunner.packer` starts a QOP session taking arrivals one by
one.  Each answer is a list of :class:`Placement` objects, the pose given for
the item's own mesh file (see :mod:`anyorder.poses`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from anyorder.errors import InputError
from anyorder.model import CDG, Container, Plan
from anyorder.poses import MeshFrame, pose_record, user_matrix


def axis_angle(rotation: Any) -> tuple[list[float], float]:
    """Unit axis and angle (radians) of a rotation matrix (no rotation: the z axis, angle 0).

    Examples
    --------
    >>> axis, angle = axis_angle([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    >>> axis, round(math.degrees(angle), 6)
    ([0.0, 0.0, 1.0], 90.0)
    """
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-9:
        return [0.0, 0.0, 1.0], 0.0
    axis = rotvec / angle
    if np.pi - angle < 1e-6 and axis[np.argmax(np.abs(axis))] < 0:
        axis = -axis  # a half turn about -a is one about a: report the axis whose largest component is positive
    return [round(float(a), 9) + 0.0 for a in axis], angle


@dataclass(frozen=True)
class Placement:
    """One thing to do: place an item at a pose, or hold it in the buffer.

    Attributes
    ----------
    action : {"place", "hold"}
    item : str
    matrix : (4, 4) list or None
        The pose of the item's own mesh file (scaled to metres) in the container frame.
    position : list of float or None
        Its translation, metres.
    quaternion_xyzw : list of float or None
        Its rotation, scalar-last, ``w >= 0``.
    local_pose : (4, 4) list or None
        The certificate's local-frame pose (centre of mass at the origin).
    grasp : list of float or None
        Where the gripper holds it (container frame), when the plan records one.
    slot : str or None
        An abstract plan (``"geometry": false``) has no placements: the item of
        the plan whose slot the item takes, and no pose.

    Examples
    --------
    >>> Placement("hold", "a").to_json()
    {'action': 'hold', 'item': 'a'}
    """

    action: str
    item: str
    matrix: list[list[float]] | None = None
    position: list[float] | None = None
    quaternion_xyzw: list[float] | None = None
    local_pose: list[list[float]] | None = None
    grasp: list[float] | None = None
    slot: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The object ``pack --json`` prints (with the rotation also as a matrix and as axis and angle)."""
        if self.action == "hold":
            return {"action": "hold", "item": self.item}
        if self.matrix is None:  # a slot of an abstract plan is no placement
            return {"action": "place", "item": self.item, "abstract": True, "slot": self.slot}
        assert self.matrix is not None
        rotation = [row[:3] for row in self.matrix[:3]]
        axis, angle = axis_angle(rotation)
        return {"action": "place", "item": self.item, "matrix": self.matrix, "position": self.position,
                "quaternion_xyzw": self.quaternion_xyzw, "rotation": rotation, "axis": axis,
                "angle_degrees": round(math.degrees(angle), 6), "local_pose": self.local_pose, "grasp": self.grasp}


class CertificateRunner:
    """A certificate's plans and policy, ready to answer arrivals.

    Parameters
    ----------
    data : dict
        A loaded certificate (``anyorder-certificate/1``).

    Raises
    ------
    InputError
        If its plans or item frames cannot be read.
    """

    def __init__(self, data: Mapping[str, Any]) -> None:
        from anyorder.proofs.certificate import pose_from_json

        self.data = data
        claim = data.get("claim") or {}
        self.kind = claim.get("kind")
        self.buffer = int(claim.get("buffer") or 0)
        self.classes = claim.get("classes")
        self.abstract = data.get("geometry") is not True
        try:
            self.items = [str(i["id"]) for i in data["items"]]
            self.plans = [Plan(tuple(p["order"]), {v: pose_from_json(m) for v, m in p["poses"].items()},
                               CDG(self.items, [tuple(e) for e in p["cdg"]])) for p in data["plans"]]
            self.grasps = [dict(p.get("grasps") or {}) for p in data["plans"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"the certificate's plans cannot be read ({exc.__class__.__name__}: {exc})") from None
        self.frames = {str(i["id"]): MeshFrame.from_json(i.get("frame")) for i in data["items"]}

    @property
    def container(self) -> Container:
        """The certificate's container."""
        box = self.data["container"]
        return Container(str(box.get("name", "container")), box["length"], box["width"], box["height"])

    @property
    def masses(self) -> dict[str, float]:
        """Item id -> kilograms, where the certificate records it."""
        return {str(i["id"]): float(i["mass"]) for i in self.data["items"] if "mass" in i}

    @property
    def friction(self) -> float:
        """The certificate's friction coefficient (0.5 when it has no physics)."""
        return float((self.data.get("physics") or {}).get("mu", 0.5))

    def _class(self, v: str) -> str:
        return self.classes[v] if self.classes else v

    def grasp_of(self, item: str, pose: Any, prefer: int | None = None) -> list[float] | None:
        """The grasp a plan gives an item of ``item``'s class at ``pose`` (plan ``prefer`` first)."""
        found = self._slot(item, pose, prefer, need_grasp=True)
        return None if found is None else [float(g) for g in self.grasps[found[0]][found[1]]]

    def slot_of(self, item: str, pose: Any, prefer: int | None = None) -> str | None:
        """The item of a plan whose pose ``item`` takes (itself, or an item of its class)."""
        found = self._slot(item, pose, prefer, need_grasp=False)
        return None if found is None else found[1]

    def _slot(self, item: str, pose: Any, prefer: int | None, need_grasp: bool) -> tuple[int, str] | None:
        target = np.asarray(pose.matrix())
        order = list(range(len(self.plans)))
        if prefer is not None:
            order.remove(prefer)
            order.insert(0, prefer)
        for k in order:
            for u, p in self.plans[k].poses.items():
                if ((u in self.grasps[k] or not need_grasp) and self._class(u) == self._class(item)
                        and np.allclose(np.asarray(p.matrix()), target, rtol=0.0, atol=1e-9)):
                    return k, u
        return None

    def placement(self, action: Any, prefer: int | None = None) -> Placement:
        """A :class:`Placement` of a policy action (``anyorder.policy.Action``)."""
        if action.kind == "hold":
            return Placement("hold", action.item)
        if self.abstract:
            return Placement("place", action.item, slot=self.slot_of(action.item, action.pose, prefer))
        record = pose_record(user_matrix(action.pose, self.frames.get(action.item, MeshFrame())))
        return Placement("place", action.item, record["matrix"], record["position"], record["quaternion_xyzw"],
                         action.pose.matrix(), self.grasp_of(action.item, action.pose, prefer))

    def check_order(self, order: Sequence[str]) -> None:
        """Refuse an NDOP order that is not a permutation of the certificate's items."""
        unknown = [v for v in order if v not in self.items]
        if unknown:
            raise InputError(f"item {unknown[0]!r} is not in the certificate")
        repeated = sorted({v for v in order if list(order).count(v) > 1})
        if repeated:
            raise InputError(f"item {repeated[0]!r} arrives twice")
        missing = [v for v in self.items if v not in order]
        if missing:
            raise InputError(f"the order misses item {missing[0]!r} (NDOP needs the whole order)")

    def schedule(self, order: Sequence[str]) -> tuple[int, list[Any]]:
        """NDOP: the plan that handles ``order`` and its actions.

        Raises
        ------
        InputError
            If the order is not a permutation of the items.
        anyorder.policy.PolicyBroken
            If no plan handles it (the guarantee fails for it).
        """
        from anyorder.policy import ndop_schedule

        self.check_order(order)
        return ndop_schedule(self.plans, list(order), buffer=self.buffer, classes=self.classes or None)

    def packer(self) -> Any:
        """QOP: a fresh :class:`anyorder.policy.Packer` over the certificate's policy tree."""
        from anyorder.policy import Packer, policy_from_json

        raw = self.data.get("policy") if isinstance(self.data, Mapping) else None
        if not isinstance(raw, Mapping) or not isinstance(raw.get("root"), Mapping):
            raise InputError("the certificate's policy tree cannot be read (no policy root)")
        return Packer(policy_from_json(raw), self.plans, self.items, buffer=self.buffer,
                      classes=self.classes or None)

    def placed(self, actions: Sequence[Any]) -> list[tuple[str, Any, np.ndarray]]:
        """Scene entries (id, mesh, pose) of the place actions, in order: the item's own mesh at its
        user-frame pose, or, when its source cannot be read here, the certificate's mesh at the local pose."""
        import trimesh

        from anyorder.model import Item
        from anyorder.proofs.certificate import decode_mesh
        from anyorder.scene import item_mesh

        if self.abstract:
            raise InputError("the certificate's plans are abstract (no geometry): there is nothing to show")
        entries = {str(i["id"]): i for i in self.data["items"]}
        out = []
        for action in actions:
            if action.kind != "place":
                continue
            frame = self.frames[action.item]
            try:
                mesh = item_mesh(Item(action.item, str(entries[action.item].get("source")), unit=frame.unit))
                matrix = user_matrix(action.pose, frame)
            except InputError:
                vertices, faces = decode_mesh(entries[action.item]["mesh"])
                mesh, matrix = trimesh.Trimesh(vertices, faces, process=False), np.asarray(action.pose.matrix())
            out.append((action.item, mesh, matrix))
        return out
