"""Recheck a certificate, trusting no solver: structure, physics limits, coverage, geometry.

:func:`check_certificate` takes a loaded ``anyorder-certificate/1`` object and
returns a :class:`CheckReport` listing every reason it is rejected (none: it
is valid).  It uses only the model, the certificate's own data, its own proof
checkers (:mod:`anyorder.proofs.coverage_check`,
:mod:`anyorder.proofs.policy_check`) and the geometric primitives of the
oracle (collision, contacts, loading, gripper), with an equilibrium LP of its
own (:mod:`anyorder.proofs.equilibrium_lp`).  The checks, in order:

1. structure: the claim (kind, buffer, classes), unique items, a class map
   that matches the items, a positive container, and per plan an order that
   is a permutation of the items, rigid poses, an acyclic CDG over the items
   that the plan's own order respects;
2. physics limits: a certificate claiming more friction, a wider contact
   margin or a deeper penetration tolerance than the checker accepts
   (:class:`CheckLimits`) is rejected;
3. coverage: the proof (NDOP) or the policy tree (QOP);
4. geometry (``"geometry": true``), per plan, on every down-set of its CDG
   (:mod:`anyorder.proofs.geometry_check`).

Coverage and geometry are judged only once the structure and limits pass
(on a malformed certificate their answers would mean nothing).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import CDG, Container
from anyorder.proofs.certificate import ATTEMPT_FORMAT, FORMAT, CertificateUnreadable, decode_mesh
from anyorder.proofs.coverage_check import check_coverage_proof
from anyorder.proofs.geometry_check import GeometryCache, Solid, check_plan_geometry
from anyorder.proofs.gripper_model import GripperModel
from anyorder.proofs.policy_check import check_policy_tree
from anyorder.proofs.sources import source_problem

RIGID_TOLERANCE = 1e-6


def _frame_scale(entry: Mapping[str, Any]) -> Any:
    """Metres per unit of an item's source, from its ``frame`` (1 when it has none)."""
    frame = entry.get("frame")
    return frame.get("scale", 1.0) if isinstance(frame, Mapping) else 1.0
ABSTRACT_REASON = ("an abstract certificate ('geometry': false): its plans are not physical and nothing geometric "
                   "can be checked; accept it only as abstract")
# Pairwise geometric answers are keyed by their whole content, so every check of this process may share them.
SHARED_CACHE = GeometryCache()
_PHYSICS_KEYS = (("mu", "friction coefficient", ""), ("contact_margin", "contact margin", " m"),
                 ("penetration_tolerance", "penetration tolerance", " m"))


@dataclass(frozen=True)
class CheckLimits:
    """The most permissive physics the checker accepts, and how much it enumerates.

    Attributes
    ----------
    max_mu : float
        Largest accepted Coulomb friction coefficient.
    max_contact_margin : float
        Largest accepted contact margin, metres.
    max_penetration_tolerance : float
        Largest accepted interpenetration, metres.
    max_down_sets : int
        A plan whose CDG has more down-sets is rejected rather than enumerated.

    Examples
    --------
    >>> CheckLimits().max_mu
    0.5
    """

    max_mu: float = 0.5
    max_contact_margin: float = 0.0025
    max_penetration_tolerance: float = 0.0005
    max_down_sets: int = 100_000

    def accepted(self, key: str) -> float:
        """The limit for a ``physics`` key of a certificate."""
        return {"mu": self.max_mu, "contact_margin": self.max_contact_margin,
                "penetration_tolerance": self.max_penetration_tolerance}[key]


@dataclass(frozen=True)
class CheckReport:
    """The checker's verdict.

    Attributes
    ----------
    valid : bool
        True iff no reason was found.
    reasons : list of str
        Every reason for rejecting, one line each.
    stats : dict
        Counts and seconds per check (``structure``, ``coverage``, ``geometry``).
    abstract : bool
        True for a certificate of abstract plans (``"geometry": false``): only its structure and
        coverage were checked, nothing physical.
    """

    valid: bool
    reasons: list[str]
    stats: dict[str, Any] = field(default_factory=dict)
    abstract: bool = False

    def __bool__(self) -> bool:
        return self.valid


@dataclass
class CheckedPlan:
    """One plan as the structural check read it."""

    order: tuple[str, ...]
    poses: dict[str, np.ndarray]
    cdg: CDG | None
    grasps: dict[str, Any]
    raw: Mapping[str, Any]


@dataclass
class ParsedCertificate:
    """What the structural check read from a certificate (its fields are only trusted once checked)."""

    kind: str
    buffer: int
    classes: dict[str, str] | None
    items: list[str]
    item_entries: dict[str, Mapping[str, Any]]
    container: Container | None
    geometry: bool
    physics: dict[str, float] | None
    gripper: GripperModel | None
    plans: list[CheckedPlan]
    data: Mapping[str, Any]


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def rigid_transform_problem(matrix: Any) -> str | None:
    """Why a pose is not a rigid transform, or None.

    Examples
    --------
    >>> rigid_transform_problem(np.eye(4)) is None
    True
    >>> rigid_transform_problem(np.diag([2.0, 1.0, 1.0, 1.0]))
    'its rotation is not orthonormal (|R^T R - I| = 3)'
    """
    try:
        m = np.asarray(matrix, dtype=float)
    except (TypeError, ValueError):
        return "it is not a 4 x 4 matrix of numbers"
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        return "it is not a finite 4 x 4 matrix"
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-9):
        return f"its last row is {m[3].tolist()}, not [0, 0, 0, 1]"
    r = m[:3, :3]
    err = float(np.max(np.abs(r.T @ r - np.eye(3))))
    if err > RIGID_TOLERANCE:
        return f"its rotation is not orthonormal (|R^T R - I| = {err:.3g})"
    det = float(np.linalg.det(r))
    if det < 0.0:
        return f"its rotation is a reflection (det {det:.9g})"
    if abs(det - 1.0) > RIGID_TOLERANCE:
        return f"it is not a rigid transform (det {det:.9g}, allowed 1 +- {RIGID_TOLERANCE:g})"
    return None


class _Structure:
    """The structural check, collecting reasons as it reads."""

    def __init__(self, data: Mapping[str, Any], limits: CheckLimits) -> None:
        self.data = data
        self.limits = limits
        self.reasons: list[str] = []

    def fail(self, text: str) -> None:
        self.reasons.append(text)

    def run(self) -> ParsedCertificate | None:
        data = self.data
        claim = data.get("claim")
        if not isinstance(claim, Mapping):
            self.fail("the claim is missing or not an object")
            return None
        kind = claim.get("kind")
        if kind not in ("ndop", "qop"):
            self.fail(f"claim kind {kind!r} is neither 'ndop' nor 'qop'")
        buffer = claim.get("buffer", 0)
        if isinstance(buffer, bool) or not isinstance(buffer, int) or buffer < 0:
            self.fail(f"claim buffer {buffer!r} is not a non-negative integer")
            buffer = 0
        items, entries = self._items(data.get("items"))
        if items is None:
            return None
        if buffer > len(items):
            self.fail(f"claim buffer {buffer} exceeds the {len(items)} items")
        classes = self._classes(claim.get("classes"), items, entries)
        container = self._container(data.get("container"))
        geometry = data.get("geometry")
        if not isinstance(geometry, bool):
            self.fail(f"'geometry' must be true or false, got {geometry!r}")
            geometry = False
        physics, gripper = self._physics(data, geometry)
        if geometry:
            self._geometric_items(items, entries, classes)
        else:
            meshed = [v for v in items if "mesh" in entries[v]]
            if meshed:
                self.fail(f"'geometry' is false but item {meshed[0]!r} carries a mesh: a certificate of real items "
                          "cannot be checked as abstract")
        plans = self._plans(data.get("plans"), items, geometry)
        if kind == "qop":
            policy = data.get("policy")
            if not isinstance(policy, Mapping) or not isinstance(policy.get("root"), Mapping):
                self.fail("a QOP certificate needs a policy tree ('policy': {'root': ...})")
        elif kind == "ndop" and not isinstance(data.get("coverage_proof"), Mapping):
            self.fail("an NDOP certificate needs a coverage proof")
        return ParsedCertificate(str(kind), buffer, classes, items, entries, container, geometry, physics, gripper,
                                 plans, data)

    def _items(self, raw: Any) -> tuple[list[str] | None, dict[str, Mapping[str, Any]]]:
        if not isinstance(raw, list) or not raw:
            self.fail("'items' must be a non-empty list")
            return None, {}
        items: list[str] = []
        entries: dict[str, Mapping[str, Any]] = {}
        for k, entry in enumerate(raw):
            v = entry.get("id") if isinstance(entry, Mapping) else None
            if not isinstance(v, str) or not v:
                self.fail(f"item entry {k} has no id")
                return None, {}
            if v in entries:
                self.fail(f"item {v!r} is listed twice")
                return None, {}
            items.append(v)
            entries[v] = entry
        return items, entries

    def _classes(self, raw: Any, items: list[str], entries: Mapping[str, Mapping[str, Any]]) -> dict[str, str] | None:
        if raw is None:
            return None
        if not isinstance(raw, Mapping):
            self.fail("claim classes must be an object (item id -> class) or null")
            return None
        ok = True
        for v in raw:
            if v not in entries:
                self.fail(f"claim classes name an unknown item {v!r}")
                ok = False
        for v in items:
            c = raw.get(v)
            if not isinstance(c, str) or not c:
                self.fail(f"claim classes give item {v!r} no class")
                ok = False
            elif entries[v].get("class") != c:
                self.fail(f"item {v!r} is of class {entries[v].get('class')!r} but the claim puts it in class {c!r}")
                ok = False
        return {v: str(raw[v]) for v in items} if ok else None

    def _container(self, raw: Any) -> Container | None:
        if not isinstance(raw, Mapping):
            self.fail("the container is missing")
            return None
        sizes = {}
        for key in ("length", "width", "height"):
            value = _number(raw.get(key))
            if value is None or value <= 0:
                self.fail(f"container {key} {raw.get(key)!r} is not a positive number")
                return None
            sizes[key] = value
        return Container(str(raw.get("name", "")), sizes["length"], sizes["width"], sizes["height"])

    def _physics(self, data: Mapping[str, Any], geometry: bool) -> tuple[dict[str, float] | None, GripperModel | None]:
        if not geometry:
            return None, None
        raw = data.get("physics")
        if not isinstance(raw, Mapping):
            self.fail("a geometric certificate needs its physics parameters")
            return None, None
        physics: dict[str, float] = {}
        for key, name, unit in _PHYSICS_KEYS:
            value = _number(raw.get(key))
            if value is None or value < 0:
                self.fail(f"{name} {raw.get(key)!r} is not a non-negative number")
                continue
            accepted = self.limits.accepted(key)
            if value > accepted:
                self.fail(f"{name} {value:g}{unit} exceeds the accepted {accepted:g}{unit}")
            physics[key] = value
        gripper = None
        try:
            gripper = GripperModel.from_json(data.get("gripper"))
        except InputError as exc:
            self.fail(f"the gripper is unusable: {exc}")
        return (physics if len(physics) == len(_PHYSICS_KEYS) else None), gripper

    def _geometric_items(self, items: list[str], entries: Mapping[str, Mapping[str, Any]],
                         classes: Mapping[str, str] | None) -> None:
        for v in items:
            mass = _number(entries[v].get("mass"))
            if mass is None or mass <= 0:
                self.fail(f"item {v!r} has mass {entries[v].get('mass')!r}, not a positive number")
            if not isinstance(entries[v].get("mesh"), Mapping):
                self.fail(f"item {v!r} has no mesh")
        if classes is None:
            return
        first: dict[str, str] = {}
        for v in items:
            c = classes[v]
            u = first.setdefault(c, v)
            if u == v:
                continue
            a, b = entries[u], entries[v]
            mesh_a, mesh_b = a.get("mesh"), b.get("mesh")
            same_mesh = (isinstance(mesh_a, Mapping) and isinstance(mesh_b, Mapping)
                         and mesh_a.get("sha256") == mesh_b.get("sha256"))
            if not same_mesh or a.get("mass") != b.get("mass"):
                self.fail(f"items {u!r} and {v!r} share class {c!r} but are not identical (mesh or mass differ)")

    def _plans(self, raw: Any, items: list[str], geometry: bool) -> list[CheckedPlan]:
        if not isinstance(raw, list) or not raw:
            self.fail("'plans' must be a non-empty list")
            return []
        out = []
        for index, plan in enumerate(raw):
            checked = self._plan(index, plan, items, geometry)
            if checked is not None:
                out.append(checked)
        return out if len(out) == len(raw) else []

    def _plan(self, index: int, plan: Any, items: list[str], geometry: bool) -> CheckedPlan | None:
        where = f"plan {index}"
        if not isinstance(plan, Mapping):
            self.fail(f"{where} is not an object")
            return None
        ok = True
        order = plan.get("order")
        if not isinstance(order, list) or sorted(map(str, order)) != sorted(items) or len(set(order)) != len(order):
            got = order if isinstance(order, list) else []
            missing = sorted(set(items) - set(map(str, got)))
            repeated = sorted({str(v) for v in got if got.count(v) > 1})
            unknown = sorted(set(map(str, got)) - set(items))
            detail = "; ".join(f"{what} {vals}" for what, vals in
                               (("missing", missing), ("repeated", repeated), ("unknown", unknown)) if vals)
            self.fail(f"{where}: its order is not a permutation of the items ({detail or 'not a list'})")
            ok = False
        poses_raw = plan.get("poses")
        poses: dict[str, np.ndarray] = {}
        if not isinstance(poses_raw, Mapping) or set(poses_raw) != set(items):
            self.fail(f"{where}: it must give a pose for every item and no other")
            ok = False
        else:
            for v in items:
                problem = rigid_transform_problem(poses_raw[v])
                if problem is not None:
                    self.fail(f"{where}: the pose of item {v!r} is not a rigid transform: {problem}")
                    ok = False
                else:
                    poses[v] = np.asarray(poses_raw[v], dtype=float)
        cdg = None
        edges = plan.get("cdg")
        if not isinstance(edges, list) or not all(isinstance(e, list) and len(e) == 2 for e in edges):
            self.fail(f"{where}: its CDG must be a list of [before, after] pairs")
            ok = False
        else:
            try:
                cdg = CDG(items, [tuple(map(str, e)) for e in edges])
            except InputError as exc:
                self.fail(f"{where}: its CDG is not a DAG over the items ({exc})")
                ok = False
        if cdg is not None and ok:
            position = {v: k for k, v in enumerate(order)}
            for u, v in cdg.edges:
                if position[u] > position[v]:
                    self.fail(f"{where}: its own order puts {v!r} before {u!r}, against its CDG edge ({u}, {v})")
                    ok = False
        grasps = plan.get("grasps") or {}
        if not isinstance(grasps, Mapping):
            self.fail(f"{where}: its grasps must be an object")
            ok = False
        if not ok:
            return None
        return CheckedPlan(tuple(order), poses, cdg, dict(grasps), plan)


def check_structure(data: Mapping[str, Any],
                    limits: CheckLimits = CheckLimits()) -> tuple[list[str], ParsedCertificate | None]:
    """The cheap structural part of the check: every reason found, and what could be read.

    Raises
    ------
    CertificateUnreadable
        If ``data`` is not an ``anyorder-certificate/1`` or ``anyorder-attempt/1`` object.

    Examples
    --------
    >>> check_structure({"format": "anyorder-attempt/1", "reason": "no box fits"})[0]
    ['not a certificate: a refuted attempt (reason: no box fits)']
    """
    if not isinstance(data, Mapping) or data.get("format") not in (FORMAT, ATTEMPT_FORMAT):
        found = data.get("format") if isinstance(data, Mapping) else None
        raise CertificateUnreadable(f"not an anyorder certificate (format {found!r}, expected {FORMAT!r})")
    if data["format"] == ATTEMPT_FORMAT:
        return [f"not a certificate: a refuted attempt (reason: {data.get('reason', 'none given')})"], None
    structure = _Structure(data, limits)
    parsed = structure.run()
    return structure.reasons, parsed


def _coverage(parsed: ParsedCertificate, deadline: Callable[[], None]) -> tuple[list[str], dict[str, Any]]:
    cdgs = [p.cdg for p in parsed.plans if p.cdg is not None]
    try:
        if parsed.kind == "qop":
            plans_json = [p.raw for p in parsed.plans]
            policy = parsed.data["policy"]
            reasons, counts = check_policy_tree(parsed.items, plans_json, cdgs, policy["root"],
                                                buffer=parsed.buffer, classes=parsed.classes,
                                                subtrees=policy.get("subtrees"), deadline=deadline)
            return reasons, {"kind": "policy-tree", **counts}
        proof = parsed.data["coverage_proof"]
        reasons = check_coverage_proof(parsed.items, cdgs, proof, buffer=parsed.buffer, classes=parsed.classes,
                                       deadline=deadline)
        extra = {"lines": len(proof.get("lines") or [])} if proof.get("kind") == "drup" else {}
        return [r if "proof" in r else f"coverage proof: {r}" for r in reasons], {"kind": proof.get("kind"), **extra}
    except (ValueError, TypeError, AttributeError, KeyError) as exc:
        return [f"the coverage {'policy tree' if parsed.kind == 'qop' else 'proof'} is malformed ({exc})"], {}


def _solids(parsed: ParsedCertificate, base_dir: Path | None) -> tuple[dict[str, Solid], list[str]]:
    import trimesh

    solids: dict[str, Solid] = {}
    reasons: list[str] = []
    by_hash: dict[str, Solid] = {}
    by_source: dict[str, Any] = {}
    for v in parsed.items:
        entry = parsed.item_entries[v]
        mesh_entry = entry["mesh"]
        key = f"{mesh_entry.get('sha256')}/{entry.get('mass')}"
        try:
            vertices, faces = decode_mesh(mesh_entry, base_dir)
        except CertificateUnreadable as exc:
            reasons.append(f"item {v!r}: {exc}")
            continue
        if key in by_hash:  # identical content (the hash was just verified): share the solid
            problem = (source_problem(entry.get("source"), vertices, _frame_scale(entry))
                       if entry.get("source") != by_source[key] else None)
            if problem is not None:
                reasons.append(f"item {v!r}: {problem}")
                continue
            solids[v] = by_hash[key]
            continue
        if len(faces) == 0 or faces.min(initial=0) < 0 or faces.max(initial=0) >= len(vertices):
            reasons.append(f"item {v!r}: its mesh faces index missing vertices")
            continue
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        if not mesh.is_watertight or not mesh.volume > 0:
            reasons.append(f"item {v!r}: its mesh is not a closed solid, so its centre of mass is undefined")
            continue
        problem = source_problem(entry.get("source"), vertices, _frame_scale(entry))
        if problem is not None:
            reasons.append(f"item {v!r}: {problem}")
            continue
        by_source[key] = entry.get("source")
        solids[v] = by_hash[key] = Solid(vertices, faces, float(entry["mass"]), key)
    return solids, reasons


def borrowed_grasps(parsed: ParsedCertificate, plan: CheckedPlan) -> dict[str, Any]:
    """The plan's grasps, completed from other plans for items it takes as already placed.

    A QOP plan made after some items were placed in the tree records no grasp
    for them (nothing is loaded); the item was loaded at that very pose in
    another plan, whose grasp of an item of the same class at the same pose is
    the same load.  Items with no such grasp anywhere stay without one (and are
    rejected by the geometric check).
    """
    cls = parsed.classes or {v: v for v in parsed.items}
    out = dict(plan.grasps)
    for v in parsed.items:
        if v in out:
            continue
        for other in parsed.plans:
            match = next((u for u in parsed.items if u in other.grasps and cls[u] == cls[v] and u in other.poses
                          and np.allclose(other.poses[u], plan.poses[v], rtol=0.0, atol=1e-9)), None)
            if match is not None:
                out[v] = other.grasps[match]
                break
    return out


def _geometry(parsed: ParsedCertificate, base_dir: Path | None, limits: CheckLimits,
              cache: GeometryCache, deadline: Callable[[], None]) -> tuple[list[str], dict]:
    solids, reasons = _solids(parsed, base_dir)
    stats: dict[str, Any] = {"plans": 0, "down_sets": 0, "lp_solves": 0, "contacts": 0, "pairs": 0, "cache_hits": 0,
                             "seconds": {}}
    if reasons or parsed.container is None or parsed.physics is None or parsed.gripper is None:
        return reasons, stats
    for index, plan in enumerate(parsed.plans):
        assert plan.cdg is not None
        grasps = borrowed_grasps(parsed, plan)
        deadline()
        found, counts = check_plan_geometry(index, plan.order, plan.poses, grasps, plan.cdg, solids,
                                            parsed.container, parsed.physics, parsed.gripper, limits.max_down_sets,
                                            cache, deadline)
        reasons.extend(found)
        stats["plans"] += 1
        for key in ("down_sets", "lp_solves", "contacts", "pairs", "cache_hits"):
            stats[key] += counts.get(key, 0)
        for key, seconds in counts["seconds"].items():
            stats["seconds"][key] = round(stats["seconds"].get(key, 0.0) + seconds, 6)
    return reasons, stats


def check_certificate(data: Mapping[str, Any], base_dir: str | Path | None = None, *,
                      limits: CheckLimits = CheckLimits(), geometry: bool = True,
                      abstract: bool = False, cache: GeometryCache | None = None,
                      time_limit: float | None = None) -> CheckReport:
    """Recheck a loaded certificate; every reason it fails is listed.

    Parameters
    ----------
    data : dict
        The JSON object (:func:`~anyorder.proofs.certificate.load_certificate`).
    base_dir : str or Path, optional
        Where mesh files shipped beside the certificate are looked up.
    limits : CheckLimits
        The most permissive physics accepted.
    geometry : bool
        False skips the geometric recheck (structure, limits and coverage only).
    abstract : bool
        Accept a certificate of abstract plans (``"geometry": false``, made with an oracle that has no
        geometry); without it such a certificate is rejected, as nothing physical can be checked.  A
        certificate whose items carry meshes is never abstract.
    cache : GeometryCache, optional
        Pairwise geometric answers to share; default :data:`SHARED_CACHE` (sound, as every
        answer is keyed by all it depends on).  Pass ``GeometryCache()`` for a cold check.
    time_limit : float, optional
        Seconds; running out raises :class:`~anyorder.errors.TimeLimitReached` (never a verdict).

    Returns
    -------
    CheckReport

    Raises
    ------
    CertificateUnreadable
        If ``data`` is not a certificate at all.
    TimeLimitReached
        If ``time_limit`` runs out first.

    Examples
    --------
    >>> cert = {"format": "anyorder-certificate/1", "claim": {"kind": "ndop", "buffer": 0, "classes": None},
    ...         "items": [{"id": "a"}, {"id": "b"}], "container": {"name": "c", "length": 1, "width": 1, "height": 1},
    ...         "geometry": False, "plans": [{"order": ["a", "b"], "poses": {"a": np.eye(4).tolist(),
    ...         "b": np.eye(4).tolist()}, "cdg": []}],
    ...         "coverage_proof": {"kind": "drup", "cnf": "pairwise-transitive/1", "lines": ["0"]}}
    >>> check_certificate(cert).reasons
    ["an abstract certificate ('geometry': false): its plans are not physical and nothing geometric can be checked; accept it only as abstract"]
    >>> check_certificate(cert, abstract=True).valid
    True
    >>> cert["plans"][0]["cdg"] = [["a", "b"]]
    >>> check_certificate(cert, abstract=True).reasons
    ['DRUP proof line 1: lemma 0 is not implied by unit propagation']
    """
    base = Path(base_dir) if base_dir is not None else None
    start = time.perf_counter()

    def deadline() -> None:
        if time_limit is not None and time.perf_counter() - start > time_limit:
            raise TimeLimitReached(time_limit, {"seconds": round(time.perf_counter() - start, 6)})

    reasons, parsed = check_structure(data, limits)
    stats: dict[str, Any] = {"structure": {"seconds": round(time.perf_counter() - start, 6)}}
    if parsed is not None and not reasons and not parsed.plans:
        reasons.append("the certificate has no usable plan")
    if parsed is not None and not reasons:
        # Coverage and geometry are judged only on a certificate whose structure is sound.
        clock = time.perf_counter()
        deadline()
        found, counts = _coverage(parsed, deadline)
        reasons.extend(found)
        stats["coverage"] = counts | {"seconds": round(time.perf_counter() - clock, 6)}
        if geometry and parsed.geometry:
            clock = time.perf_counter()
            found, counts = _geometry(parsed, base, limits, SHARED_CACHE if cache is None else cache, deadline)
            reasons.extend(found)
            stats["geometry"] = counts | {"total_seconds": round(time.perf_counter() - clock, 6)}
        else:
            stats["geometry"] = {"skipped": "abstract plans" if not parsed.geometry else "not asked"}
    is_abstract = parsed is not None and not parsed.geometry
    if is_abstract and not abstract:
        reasons.append(ABSTRACT_REASON)
    stats["seconds"] = round(time.perf_counter() - start, 6)
    return CheckReport(not reasons, reasons, stats, is_abstract)
