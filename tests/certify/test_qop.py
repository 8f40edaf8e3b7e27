"""QOP-Solve: every arrival sequence, walked through the policy tree, is a feasible execution."""

from __future__ import annotations

import itertools

import pytest

from anyorder.certify.qop import certify_qop
from anyorder.model import CDG, Container, Item, Plan, Pose
from anyorder.options import CertifyOptions
from anyorder.oracle.synthetic import SyntheticOracle
from anyorder.oracle.table import TableOracle
from anyorder.policy import Packer

UNCAPPED = CertifyOptions(max_plans=None, max_nodes=None)  # the solvers' own tests run without caps

BOX = Container("box", 1.0, 1.0, 1.0)


def _items(n: int) -> list[Item]:
    return [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(n)]


def _pose(x: float) -> Pose:
    return Pose(Pose.identity().rotation, (x, 0.0, 0.0))


def explained_by_some_plan(plans, placements, classes) -> bool:
    """Some plan explains the placements in order: same pose and class, each a root of what is left."""
    cls = classes or {v: v for v, _ in placements}
    for plan in plans:
        used: set[str] = set()
        for real, pose in placements:
            match = [r for r in plan.cdg.items if r not in used and cls[r] == cls[real] and plan.poses[r] == pose]
            if not match or not plan.cdg.ancestors[match[0]] <= used:
                break
            used.add(match[0])
        else:
            return True
    return False


def _run(result, ids, classes, k):
    """Walk every arrival order through the tree; check the buffer and the placements."""
    for arrivals in itertools.permutations(ids):
        packer = Packer(result.root, result.plans, ids, buffer=k, classes=classes)
        arrived, held, placements = set(), set(), []
        for v in arrivals:
            arrived.add(v)
            for a in packer.arrive(v):
                if a.kind == "hold":
                    held.add(a.item)
                else:
                    assert a.item in arrived and a.item not in {x for x, _ in placements}
                    held.discard(a.item)
                    placements.append((a.item, a.pose))
            assert len(held) <= k
        assert not held and len(placements) == len(ids)
        assert explained_by_some_plan(result.plans, placements, classes), arrivals


@pytest.mark.parametrize("p", [1.0, 0.5, 0.0])
@pytest.mark.parametrize("n", [3, 4, 5])
def test_every_path_is_a_feasible_execution(p, n):
    items = _items(n)
    r = certify_qop(items, BOX, SyntheticOracle(p, seed=n), UNCAPPED)
    assert r.certified
    _run(r, [i.id for i in items], None, 0)


@pytest.mark.parametrize("k", [1, 2])
@pytest.mark.parametrize("n", [3, 4, 5])
def test_buffered_tree(k, n):
    items = _items(n)
    r = certify_qop(items, BOX, SyntheticOracle(1.0, seed=n), UNCAPPED.replace(buffer=k))
    assert r.certified
    _run(r, [i.id for i in items], None, k)
    plain = certify_qop(items, BOX, SyntheticOracle(1.0, seed=n), UNCAPPED)
    assert r.stats["oracle_calls"] <= plain.stats["oracle_calls"]


@pytest.mark.parametrize("n, kinds, k", [(4, 2, 0), (5, 2, 0), (5, 3, 0), (4, 2, 1), (5, 2, 1)])
def test_class_tree(n, kinds, k):
    items = _items(n)
    classes = {f"i{j}": f"c{j % kinds}" for j in range(n)}
    r = certify_qop(items, BOX, SyntheticOracle(1.0, seed=2), UNCAPPED.replace(buffer=k), classes=classes)
    assert r.certified
    _run(r, [i.id for i in items], classes, k)
    # branching on classes: the root has one child per class
    assert len(r.root.children) == kinds


def test_fig5_incompleteness():
    """The greedy QOP-Solve commits to A's first location and fails, although a policy exists."""
    ids = ("A", "B", "C")
    first = Plan(ids, {"A": _pose(0.0), "B": _pose(0.3), "C": _pose(0.6)}, CDG(ids, [("B", "C")]))
    spread = Plan(ids, {"A": _pose(0.9), "B": _pose(0.3), "C": _pose(0.6)}, CDG(ids, []))
    items = [Item(v, "box:0.1,0.1,0.1") for v in ids]
    failed = certify_qop(items, BOX, TableOracle([first, spread]), UNCAPPED, revisions=0)
    assert not failed.certified
    assert failed.failed_prefix == ("A", "C")
    # Revising A's placement once its subtree fails: a plan for the failing arrivals A, C moves A.
    revised = certify_qop(items, BOX, TableOracle([first, spread]), UNCAPPED)
    assert revised.certified and revised.stats["revisions"] == 1 and revised.stats["revision_plans"] == 1
    assert revised.root.children["A"].packed == [("A", _pose(0.9))]
    _run(revised, list(ids), None, 0)
    # The other placement of A is a policy on its own: every order is compatible with it.
    ok = certify_qop(items, BOX, TableOracle([spread, first]), UNCAPPED)
    assert ok.certified and ok.stats["plans"] == 1


def test_tree_cap():
    r = certify_qop(_items(5), BOX, SyntheticOracle(1.0, seed=0), CertifyOptions(max_nodes=10))
    assert not r.certified and "cap" in r.failure.reason
