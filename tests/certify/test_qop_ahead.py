"""QOP new plans that make room for the arrivals that failed before (``certify_qop(..., ahead=...)``).

Once an arrival has found no placement in a new plan, every later new plan is first asked to pack it
(and one more such item) right after the arrival, at reduced effort; a refusal is followed by the plain
request at full effort, so it never refutes anything.  The planner is the skyline planner of
``test_qop_revisions`` with a reduced planner beside it: one that refuses every request (the worst a
reduced planner can do), or the planner itself.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings

from anyorder.certify.qop import certify_qop
from anyorder.errors import InputError
from anyorder.oracle.base import PlanFailure

from test_qop_revisions import (FIG5, REFUTED_BY_THE_GREEDY_TREE, UNCAPPED, SkylineOracle, _replays, _tree_reasons,
                                skyline_cases, skyline_items)


class _Refusing(SkylineOracle):
    """A reduced planner that refuses every request (and counts them)."""

    def plan(self, items, container, **kwargs):
        self.calls += 1
        return PlanFailure("refused at reduced effort", None)


class _WithReduced(SkylineOracle):
    """The skyline planner offering ``reduced_effort()``: a refusing planner, or itself."""

    def __init__(self, sizes, columns, rows, refusing: bool) -> None:
        super().__init__(sizes, columns, rows)
        self.quick = _Refusing(sizes, columns, rows) if refusing else self

    def reduced_effort(self):
        return self.quick


_LONG = ({"cube": (1, 1), "slab": (2, 1), "long": (3, 1)}, 3, 3)  # refuted after every revision
CASES = [(columns, rows, sizes, k, with_classes) for columns, rows, sizes, k, with_classes in REFUTED_BY_THE_GREEDY_TREE]
CASES += [(3, 3, FIG5, 0, False), (_LONG[1], _LONG[2], _LONG[0], 0, False)]


@pytest.mark.parametrize("columns, rows, sizes, k, with_classes", CASES)
def test_refused_requests_ahead_leave_the_search_as_it_was(columns, rows, sizes, k, with_classes):
    """Every request ahead refused: the same tree, plans, refutation and full-effort calls as without them."""
    classes = {v: f"{w}x{h}" for v, (w, h) in sizes.items()} if with_classes else None
    options = UNCAPPED.replace(buffer=k)
    plain_oracle = SkylineOracle(sizes, columns, rows)
    plain = certify_qop(plain_oracle.items(), plain_oracle.container(), plain_oracle, options, classes=classes,
                        ahead=0)
    oracle = _WithReduced(sizes, columns, rows, refusing=True)
    result = certify_qop(oracle.items(), oracle.container(), oracle, options, classes=classes)
    assert result.certified == plain.certified
    assert [p.poses for p in result.plans] == [p.poses for p in plain.plans]
    if plain.certified:
        assert result.root.to_json() == plain.root.to_json()
    else:
        assert (result.failure.reason, result.failed_prefix) == (plain.failure.reason, plain.failed_prefix)
    # the full-effort planner answered exactly the requests it answered before; the reduced one the rest
    assert oracle.calls == plain_oracle.calls
    assert oracle.quick.calls == result.stats["ahead_refusals"] and result.stats["ahead_plans"] == 0
    assert result.stats["oracle_calls"] == plain.stats["oracle_calls"] + oracle.quick.calls


def test_a_new_plan_is_asked_to_make_room_for_an_arrival_that_failed():
    # FIG5: the slab i2 fails once; every later new plan is asked to pack it right after the arrival
    oracle = _WithReduced(FIG5, 3, 3, refusing=True)
    result = certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED)
    assert result.certified and oracle.quick.calls >= 1
    asked = _WithReduced(FIG5, 3, 3, refusing=False)
    again = certify_qop(asked.items(), asked.container(), asked, UNCAPPED)
    assert again.certified and again.stats["ahead_plans"] >= 1
    assert _tree_reasons(again, list(FIG5)) == []
    _replays(again, asked)


def test_ahead_must_be_a_non_negative_integer():
    oracle = SkylineOracle(FIG5, 3, 3)
    with pytest.raises(InputError, match="planned ahead"):
        certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED, ahead=-1)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**skyline_cases())
def test_trees_planned_ahead_are_valid(shapes, columns, rows, k, with_classes):
    case = skyline_items(shapes, columns, rows, with_classes)
    if case is None:
        return
    sizes, classes = case
    oracle = _WithReduced(sizes, columns, rows, refusing=False)
    result = certify_qop(oracle.items(), oracle.container(), oracle, UNCAPPED.replace(buffer=k), classes=classes)
    if result.certified:
        assert _tree_reasons(result, list(sizes), classes) == []
        _replays(result, oracle, classes)
    else:
        assert "does not fit" in result.failure.reason or "refused" in result.failure.reason
