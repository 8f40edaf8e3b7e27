"""QOP with shared subtrees: a state (packed items at their poses, held items) is solved once.

The shared search must answer as the search that builds a subtree for every arrival prefix does, build
fewer nodes where prefixes meet, reuse a subtree only under a packing order its leaf plans allow, and
write certificates (``policy.subtrees``) that the checker walks path by path and rejects when tampered.
"""

from __future__ import annotations

import copy
import itertools

import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

import anyorder.certify.qop as qop
import anyorder.proofs.policy_check as policy_check
from anyorder.certify.export import plan_to_json
from anyorder.certify.qop import QopResult, certify_qop
from anyorder.model import CDG, Container, Item, Plan, Pose
from anyorder.options import CertifyOptions
from anyorder.oracle.base import PlanFailure
from anyorder.oracle.synthetic import SyntheticOracle
from anyorder.oracle.table import TableOracle
from anyorder.policy import Packer, policy_from_json, policy_to_json
from anyorder.proofs.policy_check import check_policy_tree

from test_qop import explained_by_some_plan
from test_qop_revisions import SkylineOracle, _replays, skyline_cases, skyline_items

UNCAPPED = CertifyOptions(max_plans=None, max_nodes=None)
BOX = Container("box", 1.0, 1.0, 1.0)


def _pose(x: float) -> Pose:
    return Pose(Pose.identity().rotation, (x, 0.0, 0.0))


def _reasons(result: QopResult, ids, classes=None, doc=None) -> list[str]:
    """The checker's walk of the certificate's policy entry (shared subtrees as written)."""
    doc = policy_to_json(result.root) if doc is None else doc
    plans = [plan_to_json(p) for p in result.plans]
    return check_policy_tree(list(ids), plans, [p.cdg for p in result.plans], doc["root"], buffer=result.buffer,
                             classes=classes, subtrees=doc.get("subtrees"))[0]


def _every_order(result: QopResult, ids, classes=None, k=0) -> None:
    """Every arrival order through the policy read back from its certificate entry: each item placed once."""
    root = policy_from_json(policy_to_json(result.root))
    for arrivals in itertools.permutations(ids):
        packer = Packer(root, result.plans, ids, buffer=k, classes=classes)
        placements = []
        for v in arrivals:
            placements += [(a.item, a.pose) for a in packer.arrive(v) if a.kind == "place"]
        assert sorted(v for v, _ in placements) == sorted(ids)
        assert explained_by_some_plan(result.plans, placements, classes), arrivals


def _items(ids) -> list[Item]:
    return [Item(v, "box:0.1,0.1,0.1") for v in ids]


# Four items on fixed poses; one plan's CDG needs only c before d, so a and b may come in either order and
# the prefixes (a, b) and (b, a) meet at the same two placements.
ABCD = ("a", "b", "c", "d")
POSES = {v: _pose(0.2 * k) for k, v in enumerate(ABCD)}


def _plan(edges) -> Plan:
    return Plan(ABCD, dict(POSES), CDG(ABCD, edges))


def test_prefixes_that_meet_share_one_subtree():
    plans = [_plan([("c", "d")]), _plan([("d", "c")])]
    plain = certify_qop(_items(ABCD), BOX, TableOracle(plans), UNCAPPED, share=False)
    shared = certify_qop(_items(ABCD), BOX, TableOracle(plans), UNCAPPED)
    assert plain.certified and shared.certified
    assert shared.stats["shared"] > 0 and plain.stats["shared"] == 0
    assert shared.stats["nodes"] < plain.stats["nodes"]
    # the tree it stands for is the unshared one, node for node
    assert shared.stats["tree_nodes"] == plain.stats["nodes"] == plain.stats["tree_nodes"]
    assert shared.root.to_json() == plain.root.to_json()
    after_ab = shared.root.children["a"].children["b"]
    after_ba = shared.root.children["b"].children["a"]
    assert after_ab is not after_ba and after_ab.children is after_ba.children
    doc = policy_to_json(shared.root)
    assert doc.get("subtrees") and "subtrees" not in policy_to_json(plain.root)
    assert _reasons(shared, ABCD) == [] and _reasons(plain, ABCD) == []
    _every_order(shared, ABCD)


# The same placements reached in an order one of the subtree's leaf plans forbids: plan 0 needs a before b,
# so the subtree found after (a, b) cannot serve (b, a), which a plan without that edge packs.
ORDERED = [_plan([("a", "b"), ("c", "d")]), _plan([("c", "d")]), _plan([("d", "c")])]


def test_a_subtree_is_not_shared_under_an_order_its_plans_forbid(monkeypatch):
    result = certify_qop(_items(ABCD), BOX, TableOracle(ORDERED), UNCAPPED)
    assert result.certified and _reasons(result, ABCD) == []
    assert result.root.children["a"].children["b"].children is not result.root.children["b"].children["a"].children
    _every_order(result, ABCD)
    # Sharing by the placements alone would hand (b, a) a leaf whose plan places b before a depends on it.
    monkeypatch.setattr(qop, "_honours", lambda packed, before: True)
    naive = certify_qop(_items(ABCD), BOX, TableOracle(ORDERED), UNCAPPED)
    assert naive.certified
    assert any("before items it depends on" in r for r in _reasons(naive, ABCD))


@pytest.mark.parametrize("p", [1.0, 0.7, 0.5, 0.3])
@pytest.mark.parametrize("n, k", [(4, 0), (5, 0), (4, 1), (5, 1), (6, 1)])
def test_shared_and_unshared_searches_certify_alike_on_synthetic_plans(p, n, k):
    items = _items([f"i{j}" for j in range(n)])
    ids = [i.id for i in items]
    options = UNCAPPED.replace(buffer=k)
    plain = certify_qop(items, BOX, SyntheticOracle(p, seed=n), options, share=False)
    shared = certify_qop(items, BOX, SyntheticOracle(p, seed=n), options)
    assert plain.certified == shared.certified
    assert shared.stats["nodes"] <= plain.stats["nodes"]
    if shared.certified:
        assert _reasons(shared, ids) == []
        _every_order(shared, ids, k=k)


@pytest.mark.parametrize("n, kinds, k", [(4, 2, 0), (5, 2, 0), (5, 3, 1)])
def test_shared_class_trees_check(n, kinds, k):
    items = _items([f"i{j}" for j in range(n)])
    ids = [i.id for i in items]
    classes = {f"i{j}": f"c{j % kinds}" for j in range(n)}
    options = UNCAPPED.replace(buffer=k)
    plain = certify_qop(items, BOX, SyntheticOracle(1.0, seed=2), options, classes=classes, share=False)
    shared = certify_qop(items, BOX, SyntheticOracle(1.0, seed=2), options, classes=classes)
    assert plain.certified and shared.certified
    assert _reasons(shared, ids, classes) == []
    _every_order(shared, ids, classes, k)


def test_the_node_cap_counts_a_shared_subtree_once():
    plans = [_plan([("c", "d")]), _plan([("d", "c")])]
    plain = certify_qop(_items(ABCD), BOX, TableOracle(plans), UNCAPPED, share=False)
    shared = certify_qop(_items(ABCD), BOX, TableOracle(plans), UNCAPPED)
    cap = CertifyOptions(max_nodes=shared.stats["nodes"])
    assert certify_qop(_items(ABCD), BOX, TableOracle(plans), cap).certified
    capped = certify_qop(_items(ABCD), BOX, TableOracle(plans), cap, share=False)
    assert plain.stats["nodes"] > cap.max_nodes and not capped.certified and "cap" in capped.failure.reason


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**skyline_cases(5))
def test_shared_and_unshared_searches_answer_alike_on_skylines(shapes, columns, rows, k, with_classes):
    case = skyline_items(shapes, columns, rows, with_classes)
    if case is None:
        return
    sizes, classes = case
    base = SkylineOracle(sizes, columns, rows)
    if isinstance(base.plan(base.items(), base.container()), PlanFailure):
        return
    options = UNCAPPED.replace(buffer=k)
    plain = certify_qop(base.items(), base.container(), SkylineOracle(sizes, columns, rows), options,
                        classes=classes, share=False)
    oracle = SkylineOracle(sizes, columns, rows)
    shared = certify_qop(oracle.items(), oracle.container(), oracle, options, classes=classes)
    assert shared.certified == plain.certified
    assert shared.stats["nodes"] <= plain.stats["nodes"]
    if shared.certified:
        assert _reasons(shared, list(sizes), classes) == []
        _replays(shared, oracle, classes)


# --- the checker on shared subtrees -------------------------------------------------------------------------

def _shared_certificate():
    result = certify_qop(_items(ABCD), BOX, TableOracle([_plan([("c", "d")]), _plan([("d", "c")])]), UNCAPPED)
    doc = policy_to_json(result.root)
    assert doc["subtrees"] and _reasons(result, ABCD, doc=doc) == []
    return result, doc


def _referring(doc):
    """(parent's children list, index) of every node naming a subtree, in the root's tree and the subtrees."""
    out = []
    stack = [doc["root"], *doc["subtrees"]]
    while stack:
        node = stack.pop()
        for i, child in enumerate(node.get("children") or []):
            if "subtree" in child:
                out.append((node["children"], i))
            stack.append(child)
    return out


@pytest.mark.parametrize("tamper, expected", [
    (lambda doc, ref: ref.update(subtree=len(doc["subtrees"])), "not a subtree written before"),
    (lambda doc, ref: ref.update(subtree=-1), "not a subtree written before"),
    (lambda doc, ref: ref.update(subtree="0"), "not a subtree written before"),
    (lambda doc, ref: ref.update(children=[]), "children or a leaf of its own"),
    (lambda doc, ref: ref.update(leaf={"plan": 0}), "children or a leaf of its own"),
    (lambda doc, ref: doc["subtrees"][ref["subtree"]].update(children=[]), "is not a list of children"),
])
def test_the_checker_rejects_a_tampered_reference(tamper, expected):
    result, doc = _shared_certificate()
    doc = copy.deepcopy(doc)
    siblings, i = _referring(doc)[0]
    tamper(doc, siblings[i])
    assert any(expected in r for r in _reasons(result, ABCD, doc=doc))


def test_a_subtree_naming_itself_or_a_later_one_is_rejected_without_looping():
    result, doc = _shared_certificate()
    doc = copy.deepcopy(doc)
    # a node inside subtree 0 names subtree 0: a cycle, refused (only earlier subtrees may be named)
    body = doc["subtrees"][0]
    child = body["children"][0]
    child.pop("children", None)
    child.pop("leaf", None)
    child["subtree"] = 0
    assert any("not a subtree written before" in r for r in _reasons(result, ABCD, doc=doc))


def test_a_pose_changed_inside_a_shared_subtree_is_found_on_every_path_through_it():
    result, doc = _shared_certificate()
    doc = copy.deepcopy(doc)
    body = doc["subtrees"][0]
    placed = next(c for c in body["children"] if c.get("packed"))
    placed["packed"][0][1][0][3] += 0.05
    reasons = _reasons(result, ABCD, doc=doc)
    naming = sum(1 for siblings, i in _referring(doc) if siblings[i]["subtree"] == 0)
    assert naming >= 2 and len([r for r in reasons if "at the pose where" in r]) >= naming


def test_a_shared_subtree_under_an_order_its_leaf_plan_forbids_is_rejected():
    # Hand-written: the subtree after {a, b} ends in plan 0's leaf, which needs a before b; the path b, a names it.
    def node(v, leaf=None, **rest):
        out = {"arrival": v, "item": v, "packed": [[v, POSES[v].matrix()]], "buffer": []}
        if leaf is not None:
            out["leaf"] = {"plan": leaf, "assignment": {}}
        return {**out, **rest}

    plan = _plan([("a", "b")])
    tail = {"children": [node("c", leaf=0), node("d", leaf=0)]}
    root = {"arrival": None, "item": None, "packed": [], "buffer": [], "children": [
        node("a", children=[node("b", subtree=0), node("c", leaf=0), node("d", leaf=0)]),
        node("b", children=[node("a", subtree=0), node("c", leaf=0), node("d", leaf=0)]),
        node("c", leaf=0), node("d", leaf=0)]}
    reasons = check_policy_tree(list(ABCD), [plan_to_json(plan)], [plan.cdg], root, subtrees=[tail])[0]
    for path in ("b,a,c", "b,a,d"):  # both paths through the subtree after b, a; none after a, b
        assert f"policy tree after {path}: 'b' was placed (as plan 0's 'b') before items it depends on" in reasons
    assert not any(r.startswith("policy tree after a,b") for r in reasons)
    # the same paths, with b before a forbidden by nothing, pass
    free = _plan([])
    assert check_policy_tree(list(ABCD), [plan_to_json(free)], [free.cdg], root, subtrees=[tail])[0] == []


def test_the_walk_stops_past_its_node_limit(monkeypatch):
    result, doc = _shared_certificate()
    monkeypatch.setattr(policy_check, "MAX_WALKED_NODES", 5)
    reasons = _reasons(result, ABCD, doc=doc)
    assert any("more than 5 nodes to walk" in r for r in reasons)


def test_subtrees_must_be_a_list():
    result, doc = _shared_certificate()
    doc = {**doc, "subtrees": {"0": doc["subtrees"][0]}}
    assert _reasons(result, ABCD, doc=doc) == ["policy tree: 'subtrees' is not a list"]


# --- the checker's walk answered from an earlier walk of the same subtree -----------------------------------

def _written_out(doc):
    """The policy entry with every shared subtree copied under each node naming it (no sharing left)."""
    def expand(node):
        node = dict(node)
        if "subtree" in node:
            node["children"] = doc["subtrees"][node.pop("subtree")]["children"]
        if node.get("children"):
            node["children"] = [expand(c) for c in node["children"]]
        return node

    return {"root": expand(doc["root"])}


def _walk(result, ids, doc, classes=None, **kw):
    plans = [plan_to_json(p) for p in result.plans]
    return check_policy_tree(list(ids), plans, [p.cdg for p in result.plans], doc["root"], buffer=result.buffer,
                             classes=classes, subtrees=doc.get("subtrees"), **kw)


def test_a_subtree_reached_again_in_another_order_is_not_walked_again():
    result, doc = _shared_certificate()
    reasons, counts = _walk(result, ABCD, doc)
    written, written_counts = _walk(result, ABCD, _written_out(doc))
    assert reasons == written == []
    assert counts["nodes"] == written_counts["nodes"] == written_counts["visited"]
    assert counts["leaves"] == written_counts["leaves"]
    assert counts["visited"] < counts["nodes"]


def test_the_walk_calls_its_deadline_and_stops_when_it_raises(monkeypatch):
    result, doc = _shared_certificate()
    monkeypatch.setattr(policy_check, "DEADLINE_EVERY", 3)
    calls = []
    _walk(result, ABCD, doc, deadline=lambda: calls.append(1))
    assert calls

    def out_of_time():
        raise TimeoutError

    with pytest.raises(TimeoutError):
        _walk(result, ABCD, doc, deadline=out_of_time)


def _tampered(doc, data):
    """``doc`` with one packing pose moved or one leaf's plan changed, somewhere in the tree or its subtrees."""
    doc = copy.deepcopy(doc)
    nodes, stack = [], [doc["root"], *doc.get("subtrees", [])]
    while stack:
        node = stack.pop()
        nodes.append(node)
        stack.extend(node.get("children") or [])
    packing = [n for n in nodes if n.get("packed")]
    leaves = [n for n in nodes if "leaf" in n]
    how = data.draw(st.sampled_from(["none", "pose", "plan"]))
    if how == "pose" and packing:
        entry = data.draw(st.sampled_from(packing))["packed"]
        entry[data.draw(st.integers(0, len(entry) - 1))][1][0][3] += 0.3
    elif how == "plan" and leaves:
        leaf = data.draw(st.sampled_from(leaves))["leaf"]
        leaf["plan"] = data.draw(st.integers(0, leaf["plan"] + 1))
    return doc


@st.composite
def _listed_plans(draw):
    """Four or five items, each with one or two poses, and two to four plans over them with some order edges."""
    ids = tuple(f"i{j}" for j in range(draw(st.integers(4, 5))))
    plans = []
    for _ in range(draw(st.integers(2, 4))):
        order = draw(st.permutations(ids))
        pairs = [(order[a], order[b]) for a in range(len(ids)) for b in range(a + 1, len(ids))]
        edges = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=3, unique=True))
        poses = {v: _pose(0.2 * k + 0.05 * draw(st.integers(0, 1))) for k, v in enumerate(ids)}
        plans.append(Plan(order, poses, CDG(ids, edges)))
    return ids, plans


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(listed=_listed_plans(), k=st.sampled_from([0, 1]), with_classes=st.booleans(), data=st.data())
def test_the_walk_with_shared_subtrees_answers_as_the_tree_written_out(listed, k, with_classes, data):
    ids, plans = listed
    classes = {v: ("even" if j % 2 == 0 else "odd") for j, v in enumerate(ids)} if with_classes else None
    result = certify_qop(_items(ids), BOX, TableOracle(plans), UNCAPPED.replace(buffer=k), classes=classes)
    assume(result.certified)
    doc = _tampered(policy_to_json(result.root), data)
    reasons, counts = _walk(result, ids, doc, classes)
    written, written_counts = _walk(result, ids, _written_out(doc), classes)
    event("an earlier walk answered" if counts["visited"] < counts["nodes"] else "every node visited")
    event("rejected" if reasons else "valid")
    assert reasons == written
    assert (counts["nodes"], counts["leaves"]) == (written_counts["nodes"], written_counts["leaves"])
