"""Collision shapes of the physics replay against the solids: deviation both ways and CPU seconds per scan.

For every YCB object of the dataset files given (default ``docs/scale/datasets/*.jsonl``):
the collision shape :func:`anyorder.simulate.collision_parts` gives it (hull or
convex parts), how many parts, how far the parts poke out of the solid and how
far the solid's surface lies outside every part (:func:`anyorder.simulate.shape_deviation`,
sampled every millimetre), and the CPU seconds of the decomposition (0 when it
came from the cache: run with ``ANYORDER_CACHE=none`` for the time of a first
decomposition). One JSON line per object (appended; objects already in the
output are skipped, so it can be resumed), then a table with ``--table``.

Usage::

    python benchmarks/collision_shapes.py -o shapes.jsonl
    python benchmarks/collision_shapes.py -o shapes.jsonl --table
"""

from __future__ import annotations

import argparse
import glob
import json
import re
import sys
import time
import warnings
from pathlib import Path


def dataset_objects(paths: list[str]) -> list[str]:
    """The YCB sources named in dataset files (``"4 x ycb:..."`` counted once)."""
    found: set[str] = set()
    for path in paths:
        for line in Path(path).read_text().splitlines():
            if line.strip():
                for entry in json.loads(line)["items"]["items"]:
                    source = entry if isinstance(entry, str) else entry["source"]
                    found.add(re.sub(r"^\d+ x ", "", source))
    return sorted(found)


def measure(sources: list[str], out: Path) -> None:
    from anyorder.model import Item
    from anyorder.oracle.items import load_shape
    from anyorder.simulate import collision_parts, shape_deviation

    done = set()
    if out.exists():
        done = {json.loads(line)["source"] for line in out.read_text().splitlines() if line.strip()}
    for source in sources:
        if source in done:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = load_shape(Item("x", source)).mesh
        start = time.process_time()
        kind, claimed, parts = collision_parts(mesh.vertices, mesh.faces)
        cpu = time.process_time() - start
        poke, uncovered = shape_deviation(mesh.vertices, mesh.faces, parts)
        row = {"source": source, "faces": len(mesh.faces), "kind": kind, "parts": len(parts),
               "poke_mm": round(1000 * poke, 2), "uncovered_mm": round(1000 * uncovered, 3),
               "cpu_seconds": round(cpu, 1)}
        with out.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(json.dumps(row), flush=True)


def table(out: Path) -> None:
    rows = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    parts = [r for r in rows if r["kind"] == "parts"]
    print(f"{len(rows)} objects: {len(rows) - len(parts)} hulls, {len(parts)} decomposed; "
          f"poke-out max {max(r['poke_mm'] for r in rows):.2f} mm, "
          f"uncovered max {max(r['uncovered_mm'] for r in rows):.3f} mm")
    print("\n| object | faces | parts | poke-out (mm) | uncovered (mm) | CPU s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for r in sorted(parts, key=lambda r: -r["poke_mm"]):
        print(f"| {r['source'].removeprefix('ycb:')} | {r['faces'] or '-'} | {r['parts']} | {r['poke_mm']:.2f} "
              f"| {r['uncovered_mm']:.3f} | {r['cpu_seconds']:.1f} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="*", default=sorted(glob.glob("docs/scale/datasets/*.jsonl")))
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--table", action="store_true", help="print the table of the output and stop")
    args = parser.parse_args(argv)
    if not args.table:
        measure(dataset_objects(args.datasets), args.output)
    table(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
