"""The contract between the certification solvers and any offline planner.

An oracle is anything with a ``plan`` method of the :class:`Oracle` shape: the
heightmap planner on real meshes, the artificial planner of the experiments, or
a user's own.  It answers either a :class:`~anyorder.model.Plan` or a
:class:`PlanFailure` that says why.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from anyorder.model import Container, Edge, Item, ItemId, Plan, Pose


CONTACT_TOLERANCE = 0.0005
"""Metres: two surfaces touch (and can push each other) only where they come within 0.5 mm."""
FRICTION_SAFETY = 1.25
"""The planner balances every pile with friction ``mu / FRICTION_SAFETY`` (0.4 for mu = 0.5), a margin
against rounding and small shocks; certificates record and the checker uses the true ``mu``."""
TILT_MARGIN_DEGREES = 3.0
"""... and every pile it builds must also stand with gravity tilted 3 degrees towards any of eight directions (a
sideways push of 5 % of each item's weight): a load that the contacts hold only at the border of a support, where
the 0.5 mm tolerance widens a curved item's line of contact into a patch, is rejected (a bowl on a lying mustard
bottle rolled it over in the physics replay)."""
TOUCH_TOLERANCE = 0.0001
"""Metres: ... and every pile it builds must also balance upright (friction ``mu / FRICTION_SAFETY``) with its contacts
with the floor and walls taken within 0.1 mm only, the points that really touch (settling rests an item on points
within this gap): the 0.5 mm tolerance widens a thin item's line of contact with the floor into a strip, and a load
from above can balance on points up to 0.5 mm off it that the tilt margin does not test (a fork lying on the floor
rocked 10 degrees under a clamp laid on it in the physics replay).  Contacts between two items keep the 0.5 mm
tolerance in that check (see ``planner._touching_contacts``)."""


@dataclass(frozen=True)
class PhysicsParams:
    """The physical tolerances every check uses (and a certificate records).

    Attributes
    ----------
    mu : float
        Coulomb friction coefficient between any two surfaces.
    contact_margin : float
        Metres; surfaces closer than this are in contact (``CONTACT_TOLERANCE``, 0.5 mm).
    penetration_tolerance : float
        Metres; touching is allowed, interpenetration deeper than this is not.
    """

    mu: float = 0.5
    contact_margin: float = CONTACT_TOLERANCE
    penetration_tolerance: float = 0.0005


@dataclass(frozen=True)
class PlanFailure:
    """Why an oracle could not produce a plan.

    Tell it from a plan with ``isinstance(answer, PlanFailure)``; like any
    object it is true in a boolean test.

    Attributes
    ----------
    reason : str
        One line, naming the item that could not be placed when there is one.
    item : str or None
        That item.
    stats : dict
        Counts and times of the failed attempt.
    """

    reason: str
    item: ItemId | None = None
    stats: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Oracle(Protocol):
    """Offline-Pack: a feasible plan honouring fixed poses and required precedences.

    ``fixed`` items keep their poses (the items already in the box); every pair
    ``(before, after)`` of ``precedences`` must hold in the plan's order (an
    arrival prefix is the chain case); ``prior`` is a plan whose poses should be
    tried first; with ``buffer = k`` the planner may delay up to k arrived items.
    A planner that works long should poll
    :func:`~anyorder.deadline.check_planning_deadline`, which raises
    :class:`~anyorder.errors.TimeLimitReached` once the caller's deadline passes.
    """

    def plan(
        self,
        items: Sequence[Item],
        container: Container,
        *,
        fixed: Mapping[ItemId, Pose] | None = None,
        prior: Plan | None = None,
        precedences: Sequence[Edge] = (),
        buffer: int = 0,
    ) -> Plan | PlanFailure: ...
