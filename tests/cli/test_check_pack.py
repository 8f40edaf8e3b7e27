"""`anyorder check` and `anyorder pack`: round trips through the CLI, and packing every permutation."""

from __future__ import annotations

import io
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from anyorder.cli import main
from anyorder.proofs.certificate import load_certificate

SYNTHETIC_ITEMS = [{"id": "m1", "source": "box:0.1,0.1,0.1"}, {"id": "m2", "source": "box:0.1,0.1,0.1"},
                   {"id": "b", "source": "box:0.2,0.1,0.1"}, {"id": "c", "source": "box:0.1,0.2,0.1"}]
REAL_ITEMS = [{"id": "a", "source": "box:0.1,0.08,0.06"}, {"id": "b", "source": "box:0.09,0.07,0.05"},
              {"id": "c", "source": "box:0.12,0.06,0.04"}]
VARIANTS = [(mode, k, cls) for mode in ("ndop", "qop") for k in (0, 1) for cls in ("none", "auto")]


def _certify(folder: Path, name: str, items: list[dict], *options: str) -> Path:
    items_path = folder / f"{name}-items.json"
    items_path.write_text(json.dumps({"items": items}))
    out = folder / f"{name}.json"
    assert main(["certify", str(items_path), "-o", str(out), "--quiet", "--container", "small-mailer", *options]) == 0
    assert load_certificate(out)["format"] == "anyorder-certificate/1"
    return out


@pytest.fixture(scope="module")
def certificates(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("certs")
    out = {}
    for mode, k, cls in VARIANTS:
        name = f"{mode}-k{k}-{cls}"
        out[name] = _certify(folder, name, SYNTHETIC_ITEMS, "--oracle", "synthetic", "--seed", "2", "--mode", mode,
                             "--buffer", str(k), "--classes", cls)
    for mode in ("ndop", "qop"):
        out[f"real-{mode}"] = _certify(folder, f"real-{mode}", REAL_ITEMS, "--mode", mode)
    return out


@pytest.mark.parametrize("name", [f"{m}-k{k}-{c}" for m, k, c in VARIANTS] + ["real-ndop", "real-qop"])
def test_round_trip_certify_save_load_check(certificates, capsys, name):
    capsys.readouterr()
    real = name.startswith("real")
    flags = [] if real else ["--abstract"]
    if not real:  # abstract plans are accepted only when asked for, and named as such
        assert main(["check", str(certificates[name])]) == 1
        assert "an abstract certificate" in capsys.readouterr().out
    assert main(["check", str(certificates[name]), *flags]) == 0
    out = capsys.readouterr().out
    assert out.startswith("valid: ") and ("ABSTRACT" in out) != real
    assert main(["check", str(certificates[name]), "--json", *flags]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["valid"] and report["reasons"] == [] and report["abstract"] != real
    if real:
        assert report["stats"]["geometry"]["plans"] >= 1
        assert main(["check", str(certificates[name]), "--abstract"]) == 0  # the flag never skips geometry
        assert "ABSTRACT" not in capsys.readouterr().out


def test_a_certificate_with_meshes_is_never_abstract(certificates, tmp_path, capsys):
    cert = load_certificate(certificates["real-ndop"])
    cert["geometry"] = False
    path = tmp_path / "flipped.json"
    path.write_text(json.dumps(cert))
    capsys.readouterr()
    assert main(["check", str(path), "--abstract"]) == 1
    assert "cannot be checked as abstract" in capsys.readouterr().out
    assert main(["pack", str(path), "--order", "a,b,c"]) == 1
    assert "place" not in capsys.readouterr().out


def test_pack_prints_no_placement_from_an_abstract_certificate(certificates, capsys):
    capsys.readouterr()
    assert main(["pack", str(certificates["ndop-k0-none"]), "--order", "m1,m2,b,c"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("(abstract: an order, no placements)")
    assert all(line.endswith("(abstract plan: no placement)") and " at (" not in line for line in lines[1:])


def test_check_lists_every_reason_one_per_line(certificates, tmp_path, capsys):
    cert = load_certificate(certificates["real-ndop"])
    cert["physics"]["mu"] = 0.8
    cert["plans"][0]["poses"]["a"][0][1] += 0.1
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(cert))
    capsys.readouterr()
    assert main(["check", str(path)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "rejected: 2 reasons"
    assert "friction coefficient 0.8 exceeds the accepted 0.5" in lines
    assert any(line.startswith("plan 0: the pose of item 'a' is not a rigid transform") for line in lines)
    assert len(lines) == 3


def test_check_accepts_stricter_or_looser_limits(certificates, capsys):
    path = str(certificates["real-qop"])
    capsys.readouterr()
    assert main(["check", path, "--max-mu", "0.4"]) == 1
    assert "friction coefficient 0.5 exceeds the accepted 0.4" in capsys.readouterr().out
    assert main(["check", path, "--max-mu", "0.9", "--no-geometry"]) == 0


def test_check_unreadable_exits_2(tmp_path, capsys):
    missing = tmp_path / "nope.json"
    assert main(["check", str(missing)]) == 2
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "something/1"}))
    assert main(["check", str(other)]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "not an anyorder certificate" in err


# --- pack ------------------------------------------------------------------------


def _pose(entry: dict) -> np.ndarray | str:
    """The certificate's (local-frame) pose of a place action, or the slot of an abstract plan; boxes have no frame
    offset, so the local pose is also the user-frame pose the action prints."""
    if entry.get("abstract"):  # an abstract plan gives no placement, only the slot (an item of the plan)
        assert set(entry) == {"action", "item", "abstract", "slot"}
        return entry["slot"]
    m = np.eye(4)
    m[:3, :3] = entry["rotation"]
    m[:3, 3] = entry["position"]
    assert np.allclose(m, entry["local_pose"], atol=1e-9) and np.allclose(m, entry["matrix"], atol=1e-9)
    return np.asarray(entry["local_pose"])


def _feasible(cert: dict, arrivals: list[str], actions: list[dict], plan_index: int | None = None) -> str | None:
    """None if the actions pack every item feasibly by some plan (the named one for NDOP), else why not."""
    k = cert["claim"]["buffer"]
    cls = cert["claim"]["classes"] or {i["id"]: i["id"] for i in cert["items"]}
    ids = [i["id"] for i in cert["items"]]
    held: set[str] = set()
    arrived: set[str] = set() if plan_index is None else set(arrivals)  # NDOP: the order is known at once
    placed: list[tuple[str, np.ndarray]] = []
    for step in actions:
        if step.get("arrival") is not None:
            arrived.add(step["arrival"])
        for a in step["actions"]:
            if a["item"] not in arrived:
                return f"{a['item']} is handled before it arrives"
            if a["action"] == "hold":
                held.add(a["item"])
            else:
                placed.append((a["item"], _pose(a)))
                held.discard(a["item"])
            if len(held) > k:
                return f"the buffer holds {sorted(held)}, more than {k}"
    first_seen = list(dict.fromkeys(a["item"] for step in actions for a in step["actions"]))
    if first_seen != list(arrivals):
        return f"items are handled in the order {first_seen}, not as they arrive {list(arrivals)}"
    if sorted(v for v, _ in placed) != sorted(ids):
        return f"placed {[v for v, _ in placed]}, not every item once"
    plans = range(len(cert["plans"])) if plan_index is None else [plan_index]
    for p in plans:
        plan = cert["plans"][p]
        parents = {v: {u for u, w in plan["cdg"] if w == v} for v in ids}
        used: set[str] = set()
        ok = True
        for v, pose in placed:
            match = [r for r in ids if r not in used and cls[r] == cls[v] and parents[r] <= used
                     and (r == pose if isinstance(pose, str) else np.allclose(plan["poses"][r], pose, atol=1e-9))]
            if not match:
                ok = False
                break
            used.add(match[0])
        if ok:
            return None
    return "no plan explains the placements (pose and root of what remains)"


def _run_pack(capsys, *argv: str) -> tuple[int, list[dict]]:
    capsys.readouterr()
    code = main(["pack", *argv, "--json"])
    return code, [json.loads(line) for line in capsys.readouterr().out.splitlines()]


@pytest.mark.parametrize("name", ["qop-k0-none", "qop-k1-auto", "qop-k1-none", "real-qop"])
def test_qop_pack_is_feasible_on_every_permutation(certificates, capsys, name):
    cert = load_certificate(certificates[name])
    ids = [i["id"] for i in cert["items"]]
    for perm in itertools.permutations(ids):
        code, steps = _run_pack(capsys, str(certificates[name]), *perm)
        assert code == 0
        assert [s["arrival"] for s in steps] == list(perm)
        assert _feasible(cert, list(perm), steps) is None, (perm, steps)
        for s in steps:  # an arrival placed at once is never first said to be held
            kinds = [(a["action"], a["item"]) for a in s["actions"]]
            assert all(kinds[j] != ("hold", v) or kinds[j + 1] != ("place", v)
                       for j, (_, v) in enumerate(kinds[:-1])), kinds
        if name == "real-qop":
            assert all(a["grasp"] is not None for s in steps for a in s["actions"] if a["action"] == "place")


@pytest.mark.parametrize("name", ["ndop-k0-none", "ndop-k1-auto", "ndop-k0-auto", "real-ndop"])
def test_ndop_pack_is_feasible_on_every_permutation(certificates, capsys, name):
    cert = load_certificate(certificates[name])
    ids = [i["id"] for i in cert["items"]]
    for perm in itertools.permutations(ids):
        code, out = _run_pack(capsys, str(certificates[name]), "--order", ",".join(perm))
        assert code == 0 and len(out) == 1
        result = out[0]
        assert 0 <= result["plan"] < len(cert["plans"])
        assert _feasible(cert, list(perm), [{"arrival": None, "actions": result["actions"]}], result["plan"]) is None


def test_pack_text_output(certificates, capsys):
    capsys.readouterr()
    assert main(["pack", str(certificates["real-qop"]), "a", "b"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("place a at (") and "grasp (" in lines[0]
    assert main(["pack", str(certificates["real-ndop"]), "--order", "c,b,a", "--rotation", "matrix"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("plan ") and len(lines) == 4 and "rotation [[" in lines[1]


def test_pack_argument_errors_exit_2(certificates, capsys):
    path = str(certificates["qop-k0-none"])
    for argv, message in (([path, "m1", "ghost"], "'ghost'"), ([path, "m1", "m1"], "already arrived")):
        capsys.readouterr()
        assert main(["pack", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    for order, message in (("m1,b", "misses item"), ("m1,m1,b,c", "twice"), ("m1,m2,b,zz", "'zz'")):
        assert main(["pack", str(certificates["ndop-k0-none"]), "--order", order]) == 2
        assert message in capsys.readouterr().err


def test_pack_stdin_keeps_going_after_an_error(certificates, capsys, monkeypatch):
    cert = load_certificate(certificates["qop-k1-none"])
    monkeypatch.setattr("sys.stdin", io.StringIO("m2\nghost\nm2\nc\n\nb\nm1\nm1\n"))
    code, steps = _run_pack(capsys, str(certificates["qop-k1-none"]))
    assert code == 0
    errors = [s for s in steps if "error" in s]
    assert [s["arrival"] for s in errors] == ["ghost", "m2", "m1"]
    good = [s for s in steps if "error" not in s]
    assert [s["arrival"] for s in good] == ["m2", "c", "b", "m1"]
    assert _feasible(cert, ["m2", "c", "b", "m1"], good) is None


def test_pack_refuses_a_structurally_broken_certificate(certificates, tmp_path, capsys):
    cert = load_certificate(certificates["qop-k0-none"])
    cert["container"]["height"] = 0
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(cert))
    capsys.readouterr()
    assert main(["pack", str(path), "m1"]) == 1
    assert "container height 0" in capsys.readouterr().err
    assert main(["pack", str(path), "m1", "--no-check"]) == 0
    assert capsys.readouterr().out.startswith("place m1 in the slot of m")
