"""Search-tree proofs: they exist exactly for covered instances, check, and mutations are rejected."""

from __future__ import annotations

import copy
from itertools import combinations, permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.certify.proofgen import search_tree_proof
from anyorder.errors import Infeasible, InputError
from anyorder.model import CDG
from anyorder.proofs.coverage_check import check_coverage_proof
from anyorder.proofs.search_tree import TREE_FORMAT, ancestor_masks, check_search_tree
from strategies import accepts, sparse_plan_sets

NAMES = "abcdefg"


# --- brute force, from docs/design.md's definitions ------------------------------------


def brute_covered(items, cdgs, k=0, classes=None):
    """Every arrival (item order, or class string) is accepted by some CDG."""
    good: dict[tuple, bool] = {}
    for order in permutations(items):
        key = order if classes is None else tuple(classes[v] for v in order)
        if not good.get(key):
            good[key] = any(accepts(order, g, k) for g in cdgs)
    return all(good.values())


@st.composite
def instances(draw, max_n: int = 6, max_m: int = 4, with_classes: bool = False):
    items, cdgs = draw(sparse_plan_sets(max_n, max_m))
    classes = None
    if with_classes:
        labels = draw(st.lists(st.sampled_from("xyz"), min_size=len(items), max_size=len(items)))
        classes = dict(zip(items, labels))
    return items, cdgs, classes


@st.composite
def covered_instances(draw, max_n: int = 6):
    """Random CDGs, then one more for every order still uncovered, sharing a few of its pairs."""
    items, cdgs, classes = draw(instances(max_n=max_n, max_m=2, with_classes=True))
    cdgs = [g for g in cdgs if g.edges]
    for order in permutations(items):
        if not any(accepts(order, g, 0) for g in cdgs):
            pairs = list(combinations(order, 2))
            chosen = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=3, unique=True)) if pairs else []
            cdgs.append(CDG(items, chosen))
    return items, cdgs, classes


def proof_or_none(items, cdgs, k=0, classes=None):
    try:
        return search_tree_proof(items, cdgs, buffer=k, classes=classes)
    except Infeasible:
        return None


@settings(max_examples=200, deadline=None)
@given(instances(), st.integers(0, 2))
def test_item_trees_exist_iff_covered_and_check(case, k):
    items, cdgs, _ = case
    tree = proof_or_none(items, cdgs, k)
    assert (tree is not None) == brute_covered(items, cdgs, k)
    if tree is not None:
        assert tree["format"] == TREE_FORMAT and tree["arrivals"] == "items" and tree["buffer"] == k
        assert check_search_tree(items, cdgs, tree, buffer=k) == []
        assert check_coverage_proof(items, cdgs, {"kind": "search-tree", "tree": tree}, buffer=k) == []


@settings(max_examples=150, deadline=None)
@given(instances(with_classes=True), st.integers(0, 2))
def test_class_trees_exist_iff_covered_and_check(case, k):
    items, cdgs, classes = case
    tree = proof_or_none(items, cdgs, k, classes)
    assert (tree is not None) == brute_covered(items, cdgs, k, classes)
    if tree is not None:
        assert tree["arrivals"] == "classes"
        assert check_search_tree(items, cdgs, tree, buffer=k, classes=classes) == []


@settings(max_examples=80, deadline=None)
@given(covered_instances(), st.integers(0, 2), st.booleans())
def test_trees_of_covered_instances_check_in_every_mode(case, k, use_classes):
    items, cdgs, classes = case
    classes = classes if use_classes else None
    tree = search_tree_proof(items, cdgs, buffer=k, classes=classes)
    assert check_search_tree(items, cdgs, tree, buffer=k, classes=classes) == []


@settings(max_examples=120, deadline=None)
@given(st.one_of(instances(max_n=5, with_classes=True), covered_instances(max_n=5)), st.integers(0, 2),
       st.booleans(), st.data())
def test_a_tree_never_passes_for_an_uncovered_claim(case, k, use_classes, data):
    """Soundness: a proof of a covered claim, replayed on a weaker claim (one CDG dropped)."""
    items, cdgs, classes = case
    classes = classes if use_classes else None
    tree = proof_or_none(items, cdgs, k, classes)
    if tree is None or not cdgs:
        return
    drop = data.draw(st.integers(0, len(cdgs) - 1))
    weaker = cdgs[:drop] + cdgs[drop + 1 :]
    reasons = check_search_tree(items, weaker, tree, buffer=k, classes=classes)
    if not brute_covered(items, weaker, k, classes):
        assert reasons
    # Fewer buffer slots than claimed: accepted only if the smaller claim holds too.
    if k > 0:
        tree_small = dict(tree, buffer=k - 1)
        if check_search_tree(items, cdgs, tree_small, buffer=k - 1, classes=classes) == []:
            assert brute_covered(items, cdgs, k - 1, classes)


# --- mutations --------------------------------------------------------------------


def books(n):
    items = tuple(NAMES[:n])
    return items, [CDG(items, [(j, i) for j in items if j != i]) for i in items]


def branch_nodes(tree):
    return [i for i, node in enumerate(tree["nodes"]) if "branch" in node]


def test_books_tree_shares_nodes_and_rejects_a_removed_branch():
    items, cdgs = books(5)
    tree = search_tree_proof(items, cdgs)
    assert check_search_tree(items, cdgs, tree) == []
    # One node per non-empty set of remaining items (the alive plans are those of the remaining items).
    assert len(tree["nodes"]) == 2**5 - 1
    for i in branch_nodes(tree):
        broken = copy.deepcopy(tree)
        symbol = sorted(broken["nodes"][i]["branch"])[0]
        del broken["nodes"][i]["branch"][symbol]
        reasons = check_search_tree(items, cdgs, broken)
        assert reasons and "missing branch" in reasons[0]


def test_a_leaf_naming_a_dead_or_unfinished_plan_is_rejected():
    items, cdgs = books(4)
    tree = search_tree_proof(items, cdgs)
    leaves = [i for i, node in enumerate(tree["nodes"]) if "leaf" in node]
    assert leaves
    for i in leaves:
        for plan in range(len(cdgs)):
            if plan == tree["nodes"][i]["leaf"]:
                continue
            broken = copy.deepcopy(tree)
            broken["nodes"][i]["leaf"] = plan
            reasons = check_search_tree(items, cdgs, broken)
            assert reasons and "leaf plan" in reasons[0]
    # A leaf one step too early: the plan is alive but the remaining graph has edges.
    chain = (tuple("abc"), [CDG(tuple("abc"), [("a", "b")]), CDG(tuple("abc"), [("b", "a")])])
    early = {"format": TREE_FORMAT, "arrivals": "items", "buffer": 0, "nodes": [{"leaf": 0}]}
    assert "still has edges" in check_search_tree(*chain, early)[0]
    assert "names no plan" in check_search_tree(*chain, {**early, "nodes": [{"leaf": 7}]})[0]


def test_buffer_leaves_count_waiting_items():
    items = tuple("abcd")
    star = [CDG(items, [("a", "b"), ("a", "c"), ("a", "d")])]
    leaf = {"format": TREE_FORMAT, "arrivals": "items", "buffer": 3, "nodes": [{"leaf": 0}]}
    assert check_search_tree(items, star, leaf, buffer=3) == []
    reasons = check_search_tree(items, star, dict(leaf, buffer=2), buffer=2)
    assert reasons == ["prefix [] (node 0): leaf plan 0 has 3 items that may still wait, more than 2"]


def test_bogus_skips_are_rejected():
    items = tuple("abc")
    cdgs = [CDG(items, [("a", "b")]), CDG(items, [("b", "a")])]
    tree = search_tree_proof(items, cdgs)
    assert tree["nodes"][0].get("skip") == ["c"]
    assert check_search_tree(items, cdgs, tree) == []
    bad = copy.deepcopy(tree)
    bad["nodes"][0]["skip"] = ["a"]
    bad["nodes"][0]["branch"] = {"b": bad["nodes"][0]["branch"]["b"], "c": bad["nodes"][0]["branch"]["b"]}
    reasons = check_search_tree(items, cdgs, bad)
    assert reasons and "wrong skip of 'a'" in reasons[0]
    twice = copy.deepcopy(tree)
    twice["nodes"][0]["skip"] = ["c", "c"]
    assert "cannot arrive" in check_search_tree(items, cdgs, twice)[0]


def test_truncation_bad_prefixes_and_claim_mismatch_are_rejected():
    items, cdgs = books(3)
    tree = search_tree_proof(items, cdgs)
    assert check_search_tree(items, cdgs, tree) == []
    cut = copy.deepcopy(tree)
    cut["nodes"] = cut["nodes"][:3]
    assert any("truncated tree" in r for r in check_search_tree(items, cdgs, cut))
    extra = copy.deepcopy(tree)
    root = extra["nodes"][0]["branch"]
    first = sorted(root)[0]
    child = extra["nodes"][root[first]]
    child["branch"][first] = 0  # the same item arriving twice
    assert any("not a permutation prefix" in r for r in check_search_tree(items, cdgs, extra))
    unknown = copy.deepcopy(tree)
    unknown["nodes"][0]["branch"]["zz"] = 1
    assert any("not a permutation prefix" in r for r in check_search_tree(items, cdgs, unknown))
    neither = copy.deepcopy(tree)
    neither["nodes"][1] = {}
    assert any("either a leaf or a branch" in r for r in check_search_tree(items, cdgs, neither))
    assert "buffer" in check_search_tree(items, cdgs, tree, buffer=1)[0]
    assert "arrivals" in check_search_tree(items, cdgs, tree, classes=dict.fromkeys(items, "k"))[0]
    assert "format" in check_search_tree(items, cdgs, dict(tree, format="x"))[0]
    assert check_search_tree(items, cdgs, []) == ["the search tree must be a JSON object"]
    assert check_search_tree(items, cdgs, dict(tree, nodes=[])) == ["the search tree has no nodes"]
    assert "no 'tree'" in check_coverage_proof(items, cdgs, {"kind": "search-tree"})[0]
    with pytest.raises(InputError):
        check_search_tree(items, [[("a", "q")]], tree)


def test_class_leaves_name_a_reachable_state():
    items = ("m1", "m2", "box")
    classes = {"m1": "mug", "m2": "mug", "box": "box"}
    # The box needs mug m1 first; with classes any mug can be called m1.
    cdgs = [CDG(items, [("m1", "box")]), CDG(items, [("box", "m1"), ("box", "m2")])]
    tree = search_tree_proof(items, cdgs, classes=classes)
    assert check_search_tree(items, cdgs, tree, classes=classes) == []
    assert brute_covered(items, cdgs, 0, classes) and not brute_covered(items, cdgs)
    leaves = [node for node in tree["nodes"] if "leaf" in node]
    assert all(set(node) == {"leaf", "packed", "buffered"} for node in leaves)
    for i, node in enumerate(tree["nodes"]):
        if "leaf" in node and node["packed"]:
            broken = copy.deepcopy(tree)
            broken["nodes"][i]["packed"] = [v for v in items if v not in node["packed"]]
            assert any("named state" in r for r in check_search_tree(items, cdgs, broken, classes=classes))
            broken["nodes"][i] = {"leaf": node["leaf"]}
            assert any("must list" in r for r in check_search_tree(items, cdgs, broken, classes=classes))


def test_uncovered_instances_raise_with_the_killing_prefix():
    items = tuple("abc")
    with pytest.raises(Infeasible) as info:
        search_tree_proof(items, [[("a", "b")], [("b", "c")]])
    assert info.value.counterexample[:1] == ["c"]
    with pytest.raises(Infeasible):
        search_tree_proof(items, [[("a", "b"), ("a", "c")]], buffer=1)
    assert search_tree_proof(items, [[("a", "b"), ("a", "c")]], buffer=2)["nodes"] == [{"leaf": 0}]


def test_ancestor_masks_are_transitive():
    items = tuple("abcd")
    assert ancestor_masks(items, CDG(items, [("c", "d"), ("b", "c"), ("a", "b")])) == [0, 1, 3, 7]
