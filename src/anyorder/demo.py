"""``anyorder demo``: the whole product on built-in examples, in about a minute.

1. Coverage verification of a built-in instance set with all three engines.
2. A small random 3-SAT complexity table.
3. A real certification: four YCB objects (two identical gelatin boxes), NDOP
   and QOP over the default catalogue with the geometric planner, each
   certificate rechecked by the independent checker, a picture of each NDOP
   plan, and the QOP policy driven through one arrival order.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TextIO

from anyorder.certify.coverage import ENGINES, verify_instance
from anyorder.encodings.instances import books_instance, books_reversed_instance
from anyorder.encodings.threesat import ThreeSat, reduce_to_depset
from anyorder.model import CDG, CoverageInstance
from anyorder.options import CertifyOptions

DEMO_ITEMS = ("ycb:009_gelatin_box", "ycb:009_gelatin_box", "ycb:008_pudding_box", "ycb:007_tuna_fish_can")


def builtin_instances() -> list[tuple[str, CoverageInstance]]:
    """Named instances: the paper's Fig. 6 and Fig. 8 examples and two 3-SAT reductions.

    Examples
    --------
    >>> [name for name, _ in builtin_instances()][:2]
    ['books 6 (Fig. 6a)', 'books reversed 6 (Fig. 6b)']
    """
    fig8_items = ("A", "B", "C", "D")
    fig8 = [
        CDG(fig8_items, [("A", "C"), ("B", "C"), ("C", "D")]),
        CDG(fig8_items, [("D", "C"), ("C", "A"), ("C", "B")]),
        CDG(fig8_items, [("C", "D"), ("D", "A"), ("D", "B")]),
    ]
    sat = ThreeSat(3, ((1, 2, 3), (-1, 2, -3), (1, -2, 3), (-1, -2, -3)))
    unsat = ThreeSat(2, ((1, 2), (1, -2), (-1, 2), (-1, -2)))
    return [
        ("books 6 (Fig. 6a)", books_instance(6)),
        ("books reversed 6 (Fig. 6b)", books_reversed_instance(6)),
        ("Fig. 8 plans, no buffer", CoverageInstance(fig8_items, tuple(fig8))),
        ("Fig. 8 plans, buffer 1", CoverageInstance(fig8_items, tuple(fig8), None, 1)),
        ("3-SAT, satisfiable", reduce_to_depset(sat)[0]),
        ("2-SAT, unsatisfiable", reduce_to_depset(unsat)[0]),
    ]


def _verification_table(out: TextIO) -> None:
    out.write("1. Coverage verification (every engine, same answers)\n\n")
    out.write(f"   {'instance':<28} {'items':>5} {'plans':>5}  " + "  ".join(f"{e:>16}" for e in ENGINES) + "\n")
    for name, inst in builtin_instances():
        cells = []
        answers = set()
        for engine in ENGINES:
            r = verify_instance(inst, engine)
            answers.add(r.covered)
            word = "covered" if r.covered else "NOT covered"
            cells.append(f"{word:>11} {1000 * r.stats['seconds']:>3.0f}ms")
        assert len(answers) == 1, f"engines disagree on {name}"
        out.write(f"   {name:<28} {len(inst.items):>5} {len(inst.cdgs):>5}  " + "  ".join(cells) + "\n")
    out.write("\n")


def _complexity_table(out: TextIO) -> None:
    from anyorder.complexity import format_table, run_complexity

    out.write("2. Random 3-SAT at ratio 4.26 reduced to coverage (3 seeds per size)\n\n")
    rows = run_complexity((4, 6, 8), seeds=3, time_limit=2.0)
    out.write("   " + format_table(rows).replace("\n", "\n   ") + "\n\n")


def _certification(out: TextIO, folder: Path) -> None:
    from anyorder.certify.pipeline import certify_item_set
    from anyorder.oracle.catalogue import default_catalogue
    from anyorder.oracle.items import items_from_json
    from anyorder.oracle.planner import HeightmapPlanner
    from anyorder.oracle.render import render_plan
    from anyorder.policy import Packer
    from anyorder.proofs.certificate import load_certificate, save_certificate
    from anyorder.proofs.check import check_certificate

    items = list(items_from_json({"items": list(DEMO_ITEMS)}).items)
    out.write("3. Certify " + ", ".join(i.id for i in items) + " (cheapest container first)\n\n")
    folder.mkdir(parents=True, exist_ok=True)
    for mode in ("ndop", "qop"):
        start = time.perf_counter()
        outcome = certify_item_set(items, default_catalogue(), HeightmapPlanner(), CertifyOptions(mode=mode))
        out.write(f"   {outcome.summary()}\n")
        cert_path = folder / f"demo-{mode}-certificate.json"
        save_certificate(outcome.document, cert_path)
        out.write(f"   certificate: {cert_path} ({time.perf_counter() - start:.1f} s)\n")
        if not (outcome.certified and outcome.result is not None and outcome.container is not None):
            continue
        report = check_certificate(load_certificate(cert_path), cert_path.parent)
        verdict = "VALID" if report.valid else "REJECTED: " + "; ".join(report.reasons[:3])
        out.write(f"   independent check: {verdict} ({report.stats.get('seconds', 0):.1f} s)\n")
        result = outcome.result
        if mode == "ndop":
            for k, plan in enumerate(result.plans[:3], start=1):
                png = render_plan(plan, items, outcome.container, folder / f"demo-ndop-plan-{k}.png",
                                  title=f"NDOP plan {k} of {len(result.plans)} in {outcome.container.name}")
                out.write(f"   picture of plan {k}: {png}\n")
        else:
            arrivals = [i.id for i in reversed(items)]
            packer = Packer(result.root, result.plans, [i.id for i in items], buffer=result.buffer,
                            classes=result.classes)
            out.write("   QOP policy on arrivals " + ", ".join(arrivals) + ":\n")
            for v in arrivals:
                for action in packer.arrive(v):
                    out.write(f"     {v} arrives: {action.describe()}\n")
        out.write("\n")


def run_demo(folder: Path = Path("out"), out: TextIO | None = None) -> int:
    """Run the three parts of the demo; files go to ``folder``.

    Returns
    -------
    int
        The exit status (0).
    """
    stream = out if out is not None else sys.stdout
    stream.write("anyorder demo\n\n")
    _verification_table(stream)
    stream.flush()
    _complexity_table(stream)
    stream.flush()
    _certification(stream, folder)
    return 0
