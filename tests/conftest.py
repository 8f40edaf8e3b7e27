"""Shared test helpers."""

from __future__ import annotations

from functools import lru_cache

import pytest

from anyorder.model import Container, Plan
from anyorder.oracle.base import PhysicsParams
from anyorder.oracle.collision import CollisionScene, contained
from anyorder.oracle.contacts import find_contacts
from anyorder.oracle.gripper import Gripper, grasp_candidates, gripper_mesh
from anyorder.oracle.loading import loading_obstructions
from anyorder.oracle.render import plan_bodies
from anyorder.oracle.stability import pile_equilibrium

PARAMS = PhysicsParams()
TOL = PARAMS.penetration_tolerance


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under pytest-xdist (``make test``), the tests sharing a module-scoped fixture run on one worker.

    ``--dist loadgroup`` hands out the other tests one by one, so the workers stay evenly loaded, while a
    module's certificate or meshes (built once per module) are built once in the whole run, not once per worker.
    """
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is not None and any(
                defs and defs[-1].scope == "module" for defs in info.name2fixturedefs.values()):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


class PlanChecker:
    """Re-runs every feasibility check of a plan on any set of placed items."""

    def __init__(self, plan: Plan, items, container: Container) -> None:
        self.bodies = plan_bodies(plan, items)
        self.container = container
        self.contacts = find_contacts(list(self.bodies.values()), container, PARAMS.contact_margin)
        self.gripper = Gripper()

    def pairwise_clear(self) -> bool:
        scene = CollisionScene()
        for body in self.bodies.values():
            if not contained(body.mesh, self.container, TOL) or scene.penetrations(body.mesh, TOL):
                return False
            scene.add(body)
        return True

    @lru_cache(maxsize=None)
    def stable(self, placed: frozenset) -> bool:
        pile = [b for v, b in self.bodies.items() if v in placed]
        return pile_equilibrium(pile, self.contacts, PARAMS).stable

    @lru_cache(maxsize=None)
    def loadable(self, item: str, present: frozenset) -> bool:
        body = self.bodies[item]
        others = [b for v, b in self.bodies.items() if v in present]
        return any(
            not loading_obstructions(body, gripper_mesh(self.gripper, body, g), others, self.container, TOL)
            for g in grasp_candidates(self.gripper, body)
        )

    def order_feasible(self, order) -> bool:
        placed: frozenset = frozenset()
        for v in order:
            if not self.loadable(v, placed):
                return False
            placed = placed | {v}
            if not self.stable(placed):
                return False
        return True



@pytest.fixture
def plan_checker():
    """The :class:`PlanChecker` class: every feasibility check of a plan, on any set of placed items."""
    return PlanChecker


def check_unreadable_json(load, tmp_path, broken: str) -> None:
    """``load`` refuses a missing file and a file holding the text ``broken`` (not JSON) with an InputError each."""
    from anyorder.errors import InputError

    with pytest.raises(InputError, match="does not exist"):
        load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(broken)
    with pytest.raises(InputError, match="not valid JSON"):
        load(bad)


@pytest.fixture
def unreadable_json():
    """:func:`check_unreadable_json`, for tests of the loaders of each JSON input."""
    return check_unreadable_json
