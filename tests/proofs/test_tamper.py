"""Tampered certificates are rejected, each with a reason naming what was changed.

Real certificates are built once per module: with the synthetic oracle (NDOP and
QOP, with and without a buffer, with classes) and with the heightmap planner on
real meshes (three boxes that must stack in the smallest default container, and
three boxes side by side).  Every mutation below breaks the certificate; whether
a mutation of the coverage proof really breaks it is decided independently of
the checker (brute force over permutations, a naive RUP check).
"""

from __future__ import annotations

import copy
import itertools
import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from anyorder.certify.pipeline import certify_item_set
from anyorder.cli import main
from anyorder.model import Container, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.catalogue import default_catalogue
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.oracle.synthetic import SyntheticOracle
from anyorder.proofs import check_certificate
from anyorder.proofs.canonical import canonical_cnf
from anyorder.proofs.certificate import decode_mesh


def _synthetic(mode: str, buffer: int, classes: bool, seed: int = 1) -> dict:
    items = [Item(f"m{k}", "box:0.1,0.1,0.1") for k in range(3)] + [Item(f"b{k}", "box:0.2,0.1,0.1") for k in range(2)]
    out = certify_item_set(items, [Container("c", 1, 1, 1)], SyntheticOracle(0.5, seed=seed),
                           CertifyOptions(mode=mode, buffer=buffer, classes="auto" if classes else "none"))
    assert out.certified
    return out.document


def _real(mode: str, sources: list[str]) -> dict:
    items = [Item(v, s) for v, s in zip("abc", sources)]
    out = certify_item_set(items, default_catalogue()[:1], HeightmapPlanner(),
                           CertifyOptions(mode=mode, classes="none"))
    assert out.certified
    return out.document


STACK = ["box:0.19,0.14,0.025", "box:0.18,0.13,0.025", "box:0.17,0.12,0.025"]
FLOOR = ["box:0.1,0.08,0.06", "box:0.09,0.07,0.05", "box:0.12,0.06,0.04"]


@pytest.fixture(scope="module")
def certs() -> dict[str, dict]:
    out = {}
    for mode in ("ndop", "qop"):
        for buffer in (0, 1):
            for classes in (False, True):
                out[f"syn-{mode}-k{buffer}{'-classes' if classes else ''}"] = _synthetic(mode, buffer, classes)
        out[f"stack-{mode}"] = _real(mode, STACK)
        out[f"floor-{mode}"] = _real(mode, FLOOR)
    return out


# --- independent judges ----------------------------------------------------------


def _covered_by_brute_force(items: list[str], cdgs: list[list[list[str]]]) -> bool:
    """Every permutation is compatible with some CDG (plain NDOP, no buffer, no classes)."""
    for perm in itertools.permutations(items):
        pos = {v: i for i, v in enumerate(perm)}
        if not any(all(pos[u] < pos[v] for u, v in g) for g in cdgs):
            return False
    return True


def _naive_rup_refutes(clauses: list[list[int]], lines: list[str]) -> bool:
    """Does the proof derive the empty clause by RUP steps? Deletions are ignored (more permissive)."""
    db = [list(c) for c in clauses]

    def propagates_to_conflict(assumed: list[int]) -> bool:
        value = {abs(x): x > 0 for x in assumed}
        changed = True
        while changed:
            changed = False
            for clause in db:
                free, satisfied = [], False
                for lit in clause:
                    v = value.get(abs(lit))
                    if v is None:
                        free.append(lit)
                    elif v == (lit > 0):
                        satisfied = True
                        break
                if satisfied:
                    continue
                if not free:
                    return True
                if len(free) == 1:
                    value[abs(free[0])] = free[0] > 0
                    changed = True
        return False

    for line in lines:
        text = line.strip()
        if not text or text.startswith(("c", "d")):
            continue
        try:
            lits = [int(x) for x in text.split()]
        except ValueError:
            return False
        if not lits or lits[-1] != 0:
            return False
        lemma = lits[:-1]
        if not propagates_to_conflict([-x for x in lemma]):
            return False
        if not lemma:
            return True
        db.append(lemma)
    return propagates_to_conflict([])  # the final database may be refuted by propagation alone


def _cnf(cert: dict) -> list[list[int]]:
    items = [i["id"] for i in cert["items"]]
    return [list(c) for c in canonical_cnf(items, [p["cdg"] for p in cert["plans"]], cert["claim"]["buffer"]).clauses]


# --- mutations -------------------------------------------------------------------


@dataclass
class Mutation:
    name: str
    cert: str
    change: Callable[[dict], None]
    expect: tuple[str, ...]  # every string must appear in one reason


def _shift(plan: int, item: str, dz: float) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        c["plans"][plan]["poses"][item][2][3] += dz
        _follow_in_policy(c, plan, item)
    return change


def _rotate(plan: int, item: str, degrees: float) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        m = np.asarray(c["plans"][plan]["poses"][item], dtype=float)
        t = np.radians(degrees)
        tilt = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
        m[:3, :3] = tilt @ m[:3, :3]
        c["plans"][plan]["poses"][item] = m.tolist()
        _follow_in_policy(c, plan, item)
    return change


def _follow_in_policy(c: dict, plan: int, item: str) -> None:
    """In a QOP tree, move the placements that used the plan's old pose too (so only the geometry is wrong)."""
    if not c.get("policy"):
        return
    new = c["plans"][plan]["poses"][item]
    stack = [c["policy"]["root"]]
    while stack:
        node = stack.pop()
        stack.extend(node.get("children") or [])
        leaf = node.get("leaf")
        if leaf is not None and leaf["plan"] == plan:
            for entry in node.get("packed") or []:
                if entry[0] == item:
                    entry[1] = new


def _non_rigid(plan: int, item: str, how: str) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        m = c["plans"][plan]["poses"][item]
        if how == "scale":
            for r in range(3):
                m[r][0] *= 1.01
        elif how == "shear":
            m[0][1] += 0.05
        elif how == "reflect":
            for r in range(3):
                m[r][0] = -m[r][0]
        else:
            m[3][2] = 0.5
    return change


def _swap(plan: int, i: int, j: int) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        order = c["plans"][plan]["order"]
        order[i], order[j] = order[j], order[i]
    return change


def _drop_edge(plan: int, edge: int) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        del c["plans"][plan]["cdg"][edge]
    return change


def _drop_plan(plan: int) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        del c["plans"][plan]
    return change


def _set(path: tuple, value) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        target = c
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return change


def _reach(cert: dict, axis: int) -> float:
    """The farthest any placed item reaches along an axis, in any plan."""
    far = 0.0
    meshes = {i["id"]: decode_mesh(i["mesh"])[0] for i in cert["items"]}
    for plan in cert["plans"]:
        for v, pose in plan["poses"].items():
            m = np.asarray(pose)
            far = max(far, float((meshes[v] @ m[:3, :3].T + m[:3, 3])[:, axis].max()))
    return far


def _shrink_container(key: str, reach: float) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        c["container"][key] = round(reach - 0.005, 6)
    return change


def _lines(new_lines: list[str]) -> Callable[[dict], None]:
    """The DRUP lines replaced, and the LRAT elaboration dropped (so that the DRUP lines are what is checked)."""
    def change(c: dict) -> None:
        c["coverage_proof"]["lines"] = list(new_lines)
        c["coverage_proof"].pop("lrat", None)
    return change


def _lrat(new_lines: list[str]) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        c["coverage_proof"]["lrat"] = list(new_lines)
    return change


def _naive_lrat_accepts(clauses: list[list[int]], lines: list[str]) -> bool:
    """Each step's hints, in order, are unit (or the last one falsified) under the step's negation; ends in 0."""
    db = {k + 1: list(c) for k, c in enumerate(clauses)}
    for line in lines:
        words = [int(w) for w in line.split()]
        cid, rest = words[0], words[1:]
        cut = rest.index(0)
        lemma, hints = rest[:cut], rest[cut + 1:-1]
        if cid in db or any(cid <= k for k in db):
            return False
        value = {abs(x): x < 0 for x in lemma}
        closed = False
        for h in hints:
            if h not in db:
                return False
            free = [x for x in db[h] if abs(x) not in value]
            if any(value[abs(x)] == (x > 0) for x in db[h] if abs(x) in value):
                return False
            if not free:
                closed = True
                break
            if len(set(free)) > 1:
                return False
            value[abs(free[0])] = free[0] > 0
        if not closed:
            return False
        db[cid] = lemma
        if not lemma:
            return True
    return False


def _policy_nodes(root: dict) -> list[tuple[tuple[int, ...], dict]]:
    out, stack = [], [((), root)]
    while stack:
        path, node = stack.pop()
        out.append((path, node))
        for k, child in enumerate(node.get("children") or []):
            stack.append((path + (k,), child))
    return out


def _remove_policy_child(path: tuple[int, ...], k: int) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        node = c["policy"]["root"]
        for step in path:
            node = node["children"][step]
        del node["children"][k]
    return change


def _remove_tree_branch(node: int, symbol: str) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        del c["coverage_proof"]["tree"]["nodes"][node]["branch"][symbol]
    return change


def _corrupt_mesh(item: int) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        mesh = c["items"][item]["mesh"]
        mesh["sha256"] = "0" * 64
    return change


def _geometric_mutations(name: str, cert: dict, plans: list[int]) -> list[Mutation]:
    out = []
    for p in plans:
        plan = cert["plans"][p]
        for v in plan["order"]:
            out.append(Mutation(f"{name}: plan {p} {v} 1 cm down", name, _shift(p, v, -0.01), (repr(v),)))
            out.append(Mutation(f"{name}: plan {p} {v} 1 cm up", name, _shift(p, v, 0.01), (repr(v),)))
            out.append(Mutation(f"{name}: plan {p} {v} tilted", name, _rotate(p, v, 15.0), (repr(v),)))
    out.append(Mutation(f"{name}: friction 0.8", name, _set(("physics", "mu"), 0.8),
                        ("friction coefficient 0.8 exceeds the accepted 0.5",)))
    out.append(Mutation(f"{name}: contact margin 1 cm", name, _set(("physics", "contact_margin"), 0.01),
                        ("contact margin", "exceeds")))
    out.append(Mutation(f"{name}: penetration 2 mm", name, _set(("physics", "penetration_tolerance"), 0.002),
                        ("penetration tolerance", "exceeds")))
    for axis, key in enumerate(("length", "width", "height")):
        out.append(Mutation(f"{name}: container {key} below the reach of the items", name,
                            _shrink_container(key, _reach(cert, axis)), ("sticks out of the container",)))
    for k, entry in enumerate(cert["items"]):
        out.append(Mutation(f"{name}: mesh of {entry['id']} corrupted", name, _corrupt_mesh(k),
                            (repr(entry["id"]), "SHA-256")))
    return out


def _move(plan: int, item: str, offset: tuple[float, float, float], grasp_too: bool) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        m = c["plans"][plan]["poses"][item]
        for axis in range(3):
            m[axis][3] += offset[axis]
        grasp = c["plans"][plan]["grasps"].get(item)
        if grasp_too and grasp is not None:
            for axis in range(3):
                grasp[axis] += offset[axis]
        _follow_in_policy(c, plan, item)
    return change


def _move_grasps(plan: int, offset: tuple[float, float, float]) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        for grasp in c["plans"][plan]["grasps"].values():
            for axis in range(3):
                grasp[axis] += offset[axis]
    return change


def _swap_sources(i: int, j: int) -> Callable[[dict], None]:
    def change(c: dict) -> None:
        a, b = c["items"][i], c["items"][j]
        a["source"], b["source"] = b["source"], a["source"]
    return change


def _bounds(cert: dict, plan: int, item: str) -> np.ndarray:
    entry = next(e for e in cert["items"] if e["id"] == item)
    vertices, _ = decode_mesh(entry["mesh"])
    m = np.asarray(cert["plans"][plan]["poses"][item])
    world = vertices @ m[:3, :3].T + m[:3, 3]
    return np.array([world.min(axis=0), world.max(axis=0)])


def _into_neighbour(cert: dict, plan: int, depth: float) -> tuple[str, str, tuple[float, float, float]] | None:
    """An item, its nearest side neighbour, and the move that makes them overlap by ``depth``."""
    order = cert["plans"][plan]["order"]
    best = None
    for v in order:
        bv = _bounds(cert, plan, v)
        for u in order:
            if u == v:
                continue
            bu = _bounds(cert, plan, u)
            if bu[0][2] >= bv[1][2] or bv[0][2] >= bu[1][2]:
                continue  # not side by side
            for axis in (0, 1):
                if np.all(np.delete(bu[0] < bv[1], axis)) and np.all(np.delete(bv[0] < bu[1], axis)):
                    gap = bu[0][axis] - bv[1][axis]
                    if gap >= 0 and (best is None or gap < best[0]):
                        offset = [0.0, 0.0, 0.0]
                        offset[axis] = gap + depth
                        best = (gap, v, u, tuple(offset))
    return None if best is None else best[1:]


def _hole_mutations(name: str, cert: dict) -> list[Mutation]:
    """What a checker sharing the planner's blind spots let through: abstract flips, grasps, sources, lifts."""
    out = [Mutation(f"{name}: geometry flipped to false", name, _set(("geometry",), False),
                    ("cannot be checked as abstract",))]
    ids = [e["id"] for e in cert["items"]]
    out.append(Mutation(f"{name}: sources of {ids[0]} and {ids[1]} swapped", name, _swap_sources(0, 1),
                        (repr(ids[0]), "source")))
    out.append(Mutation(f"{name}: source of {ids[0]} unknown", name,
                        lambda c: c["items"][0].__setitem__("source", "ycb:no_such_thing"), (repr(ids[0]), "source")))
    for p in range(min(2, len(cert["plans"]))):
        plan = cert["plans"][p]
        out.append(Mutation(f"{name}: plan {p} grasps 20 cm up", name, _move_grasps(p, (0.0, 0.0, 0.2)),
                            (f"plan {p}", "grasp of item", "invalid")))
        aside = 0.2 if name.startswith("stack") else 0.06  # off the item (the stack's boxes are 19 cm long)
        out.append(Mutation(f"{name}: plan {p} grasps {round(100 * aside)} cm aside", name,
                            _move_grasps(p, (aside, 0.0, 0.0)), (f"plan {p}", "grasp of item", "invalid")))
        top = plan["order"][-1]
        for mm in (1, 2):
            out.append(Mutation(f"{name}: plan {p} {top} lifted {mm} mm", name,
                                _move(p, top, (0.0, 0.0, mm / 1000), True), (f"plan {p}", "not in equilibrium")))
        found = _into_neighbour(cert, p, 0.001)
        if found is not None:
            v, u, offset = found
            out.append(Mutation(f"{name}: plan {p} {v} pushed into {u}", name, _move(p, v, offset, True),
                                (f"plan {p}", "interpenetrate")))
    return out


def _support_removed(name: str, cert: dict) -> list[Mutation]:
    """The bottom of each stack is moved 0.5 m away: what stood on it stands on nothing."""
    plan = cert["plans"][0]
    bottom = plan["order"][0]
    return [Mutation(f"{name}: plan 0 support {bottom} removed", name, _move(0, bottom, (0.5, 0.0, 0.0), True),
                     ("plan 0", "not in equilibrium"))]


def _edge_drops(name: str, cert: dict) -> list[Mutation]:
    """Drop each CDG edge whose removal lets an unsupported item be alone in the box (all, for a stack)."""
    out = []
    for p, plan in enumerate(cert["plans"]):
        for e, (u, v) in enumerate(plan["cdg"]):
            out.append(Mutation(f"{name}: plan {p} edge {u}->{v} dropped", name, _drop_edge(p, e),
                                (f"plan {p}", "down-set", "not in equilibrium")))
    return out


def _structural_mutations(name: str, cert: dict) -> list[Mutation]:
    out = []
    items = [i["id"] for i in cert["items"]]
    for p, plan in enumerate(cert["plans"][:4]):
        v = plan["order"][0]
        for how in ("scale", "shear", "reflect", "last-row"):
            out.append(Mutation(f"{name}: plan {p} {v} pose {how}", name, _non_rigid(p, v, how),
                                (f"plan {p}", repr(v), "not a rigid transform")))
        order = plan["order"]
        position = {w: k for k, w in enumerate(order)}
        swaps = 0
        for (a, b) in plan["cdg"]:
            if swaps >= 2:
                break
            out.append(Mutation(f"{name}: plan {p} swap {a},{b}", name, _swap(p, position[a], position[b]),
                                (f"plan {p}", "its own order")))
            swaps += 1
        if plan["cdg"]:
            u, w = plan["cdg"][0]
            out.append(Mutation(f"{name}: plan {p} cycle", name,
                                lambda c, p=p, u=u, w=w: c["plans"][p]["cdg"].append([w, u]),
                                (f"plan {p}", "cycle")))
        out.append(Mutation(f"{name}: plan {p} unknown item", name,
                            lambda c, p=p: c["plans"][p]["cdg"].append([items[0], "ghost"]),
                            (f"plan {p}", "ghost")))
    out.append(Mutation(f"{name}: item listed twice", name, lambda c: c["items"].append(copy.deepcopy(c["items"][0])),
                        (repr(items[0]), "twice")))
    out.append(Mutation(f"{name}: kind", name, _set(("claim", "kind"), "magic"), ("claim kind",)))
    out.append(Mutation(f"{name}: negative buffer", name, _set(("claim", "buffer"), -1), ("buffer",)))
    return out


def _coverage_mutations(name: str, cert: dict) -> list[Mutation]:
    out = []
    items = [i["id"] for i in cert["items"]]
    claim = cert["claim"]
    proof = cert.get("coverage_proof")
    if claim["classes"]:
        classes = claim["classes"]
        for v in items[:3]:
            other = next(c for c in sorted(set(classes.values())) if c != classes[v])
            out.append(Mutation(f"{name}: class of {v}", name,
                                lambda c, v=v, o=other: c["claim"]["classes"].__setitem__(v, o), (repr(v), "class")))
    if claim["kind"] == "qop":
        for path, node in _policy_nodes(cert["policy"]["root"]):
            for k, child in enumerate(node.get("children") or []):
                out.append(Mutation(f"{name}: policy branch {path}+{k} removed", name, _remove_policy_child(path, k),
                                    ("policy tree", "missing", repr(child["arrival"]))))
        used = {node["leaf"]["plan"] for _, node in _policy_nodes(cert["policy"]["root"]) if node.get("leaf")}
        for p in sorted(used):
            expect = ("policy tree", "plan") if len(cert["plans"]) > 1 else ("'plans' must be a non-empty list",)
            out.append(Mutation(f"{name}: plan {p} dropped", name, _drop_plan(p), expect))
        return out
    if proof["kind"] == "search-tree":
        nodes = proof["tree"]["nodes"]
        for n, node in enumerate(nodes):
            for symbol in sorted(node.get("branch") or {}):
                out.append(Mutation(f"{name}: tree branch {n}/{symbol} removed", name, _remove_tree_branch(n, symbol),
                                    ("proof", "missing branch")))
        leaves = {node["leaf"] for node in nodes if "leaf" in node}
        out.append(Mutation(f"{name}: plan {max(leaves)} dropped", name, _drop_plan(max(leaves)), ("proof",)))
        return out
    # DRUP: keep only the changes an independent naive RUP check refutes.
    clauses = _cnf(cert)
    lines = list(proof["lines"])
    assert _naive_rup_refutes(clauses, lines)
    candidates: list[tuple[str, list[str]]] = []
    for k in range(len(lines)):
        candidates.append((f"line {k + 1} deleted", lines[:k] + lines[k + 1:]))
        lits = lines[k].split()
        if lits[0] != "d" and len(lits) > 1:
            edited = " ".join([str(-int(lits[0]))] + lits[1:])
            candidates.append((f"line {k + 1} edited", lines[:k] + [edited] + lines[k + 1:]))
    candidates.append(("truncated to half", lines[: len(lines) // 2]))
    candidates.append(("empty clause only", ["0"]))
    for label, new in candidates:
        if not _naive_rup_refutes(clauses, new):
            out.append(Mutation(f"{name}: proof {label}", name, _lines(new), ("proof",)))
    lrat = list(proof.get("lrat") or [])
    assert lrat and _naive_lrat_accepts(clauses, lrat)
    changed: list[tuple[str, list[str]]] = [("truncated", lrat[:-1]), ("empty clause only", lrat[-1:])]
    for k in range(len(lrat) - 1):
        words = lrat[k].split()
        cut = words.index("0")
        changed.append((f"line {k + 1} deleted", lrat[:k] + lrat[k + 1:]))
        changed.append((f"line {k + 1} last hint dropped", lrat[:k] + [" ".join(words[:-2] + ["0"])] + lrat[k + 1:]))
        if cut > 1:
            flipped = " ".join([words[0], str(-int(words[1]))] + words[2:])
            changed.append((f"line {k + 1} literal flipped", lrat[:k] + [flipped] + lrat[k + 1:]))
    for label, new in changed:
        if new and not _naive_lrat_accepts(clauses, new):
            out.append(Mutation(f"{name}: LRAT {label}", name, _lrat(new), ("LRAT proof",)))
    for p in range(len(cert["plans"])):
        rest = [q["cdg"] for k, q in enumerate(cert["plans"]) if k != p]
        if not _covered_by_brute_force(items, rest):
            expect = ("proof",) if rest else ("'plans' must be a non-empty list",)
            out.append(Mutation(f"{name}: plan {p} dropped", name, _drop_plan(p), expect))
    return out


def _foreign_proofs(certs: dict[str, dict]) -> list[Mutation]:
    """Replace a DRUP proof by a genuine proof of another CNF (other CDGs, same items and encoding)."""
    from anyorder.certify.proofgen import drup_proof_of_coverage

    out = []
    for name in ("syn-ndop-k0", "stack-ndop"):
        cert = certs[name]
        items = [i["id"] for i in cert["items"]]
        clauses = _cnf(cert)
        rng = np.random.default_rng(7)
        tries = 0
        while tries < 40 and sum(m.cert == name for m in out) < 4:
            tries += 1
            plans = list(itertools.permutations(items))
            chosen = [plans[k] for k in rng.permutation(len(plans))[: len(plans) // 2 + 2]]
            cdgs = [[[o[i], o[i + 1]] for i in range(len(o) - 1)] for o in chosen]
            if not _covered_by_brute_force(items, cdgs):
                continue
            cnf_name, lines = drup_proof_of_coverage(items, cdgs)
            if cnf_name == cert["coverage_proof"]["cnf"] and not _naive_rup_refutes(clauses, list(lines)):
                out.append(Mutation(f"{name}: foreign proof {tries}", name, _lines(list(lines)), ("proof",)))
    return out


def _all_mutations(certs: dict[str, dict]) -> list[Mutation]:
    out: list[Mutation] = []
    for name, cert in certs.items():
        out.extend(_structural_mutations(name, cert))
        out.extend(_coverage_mutations(name, cert))
        if not name.startswith("syn"):
            out.extend(_hole_mutations(name, cert))
        if name.startswith("stack"):
            out.extend(_geometric_mutations(name, cert, [0, 3]))
            out.extend(_edge_drops(name, cert))
            out.extend(_support_removed(name, cert))
        elif name.startswith("floor"):
            out.extend(_geometric_mutations(name, cert, list(range(len(cert["plans"])))))
    out.extend(_foreign_proofs(certs))
    return out


def test_unmodified_certificates_pass(certs):
    for name, cert in certs.items():
        report = check_certificate(cert, abstract=name.startswith("syn"))
        assert report.valid, (name, report.reasons)


def test_every_mutation_is_rejected_with_a_specific_reason(certs):
    mutations = _all_mutations(certs)
    assert len(mutations) >= 200
    print(f"{len(mutations)} mutations")
    kinds = {m.cert for m in mutations}
    assert kinds == set(certs)
    for kind in ("geometry flipped to false", "grasps 20 cm up", "grasps 6 cm aside", "sources of", "lifted 1 mm",
                 "lifted 2 mm", "pushed into", "support"):
        assert any(kind in m.name for m in mutations), kind
    failures = []
    for m in mutations:
        cert = copy.deepcopy(certs[m.cert])
        m.change(cert)
        report = check_certificate(cert, abstract=m.cert.startswith("syn"))
        if report.valid:
            failures.append(f"{m.name}: accepted")
        elif not any(all(e in r for e in m.expect) for r in report.reasons):
            failures.append(f"{m.name}: no reason mentions {m.expect}: {report.reasons}")
    assert not failures, "\n".join(failures[:20])


def test_truncated_file_is_unreadable_via_the_cli(certs, tmp_path, capsys):
    for name in ("syn-ndop-k0", "stack-qop"):
        text = json.dumps(certs[name])
        for cut in (len(text) // 3, len(text) - 2):
            path = tmp_path / f"{name}-{cut}.json"
            path.write_text(text[:cut])
            assert main(["check", str(path)]) == 2
            err = capsys.readouterr().err
            assert "not valid JSON" in err and err.count("\n") == 1


def test_refuted_attempt_is_reported_as_such(tmp_path, capsys):
    items = [Item(v, "box:0.3,0.3,0.3") for v in "ab"]
    out = certify_item_set(items, [Container("tiny", 0.2, 0.2, 0.2)], HeightmapPlanner(), CertifyOptions(mode="ndop"))
    assert not out.certified
    report = check_certificate(out.document)
    assert not report.valid and report.reasons[0].startswith("not a certificate: a refuted attempt (reason")
    path = tmp_path / "attempt.json"
    path.write_text(json.dumps(out.document))
    assert main(["check", str(path)]) == 1
    assert "refuted attempt" in capsys.readouterr().out
