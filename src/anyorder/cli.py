"""The ``anyorder`` command line: a thin layer over the Python API.

Exit status: 0 for any answer (covered or not), 1 for a rejected certificate,
2 for bad input (one line on stderr, no traceback), 3 when a time limit is
reached before an answer.

Each subcommand is a pair ``_add_NAME(subparsers)`` / ``_run_NAME(args)``,
registered in ``_COMMANDS``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from anyorder.errors import AnyorderError, InputError, TimeLimitReached

EXIT_OK, EXIT_REJECTED, EXIT_INPUT, EXIT_TIMEOUT = 0, 1, 2, 3


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"anyorder: error: {message}\n")
        raise SystemExit(EXIT_INPUT)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be non-negative: {text!r}")
    return value


def _refuse_overwrite(path: Path, inputs: Sequence[Path], force: bool = False) -> None:
    """Never write over an input file; refuse an existing output unless forced."""
    for p in inputs:
        if p.exists() and path.exists() and path.resolve() == p.resolve():
            raise InputError(f"output {str(path)!r} is also an input; choose another name")
    if path.exists() and not force:
        raise InputError(f"{str(path)!r} already exists (use --force to replace it)")


def _print_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj, indent=None, sort_keys=False) + "\n")


# --- verify -------------------------------------------------------------------


def _add_verify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify",
        help="do these CDGs cover every arrival order?",
        description=(
            "Decide whether every arrival order of the instance's items is compatible with at least "
            "one of its CDGs (plans). Prints one JSON object: covered, a counterexample "
            "(must-precede pairs, one full order, the shortest uncovered prefix), engine, stats."
        ),
    )
    p.add_argument("instance", type=Path, help="instance JSON: {items, cdgs, [classes], [buffer]}")
    p.add_argument("--engine", choices=("recursive", "sat", "cpsat"), default="sat", help="default: sat")
    p.add_argument("--buffer", type=_non_negative_int, default=None, metavar="K",
                   help="k-item buffer (overrides the instance's 'buffer')")
    p.add_argument("--minimize", choices=("none", "pairs", "prefix"), default="none",
                   help="smallest counterexample: fewest pairs or shortest prefix (sat, cpsat)")
    p.add_argument("--proof", type=Path, default=None, metavar="FILE",
                   help="sat engine: write the CNF and its DRUP refutation here when covered")
    p.add_argument("--time-limit", type=_positive_float, default=None, metavar="S", help="seconds")
    p.add_argument("--force", action="store_true", help="replace an existing --proof file")


def _run_verify(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from anyorder.certify.coverage import verify_instance
    from anyorder.instance import load_instance

    inst = load_instance(args.instance)
    if args.buffer is not None:
        inst = replace(inst, buffer=args.buffer)
    if args.proof is not None:
        _refuse_overwrite(args.proof, [args.instance], args.force)
    result = verify_instance(inst, args.engine, minimize=args.minimize, proof=args.proof, time_limit=args.time_limit)
    _print_json(result.to_json())
    return EXIT_OK


# --- plan ---------------------------------------------------------------------


def _add_plan(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="pack items offline and show the packing",
        description=(
            "Pack the items offline with the heightmap planner (every placement verified: containment, "
            "no interpenetration, top-down loading, equilibrium) and print the order, each item's position "
            "and orientation, the dependency graph (CDG) edges and statistics. Without --container the "
            "catalogue is tried cheapest first and the first container that packs is reported."
        ),
    )
    p.add_argument("items", type=Path, help="items JSON file")
    p.add_argument("--container", default=None, metavar="NAME", help="container name in the catalogue")
    p.add_argument("--containers", type=Path, default=None, metavar="CATALOGUE",
                   help="container catalogue (JSON or TOML); default: the built-in five boxes")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="PLAN.json", help="write the plan here")
    p.add_argument("--png", type=Path, default=None, metavar="FILE", help="write a picture of the packing here")
    p.add_argument("--resolution", type=_positive_float, default=0.005, metavar="M",
                   help="heightmap cell size in metres (default 0.005)")
    p.add_argument("--yaw-steps", type=int, default=4, metavar="N", help="yaw angles per resting pose (default 4)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--force", action="store_true", help="replace existing output files")


def _run_plan(args: argparse.Namespace) -> int:
    from anyorder.model import Plan
    from anyorder.oracle.catalogue import default_catalogue, find_container, load_catalogue
    from anyorder.oracle.items import load_items
    from anyorder.oracle.planner import HeightmapPlanner, first_fitting_container, plan_to_json

    inputs = [args.items] + ([args.containers] if args.containers is not None else [])
    for out in (args.output, args.png):
        if out is not None:
            _refuse_overwrite(out, inputs, args.force)
    if args.output is not None and args.png is not None and args.output.resolve() == args.png.resolve():
        raise InputError("-o and --png name the same file")
    if args.yaw_steps < 1:
        raise InputError(f"--yaw-steps must be at least 1, got {args.yaw_steps}")
    item_set = load_items(args.items)
    catalogue = load_catalogue(args.containers) if args.containers is not None else default_catalogue()
    containers = [find_container(catalogue, args.container)] if args.container is not None else list(catalogue)
    planner = HeightmapPlanner(resolution=args.resolution, yaw_steps=args.yaw_steps)
    container, result, tried = first_fitting_container(planner, item_set.items, containers)
    if container is None or not isinstance(result, Plan):
        answer = {"packed": False, "reason": result.reason, "item": result.item, "tried": [list(t) for t in tried]}
        if args.json:
            _print_json(answer)
        else:
            for name, outcome in tried:
                sys.stdout.write(f"{name}: {outcome}\n")
            sys.stdout.write(f"no plan: {result.reason}\n")
        return EXIT_OK
    doc = plan_to_json(result, container, planner.stats)
    if args.output is not None:
        args.output.write_text(json.dumps(doc, indent=1) + "\n")
    if args.png is not None:
        from anyorder.oracle.render import render_plan

        render_plan(result, item_set.items, container, args.png)
    if args.json:
        _print_json({"packed": True, **doc, "tried": [list(t) for t in tried]})
    else:
        sys.stdout.write(_plan_text(doc, tried))
    return EXIT_OK


def _plan_text(doc: dict, tried: list[tuple[str, str]]) -> str:
    import numpy as np
    from scipy.spatial.transform import Rotation

    c = doc["container"]
    lines = [f"{name}: {outcome}" for name, outcome in tried[:-1]]
    lines.append(f"packed in {c['name']} ({c['length']:g} x {c['width']:g} x {c['height']:g} m)")
    lines.append("order  item                      x      y      z (m)   roll  pitch    yaw (deg)")
    for rank, v in enumerate(doc["order"], start=1):
        m = np.asarray(doc["poses"][v])
        roll, pitch, yaw = Rotation.from_matrix(m[:3, :3]).as_euler("xyz", degrees=True) + 0.0
        x, y, z = m[:3, 3]
        lines.append(f"{rank:5d}  {v:22.22s} {x:6.3f} {y:6.3f} {z:6.3f}   {roll:6.1f} {pitch:6.1f} {yaw:6.1f}")
    edges = ", ".join(f"{u} -> {w}" for u, w in doc["cdg"]) or "none (any order works)"
    lines.append(f"CDG edges: {edges}")
    st = doc["stats"]
    lines.append(
        f"stats: {st.get('seconds', 0.0):.2f} s, {st.get('candidates', 0)} positions scored, "
        f"{st.get('verifications', 0)} verified"
    )
    return "\n".join(lines) + "\n"


# --- certify ------------------------------------------------------------------


def _add_oracle_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--oracle", choices=("heightmap", "synthetic"), default="heightmap",
                   help="offline planner: the geometric heightmap planner (default) or the artificial one "
                        "of the scaling experiments (no geometry)")
    p.add_argument("--keep-probability", type=float, default=0.5, metavar="P",
                   help="synthetic oracle: each edge of the full CDG kept with probability P (default 0.5)")
    p.add_argument("--seed", type=int, default=0, help="synthetic oracle seed (default 0)")
    p.add_argument("--resolution", type=_positive_float, default=None, metavar="M",
                   help="heightmap planner: cell size in metres")


def _make_oracle(args: argparse.Namespace):
    if args.oracle == "synthetic":
        from anyorder.oracle.synthetic import SyntheticOracle

        return SyntheticOracle(keep_probability=args.keep_probability, seed=args.seed)
    from anyorder.oracle.planner import HeightmapPlanner

    return HeightmapPlanner() if args.resolution is None else HeightmapPlanner(resolution=args.resolution)


def _catalogue(args: argparse.Namespace):
    from anyorder.oracle.catalogue import default_catalogue, find_container, load_catalogue

    boxes = load_catalogue(args.containers) if args.containers else default_catalogue()
    if args.container:
        return [find_container(boxes, args.container)]
    return boxes


def _add_certify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "certify",
        help="find the cheapest container with an NDOP or QOP guarantee and write its certificate",
        description=(
            "Certify that the items pack whatever order they arrive in. NDOP: the whole order is known before "
            "packing; QOP: items are revealed one at a time and never moved. Containers are tried cheapest first "
            "(length + girth); each must first pack offline. The certificate (-o) can be rechecked by "
            "'anyorder check' and driven by 'anyorder pack'. A refuted attempt writes the arrival order that could "
            "not be packed instead."
        ),
    )
    p.add_argument("items", type=Path, help="items file (see docs/formats.md)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="CERT.json", help="where to write the certificate")
    p.add_argument("--containers", type=Path, default=None, metavar="CATALOGUE",
                   help="container catalogue (JSON or TOML); default: the built-in five boxes")
    p.add_argument("--container", default=None, metavar="NAME", help="certify this container only")
    p.add_argument("--mode", choices=("ndop", "qop"), default="ndop", help="default: ndop")
    p.add_argument("--buffer", type=_non_negative_int, default=0, metavar="K", help="k-item buffer (default 0)")
    p.add_argument("--classes", choices=("auto", "none"), default="auto",
                   help="auto: treat items of one class (same source by default) as identical (default)")
    p.add_argument("--engine", choices=("recursive", "sat", "cpsat"), default="sat", help="coverage engine")
    p.add_argument("--strategy", choices=("cheapest-first", "large-to-small"), default="cheapest-first",
                   help="large-to-small needs --time-limit and returns the best guarantee found in time")
    p.add_argument("--max-plans", type=_non_negative_int, default=50, metavar="N",
                   help="NDOP: give up on a container after N plans (default 50)")
    p.add_argument("--max-nodes", type=_non_negative_int, default=5000, metavar="N",
                   help="QOP: give up on a container past N tree nodes (default 5000)")
    p.add_argument("--time-limit", type=_positive_float, default=None, metavar="S", help="seconds overall")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    _add_oracle_options(p)


def _run_certify(args: argparse.Namespace) -> int:
    from anyorder.certify.pipeline import certify_item_set
    from anyorder.oracle.items import load_items
    from anyorder.progress import ProgressLine
    from anyorder.proofs.certificate import save_certificate

    inputs = [args.items] + ([args.containers] if args.containers else [])
    _refuse_overwrite(args.output, inputs, args.force)
    items = load_items(args.items).items
    boxes = _catalogue(args)
    show = None if args.quiet else ProgressLine()
    try:
        outcome = certify_item_set(
            items, boxes, _make_oracle(args), mode=args.mode, buffer=args.buffer, classes=args.classes,
            engine=args.engine, strategy=args.strategy, max_plans=args.max_plans, max_nodes=args.max_nodes,
            time_limit=args.time_limit, progress=show, oracle_name=args.oracle,
        )
    finally:
        if show:
            show.close()
    save_certificate(outcome.document, args.output)
    if args.json:
        _print_json({"certified": outcome.certified,
                     "container": outcome.container.name if outcome.container else None,
                     "output": str(args.output), "stats": outcome.stats,
                     "attempts": outcome.document.get("solver", {}).get("attempts") or outcome.document.get("attempts")})
    else:
        sys.stdout.write(outcome.summary() + "\n")
        sys.stdout.write(("certificate" if outcome.certified else "refuted attempt") + f" written to {args.output}\n")
    return EXIT_OK


# --- reduce -------------------------------------------------------------------


def _add_reduce(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reduce",
        help="3-SAT in DIMACS -> DEPSET-COMPAT instance",
        description=(
            "Reduce a CNF formula (DIMACS) to a coverage instance as in the NP-completeness proof: "
            "items x1..xn, not_x1..not_xn, one CDG per non-tautological clause. The instance is "
            "not covered iff the formula is satisfiable."
        ),
    )
    p.add_argument("formula", type=Path, help="DIMACS CNF file")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="INSTANCE.json", help="instance file to write")
    p.add_argument("--width", type=_non_negative_int, default=3, metavar="W",
                   help="required literals per clause (default 3; 0 accepts any width)")
    p.add_argument("--force", action="store_true", help="replace an existing output file")


def _run_reduce(args: argparse.Namespace) -> int:
    from anyorder.encodings.threesat import read_dimacs, reduce_to_depset
    from anyorder.instance import save_instance

    _refuse_overwrite(args.output, [args.formula], args.force)
    formula = read_dimacs(args.formula, width=args.width or None)
    inst, _ = reduce_to_depset(formula)
    save_instance(inst, args.output)
    dropped = len(formula.clauses) - len(inst.cdgs)
    sys.stderr.write(
        f"reduced {formula.num_vars} variables, {len(formula.clauses)} clauses ({dropped} tautological dropped) "
        f"to {len(inst.items)} items, {len(inst.cdgs)} CDGs: {args.output}\n"
    )
    return EXIT_OK


# --- complexity ---------------------------------------------------------------


def _int_list(text: str) -> tuple[int, ...]:
    if text.strip().lower() == "none":
        return ()
    try:
        values = tuple(int(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers or 'none', got {text!r}") from None
    if any(v < 3 for v in values):
        raise argparse.ArgumentTypeError(f"random 3-SAT needs at least 3 variables, got {text!r}")
    return values


def _add_complexity(sub: argparse._SubParsersAction) -> None:
    from anyorder.complexity import DEFAULT_RATIO, DEFAULT_SIZES

    p = sub.add_parser(
        "complexity",
        help="random 3-SAT experiment: table + plot",
        description=(
            "Reduce uniform random 3-SAT formulas to coverage instances and time each engine: a sweep "
            "over the number of variables at a fixed ratio and, with --ratios, a sweep over the "
            "clause-to-variable ratio at --size variables. Prints a table on stdout, progress on stderr."
        ),
    )
    p.add_argument("--vars", type=_int_list, default=DEFAULT_SIZES, metavar="N,N,...",
                   help=f"variable counts of the size sweep, or 'none' (default {','.join(map(str, DEFAULT_SIZES))})")
    p.add_argument("--ratio", type=float, default=DEFAULT_RATIO, help=f"ratio of the size sweep (default {DEFAULT_RATIO})")
    p.add_argument("--ratios", default=None, metavar="START:STOP:STEP",
                   help="also sweep the ratio, e.g. 2:7:0.5 (or a comma list)")
    p.add_argument("--size", type=int, default=10, metavar="N", help="variables of the ratio sweep (default 10)")
    p.add_argument("--seeds", type=int, default=4, help="formulas per point (default 4)")
    p.add_argument("--engines", default="recursive,sat,cpsat", help="comma list (default recursive,sat,cpsat)")
    p.add_argument("--time-limit", type=_positive_float, default=2.0, metavar="S",
                   help="seconds per run; timeouts are counted (default 2)")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="write a PNG plot here")
    p.add_argument("--force", action="store_true", help="replace an existing plot file")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _run_complexity(args: argparse.Namespace) -> int:
    from anyorder.complexity import format_table, parse_ratio_range, plot_complexity, run_complexity

    ratios = parse_ratio_range(args.ratios) if args.ratios else ()
    if not args.vars and not ratios:
        raise InputError("nothing to run: --vars none and no --ratios")
    if args.plot is not None:
        _refuse_overwrite(args.plot, [], args.force)
    engines = tuple(e.strip() for e in args.engines.split(",") if e.strip())
    rows = run_complexity(
        args.vars, ratio=args.ratio, ratios=ratios, size=args.size, seeds=args.seeds, engines=engines,
        time_limit=args.time_limit, progress=None if args.quiet else sys.stderr,
    )
    sys.stdout.write(format_table(rows) + "\n")
    if args.plot is not None:
        plot_complexity(rows, args.plot)
        sys.stderr.write(f"plot written to {args.plot}\n")
    return EXIT_OK


# --- registry -----------------------------------------------------------------

_COMMANDS: dict[str, tuple[Callable[[argparse._SubParsersAction], None], Callable[[argparse.Namespace], int]]] = {
    "verify": (_add_verify, _run_verify),
    "certify": (_add_certify, _run_certify),
    "plan": (_add_plan, _run_plan),
    "reduce": (_add_reduce, _run_reduce),
    "complexity": (_add_complexity, _run_complexity),
}


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (exposed for documentation and tests)."""
    parser = _Parser(
        prog="anyorder",
        description=(
            "Certify that a known set of items can be packed whatever order they arrive in. "
            "Exit 0 for any answer, 2 for bad input, 3 when a time limit is reached."
        ),
    )
    from anyorder import __version__

    parser.add_argument("--version", action="version", version=f"anyorder {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add, _ in _COMMANDS.values():
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns (and exits with) the status code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return EXIT_INPUT
    _, run = _COMMANDS[args.command]
    try:
        return run(args)
    except InputError as exc:
        sys.stderr.write(f"anyorder: error: {exc}\n")
        return EXIT_INPUT
    except TimeLimitReached as exc:
        sys.stderr.write(f"anyorder: {exc}\n")
        return EXIT_TIMEOUT
    except AnyorderError as exc:
        sys.stderr.write(f"anyorder: error: {exc}\n")
        return EXIT_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("anyorder: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
