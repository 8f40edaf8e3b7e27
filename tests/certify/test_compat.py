"""buffer_compatible and class_compatible against the definitions of docs/design.md, by enumeration."""

from __future__ import annotations

from itertools import permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder import CDG, InputError, buffer_compatible, class_compatible
from anyorder.certify import brute
from anyorder.compat import class_string_of, realise_class_string

NAMES = "abcdefg"


@st.composite
def dags(draw, max_n: int = 6) -> CDG:
    n = draw(st.integers(1, max_n))
    items = tuple(NAMES[:n])
    perm = draw(st.permutations(items))
    pairs = [(perm[i], perm[j]) for i in range(n) for j in range(i + 1, n)]
    mask = draw(st.integers(0, 2 ** len(pairs) - 1))
    return CDG(items, [p for b, p in enumerate(pairs) if mask >> b & 1])


def waiting_counts(order, cdg):
    """docs/design.md: after t arrivals, the arrived items with an ancestor not yet arrived."""
    out = []
    for t in range(1, len(order) + 1):
        arrived = set(order[:t])
        out.append(sum(1 for v in arrived if not cdg.ancestors[v] <= arrived))
    return out


@settings(max_examples=150, deadline=None)
@given(dags(), st.data(), st.integers(0, 3))
def test_buffer_compatible_matches_the_design_formula(cdg, data, k):
    order = data.draw(st.permutations(cdg.items))
    counts = waiting_counts(order, cdg)
    r = buffer_compatible(order, cdg, k)
    assert r.compatible == all(c <= k for c in counts)
    assert r.compatible == brute.buffer_compatible(order, cdg, k)
    assert r.compatible == brute.brute_buffer_feasible(order, cdg, k)  # the greedy policy is optimal
    if r.compatible:
        assert r.overflow_index is None and r.overflow_item is None
        assert r.max_buffer == max(counts)
        assert sorted(r.packing_sequence) == sorted(cdg.items)
        assert cdg.is_compatible(r.packing_sequence)
    else:
        t = next(i + 1 for i, c in enumerate(counts) if c > k)
        assert r.overflow_index == t and r.overflow_item == order[t - 1]
        assert r.max_buffer == k + 1
    # the packing sequence packs each item no earlier than its arrival, parents first
    packed: set[str] = set()
    arrived_at = {v: i for i, v in enumerate(order)}
    for v in r.packing_sequence:
        assert set(cdg.parents[v]) <= packed
        packed.add(v)
    assert all(arrived_at[v] < (r.overflow_index or len(order) + 1) for v in packed)


def test_buffer_cleaning_cascades_as_in_the_paper():
    g = CDG(("v1", "v2", "v3"), [("v3", "v2"), ("v2", "v1")])
    r = buffer_compatible(("v1", "v2", "v3"), g, 2)
    assert r.compatible and r.packing_sequence == ("v3", "v2", "v1") and r.max_buffer == 2
    r = buffer_compatible(("v1", "v2", "v3"), g, 1)
    assert (r.compatible, r.overflow_index, r.overflow_item, r.packing_sequence) == (False, 2, "v2", ())


def test_buffer_zero_is_plain_compatibility():
    items = ("a", "b", "c", "d")
    g = CDG(items, [("a", "c"), ("b", "d")])
    for order in permutations(items):
        assert buffer_compatible(order, g, 0).compatible == g.is_compatible(order)


@pytest.mark.parametrize("k", [-1, 1.5, True, "1"])
def test_bad_buffer_is_input_error(k):
    with pytest.raises(InputError, match="buffer"):
        buffer_compatible(("a",), CDG(("a",)), k)


def test_order_must_be_a_permutation():
    g = CDG(("a", "b"), [("a", "b")])
    for bad in [("a",), ("a", "a"), ("a", "c")]:
        with pytest.raises(InputError, match="permutation"):
            buffer_compatible(bad, g, 0)


# --- classes -----------------------------------------------------------------------


@st.composite
def classed_dags(draw, max_n: int = 6):
    cdg = draw(dags(max_n))
    n_classes = draw(st.integers(1, len(cdg.items)))
    classes = {v: "c" + str(draw(st.integers(0, n_classes - 1))) for v in cdg.items}
    return cdg, classes


def survives(prefix_classes, cdg, classes, k):
    """Some injective assignment of the class prefix keeps the buffer within k all along."""
    t = len(prefix_classes)
    for order in permutations(cdg.items):
        if class_string_of(order[:t], classes) != tuple(prefix_classes):
            continue
        if all(c <= k for c in waiting_counts(order, cdg)[:t]):
            return True
    return t == 0


@settings(max_examples=120, deadline=None)
@given(classed_dags(), st.data(), st.integers(0, 2))
def test_class_compatible_matches_enumeration(pair, data, k):
    cdg, classes = pair
    order = data.draw(st.permutations(cdg.items))
    string = class_string_of(order, classes)
    r = class_compatible(string, cdg, classes, buffer=k)
    realising = [o for o in permutations(cdg.items) if class_string_of(o, classes) == string]
    expect = any(brute.buffer_compatible(o, cdg, k) for o in realising)
    assert r.compatible == expect
    if r.compatible:
        assert class_string_of(r.order, classes) == string
        assert brute.buffer_compatible(r.order, cdg, k)
        assert r.failed_at is None
    else:
        assert r.order is None
        t = r.failed_at
        assert 1 <= t <= len(string)
        assert not survives(string[:t], cdg, classes, k)
        assert survives(string[: t - 1], cdg, classes, k)


def test_class_compatible_examples():
    g = CDG(("m1", "m2", "box"), [("m1", "box")])
    cls = {"m1": "mug", "m2": "mug", "box": "box"}
    assert class_compatible(["mug", "box", "mug"], g, cls).order == ("m1", "box", "m2")
    r = class_compatible(["box", "mug", "mug"], g, cls)
    assert not r.compatible and r.failed_at == 1
    assert class_compatible(["box", "mug", "mug"], g, cls, buffer=1).compatible


def test_distinct_classes_is_plain_compatibility():
    items = ("a", "b", "c", "d")
    g = CDG(items, [("a", "c"), ("b", "c"), ("c", "d")])
    cls = {v: v.upper() for v in items}
    for order in permutations(items):
        assert class_compatible(class_string_of(order, cls), g, cls).compatible == g.is_compatible(order)


def test_class_input_errors():
    g = CDG(("a", "b"), [("a", "b")])
    with pytest.raises(InputError, match="misses item 'b'"):
        class_compatible(["x", "x"], g, {"a": "x"})
    with pytest.raises(InputError, match="unknown item 'z'"):
        class_compatible(["x", "x"], g, {"a": "x", "b": "x", "z": "x"})
    with pytest.raises(InputError, match="class counts"):
        class_compatible(["x", "y"], g, {"a": "x", "b": "x"})
    with pytest.raises(InputError, match="buffer"):
        class_compatible(["x", "x"], g, {"a": "x", "b": "x"}, buffer=-1)


def test_realise_class_string_takes_each_class_in_listed_order():
    cls = {"m1": "mug", "m2": "mug", "b": "box"}
    assert realise_class_string(["mug", "box", "mug"], ["m1", "m2", "b"], cls) == ("m1", "b", "m2")
    with pytest.raises(InputError):
        realise_class_string(["mug", "mug", "mug"], ["m1", "m2", "b"], cls)
