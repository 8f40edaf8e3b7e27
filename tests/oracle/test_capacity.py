"""The capacity bounds never reject a set the planner packs, and refute without any placement search."""

from __future__ import annotations

from unittest import mock

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anyorder.model import Container, Item, Plan
from anyorder.oracle import planner as planner_module
from anyorder.oracle.capacity import capacity_refutation
from anyorder.oracle.items import load_shape
from anyorder.oracle.planner import HeightmapPlanner

size = st.integers(2, 20).map(lambda k: k / 100)
primitive = st.one_of(
    st.tuples(size, size, size).map(lambda d: "box:{},{},{}".format(*d)),
    st.tuples(st.integers(1, 8).map(lambda k: k / 100), size).map(lambda d: "cylinder:{},{}".format(*d)),
)


def refute(items, box, planner):
    shapes = {it.id: load_shape(it) for it in items}
    return capacity_refutation(shapes, box, yaw_steps=planner.yaw_steps, tolerance=planner.params.penetration_tolerance)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(primitive, min_size=1, max_size=4), st.tuples(size, size, size))
def test_bounds_never_reject_a_set_the_planner_packs(sources, dims):
    items = [Item(f"i{k}", s) for k, s in enumerate(sources)]
    box = Container("box", *dims)
    planner = HeightmapPlanner(resolution=0.01)
    if refute(items, box, planner) is None:
        return
    with mock.patch.object(planner_module, "capacity_refutation", lambda *a, **k: None):
        assert not isinstance(planner.plan(items, box), Plan)


def test_each_bound_refutes_before_any_placement_is_tried():
    planner = HeightmapPlanner(resolution=0.01)
    long_item = planner.plan([Item("rod", "box:0.5,0.02,0.02")], Container("small", 0.3, 0.3, 0.3))
    assert not isinstance(long_item, Plan) and long_item.item == "rod" and "exceeds container small" in long_item.reason
    assert planner.stats["verifications"] == 0 and planner.stats["refuted_by"] == "capacity bound"
    bricks = [Item(f"b{k}", "box:0.1,0.1,0.1") for k in range(9)]
    crowded = planner.plan(bricks, Container("cube", 0.2, 0.2, 0.2))  # 9 litres into 8
    assert not isinstance(crowded, Plan) and crowded.item in {b.id for b in bricks}
    assert "more than container cube holds" in crowded.reason
    assert planner.stats["verifications"] == 0
    # eight fit exactly: no bound may refuse them
    assert refute(bricks[:8], Container("cube", 0.2, 0.2, 0.2), planner) is None


def test_orientation_extents_are_kept_per_solid_and_equal_a_fresh_computation():
    import dataclasses

    import numpy as np

    from anyorder.oracle import capacity

    shape = load_shape(Item("b", "box:0.3,0.2,0.1"))
    fresh = np.array([np.ptp(np.asarray(shape.mesh.vertices) @ r.T, axis=0) for r in shape.orientations(4)])
    first = capacity.orientation_extents(shape, 4)
    assert np.array_equal(first, fresh) and capacity.orientation_extents(shape, 4) is first
    assert all(np.array_equal(a, b) for a, b in zip(capacity.shape_orientations(shape, 4), shape.orientations(4)))
    # other resting rotations of the same mesh are a different solid to the planner
    flat = dataclasses.replace(shape, resting=shape.resting[:1])
    assert len(capacity.orientation_extents(flat, 4)) < len(first)
