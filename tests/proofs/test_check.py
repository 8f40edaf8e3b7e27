"""The certificate checker: its pieces against brute force and the planner's physics, and its rules."""

from __future__ import annotations

import ast
import copy
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.certify.pipeline import certify_item_set
from anyorder.model import CDG, Container, Item
from anyorder.options import CertifyOptions
from anyorder.oracle.base import PhysicsParams
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.contacts import find_contacts
from anyorder.oracle.stability import pile_equilibrium
from anyorder.oracle.synthetic import SyntheticOracle
from anyorder.proofs import CheckLimits, check_certificate
from anyorder.proofs.check import check_structure, rigid_transform_problem
from anyorder.proofs.contact_points import environment_contacts, pair_contacts
from anyorder.proofs.equilibrium_lp import solve_equilibrium
from anyorder.proofs.geometry_check import GeometryCache, Solid, check_plan_geometry, enumerate_down_sets
from anyorder.proofs.gripper_model import GripperModel
from anyorder.proofs.shapes import Body

ROOT = Path(__file__).resolve().parents[2]
PHYSICS = {"mu": 0.5, "contact_margin": 0.0025, "penetration_tolerance": 0.0005}


# --- import discipline -----------------------------------------------------------

def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names if node.module == "anyorder")
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {m for m in found if m == "anyorder" or m.startswith("anyorder.")}


def test_proofs_import_only_the_model_and_errors():
    files = sorted((ROOT / "src" / "anyorder" / "proofs").glob("*.py"))
    assert files
    for path in files:
        for module in _imports(path):
            # anyorder.instance and anyorder.limits: the one guarded JSON reader and the input limits.
            ok = (module in ("anyorder.model", "anyorder.errors", "anyorder.instance", "anyorder.limits")
                  or module.startswith("anyorder.proofs"))
            assert ok, f"{path.name} imports {module}"


# --- pieces ------------------------------------------------------------------------


def test_rigid_transforms():
    yaw = trimesh.transformations.rotation_matrix(0.7, [0, 0, 1])
    yaw[:3, 3] = (0.1, 0.2, 0.3)
    assert rigid_transform_problem(yaw) is None
    bad = yaw.copy()
    bad[0, 0] *= 1.001
    assert "orthonormal" in rigid_transform_problem(bad)
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    assert "reflection" in rigid_transform_problem(mirror)
    last = np.eye(4)
    last[3, 0] = 0.1
    assert "last row" in rigid_transform_problem(last)
    assert "finite" in rigid_transform_problem(np.full((4, 4), np.nan))
    assert "finite" in rigid_transform_problem(np.eye(3))


@st.composite
def dags(draw):
    n = draw(st.integers(1, 6))
    items = [f"v{k}" for k in range(n)]
    pairs = [(items[i], items[j]) for i in range(n) for j in range(i + 1, n)]
    edges = [e for e in pairs if draw(st.booleans())]
    perm = draw(st.permutations(items))
    return CDG(perm, edges)


@given(dags())
@settings(max_examples=80, deadline=None)
def test_down_sets_match_brute_force(g):
    parents = {v: {u for u, w in g.edges if w == v} for v in g.items}
    brute = set()
    for r in range(len(g.items) + 1):
        for subset in itertools.combinations(g.items, r):
            s = set(subset)
            if all(parents[v] <= s for v in s):
                brute.add(frozenset(s))
    found = enumerate_down_sets(g)
    assert len(found) == len(set(found))
    assert set(found) == brute


def _body(name: str, lo, hi, mass: float = 1.0) -> PlacedBody:
    mesh = trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))
    return PlacedBody(name, mesh, mass, np.asarray(mesh.center_mass))


PILES = {
    "one box on the floor": [("a", [0.05, 0.05, 0], [0.15, 0.15, 0.1])],
    "floating": [("a", [0.05, 0.05, 0.01], [0.15, 0.15, 0.1])],
    "centred stack": [("a", [0.05, 0.05, 0], [0.15, 0.15, 0.1]), ("b", [0.07, 0.07, 0.1], [0.13, 0.13, 0.15])],
    "overhang beyond the edge": [("a", [0.05, 0.05, 0], [0.1, 0.15, 0.1]), ("b", [0.08, 0.05, 0.1], [0.2, 0.15, 0.12])],
    "overhang within the edge": [("a", [0.05, 0.05, 0], [0.15, 0.15, 0.1]),
                                 ("b", [0.1, 0.05, 0.1], [0.18, 0.15, 0.12])],
    "plank on two pillars": [("p", [0.0, 0.0, 0], [0.05, 0.1, 0.1]), ("q", [0.2, 0.0, 0], [0.25, 0.1, 0.1]),
                             ("r", [0.0, 0.0, 0.1], [0.25, 0.1, 0.12])],
    "plank on one pillar": [("p", [0.0, 0.0, 0], [0.05, 0.1, 0.1]), ("r", [0.0, 0.0, 0.1], [0.25, 0.1, 0.12])],
    "leaning on a wall": [("a", [0.0, 0.0, 0.0], [0.02, 0.2, 0.3])],
}


@pytest.mark.parametrize("name", sorted(PILES))
def test_lp_equilibrium_agrees_with_the_planner_physics(name):
    bodies = [_body(*spec) for spec in PILES[name]]
    container = Container("c", 0.3, 0.3, 0.3)
    contacts = find_contacts(bodies, container)
    planner = pile_equilibrium(bodies, contacts, PhysicsParams())
    lp = solve_equilibrium(bodies, contacts, 0.5)
    assert lp.stable == planner.stable
    if not lp.stable:
        assert lp.worst_body is not None and lp.residual > 1e-3
    # The checker's own contacts give the same verdict.
    own = [Body(b.id, b.mesh, b.mass) for b in bodies]
    found = [c for k, b in enumerate(own) for c in environment_contacts(b, 0.3, 0.3, 0.3)
             + [c for o in own[k + 1:] for c in pair_contacts(b, o)]]
    assert solve_equilibrium(own, found, 0.5).stable == planner.stable


def test_lp_without_friction_cannot_hold_a_sliding_block():
    ramp = [_body("a", [0.05, 0.05, 0], [0.15, 0.15, 0.1])]
    contacts = find_contacts(ramp, Container("c", 0.3, 0.3, 0.3))
    assert solve_equilibrium(ramp, contacts, 0.0).stable  # flat floor: normal forces suffice
    tilted = []
    for c in contacts:
        normal = np.array([0.3, 0.0, 1.0]) / np.linalg.norm([0.3, 0.0, 1.0])
        tilted.append(type(c)(c.a, c.b, c.point, normal))
    assert not solve_equilibrium(ramp, tilted, 0.0).stable
    assert solve_equilibrium(ramp, tilted, 0.5).stable  # tan(angle) = 0.3 < mu


def _shelf_plan(cdg_edges):
    """A plate on a pillar overhanging a small box: the plate blocks loading the box from above."""
    specs = {"w": ([0.15, 0.05, 0.0], [0.25, 0.15, 0.1]), "u": ([0.05, 0.05, 0.1], [0.35, 0.15, 0.12]),
             "v": ([0.27, 0.07, 0.0], [0.33, 0.13, 0.05])}
    solids, poses, grasps = {}, {}, {}
    for name, (lo, hi) in specs.items():
        lo, hi = np.array(lo), np.array(hi)
        box = trimesh.creation.box(hi - lo)
        solids[name] = Solid(box.vertices, box.faces, 1.0, name)
        poses[name] = np.eye(4)
        poses[name][:3, 3] = (lo + hi) / 2
        grasps[name] = [float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), float(hi[2])]
    order = ["v", "w", "u"]
    return (order, poses, grasps, CDG(order, cdg_edges), solids, Container("c", 0.4, 0.2, 0.3), PHYSICS, GripperModel())


def test_loading_blockers_must_be_descendants():
    reasons, stats = check_plan_geometry(0, *_shelf_plan([("w", "u")]), cache=GeometryCache())
    assert any("item 'u' blocks the top-down load of 'v'" in r and "{w, u}" in r for r in reasons), reasons
    reasons, stats = check_plan_geometry(0, *_shelf_plan([("w", "u"), ("v", "u")]), cache=GeometryCache())
    assert reasons == []
    assert stats["down_sets"] == 5 and stats["pairs"] == 3


def test_down_set_equilibrium_is_exact_not_pairwise():
    # The plate on the pillar is fine; without the pillar edge the plate may be alone in the box.
    reasons, _ = check_plan_geometry(0, *_shelf_plan([("v", "u")]), cache=GeometryCache())
    assert any("down-set {v, u} is not in equilibrium: item 'u'" in r for r in reasons), reasons


# --- certificates ------------------------------------------------------------------


@pytest.fixture(scope="module")
def small() -> dict[str, dict]:
    items = [Item(f"i{k}", "box:0.1,0.1,0.1") for k in range(4)]
    out = {}
    for mode in ("ndop", "qop"):
        doc = certify_item_set(items, [Container("c", 1, 1, 1)], SyntheticOracle(0.5, seed=3),
                               CertifyOptions(mode=mode, classes="none")).document
        out[mode] = doc
    real = [Item("a", "box:0.1,0.08,0.06"), Item("b", "box:0.09,0.07,0.05")]
    out["real"] = certify_item_set(real, [Container("c", 0.2, 0.15, 0.08)], _planner(),
                                   CertifyOptions(mode="ndop")).document
    return out


def _planner():
    from anyorder.oracle.planner import HeightmapPlanner

    return HeightmapPlanner()


def test_valid_certificates_and_stats(small):
    for name, cert in small.items():
        report = check_certificate(cert, cache=GeometryCache(), abstract=name != "real")
        assert report.valid, report.reasons
        assert report.abstract == (name != "real")
        assert report.stats["seconds"] >= 0 and "coverage" in report.stats
    geo = check_certificate(small["real"], cache=GeometryCache()).stats["geometry"]
    assert geo["plans"] == 1 and geo["down_sets"] >= 3 and geo["lp_solves"] >= 1 and geo["contacts"] > 0
    assert set(geo["seconds"]) == {"containment", "collision", "contacts", "loading", "equilibrium"}


def test_physics_limits_are_the_checkers_own(small):
    cert = copy.deepcopy(small["real"])
    assert not check_certificate(cert, limits=CheckLimits(max_mu=0.3)).valid
    assert ("friction coefficient 0.5 exceeds the accepted 0.3"
            in check_certificate(cert, limits=CheckLimits(max_mu=0.3)).reasons)
    cert["physics"]["contact_margin"] = 0.004
    reasons = check_certificate(cert).reasons
    assert reasons == ["contact margin 0.004 m exceeds the accepted 0.0025 m"]
    cert["physics"]["mu"] = "lots"
    assert any("friction coefficient 'lots' is not a non-negative number" in r for r in check_certificate(cert).reasons)


def test_structure_reasons_are_all_listed(small):
    cert = copy.deepcopy(small["ndop"])
    cert["container"]["width"] = -1
    cert["plans"][0]["order"] = cert["plans"][0]["order"][:-1]
    reasons, parsed = check_structure(cert)
    assert any("container width -1" in r for r in reasons)
    assert any(r.startswith("plan 0: its order is not a permutation of the items (missing") for r in reasons)
    cert = copy.deepcopy(small["qop"])
    cert["policy"] = None
    assert "a QOP certificate needs a policy tree" in check_certificate(cert).reasons[0]


def test_class_map_must_match_items():
    items = [Item(f"m{k}", "box:0.1,0.1,0.1") for k in range(3)] + [Item("b", "box:0.2,0.1,0.1")]
    cert = certify_item_set(items, [Container("c", 1, 1, 1)], SyntheticOracle(0.5, seed=0)).document
    assert cert["claim"]["classes"] is not None and check_certificate(cert, abstract=True).valid
    cert["items"][0]["class"] = "other"
    assert any("item 'm0' is of class 'other'" in r for r in check_certificate(cert).reasons)
    del cert["claim"]["classes"]["m1"]
    assert any("give item 'm1' no class" in r for r in check_certificate(cert).reasons)


def test_same_class_items_must_be_identical(small):
    cert = copy.deepcopy(small["real"])
    cert["claim"]["classes"] = {"a": "x", "b": "x"}
    for entry in cert["items"]:
        entry["class"] = "x"
    reasons = check_certificate(cert).reasons
    assert any("items 'a' and 'b' share class 'x' but are not identical" in r for r in reasons)


def test_non_certificates():
    from anyorder.proofs.certificate import CertificateUnreadable

    with pytest.raises(CertificateUnreadable):
        check_certificate({"format": "something-else"})
    report = check_certificate({"format": "anyorder-attempt/1", "reason": "no container fits"})
    assert report.reasons == ["not a certificate: a refuted attempt (reason: no container fits)"]


def test_schema_accepts_real_certificates(small):
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((ROOT / "src" / "anyorder" / "data" / "certificate.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for cert in small.values():
        validator.validate(json.loads(json.dumps(cert)))
    broken = copy.deepcopy(small["ndop"])
    broken["claim"]["kind"] = "maybe"
    assert not validator.is_valid(broken)
