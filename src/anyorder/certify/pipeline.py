"""The whole job for one item set: pick the container, certify, write the certificate.

:func:`certify_item_set` is what ``anyorder certify`` and the batch runner call:
it resolves classes, runs container optimisation (or a single named container),
and returns the certificate (or the attempt record of a refutation) ready to save.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from anyorder.certify.containers import ContainerChoice, optimise_container
from anyorder.certify.export import build_attempt, build_certificate
from anyorder.certify.ndop import NdopResult
from anyorder.certify.qop import QopResult
from anyorder.model import Container, Item, ItemId
from anyorder.notices import plural
from anyorder.options import CertifyOptions, ClassesMode


@dataclass(frozen=True)
class CertifyOutcome:
    """What :func:`certify_item_set` found.

    Attributes
    ----------
    certified : bool
        True iff some container got a guarantee.
    container : Container or None
    result : NdopResult, QopResult or None
        The winning guarantee.
    document : dict
        The certificate (``anyorder-certificate/1``) or attempt (``anyorder-attempt/1``).
    choice : ContainerChoice
        Every container tried.
    stats : dict
        ``seconds``, ``oracle_calls``, ``plans`` / ``nodes``.
    """

    certified: bool
    container: Container | None
    result: NdopResult | QopResult | None
    document: dict[str, Any]
    choice: ContainerChoice
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def timed_out(self) -> bool:
        """True iff nothing was certified and the time limit stopped the search (not a refutation)."""
        return not self.certified and self.document.get("timed_out") is not None

    def summary(self) -> str:
        """One line for a person."""
        tried = ", ".join(f"{a.container}: {a.outcome}" for a in self.choice.attempts)
        if self.timed_out:
            return f"no answer: the time limit was reached ({tried or 'no container tried'})"
        if not self.certified or self.result is None or self.container is None:
            return f"no guarantee found ({tried})"
        kind = "QOP" if isinstance(self.result, QopResult) else "NDOP"
        plans = plural(len(self.result.plans), "plan")
        size = f"{plural(self.result.stats.get('nodes', 0), 'tree node')}, {plans}" if kind == "QOP" else plans
        extra = f", buffer {self.result.buffer}" if self.result.buffer else ""
        extra += ", with classes" if self.result.classes else ""
        return (f"{kind} guarantee in container {self.container.name} (cost {self.container.cost:g}){extra}: "
                f"{size}, {plural(self.stats.get('oracle_calls', 0), 'planner call')}, {self.stats.get('seconds', 0):.2f} s "
                f"[{tried}]")


def resolve_classes(items: Sequence[Item], mode: ClassesMode) -> dict[ItemId, str] | None:
    """``auto``: the items' classes when some class has two or more items; ``none``: no classes.

    Examples
    --------
    >>> resolve_classes([Item("a", "ycb:x"), Item("b", "ycb:x")], "auto")
    {'a': 'ycb:x', 'b': 'ycb:x'}
    >>> resolve_classes([Item("a", "ycb:x"), Item("b", "ycb:y")], "auto") is None
    True
    """
    if mode == "none":
        return None
    classes = {i.id: (i.class_name or i.source) for i in items}
    counts: dict[str, int] = {}
    for c in classes.values():
        counts[c] = counts.get(c, 0) + 1
    return classes if any(n > 1 for n in counts.values()) else None


def certify_item_set(
    items: Sequence[Item],
    catalogue: Sequence[Container],
    oracle: Any,
    options: CertifyOptions = CertifyOptions(),
    *,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> CertifyOutcome:
    """Certify one item set over a catalogue (give a one-container list to force a box).

    Parameters
    ----------
    items : sequence of Item
    catalogue : sequence of Container
    oracle : Oracle
        The offline planner; its ``name`` attribute (else its type name) is
        recorded in the certificate's informational ``solver`` block.
    options : CertifyOptions
        Mode, engine, strategy, buffer, classes, caps, time limit, workers.
    progress : callable, optional
        As in :func:`~anyorder.certify.containers.optimise_container`.

    Returns
    -------
    CertifyOutcome

    Examples
    --------
    >>> from anyorder.oracle.synthetic import SyntheticOracle
    >>> items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(3)]
    >>> out = certify_item_set(items, [Container("c", 1, 1, 1)], SyntheticOracle(0.5, seed=0))
    >>> out.certified, out.document["format"]
    (True, 'anyorder-certificate/1')
    """
    start = time.perf_counter()
    choice = optimise_container(items, catalogue, oracle, options, classes=resolve_classes(items, options.classes),
                                progress=progress)
    stats = dict(choice.stats)
    stats["seconds"] = round(time.perf_counter() - start, 6)
    attempts = [{"container": a.container, "outcome": a.outcome, "seconds": round(a.seconds, 6), "detail": a.detail}
                for a in choice.attempts]
    if choice.container is None or not isinstance(choice.result, (NdopResult, QopResult)):
        cx = _last_counterexample(choice)
        timed_out = [a.container for a in choice.attempts if a.outcome == "timeout"]
        tried = {a.container for a in choice.attempts}
        not_tried = [c.name for c in sorted(catalogue, key=lambda c: (c.cost, c.name)) if c.name not in tried]
        capped = [a for a in choice.attempts if a.outcome == "capped"]
        # A cap of the search is no refutation either: the boxes it stopped are named with their caps.
        at_caps = f"; stopped at a cap, not refuted: {', '.join(f'{a.container} ({a.detail})' for a in capped)}"
        if timed_out or (not_tried and options.time_limit is not None):
            # Out of time is not a refutation: the boxes not refuted are named, not counted as failures.
            parts = ([f"out of time in {', '.join(timed_out)}"] if timed_out else []) + (
                [f"not tried: {', '.join(not_tried)}"] if not_tried else [])
            reason = "time limit reached before an answer: " + "; ".join(parts) + (at_caps if capped else "")
            document = build_attempt(items, attempts, reason, cx)
            document["timed_out"] = timed_out
            document["not_tried"] = not_tried
        else:
            reason = "no container of the catalogue has a guarantee" + (at_caps if capped else "")
            document = build_attempt(items, attempts, reason, cx)
        if capped:
            document["capped"] = [a.container for a in capped]
        return CertifyOutcome(False, None, None, document, choice, stats)
    oracle_name = getattr(oracle, "name", None) or type(oracle).__name__
    solver = {"mode": options.mode, "engine": options.engine, "oracle": oracle_name, "attempts": attempts}
    document = build_certificate(choice.result, items, oracle, solver)
    return CertifyOutcome(True, choice.container, choice.result, document, choice, stats)


def _last_counterexample(choice: ContainerChoice) -> dict[str, Any] | None:
    """The arrival order that could not be packed in the last container that got as far as certifying."""
    last = choice.last_refuted
    if isinstance(last, NdopResult) and last.counterexample is not None:
        return {"container": last.container.name, "reason": last.failure.reason if last.failure is not None else "",
                **last.counterexample.to_json()}
    if isinstance(last, QopResult):
        return {"container": last.container.name, "reason": last.failure.reason if last.failure is not None else "",
                "prefix": list(last.failed_prefix)}
    return None
