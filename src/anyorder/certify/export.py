"""Turn a solver's result into a certificate (or, when refuted, an attempt record).

The coverage proof of an NDOP certificate is produced here, after the fact and
independently of the engine that answered: a proof-logging SAT solver refutes
the *canonical* CNF (defined in :mod:`anyorder.proofs.canonical`), so the fast
engines' encodings never need to be trusted.  Where no canonical CNF exists
(classes), or a tree is smaller, a search-tree proof is written instead.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from anyorder.certify.ndop import NdopResult
from anyorder.certify.qop import QopResult
from anyorder.model import Container, Item, ItemId, Plan
from anyorder.policy import policy_to_json
from anyorder.proofs.certificate import ATTEMPT_FORMAT, FORMAT, encode_mesh

TREE_PROOF_MAX_ITEMS = 7


def container_to_json(container: Container) -> dict[str, Any]:
    """The container entry of a certificate."""
    return {"name": container.name, "length": container.length, "width": container.width, "height": container.height}


def plan_to_json(plan: Plan, frames: Mapping[ItemId, Any] | None = None) -> dict[str, Any]:
    """One plan: order, 4 x 4 poses, CDG edges, grasp points; with frames, the user-frame placements."""
    out: dict[str, Any] = {
        "order": list(plan.order),
        "poses": {v: p.matrix() for v, p in plan.poses.items()},
        "cdg": plan.cdg.to_json(),
        "grasps": {v: list(map(float, g)) for v, g in plan.grasps.items()},
    }
    if frames:
        from anyorder.poses import placements

        out["placements"] = placements(plan.poses, frames)
    return out


def items_to_json(items: Sequence[Item], classes: Mapping[ItemId, str] | None, geometric: bool) -> list[dict[str, Any]]:
    """Item entries; with geometry, the exact mesh (local frame, centre of mass at origin), mass and the
    frame of the user's own mesh (unit, scale, offset: see :mod:`anyorder.poses`)."""
    out = []
    for item in items:
        entry: dict[str, Any] = {"id": item.id, "source": item.source,
                                 "class": (classes or {}).get(item.id, item.class_name or item.source)}
        if geometric:
            from anyorder.oracle.items import load_shape, mesh_frame

            shape = load_shape(item)
            entry["mass"] = float(shape.mass)
            entry["mesh"] = encode_mesh(shape.mesh.vertices, shape.mesh.faces)
            entry["frame"] = mesh_frame(item).to_json()
        out.append(entry)
    return out


def _oracle_physics(oracle: Any) -> tuple[bool, dict[str, Any] | None, dict[str, Any] | None]:
    params = getattr(oracle, "params", None)
    gripper = getattr(oracle, "gripper", None)
    if params is None:
        return False, None, None
    physics = dataclasses.asdict(params)
    grip = dataclasses.asdict(gripper) if gripper is not None else None
    return True, physics, grip


def coverage_proof(items: Sequence[ItemId], plans: Sequence[Plan], buffer: int,
                   classes: Mapping[ItemId, str] | None) -> dict[str, Any]:
    """A proof that the plans' CDGs cover every arrival order (under buffer / classes)."""
    from anyorder.certify import proofgen

    cdgs = [p.cdg for p in plans]
    if classes is None and (len(items) > TREE_PROOF_MAX_ITEMS or buffer == 0):
        name, lines = proofgen.drup_proof_of_coverage(items, cdgs, buffer=buffer)
        return {"kind": "drup", "cnf": name, "lines": list(lines),
                "lrat": proofgen.lrat_of_coverage_proof(items, cdgs, lines, buffer=buffer)}
    return {"kind": "search-tree", "tree": proofgen.search_tree_proof(items, cdgs, buffer=buffer, classes=classes)}


def build_certificate(result: NdopResult | QopResult, items: Sequence[Item], oracle: Any,
                      solver: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``anyorder-certificate/1`` object of a certified result.

    Raises
    ------
    ValueError
        If the result is not certified (write an attempt instead).
    """
    if not result.certified:
        raise ValueError("only a certified result makes a certificate")
    geometric, physics, gripper = _oracle_physics(oracle)
    ids = [i.id for i in items]
    frames = None
    if geometric:
        from anyorder.oracle.items import mesh_frames

        frames = mesh_frames(items)
    cert: dict[str, Any] = {
        "format": FORMAT,
        "claim": {"kind": "qop" if isinstance(result, QopResult) else "ndop", "buffer": result.buffer,
                  "classes": dict(result.classes) if result.classes is not None else None},
        "items": items_to_json(items, result.classes, geometric),
        "container": container_to_json(result.container),
        "geometry": geometric,
        "gripper": gripper,
        "physics": physics,
        "plans": [plan_to_json(p, frames) for p in result.plans],
        "coverage_proof": None,
        "policy": None,
        "solver": dict(solver or {}) | {"stats": dict(result.stats)},
    }
    if isinstance(result, QopResult):
        cert["policy"] = policy_to_json(result.root)
    else:
        cert["coverage_proof"] = coverage_proof(ids, result.plans, result.buffer, result.classes)
    return cert


def build_attempt(items: Sequence[Item], attempts: Sequence[Mapping[str, Any]], reason: str,
                  counterexample: Mapping[str, Any] | None) -> dict[str, Any]:
    """The record of a refuted attempt: what was tried and the order that could not be packed."""
    return {
        "format": ATTEMPT_FORMAT,
        "items": [{"id": i.id, "source": i.source} for i in items],
        "attempts": [dict(a) for a in attempts],
        "reason": reason,
        "counterexample": None if counterexample is None else dict(counterexample),
    }
