"""Compact NDOP rounds: the order table and the synthetic oracle on index arrays, the plans made at the end.

Once a plain ``sat`` session answers from its table of every order with the
order itself as witness (:meth:`SatPlainSession.answers_with_orders`), a round
of :func:`~anyorder.certify.ndop.certify_ndop` with the synthetic oracle is
three compiled calls and two draws: the first clear order of the table,
written to a row of an array and checked against the CDG added last
(:func:`~anyorder.certify.order_table_kernel.next_order`); the plan for its
chain (:meth:`~anyorder.oracle.synthetic.ChainPlans.draw`: the same draws and
the same reduced CDG as :func:`~anyorder.oracle.synthetic.plain_plan`, as edge
codes and predecessor masks); the marking of that CDG's linear extensions.
No :class:`~anyorder.model.Counterexample`, request or :class:`~anyorder.model.Plan`
is made per round: the plans are made from the arrays when the run ends, and
they, the counterexample of a plan cap, the statistics and the progress calls
are those of the general loop.

:func:`compact_route` says whether a run may take these rounds; every other run
(another oracle or engine, a buffer, classes, minimised or several
counterexamples per round) keeps the general loop throughout.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from anyorder.certify.sessions import CoverageSession, SatPlainSession
from anyorder.deadline import remaining as time_left
from anyorder.errors import TimeLimitReached
from anyorder.model import Container, Counterexample, Item, ItemId, Plan
from anyorder.notices import plural
from anyorder.options import CertifyOptions
from anyorder.orders import InvalidCounterexample

FIRST_ROWS = 1 << 16
"""Rows of the order array first allocated (doubled when full)."""


def compact_route(
    oracle: Any, items: Sequence[Item], container: Container, options: CertifyOptions,
    classes: Mapping[ItemId, str] | None, session: CoverageSession,
) -> Any:
    """The oracle's chain route (:class:`~anyorder.oracle.synthetic.ChainPlans`) when a run may take compact rounds, else None.

    Examples
    --------
    >>> from anyorder.oracle.synthetic import SyntheticOracle
    >>> items = [Item(v, "box:0.1,0.1,0.1") for v in "abc"]
    >>> box = Container("c", 1, 1, 1)
    >>> compact_route(SyntheticOracle(), items, box, CertifyOptions(), None, SatPlainSession("abc")) is not None
    True
    >>> compact_route(SyntheticOracle(), items, box, CertifyOptions(buffer=1), None, SatPlainSession("abc"))
    """
    from anyorder.oracle.synthetic import ChainPlans

    if (options.engine != "sat" or type(options.buffer) is not int or options.buffer != 0 or classes is not None
            or options.minimize != "none" or options.counterexamples != 1):
        return None
    if not isinstance(session, SatPlainSession) or session.table_after is None:
        return None
    if tuple(it.id for it in items) != session.items:
        return None
    return ChainPlans.open(oracle, items, container)


def compact_rounds(
    session: SatPlainSession,
    route: Any,
    stats: dict[str, Any],
    *,
    done: int,
    max_plans: int | None,
    deadline: float | None,
    progress: Callable[[dict[str, Any]], None] | None,
    container: str,
    out_of_time: Callable[[int], TimeLimitReached],
) -> tuple[bool, Counterexample | None, list[Plan]]:
    """The rounds of :func:`~anyorder.certify.ndop.certify_ndop` from here on, on the session's table.

    Parameters
    ----------
    session : SatPlainSession
        Answering from its table with the order as witness; its table gets every new plan's orders.
    route : ChainPlans
        The synthetic oracle's chain route.
    stats : dict
        The run's statistics, updated as the general loop updates them.
    done : int
        Plans found before these rounds (for the progress calls and the plan cap).
    max_plans, deadline, progress, container
        The run's plan cap, deadline, progress callback and container name.
    out_of_time : callable
        Given the plans found here, the exception to raise when the deadline passes.

    Returns
    -------
    (certified, counterexample, plans)
        True and None when the plans cover every order; False and the
        uncovered counterexample at the plan cap; the plans found here, in order.

    Raises
    ------
    TimeLimitReached
        From ``out_of_time`` when the deadline passes.
    """
    from anyorder.certify import order_table_kernel as kernel

    table = session.table
    n = route.n
    bits, extra, fact, total = table.bits, table.extra, table.fact, table.total
    rows = FIRST_ROWS
    orders = np.zeros((rows, n), dtype=np.uint8)
    counts = np.zeros(rows, dtype=np.uint8)
    codes = np.zeros(rows * n, dtype=np.uint8)
    # the first answer is checked against the CDGs added since the session's last one, as the session checks them;
    # its mask rejects every order (each item after all others)
    fresh = session.take_fresh()
    full = (1 << n) - 1
    last = np.array([full ^ (1 << i) for i in range(n)], dtype=np.int64)
    one = plural(1, "counterexample")
    perf = time.perf_counter
    session_stats = session.stats
    start = table.scan_start
    k = at = 0
    certified = False
    cx: Counterexample | None = None
    try:
        while True:
            t0 = perf()
            if deadline is not None and time_left(deadline) <= 0:
                raise out_of_time(k)
            if k == rows:
                orders = np.concatenate([orders, np.zeros_like(orders)])
                counts = np.concatenate([counts, np.zeros_like(counts)])
                rows *= 2
            start, state = kernel.next_order(bits, extra, start, total, n, fact, orders, k, last)
            t1 = perf()
            stats["verify_calls"] += 1
            stats["verify_seconds"] += t1 - t0
            session_stats["calls"] += 1
            session_stats["seconds"] += t1 - t0
            if state == 2:
                raise InvalidCounterexample("the session's order is compatible with a CDG just added")
            if state == 0:
                certified = True
                break
            if fresh:
                order = tuple([session.items[i] for i in orders[k].tolist()])
                for g in fresh:
                    if g.is_compatible(order):
                        raise InvalidCounterexample("the session's order is compatible with a CDG just added")
                fresh = []
            stats["rounds"] += 1
            if progress:
                progress({"stage": "planning", "plans": done + k, "planning": one, "container": container})
            if max_plans is not None and done + k + 1 > max_plans:
                order = tuple([session.items[i] for i in orders[k].tolist()])
                cx = Counterexample(order, order, tuple(zip(order, order[1:])))
                break
            if deadline is not None and time_left(deadline) <= 0:
                raise out_of_time(k)
            stats["oracle_calls"] += 1
            if at + n * n > codes.shape[0]:
                codes = np.concatenate([codes, np.zeros_like(codes)])
            t2 = perf()
            count = route.draw(orders, k, codes, at)
            stats["oracle_seconds"] += perf() - t2
            counts[k] = count
            at += count
            k += 1
            last = route.pred
            table.covered += int(kernel.mark_extensions(last, n, fact, bits, start << 6))
    finally:
        table.scan_start = int(start)
        session.count_edges(at)  # every plan's edges: the codes written
    return certified, cx, route.plans(orders[:k], counts[:k], codes[:at])
