"""Checking a certificate against certifying it, per family: YCB sets (geometry) and dense coverage proofs.

Family ``ycb`` (default): for each seeded set of ``--size`` small YCB objects
(drawn without repetition from a pool of boxes, cans and the mug), certify it
with the heightmap planner over the default catalogue (cheapest container
first), then recheck the certificate with
:func:`anyorder.proofs.check_certificate` from a cold geometric cache (no
answer reused between certificates).  Reported per set and mode: the winning
container, plans (and QOP tree nodes), the down-sets whose equilibrium was
solved, certification and checking time (wall clock), and their ratio.

Family ``dag``: the dense random DAG sets (30 items, 400 CDGs of 3 edges,
seeds ``--seed`` on), covered, whose coverage proofs are the largest:
certifying is what the certificate's coverage proof costs (CaDiCaL's DRUP
proof and its LRAT elaboration, as ``certify`` makes it), checking is
:func:`anyorder.proofs.coverage_check.check_coverage_proof` of that proof;
the compiled forward DRUP check of the same lines is shown beside.

The target is a ratio at most 1: checking no slower than certifying.

Usage::

    python benchmarks/check.py --quick
    python benchmarks/check.py --sets 4 --markdown
    python benchmarks/check.py --family dag --sets 3 --markdown
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
import warnings

from anyorder.certify.pipeline import certify_item_set
from anyorder.model import Item
from anyorder.options import CertifyOptions
from anyorder.oracle.catalogue import default_catalogue
from anyorder.oracle.planner import HeightmapPlanner
from anyorder.proofs import check_certificate
from anyorder.proofs.geometry_check import GeometryCache

POOL = ("005_tomato_soup_can", "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box", "010_potted_meat_can",
        "025_mug", "061_foam_brick", "077_rubiks_cube")


def item_sets(count: int, size: int, seed: int) -> list[list[Item]]:
    """``count`` seeded sets of ``size`` distinct pool objects."""
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        names = rng.sample(POOL, size)
        out.append([Item(n.split("_", 1)[1], f"ycb:{n}") for n in names])
    return out


def run(items: list[Item], mode: str, time_limit: float) -> dict:
    """Certify then check one set; the row of the table."""
    start = time.perf_counter()
    outcome = certify_item_set(items, default_catalogue(), HeightmapPlanner(),
                               CertifyOptions(mode=mode, classes="none", time_limit=time_limit))
    certify_seconds = time.perf_counter() - start
    row = {"set": ",".join(i.id for i in items), "mode": mode.upper(), "certified": outcome.certified,
           "certify": certify_seconds}
    if not outcome.certified:
        return row
    doc = outcome.document
    start = time.perf_counter()
    report = check_certificate(doc, cache=GeometryCache())
    row["check"] = time.perf_counter() - start
    row["valid"] = report.valid
    row["container"] = doc["container"]["name"]
    row["plans"] = len(doc["plans"])
    row["nodes"] = doc["solver"]["stats"].get("nodes")
    row["down_sets"] = report.stats.get("geometry", {}).get("down_sets", 0)
    row["lp_solves"] = report.stats.get("geometry", {}).get("lp_solves", 0)
    return row


def table(rows: list[dict], markdown: bool) -> str:
    header = ["set", "mode", "container", "plans", "nodes", "down-sets", "LPs", "certify s", "check s", "check/certify",
              "valid"]
    body = []
    for r in rows:
        if not r["certified"]:
            body.append([r["set"], r["mode"], "none", "-", "-", "-", "-", f"{r['certify']:.1f}", "-", "-", "-"])
            continue
        body.append([r["set"], r["mode"], r["container"], str(r["plans"]), str(r["nodes"] or "-"), str(r["down_sets"]),
                     str(r["lp_solves"]), f"{r['certify']:.1f}", f"{r['check']:.2f}",
                     f"{r['check'] / r['certify']:.2f}", "yes" if r["valid"] else "NO"])
    return _render(header, body, markdown)


def run_dag(seed: int) -> dict:
    """Prove and check the coverage of one dense random DAG set; the row of the table."""
    from anyorder.certify.proofgen import drup_proof_of_coverage, lrat_of_coverage_proof
    from anyorder.encodings.instances import random_dag_set
    from anyorder.proofs.canonical import canonical_cnf
    from anyorder.proofs.coverage_check import check_coverage_proof
    from anyorder.proofs.drup import check_drup

    inst = random_dag_set(30, 400, 3, seed)
    start = time.perf_counter()
    name, lines = drup_proof_of_coverage(inst.items, inst.cdgs)
    solve = time.perf_counter() - start
    lrat = lrat_of_coverage_proof(inst.items, inst.cdgs, lines)
    certify = time.perf_counter() - start
    start = time.perf_counter()
    reasons = check_coverage_proof(inst.items, inst.cdgs, {"kind": "drup", "cnf": name, "lines": lines, "lrat": lrat})
    check = time.perf_counter() - start
    start = time.perf_counter()
    drup = check_drup(canonical_cnf(inst.items, inst.cdgs).clauses, lines)
    drup_seconds = time.perf_counter() - start
    return {"set": f"random (30, 400) seed {seed}", "lemmas": drup.lemmas, "lrat": len(lrat), "solve": solve,
            "certify": certify, "check": check, "drup": drup_seconds, "valid": not reasons and drup.valid}


def dag_table(rows: list[dict], markdown: bool) -> str:
    header = ["set", "DRUP lemmas", "LRAT lines", "solve s", "certify s (solve + LRAT)", "check s (LRAT)",
              "check/certify", "DRUP check s", "valid"]
    body = [[r["set"], str(r["lemmas"]), str(r["lrat"]), f"{r['solve']:.1f}", f"{r['certify']:.1f}",
             f"{r['check']:.2f}", f"{r['check'] / r['certify']:.2f}", f"{r['drup']:.1f}", "yes" if r["valid"] else "NO"]
            for r in rows]
    return _render(header, body, markdown)


def _render(header: list[str], body: list[list[str]], markdown: bool) -> str:
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in body]
        return "\n".join(lines)
    widths = [max(len(h), *(len(row[k]) for row in body)) if body else len(h) for k, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in body]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sets", type=int, default=3, help="item sets per mode (default 3)")
    parser.add_argument("--size", type=int, default=5, help="items per set (default 5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--modes", default="ndop,qop")
    parser.add_argument("--time-limit", type=float, default=600.0, help="seconds per certification")
    parser.add_argument("--quick", action="store_true", help="one set of 4 items")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--family", choices=("ycb", "dag"), default="ycb")
    args = parser.parse_args(argv)
    if args.quick:
        args.sets, args.size = 1, 4
    warnings.simplefilter("ignore")
    if args.family == "dag":
        rows = []
        for seed in range(args.seed, args.seed + args.sets):
            rows.append(run_dag(seed))
            sys.stderr.write(f"{rows[-1]['set']}: certify {rows[-1]['certify']:.1f} s, check {rows[-1]['check']:.2f} s\n")
        print(dag_table(rows, args.markdown))
        return 0
    rows = []
    for items in item_sets(args.sets, args.size, args.seed):
        for mode in args.modes.split(","):
            rows.append(run(items, mode, args.time_limit))
            r = rows[-1]
            sys.stderr.write(f"{r['mode']} {r['set']}: certify {r['certify']:.1f} s"
                             + (f", check {r['check']:.2f} s\n" if "check" in r else ", not certified\n"))
    print(table(rows, args.markdown))
    ratios = [r["check"] / r["certify"] for r in rows if "check" in r]
    if ratios:
        print(f"\nmedian check/certify {statistics.median(ratios):.2f}, worst {max(ratios):.2f} over {len(ratios)} "
              "certificates")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
