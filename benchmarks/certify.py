"""NDOP container optimisation and QOP in the largest box on random YCB sets, beside the paper's Tables I and II.

20 item sets of 2-5 items (five of each size) and 20 of 5 items, drawn and
kept as in the paper (each packable offline in some container); NDOP runs
container optimisation over the default catalogue, QOP certifies in the largest
box.  It is the experiment script of ``benchmarks/experiments.py`` restricted to
those two categories, so its results files, resumption and report are the same.

Usage::

    python benchmarks/certify.py OUTDIR [--sets 20] [--time-limit 600] [--workers 1]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from experiments import main as experiments_main  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0].startswith("-"):
        print(__doc__)
        return 2
    if "--sets" not in args:
        args += ["--sets", "20"]
    return experiments_main(args + ["--categories", "2-5,5", "--steps", "ndop,qop"])


if __name__ == "__main__":
    raise SystemExit(main())
