"""The Python API: plan, certify, check and pack, as the command line does them.

``plan``, ``certify_items``, ``check`` and ``pack`` (``certify_items`` because
``anyorder.certify`` is the package of the certifiers), and ``Arrivals`` for
QOP arrivals one by one.

Each function takes items as an :class:`~anyorder.model.ItemSet`, a list of
:class:`~anyorder.model.Item`, the path of an items file or its parsed JSON,
and returns a typed result::

    >>> import anyorder, os, tempfile
    >>> items = anyorder.load_items_data({"items": ["2 x box:0.1,0.1,0.1", "box:0.2,0.1,0.1"]})
    >>> result = anyorder.certify_items(items, container="small-mailer", oracle="synthetic")
    >>> result.certified, result.certificate.kind
    (True, 'ndop')
    >>> path = os.path.join(tempfile.mkdtemp(), "cert.json")
    >>> result.certificate.save(path)
    >>> cert = anyorder.Certificate.load(path)
    >>> anyorder.check(cert, abstract=True).valid   # the synthetic oracle's plans are abstract (no geometry)
    True
    >>> packed = anyorder.pack(cert, ["box#2", "box#1", "box#3"])
    >>> [(p.action, p.slot is not None) for p in packed.steps][0]
    ('place', True)

Poses are given for the user's own mesh files (see :mod:`anyorder.poses`):
``Placement.matrix``, ``position`` and the scalar-last ``quaternion_xyzw``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from anyorder.deadline import deadline_after, remaining
from anyorder.errors import InputError, TimeLimitReached
from anyorder.model import Container, Item, ItemSet, Plan
from anyorder.packing import CertificateRunner, Placement

ItemsLike = ItemSet | Sequence[Item] | str | os.PathLike | Mapping[str, Any]


def load_items_data(data: Any, base_dir: str | os.PathLike[str] | None = None, units: str | None = None) -> ItemSet:
    """An :class:`ItemSet` from items-file JSON data (see ``docs/formats.md``).

    Examples
    --------
    >>> [i.id for i in load_items_data(["box:0.1,0.1,0.1"])]
    ['box']
    """
    from anyorder.oracle.items import items_from_json

    return items_from_json(data, base_dir, units)


def as_item_set(items: ItemsLike, units: str | None = None) -> ItemSet:
    """Any accepted form of items as an :class:`ItemSet`.

    Examples
    --------
    >>> len(as_item_set([Item("a", "box:0.1,0.1,0.1")]))
    1
    """
    from anyorder.oracle.items import load_items

    if isinstance(items, ItemSet):
        return items
    if isinstance(items, (str, os.PathLike)):
        return load_items(items, units)
    if isinstance(items, Mapping):
        return load_items_data(items, units=units)
    items = list(items)
    if items and all(isinstance(i, Item) for i in items):
        return ItemSet(tuple(items))
    return load_items_data(items, units=units)


def _catalogue(container: str | Container | None, containers: Any) -> list[Container]:
    from anyorder.oracle.catalogue import default_catalogue, find_container, load_catalogue

    if isinstance(container, Container):
        return [container]
    if containers is None:
        boxes = default_catalogue()
    elif isinstance(containers, (str, os.PathLike)):
        boxes = load_catalogue(containers)
    else:
        boxes = list(containers)
    return [find_container(boxes, container)] if container is not None else boxes


# --- plan ------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanResult:
    """One offline plan, or why there is none.

    Attributes
    ----------
    packed : bool
    container : Container or None
        The first container (cheapest first) that packed.
    plan : Plan or None
        Order, local-frame poses, CDG.
    items : ItemSet
    document : dict or None
        The ``anyorder-plan/1`` object ``plan -o`` writes (with ``placements``).
    tried : list of (str, str)
        Each container tried and its outcome.
    reason : str or None
        Why not, when not packed.
    failed_item : str or None
        The item that did not fit, when known.
    masses : dict
        Item id -> kilograms.
    friction : float
        The planner's friction coefficient.
    """

    packed: bool
    container: Container | None
    plan: Plan | None
    items: ItemSet
    document: dict[str, Any] | None
    tried: list[tuple[str, str]] = field(default_factory=list)
    reason: str | None = None
    failed_item: str | None = None
    masses: dict[str, float] = field(default_factory=dict)
    friction: float = 0.5

    @property
    def placements(self) -> dict[str, dict[str, Any]]:
        """Item id -> ``{"matrix", "position", "quaternion_xyzw"}`` for the user's mesh."""
        return dict((self.document or {}).get("placements") or {})

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the plan JSON (``anyorder-plan/1``)."""
        import json

        if self.document is None:
            raise InputError("there is no plan to save")
        Path(path).write_text(json.dumps(self.document, indent=1) + "\n")

    def placed(self) -> list:
        """Scene entries (id, the item's own mesh, its user-frame pose) in the plan's order."""
        from anyorder.scene import placed_items

        if self.plan is None:
            raise InputError("there is no plan to show")
        return placed_items({i.id: i for i in self.items}, self.plan.poses, self.plan.order)

    def write_scene(self, path: str | os.PathLike[str], steps: bool = False) -> list[Path]:
        """Write the packing as a scene (``.glb`` ...), and with ``steps`` the step series; the files written."""
        from anyorder.scene import packing_scene, write_scene, write_steps

        assert self.container is not None
        placed = self.placed()
        out = [write_scene(packing_scene(self.container, placed), path)]
        return out + (write_steps(self.container, placed, path) if steps else [])

    def write_mjcf(self, path: str | os.PathLike[str]) -> Path:
        """Write a MuJoCo model of the packing (meshes beside it)."""
        from anyorder.scene import write_mjcf

        assert self.container is not None
        return write_mjcf(self.container, self.placed(), path, masses=self.masses, friction=self.friction)


def plan(items: ItemsLike, container: str | Container | None = None, *, containers: Any = None,
         units: str | None = None, resolution: float = 0.005, yaw_steps: int = 4) -> PlanResult:
    """Pack the items offline with the heightmap planner (``anyorder plan``).

    Parameters
    ----------
    items : ItemSet, list of Item, path or JSON data
    container : str or Container, optional
        A catalogue name or a container; default: the catalogue, cheapest first.
    containers : path or list of Container, optional
        The catalogue (default: the built-in five boxes).
    units : {"m", "cm", "mm"}, optional
        Unit of items that state none.
    resolution : float
        Heightmap cell, metres.
    yaw_steps : int
        Yaw angles per resting pose.

    Examples
    --------
    >>> r = plan(["box:0.1,0.08,0.06"], "small-mailer", resolution=0.01)
    >>> r.packed, r.container.name, sorted(r.placements["box"])
    (True, 'small-mailer', ['matrix', 'position', 'quaternion_xyzw'])
    """
    from anyorder.oracle.items import load_shape
    from anyorder.oracle.planner import HeightmapPlanner, first_fitting_container, plan_to_json

    if isinstance(yaw_steps, bool) or not isinstance(yaw_steps, int) or yaw_steps < 1:
        raise InputError(f"yaw_steps must be at least 1, got {yaw_steps!r}")
    item_set = as_item_set(items, units)
    planner = HeightmapPlanner(resolution=resolution, yaw_steps=yaw_steps)
    box, result, tried = first_fitting_container(planner, item_set.items, _catalogue(container, containers))
    tried = [tuple(t) for t in tried]
    if box is None or not isinstance(result, Plan):
        return PlanResult(False, None, None, item_set, None, tried, result.reason,  # type: ignore[arg-type]
                          getattr(result, "item", None))
    document = plan_to_json(result, box, planner.stats, item_set.items)
    masses = {i.id: load_shape(i).mass for i in item_set}
    return PlanResult(True, box, result, item_set, document, tried, None, None,  # type: ignore[arg-type]
                      masses, planner.params.mu)


# --- certificates ------------------------------------------------------------------


class Certificate:
    """A certificate (``anyorder-certificate/1``) or a refuted attempt (``anyorder-attempt/1``).

    Parameters
    ----------
    document : dict
        The JSON object.
    base_dir : path, optional
        Where mesh files it references live (the folder it was loaded from).

    Examples
    --------
    >>> Certificate({"format": "anyorder-attempt/1", "items": []}).certified
    False
    """

    def __init__(self, document: Mapping[str, Any], base_dir: str | os.PathLike[str] | None = None) -> None:
        self.document = dict(document)
        self.base_dir = None if base_dir is None else Path(base_dir)

    @property
    def certified(self) -> bool:
        """True for a certificate, False for a refuted attempt."""
        from anyorder.proofs.certificate import FORMAT

        return self.document.get("format") == FORMAT

    @property
    def kind(self) -> str | None:
        """``"ndop"`` or ``"qop"`` (None for an attempt)."""
        return (self.document.get("claim") or {}).get("kind")

    @property
    def items(self) -> list[str]:
        """The item ids, in the certificate's order."""
        return [str(i["id"]) for i in self.document.get("items") or []]

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write it as JSON."""
        from anyorder.proofs.certificate import save_certificate

        save_certificate(self.document, path)

    @staticmethod
    def load(path: str | os.PathLike[str]) -> Certificate:
        """Read a certificate file (:class:`~anyorder.proofs.certificate.CertificateUnreadable` if it is none)."""
        from anyorder.proofs.certificate import load_certificate

        return Certificate(load_certificate(path), Path(path).parent)

    def runner(self) -> CertificateRunner:
        """Its plans and policy, ready to answer arrivals."""
        if not self.certified:
            raise InputError("only a certificate can be packed, not a refuted attempt")
        return CertificateRunner(self.document)


def _certificate(certificate: Certificate | Mapping[str, Any] | str | os.PathLike) -> Certificate:
    if isinstance(certificate, Certificate):
        return certificate
    if isinstance(certificate, (str, os.PathLike)):
        return Certificate.load(certificate)
    return Certificate(certificate)


@dataclass(frozen=True)
class CertifyResult:
    """What :func:`certify_items` found.

    Attributes
    ----------
    certified : bool
    container : Container or None
    certificate : Certificate
        The certificate, or the record of the refuted (or unfinished) attempt.
    summary : str
        The line ``anyorder certify`` prints.
    stats : dict
    timed_out : bool
        The time limit ran out before an answer: this is never a refutation.
        The attempt's ``timed_out`` lists the containers whose search ran out
        of time, ``not_tried`` those never reached, ``reason`` says so in one
        line (what ``anyorder certify`` prints before exiting with status 3).
    """

    certified: bool
    container: Container | None
    certificate: Certificate
    summary: str
    stats: dict[str, Any]
    timed_out: bool = False

    @property
    def attempts(self) -> Any:
        """The per-container attempts recorded in the certificate or attempt file."""
        doc = self.certificate.document
        return doc.get("solver", {}).get("attempts") or doc.get("attempts")


def certify_items(items: ItemsLike, options: Any = None, *, container: str | Container | None = None,
                  containers: Any = None, oracle: Any = None, units: str | None = None,
                  progress: Callable[[dict[str, Any]], None] | None = None, **settings: Any) -> CertifyResult:
    """Find the cheapest container with an NDOP or QOP guarantee (``anyorder certify``).

    Parameters
    ----------
    items : ItemSet, list of Item, path or JSON data
    options : anyorder.options.CertifyOptions, optional
        Every certify option (mode, engine, strategy, buffer, classes, caps,
        time limit, counterexamples, workers, oracle settings); or give its
        fields as keywords (``mode="qop", buffer=1``).
    container, containers
        As for :func:`plan`.
    oracle : "heightmap", "synthetic", OracleOptions or an Oracle object, optional
        The offline planner (default: the options' oracle, the heightmap planner).
    units : str, optional
        Unit of items that state none.
    progress : callable, optional
        Called with progress events (dicts).

    Returns
    -------
    CertifyResult
        A time limit (``time_limit=``, counted from the call, loading the
        items included) that runs out mid-search gives ``timed_out=True``,
        never a refutation.

    Raises
    ------
    anyorder.errors.TimeLimitReached
        If the time limit runs out while the items are still being loaded.

    Examples
    --------
    >>> r = certify_items(["3 x box:0.1,0.1,0.1"], container="small-mailer", mode="qop", oracle="synthetic")
    >>> r.certified, r.timed_out, r.certificate.kind, r.summary.startswith("QOP guarantee")
    (True, False, 'qop', True)
    """
    from anyorder.certify.pipeline import certify_item_set
    from anyorder.options import CertifyOptions, OracleOptions, require_strategy_limit

    if options is not None and settings:
        raise InputError("give the certify options either as an options object or as keywords, not both")
    if isinstance(oracle, str):
        settings["oracle"] = OracleOptions(oracle)  # type: ignore[arg-type]
    elif isinstance(oracle, OracleOptions):
        settings["oracle"] = oracle
    options = options if options is not None else CertifyOptions(**settings)
    require_strategy_limit(options)  # before the items load, which can take seconds
    deadline = deadline_after(options.time_limit)  # the limit covers loading the items too
    item_set = as_item_set(items, units)
    boxes = _catalogue(container, containers)
    if deadline is not None:
        left = remaining(deadline)
        if left <= 0:
            raise TimeLimitReached(options.time_limit)
        options = options.replace(time_limit=left)
    planner = oracle if oracle is not None and not isinstance(oracle, (str, OracleOptions)) else options.oracle.build()
    outcome = certify_item_set(item_set.items, boxes, planner, options, progress=progress)
    return CertifyResult(outcome.certified, outcome.container, Certificate(outcome.document), outcome.summary(),
                         dict(outcome.stats), outcome.timed_out)


def check(certificate: Certificate | Mapping[str, Any] | str | os.PathLike, *, limits: Any = None,
          geometry: bool = True, abstract: bool = False, time_limit: float | None = None) -> Any:
    """Recheck a certificate without trusting any solver (``anyorder check``).

    ``abstract`` accepts a certificate of abstract plans (``"geometry": false``,
    coverage checked only); ``time_limit`` (seconds) raises
    :class:`~anyorder.errors.TimeLimitReached` past it.  A certificate is
    first matched against the shipped JSON Schema
    (``anyorder/data/certificate.schema.json``, with :mod:`jsonschema`); each
    violation is a reason ``schema: ...`` beside the checker's own.

    Returns
    -------
    anyorder.proofs.check.CheckReport
        ``valid``, every reason for rejecting, ``stats``.

    Examples
    --------
    >>> r = certify_items(["2 x box:0.1,0.1,0.1"], container="small-mailer", oracle="synthetic")
    >>> check(r.certificate).valid, check(r.certificate, abstract=True).valid
    (False, True)
    """
    from anyorder.proofs.check import CheckLimits, check_certificate

    from anyorder.proofs.certificate import FORMAT
    from anyorder.proofs.check import CheckReport
    from anyorder.schema import schema_problems

    cert = _certificate(certificate)
    report = check_certificate(cert.document, cert.base_dir or Path.cwd(), limits=limits or CheckLimits(),
                               geometry=geometry, abstract=abstract, time_limit=time_limit)
    if cert.document.get("format") != FORMAT:
        return report
    shape = [f"schema: {p}" for p in schema_problems(cert.document, "certificate")]
    if not shape:
        return report
    return CheckReport(False, shape + [r for r in report.reasons if r not in shape], dict(report.stats),
                       report.abstract)


@dataclass(frozen=True)
class PackResult:
    """The placements for an arrival order.

    Attributes
    ----------
    plan : int or None
        NDOP: the index of the plan followed; QOP: None.
    steps : list of Placement
        What to do, in order (holds and places).
    """

    plan: int | None
    steps: list[Placement]

    @property
    def placed(self) -> list[Placement]:
        """The place steps only."""
        return [p for p in self.steps if p.action == "place"]


def pack(certificate: Certificate | Mapping[str, Any] | str | os.PathLike, order: Sequence[str]) -> PackResult:
    """Run a certificate on an arrival order (``anyorder pack``): NDOP the whole order, QOP one arrival after another.

    Raises
    ------
    InputError
        An item not in the certificate, repeated, or (NDOP) missing.
    anyorder.policy.PolicyBroken
        If the certificate does not handle the order.

    Examples
    --------
    >>> r = certify_items(["2 x box:0.1,0.1,0.1"], container="small-mailer", mode="qop", oracle="synthetic")
    >>> [p.item for p in pack(r.certificate, ["box#2", "box#1"]).placed]
    ['box#2', 'box#1']
    """
    runner = _certificate(certificate).runner()
    if runner.kind == "ndop":
        index, actions = runner.schedule(list(order))
        return PackResult(index, [runner.placement(a, index) for a in actions])
    packer = runner.packer()
    steps = [runner.placement(a) for item in order for a in packer.arrive(item)]
    return PackResult(None, steps)


class Arrivals:
    """A QOP session: tell it each arrival, get what to do (``anyorder pack`` reading stdin).

    Examples
    --------
    >>> r = certify_items(["2 x box:0.1,0.1,0.1"], container="small-mailer", mode="qop", oracle="synthetic")
    >>> session = Arrivals(r.certificate)
    >>> [p.action for p in session.arrive("box#1")]
    ['place']
    """

    def __init__(self, certificate: Certificate | Mapping[str, Any] | str | os.PathLike) -> None:
        self.runner = _certificate(certificate).runner()
        if self.runner.kind != "qop":
            raise InputError("arrivals one by one need a QOP certificate (NDOP: pack the whole order)")
        self.packer = self.runner.packer()

    def arrive(self, item: str) -> list[Placement]:
        """What to do now that ``item`` has arrived (the session is unchanged on an InputError)."""
        return [self.runner.placement(a) for a in self.packer.arrive(item)]
