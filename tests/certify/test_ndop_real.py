"""NDOP on real YCB meshes: each plan re-verified on every order its CDG allows."""

from __future__ import annotations

import warnings
from itertools import permutations

import pytest

from anyorder.certify.brute import brute_force_coverage
from anyorder.certify.ndop import certify_ndop
from anyorder.model import Container
from anyorder.options import CertifyOptions
from anyorder.oracle.items import items_from_json
from anyorder.oracle.planner import HeightmapPlanner

UNCAPPED = CertifyOptions(max_plans=None, max_nodes=None)  # the solvers' own tests run without caps

SMALL = Container("small-mailer", 0.20, 0.15, 0.08)
SETS = {
    "3 items": ["ycb:008_pudding_box", "ycb:009_gelatin_box", "ycb:007_tuna_fish_can"],
    "4 items": ["ycb:009_gelatin_box", "ycb:009_gelatin_box", "ycb:008_pudding_box", "ycb:007_tuna_fish_can"],
}


# With contacts only within 0.5 mm, an item set by its resting pose onto a scanned box top touches it at a
# point or two: these stacks in the 8 cm mailer are found because the planner turns it about its contact
# until it rests on three points or a face.
@pytest.mark.parametrize("name", sorted(SETS))
def test_real_mesh_certificate_holds_on_every_compatible_order(name, plan_checker):
    items = list(items_from_json({"items": SETS[name]}).items)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # open scans are closed by their hulls
        result = certify_ndop(items, SMALL, HeightmapPlanner(), UNCAPPED.replace(engine="sat"))
    assert result.certified, result.failure
    ids = [i.id for i in items]
    assert brute_force_coverage(ids, [p.cdg for p in result.plans]) is None
    for plan in result.plans:
        check = plan_checker(plan, items, SMALL)
        assert check.pairwise_clear()
        compatible = [o for o in permutations(ids) if plan.cdg.is_compatible(o)]
        assert compatible
        for order in compatible:
            assert check.order_feasible(order), (plan.order, order)
    if name == "4 items":
        # the box is too low for everything flat: the pudding box must go on top of something
        assert len(result.plans) >= 2 and any(p.cdg.edges for p in result.plans)
