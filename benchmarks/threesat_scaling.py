"""3-SAT reductions at scale: reduce, read and verify (sat engine) beside CaDiCaL on the original formula.

Random 3-CNF at clause ratio ``--ratio`` (seeded, one formula per N) is reduced
to DEPSET-COMPAT (2N items, one three-edge CDG per clause), written as an
instance file, read back, and verified with ``--engine sat``; CaDiCaL 1.9.5
then solves the original formula (the engine hands its solver that formula: same
clauses, places, literal order and numbering, so the conflict counts of the two
runs are equal).  Every time is CPU seconds of the child
process (the machine may be shared).  Each source tree (``--new``, and ``--old``
for a checkout before the sparse CDGs) runs in its own child process, so
start-up (imports, and a warm-up verification that loads the engine's lazy
imports) is excluded from every number.

Usage::

    python benchmarks/threesat_scaling.py --old /tmp/old-sessions/src --sizes 200,400,800,1600 --markdown
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, random, sys, tempfile, time
time.perf_counter = time.process_time  # every time below (the engine's solver time too) is CPU seconds
from pathlib import Path
N, ratio, seed = json.loads(sys.argv[1])
from pysat.solvers import Solver
from anyorder.certify.coverage import verify_instance
from anyorder.encodings.threesat import ThreeSat, reduce_to_depset
from anyorder.instance import load_instance, save_instance
warm, _ = reduce_to_depset(ThreeSat(2, ((1, 2), (-1, 2))))
verify_instance(warm, "sat")  # lazy imports inside the engine are start-up too
rng = random.Random(seed * 100003 + N)
clauses = tuple(tuple(rng.choice((1, -1)) * v for v in rng.sample(range(1, N + 1), 3)) for _ in range(round(ratio * N)))
formula = ThreeSat(N, clauses)
t0 = time.perf_counter()
inst, _ = reduce_to_depset(formula)
t1 = time.perf_counter()
path = Path(tempfile.mkdtemp()) / "inst.json"
save_instance(inst, path)
t2 = time.perf_counter()
inst = load_instance(path)
t3 = time.perf_counter()
result = verify_instance(inst, "sat")
t4 = time.perf_counter()
with Solver(name="cadical195", bootstrap_with=[list(c) for c in clauses]) as s:
    t5 = time.perf_counter()
    sat = s.solve()
    t6 = time.perf_counter()
    conflicts = s.accum_stats().get("conflicts")
assert sat == (not result.covered)
print(json.dumps({"reduce": t1 - t0, "read": t3 - t2, "verify": t4 - t3,
                  "solver": result.stats.get("solve_seconds", 0.0), "cadical": t6 - t5, "sat": sat,
                  "conflicts": result.stats.get("conflicts"), "cadical_conflicts": conflicts}))
"""


def run(src: str, n: int, ratio: float, seed: int, timeout: float) -> dict | None:
    env = dict(os.environ, PYTHONPATH=src)
    try:
        done = subprocess.run([sys.executable, "-c", CHILD, json.dumps([n, ratio, seed])], env=env,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None
    if done.returncode != 0:
        raise SystemExit(f"N = {n} on {src} failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--new", default=str(Path(__file__).resolve().parent.parent / "src"))
    parser.add_argument("--old", default=None)
    parser.add_argument("--sizes", default="200,400,800,1600")
    parser.add_argument("--ratio", type=float, default=3.5)
    parser.add_argument("--seed", default="0", help="one seed or several, comma-separated")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per child")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    loops = [("new", args.new)] + ([("old", args.old)] if args.old else [])
    header = ["seed", "N", "loop", "reduce s", "read s", "verify s", "of which solver s", "CaDiCaL on formula s",
              "verify / CaDiCaL", "conflicts (engine / CaDiCaL)"]
    rows = []
    cells = [(seed, n, loop, src) for seed in (int(x) for x in args.seed.split(","))
             for n in (int(x) for x in args.sizes.split(",")) for loop, src in loops]
    for seed, n, loop, src in cells:
        r = run(src, n, args.ratio, seed, args.timeout)
        if r is None:
            rows.append([str(seed), str(n), loop, "timeout", "", "", "", "", "", ""])
        else:
            rows.append([str(seed), str(n), loop, f"{r['reduce']:.2f}", f"{r['read']:.2f}", f"{r['verify']:.2f}",
                         f"{r['solver']:.2f}", f"{r['cadical']:.2f}",
                         f"{r['verify'] / max(r['cadical'], 1e-3):.1f}x",
                         f"{r.get('conflicts')} / {r.get('cadical_conflicts')}"])
        print("  " + " | ".join(rows[-1]), file=sys.stderr, flush=True)
    if args.markdown:
        print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
        print("\n".join("| " + " | ".join(r) + " |" for r in rows))
    else:
        print("\n".join("  ".join(r) for r in [header] + rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
