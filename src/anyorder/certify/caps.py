"""The certifier's own caps: a search that stops at one has refuted nothing.

NDOP stops past ``max_plans`` plans and QOP past ``max_nodes`` tree nodes.  Such a
stop is reported as a :class:`CapReached`, a :class:`~anyorder.oracle.base.PlanFailure`
that says no arrival order was shown to be unpackable, so the container search,
the attempt file and the command line can tell it from a refutation.
"""

from __future__ import annotations

from dataclasses import dataclass

from anyorder.oracle.base import PlanFailure


@dataclass(frozen=True)
class CapReached(PlanFailure):
    """The search stopped at a cap of its own (plans or tree nodes), not at an order that cannot be packed.

    Examples
    --------
    >>> stop = CapReached("plan cap of 50 reached")
    >>> isinstance(stop, PlanFailure), stop.reason
    (True, 'plan cap of 50 reached')
    """
