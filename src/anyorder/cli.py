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
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from anyorder.errors import AnyorderError, InputError, TimeLimitReached
from anyorder.limits import DEFAULT_RESOLUTION, MAX_YAW_STEPS, check_grid, check_readable
from anyorder.options import (
    CLASSES, ENGINES, MINIMIZE, MODES, ORACLES, STRATEGIES, CertifyOptions, OracleOptions, require_strategy_limit,
)

EXIT_OK, EXIT_REJECTED, EXIT_INPUT, EXIT_TIMEOUT = 0, 1, 2, 3


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"anyorder: error: {message}\n")
        raise SystemExit(EXIT_INPUT)


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number above zero (seconds, metres, a friction coefficient).

    Examples
    --------
    >>> positive_float("2.5")
    2.5
    >>> positive_float("0")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be positive: '0'
    """
    value = _finite_float(text)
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


def _positive_int(text: str) -> int:
    value = _non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1: {text!r}")
    return value


def _yaw_steps(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_YAW_STEPS:
        raise argparse.ArgumentTypeError(f"must lie in 1..{MAX_YAW_STEPS}: {text!r}")
    return value


class _UnreadableInput(AnyorderError):
    """An input file refused while the command line is parsed (no ``ValueError``, so argparse lets it reach main)."""


def _input_file(what: str) -> Callable[[str], Path]:
    """The argparse type of a file the command reads: refused while the command line is parsed.

    A path that is missing, a folder or unreadable gets its one line (exit 2,
    the message the file's reader would give) before the command runs, so a
    mistyped name is answered before the command imports its planner or loads
    anything (nothing is opened: a pipe is neither read nor waited on here).

    Examples
    --------
    >>> _input_file("items file")("no-such-items.json")
    Traceback (most recent call last):
    anyorder.cli._UnreadableInput: items file 'no-such-items.json' does not exist
    >>> _input_file("items file")(os.devnull).name
    'null'
    """

    def readable(text: str) -> Path:
        try:
            check_readable(text, what)
        except InputError as exc:
            raise _UnreadableInput(str(exc)) from None
        return Path(text)

    return readable


def _given(*paths: Path | None) -> list[Path]:
    """The paths of the options given (an input list for :func:`_refuse_overwrite`)."""
    return [p for p in paths if p is not None]


def _refuse_overwrite(path: Path, inputs: Sequence[Path], force: bool = False, *, append: bool = False,
                      suffix: str | None = None) -> None:
    """Check an output file before any work: never an input, never a folder, in a writable folder.

    An existing file is refused unless ``force`` (or ``append``: a results file that is resumed).
    """
    _not_an_input(path, inputs)
    if suffix is not None and path.suffix.lower() != suffix:
        raise InputError(f"{str(path)!r}: the picture is written as {suffix[1:].upper()}; name it *{suffix}")
    if path.is_dir():
        raise InputError(f"output {str(path)!r} is a folder; name a file")
    if path.exists() or path.is_symlink():
        if not (force or append):
            raise InputError(f"{str(path)!r} already exists (use --force to replace it)")
        if not os.access(path, os.W_OK):
            raise InputError(f"output {str(path)!r} is not writable")
        return
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"cannot write {str(path)!r}: folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or not _can_create_in(parent):
        raise InputError(f"cannot write {str(path)!r}: folder {str(parent)!r} is not writable")


def _not_an_input(path: Path, inputs: Sequence[Path]) -> None:
    """Refuse an output that is one of the files read (the same file by any name)."""
    for p in inputs:
        if p.exists() and path.exists() and path.resolve() == p.resolve():
            raise InputError(f"output {str(path)!r} is also an input; choose another name")


def _refuse_overwrites(outputs: Sequence[Path], inputs: Sequence[Path], force: bool, options: str) -> None:
    """:func:`_refuse_overwrite` for each of a command's outputs, and no two of them the same file.

    ``options`` names them in the message (``"-o, --png, --scene and --mjcf"``).
    """
    for out in outputs:
        _refuse_overwrite(out, inputs, force)
    if len({out.resolve() for out in outputs}) < len(outputs):
        raise InputError(f"two of {options} name the same file")


def _can_create_in(folder: Path) -> bool:
    """Whether a file can really be made in ``folder`` (``os.access`` says yes to root on a read-only tree)."""
    import tempfile

    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".anyorder-probe-")
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def _check_output_folder(folder: Path, what: str) -> None:
    """A folder to be written (created if missing): not a file, and writable where it is or will be made."""
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{what} {str(folder)!r} is a file, not a folder")
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"cannot create {what} {str(folder)!r}: {str(probe)!r} is a file")
    if not os.access(probe, os.W_OK | os.X_OK) or not _can_create_in(probe):
        raise InputError(f"{what} {str(folder)!r} cannot be written: {str(probe)!r} is not writable")


def _print_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj, indent=None, sort_keys=False) + "\n")


@contextmanager
def _progress(args: argparse.Namespace) -> Iterator[Any]:
    """A progress line on stderr unless ``--quiet``, closed however the command ends."""
    from anyorder.progress import ProgressLine

    show = None if args.quiet else ProgressLine()
    try:
        yield show
    finally:
        if show:
            show.close()


# --- options shared by several subcommands (argparse parents) -------------------


def _catalogue_parent() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--containers", type=_input_file("catalogue file"), default=None, metavar="CATALOGUE",
                   help="container catalogue (JSON or TOML); default: the built-in five boxes")
    return p


def _boxes(args: argparse.Namespace):
    """The catalogue of ``--containers``, or the built-in one."""
    from anyorder.oracle.catalogue import default_catalogue, load_catalogue

    return load_catalogue(args.containers) if args.containers is not None else default_catalogue()


def _catalogue(args: argparse.Namespace):
    """The containers to try: ``--container`` alone, or the whole catalogue."""
    from anyorder.oracle.catalogue import find_container

    boxes = _boxes(args)
    return [find_container(boxes, args.container)] if args.container is not None else list(boxes)


def _check_grids(boxes: Iterable[Any], resolution: float | None, oracle: str = "heightmap") -> None:
    """Refuse a heightmap cell too fine for one of the containers to be tried, before any mesh loads.

    Only the heightmap planner has a grid; another ``oracle`` is not checked.
    """
    if oracle != "heightmap":
        return
    cell = DEFAULT_RESOLUTION if resolution is None else resolution
    for box in boxes:
        check_grid(box.length, box.width, cell, f"container {box.name!r}")


def _oracle_parent() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--oracle", choices=ORACLES, default="heightmap",
                   help="offline planner: the geometric heightmap planner (default) or the artificial one "
                        "of the scaling experiments (no geometry)")
    p.add_argument("--keep-probability", type=float, default=0.5, metavar="P",
                   help="synthetic oracle: each edge of the full CDG kept with probability P (default 0.5)")
    p.add_argument("--seed", type=int, default=0, help="synthetic oracle seed (default 0)")
    p.add_argument("--resolution", type=positive_float, default=None, metavar="M",
                   help="heightmap planner: cell size in metres")
    return p


def _certify_parent() -> argparse.ArgumentParser:
    """What ``certify`` and ``batch`` share: the fields of :class:`~anyorder.options.CertifyOptions`."""
    p = argparse.ArgumentParser(add_help=False, parents=[_catalogue_parent(), _oracle_parent()])
    p.add_argument("--mode", choices=MODES, default="ndop", help="default: ndop")
    p.add_argument("--buffer", type=_non_negative_int, default=0, metavar="K", help="k-item buffer (default 0)")
    p.add_argument("--classes", choices=CLASSES, default="auto",
                   help="auto: treat items of one class (same source by default) as identical (default)")
    p.add_argument("--engine", choices=ENGINES, default="sat", help="coverage engine")
    p.add_argument("--strategy", choices=STRATEGIES, default="cheapest-first",
                   help="large-to-small needs a time limit (batch: --time-limit or --cpu-limit) and returns the "
                        "cheapest guarantee found in time")
    p.add_argument("--max-plans", type=_non_negative_int, default=50, metavar="N",
                   help="NDOP: give up on a container after N plans (default 50)")
    p.add_argument("--max-nodes", type=_non_negative_int, default=5000, metavar="N",
                   help="QOP: give up on a container past N policy tree nodes built; a subtree shared by "
                        "arrival prefixes counts once (default 5000)")
    p.add_argument("--time-limit", type=positive_float, default=None, metavar="S", help="seconds per item set")
    p.add_argument("--counterexamples", type=_positive_int, default=1, metavar="N",
                   help="NDOP: draw N distinct counterexamples per round (default 1)")
    p.add_argument("--minimize", choices=MINIMIZE, default="none",
                   help="NDOP: hand the planner smallest counterexamples (default none; see docs/results.md)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    return p


def _certify_options(args: argparse.Namespace, workers: int = 1, dask: str | None = None) -> CertifyOptions:
    """The options object of a ``certify`` or ``batch`` command line (validated here, once)."""
    return CertifyOptions(
        mode=args.mode, engine=args.engine, strategy=args.strategy, buffer=args.buffer, classes=args.classes,
        max_plans=args.max_plans, max_nodes=args.max_nodes, time_limit=args.time_limit,
        counterexamples=args.counterexamples, workers=workers, dask=dask, minimize=args.minimize,
        oracle=OracleOptions(args.oracle, args.keep_probability, args.seed, args.resolution),
    )


# --- verify -------------------------------------------------------------------


def _add_verify(sub: argparse._SubParsersAction) -> None:
    from anyorder.certify.runner import PROOF_SOLVERS, SAT_SOLVERS

    p = sub.add_parser(
        "verify",
        help="do these CDGs cover every arrival order?",
        description=(
            "Decide whether every arrival order of the instance's items is compatible with at least "
            "one of its CDGs (plans). Prints one JSON object: covered, a counterexample "
            "(must-precede pairs, one full order, the shortest uncovered prefix), engine, stats."
        ),
    )
    p.add_argument("instance", type=_input_file("instance file"),
                   help="instance JSON: {items, cdgs, [classes], [buffer]}")
    p.add_argument("--engine", choices=ENGINES, default="sat", help="default: sat")
    p.add_argument("--buffer", type=_non_negative_int, default=None, metavar="K",
                   help="k-item buffer (overrides the instance's 'buffer')")
    p.add_argument("--minimize", choices=MINIMIZE, default="none",
                   help="provably smallest counterexample: fewest must-precede pairs (plain coverage), fewest "
                        "pairs among one-reversed-edge-per-CDG sets (faster; sat, cpsat), or shortest dead "
                        "prefix (every variant)")
    p.add_argument("--proof", type=Path, default=None, metavar="FILE",
                   help="sat engine: write the CNF and its DRUP refutation here when covered (JSON), and as plain "
                        "DIMACS and DRUP files beside it (same name, .cnf and .drup)")
    p.add_argument("--dimacs", type=Path, default=None, metavar="FILE",
                   help="write the instance's canonical CNF (unsatisfiable iff covered) as DIMACS here")
    p.add_argument("--time-limit", type=positive_float, default=None, metavar="S", help="seconds")
    p.add_argument("--solver", choices=SAT_SOLVERS, default=None,
                   help=f"sat engine: the PySAT solver (default cadical195; --proof needs one of "
                        f"{', '.join(PROOF_SOLVERS)})")
    p.add_argument("--workers", type=_positive_int, default=1, metavar="N",
                   help="cpsat engine: CP-SAT search workers (default 1)")
    p.add_argument("--force", action="store_true", help="replace an existing --proof or --dimacs file")


def _run_verify(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from anyorder.certify.coverage import verify_instance
    from anyorder.instance import load_instance

    outputs = _given(args.dimacs)  # outputs are checked before any work
    if args.proof is not None:
        from anyorder.certify.runner import proof_side_files

        outputs += [args.proof, *proof_side_files(args.proof)]
    _refuse_overwrites(outputs, [args.instance], args.force, "--proof (with its .cnf and .drup files) and --dimacs")
    inst = load_instance(args.instance)
    if args.buffer is not None:
        inst = replace(inst, buffer=args.buffer)
    if args.dimacs is not None:
        from anyorder.proofs.canonical import canonical_cnf

        if inst.classes:
            raise InputError("an instance with classes has no canonical CNF (see docs/proofs.md)")
        try:
            args.dimacs.write_text(canonical_cnf(inst.items, inst.cdgs, inst.buffer).to_dimacs() + "\n")
        except OSError as exc:
            raise InputError(f"cannot write {str(args.dimacs)!r}: {exc.strerror or exc}") from None
    result = verify_instance(inst, args.engine, minimize=args.minimize, proof=args.proof, time_limit=args.time_limit,
                             solver=args.solver, workers=args.workers)
    _print_json(result.to_json())
    return EXIT_OK


# --- plan ---------------------------------------------------------------------


def _add_scene_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", type=Path, default=None, metavar="FILE.glb",
                   help="write the container and the placed items as a 3D scene (.glb, .gltf, .obj, .ply, .stl), "
                        "one node per item named by its id")
    p.add_argument("--steps", action="store_true",
                   help="with --scene: also write FILE-stepNN.glb, the box after each placement in order")
    p.add_argument("--mjcf", type=Path, default=None, metavar="FILE.xml",
                   help="write a MuJoCo model of the packing (meshes in FILE_meshes/)")


def _scene_outputs(args: argparse.Namespace, count: int | None) -> list[Path]:
    """Every file the scene options would write (checked before any work is done).

    ``count`` is the number of items, for the step files; None checks the names alone, before the items are read.
    """
    from anyorder.scene_paths import check_mjcf_path, check_scene_path, mjcf_mesh_folder, step_paths

    if args.steps and args.scene is None:
        raise InputError("--steps needs --scene FILE")
    outs = []
    if args.scene is not None:
        check_scene_path(args.scene)
        outs.append(args.scene)
        if args.steps and count is not None:
            outs += step_paths(args.scene, count)
    if args.mjcf is not None:
        check_mjcf_path(args.mjcf)
        outs += [args.mjcf, mjcf_mesh_folder(args.mjcf)]
    return outs


def _mesh_files(paths: Iterable[str]) -> list[Path]:
    """The mesh files among item sources (a file source is held as its absolute path; ``ycb:``, ``box:`` are not)."""
    return [Path(s) for s in sorted(set(paths)) if os.path.isabs(s)]


def _write_scenes(args: argparse.Namespace, container, placed, masses, friction: float) -> None:
    from anyorder.scene import packing_scene, write_mjcf, write_scene, write_steps

    if args.scene is not None:
        write_scene(packing_scene(container, placed), args.scene)
        if args.steps:
            write_steps(container, placed, args.scene)
    if args.mjcf is not None:
        write_mjcf(container, placed, args.mjcf, masses=masses, friction=friction)


def _add_units_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--units", choices=("m", "cm", "mm"), default=None,
                   help="unit of the items' numbers and mesh files when the items file states none (default m)")


def _add_plan(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan", parents=[_catalogue_parent()],
        help="pack items offline and show the packing",
        description=(
            "Pack the items offline with the heightmap planner (every placement verified: containment, "
            "no interpenetration, top-down loading, equilibrium) and print the order, each item's position "
            "and orientation, the dependency graph (CDG) edges and statistics. Without --container the "
            "catalogue is tried cheapest first and the first container that packs is reported."
        ),
    )
    p.add_argument("items", type=_input_file("items file"), help="items JSON file")
    p.add_argument("--container", default=None, metavar="NAME", help="container name in the catalogue")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="PLAN.json", help="write the plan here")
    p.add_argument("--png", type=Path, default=None, metavar="FILE", help="write a picture of the packing here")
    p.add_argument("--resolution", type=positive_float, default=DEFAULT_RESOLUTION, metavar="M",
                   help=f"heightmap cell size in metres (default {DEFAULT_RESOLUTION:g})")
    p.add_argument("--yaw-steps", type=_yaw_steps, default=4, metavar="N",
                   help=f"yaw angles per resting pose, 1 to {MAX_YAW_STEPS} (default 4)")
    _add_units_option(p)
    _add_scene_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--force", action="store_true", help="replace existing output files")


def _run_plan(args: argparse.Namespace) -> int:
    inputs = _given(args.items, args.containers)
    if args.png is not None:
        _refuse_overwrite(args.png, inputs, args.force, suffix=".png")
    names = "-o, --png, --scene and --mjcf"
    _refuse_overwrites(_given(args.output, args.png) + _scene_outputs(args, None), inputs, args.force, names)
    boxes = _catalogue(args)  # the arguments are all checked before the planner and the meshes load
    _check_grids(boxes, args.resolution)
    from anyorder.api import plan
    from anyorder.oracle.items import load_items

    item_set = load_items(args.items, args.units)
    inputs += _mesh_files(item.source for item in item_set)  # the items' own mesh files are inputs too
    _refuse_overwrites(_given(args.output, args.png) + _scene_outputs(args, len(item_set)), inputs, args.force, names)
    result = plan(item_set, containers=boxes, resolution=args.resolution, yaw_steps=args.yaw_steps)
    tried = result.tried
    if not result.packed:
        answer = {"packed": False, "reason": result.reason, "item": result.failed_item, "tried": [list(t) for t in tried]}
        if args.json:
            _print_json(answer)
        else:
            for name, outcome in tried:
                sys.stdout.write(f"{name}: {outcome}\n")
            sys.stdout.write(f"no plan: {result.reason}\n")
        return EXIT_OK
    doc = result.document
    assert doc is not None and result.plan is not None and result.container is not None
    if args.output is not None:
        result.save(args.output)
    if args.png is not None:
        from anyorder.oracle.render import render_plan

        render_plan(result.plan, item_set.items, result.container, args.png)
    if args.scene is not None or args.mjcf is not None:
        _write_scenes(args, result.container, result.placed(), result.masses, result.friction)
    if args.json:
        _print_json({"packed": True, **doc, "tried": [list(t) for t in tried]})
    else:
        sys.stdout.write(_plan_text(doc, tried))
    return EXIT_OK


def _plan_text(doc: dict, tried: list[tuple[str, str]]) -> str:
    c = doc["container"]
    lines = [f"{name}: {outcome}" for name, outcome in tried[:-1]]
    lines.append(f"packed in {c['name']} ({c['length']:g} x {c['width']:g} x {c['height']:g} m)")
    lines.append("poses of each item's own mesh file (scaled to metres) in the container frame; "
                 "quaternion scalar-last (x, y, z, w)")
    lines.append("order  item                      x      y      z (m)    qx      qy      qz      qw")
    for rank, v in enumerate(doc["order"], start=1):
        place = doc["placements"][v]
        x, y, z = place["position"]
        qx, qy, qz, qw = place["quaternion_xyzw"]
        lines.append(f"{rank:5d}  {v:22.22s} {x:6.3f} {y:6.3f} {z:6.3f}   "
                     f"{qx:6.3f}  {qy:6.3f}  {qz:6.3f}  {qw:6.3f}")
    edges = ", ".join(f"{u} -> {w}" for u, w in doc["cdg"]) or "none (any order works)"
    lines.append(f"CDG edges: {edges}")
    st = doc["stats"]
    lines.append(
        f"stats: {st.get('seconds', 0.0):.2f} s, {st.get('candidates', 0)} positions scored, "
        f"{st.get('verifications', 0)} verified"
    )
    return "\n".join(lines) + "\n"


# --- certify ------------------------------------------------------------------


def _add_certify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "certify", parents=[_certify_parent()],
        help="find the cheapest container with an NDOP or QOP guarantee and write its certificate",
        description=(
            "Certify that the items pack whatever order they arrive in. NDOP: the whole order is known before "
            "packing; QOP: items are revealed one at a time and never moved. Containers are tried cheapest first "
            "(length + girth); each must first pack offline. The certificate (-o) can be rechecked by "
            "'anyorder check' and driven by 'anyorder pack'. A refuted attempt writes the arrival order that could "
            "not be packed instead."
        ),
    )
    p.add_argument("items", type=_input_file("items file"), help="items file (see docs/formats.md)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="CERT.json", help="where to write the certificate")
    p.add_argument("--container", default=None, metavar="NAME", help="certify this container only")
    p.add_argument("--workers", type=_positive_int, default=1, metavar="N",
                   help="NDOP: plan a round's counterexamples on a pool of N processes (default 1)")
    p.add_argument("--dask", default=None, metavar="local|tcp://HOST:PORT",
                   help="NDOP: plan a round's counterexamples on a Dask cluster (local: a LocalCluster of --workers "
                        "processes, or the CPU count); use with --counterexamples N")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    _add_units_option(p)


def _run_certify(args: argparse.Namespace) -> int:
    inputs = _given(args.items, args.containers)
    _refuse_overwrite(args.output, inputs, args.force)
    options = _certify_options(args, workers=args.workers, dask=args.dask)
    require_strategy_limit(options)
    boxes = _catalogue(args)  # the arguments are all checked before the certifiers and the meshes load
    _check_grids(boxes, args.resolution, args.oracle)
    from anyorder.api import certify_items
    from anyorder.oracle.items import load_items

    item_set = load_items(args.items, args.units)  # the entries only; the meshes load in the planner
    _not_an_input(args.output, _mesh_files(item.source for item in item_set))
    try:
        with _progress(args) as show:
            result = certify_items(item_set, options, containers=boxes, progress=show)
    except TimeLimitReached:
        if args.json:  # out of time before a box was tried: no file written, but still an answer
            _print_json({"certified": False, "timed_out": True, "container": None, "output": None, "stats": {},
                         "attempts": []})
        raise
    result.certificate.save(args.output)
    if args.json:
        _print_json({"certified": result.certified, "timed_out": result.timed_out,
                     "container": result.container.name if result.container else None,
                     "output": str(args.output), "stats": result.stats, "attempts": result.attempts})
    else:
        sys.stdout.write(result.summary + "\n")
        capped = not result.certified and bool(result.certificate.document.get("capped"))
        what = ("certificate" if result.certified else "unfinished attempt" if result.timed_out
                else "attempt stopped at a cap (raise --max-plans / --max-nodes)" if capped else "refuted attempt")
        sys.stdout.write(f"{what} written to {args.output}\n")
    if result.timed_out:
        sys.stderr.write(f"anyorder: {result.certificate.document['reason']}\n")
        return EXIT_TIMEOUT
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
    p.add_argument("formula", type=_input_file("formula file"), help="DIMACS CNF file")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="INSTANCE.json", help="instance file to write")
    p.add_argument("--assignment", type=_input_file("counterexample file"), default=None, metavar="COUNTEREXAMPLE.json",
                   help="instead of reducing: read 'anyorder verify' output (or a bare counterexample) on the "
                        "reduced instance and print the satisfying assignment it encodes ('v 1 -2 ... 0')")
    p.add_argument("--width", type=_non_negative_int, default=3, metavar="W",
                   help="required literals per clause (default 3; 0 accepts any width)")
    p.add_argument("--force", action="store_true", help="replace an existing output file")


def _read_formula(args: argparse.Namespace):
    from anyorder.encodings.threesat import ClauseWidthError, read_dimacs

    try:
        return read_dimacs(args.formula, width=args.width or None)
    except ClauseWidthError as exc:
        raise InputError(f"{exc} (--width 0 accepts clauses of any width)") from None


def _run_reduce(args: argparse.Namespace) -> int:
    from anyorder.encodings.threesat import reduce_to_depset
    from anyorder.instance import save_instance

    if args.assignment is not None:
        if args.output is not None:
            raise InputError("--assignment prints an assignment; it writes no instance (drop -o)")
        return _reduce_assignment(args)
    if args.output is None:
        raise InputError("reduce needs -o INSTANCE.json (or --assignment COUNTEREXAMPLE.json)")
    _refuse_overwrite(args.output, [args.formula], args.force)
    formula = _read_formula(args)
    inst, _ = reduce_to_depset(formula)
    save_instance(inst, args.output)
    dropped = len(formula.clauses) - len(inst.cdgs)
    sys.stderr.write(
        f"reduced {formula.num_vars} variables, {len(formula.clauses)} clauses ({dropped} tautological dropped) "
        f"to {len(inst.items)} items, {len(inst.cdgs)} CDGs: {args.output}\n"
    )
    return EXIT_OK


def _reduce_assignment(args: argparse.Namespace) -> int:
    """Decode a counterexample of the reduced instance into the assignment it encodes, and check it."""
    from anyorder.encodings.threesat import assignment_dimacs, reduce_to_depset
    from anyorder.instance import read_json_file
    from anyorder.model import Counterexample

    formula = _read_formula(args)
    data = read_json_file(args.assignment, "counterexample file")
    if isinstance(data, dict) and "covered" in data:
        if data["covered"]:
            sys.stdout.write("s UNSATISFIABLE\n")
            return EXIT_OK
        data = data.get("counterexample")
    if not isinstance(data, dict) or not isinstance(data.get("order"), list):
        raise InputError(f"{args.assignment}: expected 'anyorder verify' output or a counterexample with an 'order'")
    _, decode = reduce_to_depset(formula)
    cx = Counterexample(order=tuple(str(v) for v in data["order"]), prefix=(), precedences=())
    assignment = decode(cx)
    if not formula.satisfied_by(assignment):
        raise InputError(f"{args.assignment}: the order does not encode a satisfying assignment of {args.formula}")
    sys.stdout.write("s SATISFIABLE\n" + assignment_dimacs(assignment) + "\n")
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
    p.add_argument("--time-limit", type=positive_float, default=2.0, metavar="S",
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


# --- demo ---------------------------------------------------------------------


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="verify built-in instances, a small complexity table, and certify a real packing",
        description="Runs the product end to end on built-in examples (about a minute); files go to --out.",
    )
    p.add_argument("--out", type=Path, default=Path("out"), help="folder for the certificate and picture (default out)")


def _run_demo(args: argparse.Namespace) -> int:
    from anyorder.demo import run_demo

    _check_output_folder(args.out, "--out folder")
    return run_demo(args.out)


# --- check --------------------------------------------------------------------


def _add_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check",
        help="recheck a certificate without trusting any solver (exit 0 valid, 1 rejected, 2 unreadable)",
        description=(
            "Recheck a certificate from its own data: structure, physics limits, the coverage proof or policy "
            "tree, and (for geometric certificates) every plan's containment, non-interference, top-down "
            "loading and equilibrium on every down-set of its CDG. Every reason for rejecting is listed."
        ),
    )
    p.add_argument("certificate", type=_input_file("certificate"), help="certificate file (anyorder-certificate/1)")
    p.add_argument("--max-mu", type=positive_float, default=0.5, metavar="MU",
                   help="largest friction coefficient accepted (default 0.5)")
    p.add_argument("--max-contact-margin", type=positive_float, default=0.0025, metavar="M",
                   help="largest contact margin accepted, metres (default 0.0025)")
    p.add_argument("--max-penetration", type=positive_float, default=0.0005, metavar="M",
                   help="largest penetration tolerance accepted, metres (default 0.0005)")
    p.add_argument("--max-down-sets", type=_non_negative_int, default=100_000, metavar="N",
                   help="reject a plan whose CDG has more down-sets than this (default 100000)")
    p.add_argument("--no-geometry", action="store_true", help="skip the geometric recheck")
    p.add_argument("--time-limit", type=positive_float, default=None, metavar="S",
                   help="seconds; running out exits 3 (no verdict)")
    p.add_argument("--export", type=Path, default=None, metavar="DIR",
                   help="also write the canonical CNF (DIMACS, coverage.cnf) and the coverage proof (DRAT, "
                        "coverage.drat) into DIR, for drat-trim or another standard checker")
    p.add_argument("--abstract", action="store_true",
                   help="accept a certificate of abstract plans ('geometry': false, e.g. from the synthetic oracle): "
                        "only its coverage is checked, nothing physical")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")


def _run_check(args: argparse.Namespace) -> int:
    from anyorder.api import Certificate, check
    from anyorder.notices import plural

    cert = Certificate.load(args.certificate)
    # Imported once the file is known to be a certificate: a refusal does not wait for the geometry libraries.
    from anyorder.proofs.check import CheckLimits

    data = cert.document
    if args.export is not None:
        from anyorder.proofs.standard_formats import export_coverage_proof

        for path in export_coverage_proof(data, args.export):
            sys.stderr.write(f"wrote {path}\n")
    limits = CheckLimits(max_mu=args.max_mu, max_contact_margin=args.max_contact_margin,
                         max_penetration_tolerance=args.max_penetration, max_down_sets=args.max_down_sets)
    report = check(cert, limits=limits, geometry=not args.no_geometry, abstract=args.abstract,
                   time_limit=args.time_limit)
    if args.json:
        _print_json({"valid": report.valid, "abstract": report.abstract, "reasons": report.reasons,
                     "stats": report.stats})
    elif report.valid:
        claim = data["claim"]
        extra = f", buffer {claim['buffer']}" if claim.get("buffer") else ""
        extra += ", with classes" if claim.get("classes") else ""
        if report.abstract:
            what = f"ABSTRACT {claim['kind'].upper()} certificate (plans without geometry: coverage checked only)"
        else:
            what = f"{claim['kind'].upper()} certificate"
            where = f", container {data['container'].get('name', '')!s}"
            extra += where + (" (geometry not checked: --no-geometry)" if args.no_geometry else "")
        sys.stdout.write(f"valid: {what}{extra}, {plural(len(data['items']), 'item')}, {plural(len(data['plans']), 'plan')} "
                         f"(checked in {report.stats['seconds']:.2f} s)\n")
    else:
        sys.stdout.write(f"rejected: {plural(len(report.reasons), 'reason')}\n")
        for reason in report.reasons:
            sys.stdout.write(reason + "\n")
    return EXIT_OK if report.valid else EXIT_REJECTED


# --- pack ---------------------------------------------------------------------


def _add_pack(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pack",
        help="run a certificate: arrivals in, placements out",
        description=(
            "QOP: give arrivals one by one (as arguments, or on stdin one item a line); for each, the pose to "
            "place it at or the buffer action. NDOP: give the whole order at once (--order a,b,c); prints the "
            "plan to follow and its placements. The certificate is checked first, as by 'anyorder check' (--no-check "
            "skips it; the actions are still held to the claim: its buffer, each item placed once, after it arrives)."
        ),
    )
    p.add_argument("certificate", type=_input_file("certificate"), help="certificate file (anyorder-certificate/1)")
    p.add_argument("arrivals", nargs="*", metavar="ITEM", help="arriving items in order (default: read stdin)")
    p.add_argument("--order", default=None, metavar="A,B,C", help="NDOP: the whole arrival order, comma-separated")
    p.add_argument("--rotation", choices=("quaternion", "axis-angle", "matrix"), default="quaternion",
                   help="how rotations are printed: quaternion scalar-last (x, y, z, w) (default), "
                        "axis-angle or matrix")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--no-check", action="store_true",
                   help="skip the check of the certificate (its actions are still held to its claim)")
    _add_scene_options(p)
    p.add_argument("--force", action="store_true", help="replace existing scene files")


def _write_pack_scenes(runner, actions, args: argparse.Namespace) -> None:
    if args.scene is not None or args.mjcf is not None:
        _write_scenes(args, runner.container, runner.placed(actions), runner.masses, runner.friction)


def _action_text(entry: dict, rotation: str) -> str:
    if entry["action"] == "hold":
        return f"hold {entry['item']} in the buffer"
    if entry.get("abstract"):
        return f"place {entry['item']} in the slot of {entry['slot']} (abstract plan: no placement)"
    x, y, z = entry["position"]
    if rotation == "matrix":
        rows = ("[" + ", ".join(f"{v:.6f}" for v in row) + "]" for row in entry["rotation"])
        rot = "rotation [" + ", ".join(rows) + "]"
    elif rotation == "quaternion":
        rot = "quaternion xyzw (" + ", ".join(f"{q:.6f}" for q in entry["quaternion_xyzw"]) + ")"
    else:
        ax, ay, az = entry["axis"]
        rot = f"rotation {entry['angle_degrees']:.3f} deg about ({ax:.4f}, {ay:.4f}, {az:.4f})"
    grasp = entry["grasp"]
    where = "grasp " + ("(" + ", ".join(f"{g:.4f}" for g in grasp) + ")" if grasp is not None else "none recorded")
    return f"place {entry['item']} at ({x:.4f}, {y:.4f}, {z:.4f}), {rot}, {where}"


def _pack_ndop(runner, order: list[str], args: argparse.Namespace) -> int:
    from anyorder.policy import PolicyBroken

    try:
        index, actions = runner.schedule(order)
    except PolicyBroken as exc:
        sys.stderr.write(f"anyorder: the certificate does not handle this order: {exc}\n")
        return EXIT_REJECTED
    entries = [runner.placement(a, index).to_json() for a in actions]
    _write_pack_scenes(runner, actions, args)
    if args.json:
        _print_json({"plan": index, "order": order, "actions": entries})
    else:
        sys.stdout.write(f"plan {index}{' (abstract: an order, no placements)' if runner.abstract else ''}\n")
        for entry in entries:
            sys.stdout.write(_action_text(entry, args.rotation) + "\n")
    return EXIT_OK


def _pack_qop(runner, arrivals, interactive: bool, args: argparse.Namespace) -> int:
    from anyorder.policy import PolicyBroken

    packer = runner.packer()
    done = []
    for raw in arrivals:
        item = raw.strip()
        if not item:
            continue
        try:
            actions = packer.arrive(item)
        except InputError as exc:
            if not interactive:
                raise
            if args.json:
                _print_json({"arrival": item, "error": str(exc)})
            else:
                sys.stdout.write(f"error: {exc}\n")
            sys.stdout.flush()
            continue
        except PolicyBroken as exc:
            sys.stderr.write(f"anyorder: the certificate's policy fails: {exc}\n")
            return EXIT_REJECTED
        entries = [runner.placement(a).to_json() for a in actions]
        done += actions
        if args.json:
            _print_json({"arrival": item, "actions": entries})
        else:
            for entry in entries:
                sys.stdout.write(_action_text(entry, args.rotation) + "\n")
        sys.stdout.flush()
    _write_pack_scenes(runner, done, args)
    return EXIT_OK


def _run_pack(args: argparse.Namespace) -> int:
    from anyorder.packing import CertificateRunner
    from anyorder.proofs.certificate import load_certificate

    names = "--scene and --mjcf"
    _refuse_overwrites(_scene_outputs(args, None), [args.certificate], args.force, names)
    data = load_certificate(args.certificate)
    from anyorder.proofs.check import check_certificate

    entries = data.get("items") if isinstance(data.get("items"), list) else []
    meshes = [e["mesh"]["file"] for e in entries if isinstance(e, dict) and isinstance(e.get("mesh"), dict)
              and isinstance(e["mesh"].get("file"), str)]  # mesh files shipped beside the certificate: inputs too
    inputs = [args.certificate, *(args.certificate.parent / name for name in meshes)]
    _refuse_overwrites(_scene_outputs(args, len(entries)), inputs, args.force, names)
    if not args.no_check:
        # The same check as 'anyorder check' (with --abstract for abstract plans, which pack drives as slots):
        # a certificate it rejects is never driven.
        report = check_certificate(data, args.certificate.parent, abstract=data.get("geometry") is False)
        if not report.valid:
            more = f" (and {len(report.reasons) - 1} more; see 'anyorder check')" if len(report.reasons) > 1 else ""
            sys.stderr.write(f"anyorder: the certificate is rejected: {report.reasons[0]}{more}\n")
            return EXIT_REJECTED
    elif data.get("format") != "anyorder-certificate/1":
        raise InputError("only a certificate can be packed, not a refuted attempt")
    runner = CertificateRunner(data)
    if runner.kind == "ndop":
        if args.order is not None and args.arrivals:
            raise InputError("give the order either with --order or as arguments, not both")
        if args.order is not None:
            order = [v.strip() for v in args.order.split(",") if v.strip()]
        elif args.arrivals:
            order = list(args.arrivals)
        else:
            order = [line.strip() for line in sys.stdin if line.strip()]
        return _pack_ndop(runner, order, args)
    if args.order is not None:
        arrivals, interactive = args.order.split(","), False
    elif args.arrivals:
        arrivals, interactive = args.arrivals, False
    else:
        arrivals, interactive = sys.stdin, True
    return _pack_qop(runner, arrivals, interactive, args)


# --- simulate -----------------------------------------------------------------


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    from anyorder import replay_defaults as sim

    p = sub.add_parser(
        "simulate",
        help="replay plans in a physics engine (pybullet): does every item stay where it was put?",
        description=(
            "Place the items of a plan (anyorder plan -o) or of a certificate's plans one at a time at their "
            "poses in pybullet, settle after each, and report how far each item moved and turned. Exit 1 if any "
            "item moved beyond the tolerance. A certificate without --order replays every plan in its own order; "
            "with --order, the placements anyorder pack gives for that arrival order."
        ),
    )
    p.add_argument("plan", type=_input_file("plan or certificate"), metavar="PLAN_OR_CERT",
                   help="plan file (anyorder-plan/1) or certificate")
    p.add_argument("--order", default=None, metavar="A,B,C",
                   help="arrival order (certificate) or packing order (plan; must respect its CDG)")
    p.add_argument("--items", type=_input_file("items file"), default=None, metavar="ITEMS.json",
                   help="items file, for a plan file that names no items")
    p.add_argument("--distance", type=positive_float, default=sim.DEFAULT_DISTANCE_TOLERANCE, metavar="M",
                   help=f"an item moved if its centre of mass ends farther than this (default {sim.DEFAULT_DISTANCE_TOLERANCE})")
    p.add_argument("--degrees", type=positive_float, default=sim.DEFAULT_ANGLE_TOLERANCE, metavar="DEG",
                   help=f"... or it turned more than this (default {sim.DEFAULT_ANGLE_TOLERANCE:g})")
    p.add_argument("--mu", type=float, default=None,
                   help="friction coefficient (default: the certificate's, else 0.5)")
    p.add_argument("--settle", type=positive_float, default=sim.DEFAULT_SETTLE, metavar="S",
                   help=f"seconds of settling after each placement (default {sim.DEFAULT_SETTLE:g})")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _simulation_inputs(args: argparse.Namespace) -> tuple[object, list[tuple[dict, list]], float]:
    """The container, the replays (label, [simulate.Placement]) and mu."""
    from anyorder.instance import read_json_file
    from anyorder.model import Container

    data = read_json_file(args.plan, "plan or certificate")
    if not isinstance(data, dict):
        raise InputError(f"{str(args.plan)!r} is neither a plan nor a certificate")
    order = None if args.order is None else [v.strip() for v in args.order.split(",") if v.strip()]
    kind = data.get("format")
    try:
        c = data["container"]
        container = Container(str(c.get("name", "container")), float(c["length"]), float(c["width"]),
                              float(c["height"]))
    except (KeyError, TypeError, ValueError, AttributeError):
        raise InputError(f"{str(args.plan)!r} has no readable container") from None
    if kind == "anyorder-plan/1":
        return container, _plan_replay(data, order, args), 0.5 if args.mu is None else args.mu
    if kind != "anyorder-certificate/1":
        raise InputError(f"{str(args.plan)!r} is neither a plan (anyorder-plan/1) nor a certificate")
    from anyorder.proofs.certificate import load_certificate
    from anyorder.simulate import certificate_replays

    container, replays, mu = certificate_replays(load_certificate(args.plan), args.plan.parent, order)
    return container, replays, mu if args.mu is None else args.mu


def _plan_replay(data: dict, order: list[str] | None, args: argparse.Namespace):
    import numpy as np

    from anyorder.model import CDG, Item
    from anyorder.oracle.items import load_items, load_shape
    from anyorder.proofs.certificate import pose_from_json
    from anyorder.simulate import Placement

    try:
        plan_order = [str(v) for v in data["order"]]
        poses = {v: pose_from_json(data["poses"][v]) for v in plan_order}
        cdg = CDG(plan_order, [tuple(e) for e in data.get("cdg") or []])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"the plan cannot be read ({exc.__class__.__name__}: {exc})") from None
    if args.items is not None:
        items = {it.id: it for it in load_items(args.items).items}
    elif data.get("items"):
        try:
            items = {str(e["id"]): Item(str(e["id"]), str(e["source"]), mass=float(e["mass"]), unit=str(e.get("unit", "m")))
                     for e in data["items"]}
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"the plan's items cannot be read ({exc.__class__.__name__}: {exc})") from None
    else:
        raise InputError("the plan file names no items: give the items file with --items")
    missing = [v for v in plan_order if v not in items]
    if missing:
        raise InputError(f"item {missing[0]!r} of the plan is not in the items")
    if order is None:
        order = plan_order
    elif sorted(order) != sorted(plan_order):
        raise InputError("--order must name every item of the plan exactly once")
    rank = {v: i for i, v in enumerate(order)}
    for u, w in cdg.edges:
        if rank[u] > rank[w]:
            raise InputError(f"--order puts {w!r} before {u!r}, against the plan's CDG")
    placements = []
    for v in order:
        shape = load_shape(items[v])
        placements.append(Placement(v, shape.mesh.vertices, shape.mesh.faces, shape.mass,
                                    np.asarray(poses[v].matrix(), dtype=np.float64)))
    return [({"order": order}, placements)]


def _run_simulate(args: argparse.Namespace) -> int:
    if args.mu is not None and not (math.isfinite(args.mu) and args.mu >= 0):  # before the meshes load
        raise InputError(f"--mu must be finite and non-negative, got {args.mu!r}")
    container, replays, mu = _simulation_inputs(args)
    from anyorder.simulate import replay_to_json, simulate_placements

    if not (mu >= 0):
        raise InputError(f"the certificate's friction coefficient must be non-negative, got {mu!r}")
    out, placed, moved = [], 0, 0
    for label, placements in replays:
        replay = simulate_placements(placements, container, mu=mu, settle=args.settle,
                                     distance_tolerance=args.distance, angle_tolerance=args.degrees)
        doc = replay_to_json(replay, label)
        out.append(doc)
        placed += doc["placed"]
        moved += doc["moved"]
        if not args.json:
            head = f"plan {label['plan']}, " if "plan" in label else ""
            sys.stdout.write(f"{head}order {','.join(label['order'])}: {doc['placed']} placed, {doc['moved']} moved\n")
            for m in doc["items"]:
                flag = "" if not m["moved"] else "  MOVED" + (
                    f" (when {m['moved_at']} was placed)" if m["moved_at"] != m["item"] else "")
                sys.stdout.write(f"  {m['item']:24.24s} {1000 * m['displacement']:8.1f} mm {m['rotation_degrees']:7.1f} deg"
                                 f"  [{m['shape']}]{flag}\n")
    if args.json:
        _print_json({"replays": out, "placed": placed, "moved": moved})
    else:
        sys.stdout.write(f"{placed} placements, {moved} moved more than {1000 * args.distance:g} mm "
                         f"or {args.degrees:g} deg\n")
    return EXIT_REJECTED if moved else EXIT_OK


# --- view -----------------------------------------------------------------------


def _add_view(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="write an interactive 3D page of a certificate's packing, stepping through an arrival order",
        description=(
            "Write one self-contained HTML page (WebGL, no network needed) showing the container and the items "
            "placed as the certificate says for an arrival order: drag to turn, scroll to zoom, the slider or "
            "the arrow keys step through the placements. -o FILE.png draws the same steps as a picture instead "
            "(the top view after each placement). NDOP: --order is the whole order (default: the first "
            "plan's); QOP: the arrivals one by one (default: the certificate's item order)."
        ),
    )
    p.add_argument("certificate", type=_input_file("certificate"), help="certificate file (anyorder-certificate/1)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="VIEW.html",
                   help="the page to write (.html), or a step-by-step picture (.png)")
    p.add_argument("--order", default=None, metavar="A,B,C", help="the arrival order, comma-separated")
    p.add_argument("--force", action="store_true", help="replace an existing page")


def _run_view(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() not in (".html", ".htm", ".png"):
        raise InputError(f"a view file must end in .html or .png, got {str(args.output)!r}")
    _refuse_overwrite(args.output, [args.certificate], args.force)
    from anyorder.api import Certificate
    from anyorder.policy import PolicyBroken
    from anyorder.viewer import write_view

    runner = Certificate.load(args.certificate).runner()
    if args.order is not None:
        order = [v.strip() for v in args.order.split(",") if v.strip()]
    else:
        order = list(runner.plans[0].order) if runner.kind == "ndop" else list(runner.items)
    try:
        if runner.kind == "ndop":
            index, actions = runner.schedule(order)
            title = f"NDOP plan {index} in {runner.container.name}: arrival order {', '.join(order)}"
        else:
            packer = runner.packer()
            actions = [a for v in order for a in packer.arrive(v)]
            title = f"QOP policy in {runner.container.name}: arrivals {', '.join(order)}"
    except PolicyBroken as exc:
        sys.stderr.write(f"anyorder: the certificate does not handle this order: {exc}\n")
        return EXIT_REJECTED
    placed = runner.placed(actions)
    labels = [f"{k}. place {v}" for k, (v, _, _) in enumerate(placed, start=1)]
    if args.output.suffix.lower() == ".png":
        from anyorder.oracle.bodies import PlacedBody
        from anyorder.oracle.render import render_steps

        bodies = []
        for v, mesh, matrix in placed:
            moved = mesh.copy()
            moved.apply_transform(matrix)
            bodies.append(PlacedBody(v, moved, runner.masses.get(v, 1.0), moved.center_mass))
        render_steps(bodies, runner.container, args.output, title=title, labels=labels)
    else:
        write_view(args.output, runner.container, placed, title, labels)
    sys.stdout.write(f"view of {len(placed)} placements written to {args.output}\n")
    return EXIT_OK


# --- dataset / batch / report -------------------------------------------------


def _add_dataset(sub: argparse._SubParsersAction) -> None:
    from anyorder.datasets import CATEGORIES

    p = sub.add_parser(
        "dataset", parents=[_catalogue_parent()],
        help="draw seeded random YCB item sets that pack offline",
        description=(
            "Draw random item sets of YCB objects (paper Sec. IX): 2-5 items (equally many of each size), 5 items, "
            "10 items, or 10 items of two objects with 4-6 copies each. A set is kept only if the offline planner "
            "packs it in some container of the catalogue; the cheapest such container is recorded. Writes one JSON "
            "object per line: id, category, items (items-file JSON), offline_container."
        ),
    )
    p.add_argument("--category", choices=CATEGORIES, required=True)
    p.add_argument("--count", type=_non_negative_int, required=True, metavar="N", help="item sets to keep")
    p.add_argument("--seed", type=int, default=0, help="random seed of the draws (default 0)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DATASET.jsonl", help="file to write")
    p.add_argument("--oracle", choices=ORACLES, default="heightmap",
                   help="planner deciding which sets are kept; synthetic keeps every set (for combinatorial tests)")
    p.add_argument("--oracle-seed", type=int, default=0, help="synthetic oracle seed (default 0)")
    p.add_argument("--resolution", type=positive_float, default=None, metavar="M",
                   help="heightmap planner: cell size in metres")
    p.add_argument("--quiet", action="store_true", help="no progress display")


def _run_dataset(args: argparse.Namespace) -> int:
    from anyorder.datasets import draw_item_sets, write_dataset
    from anyorder.notices import plural

    _refuse_overwrite(args.output, _given(args.containers))
    boxes = _boxes(args)
    _check_grids(boxes, args.resolution, args.oracle)
    oracle = OracleOptions(args.oracle, seed=args.oracle_seed, resolution=args.resolution).build()
    names = None
    if args.oracle != "synthetic":
        from anyorder.datasets import usable_ycb_names
        from anyorder.notices import collected

        with collected():  # the pool's mesh repairs are not this command's news
            names, too_large = usable_ycb_names(boxes)
        if not names:
            raise InputError(f"no YCB object fits the largest container of the catalogue ({len(too_large)} tried)")
        if too_large:
            sys.stderr.write(f"left out, too large for the largest container: {', '.join(too_large)}\n")
    with _progress(args) as show:
        n = write_dataset(draw_item_sets(args.category, args.count, args.seed, catalogue=boxes, oracle=oracle,
                                         names=names, skip_too_large=False, progress=show), args.output)
    sys.stderr.write(f"{plural(n, 'item set')} of category {args.category} written to {args.output}\n")
    return EXIT_OK


def _add_batch(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch", parents=[_certify_parent()],
        help="certify every item set of a dataset (resumable; process pool or Dask)",
        description=(
            "Certify each item set of DATASET.jsonl and append its result to RESULTS.jsonl as soon as it finishes "
            "(one JSON line, flushed to disk). Rerunning skips the ids already in RESULTS.jsonl, so an interrupted "
            "batch resumes where it stopped. Runs on a local process pool by default; --dask local starts a Dask "
            "LocalCluster, --dask tcp://HOST:PORT uses a running scheduler (its workers need anyorder installed)."
        ),
    )
    p.add_argument("dataset", type=_input_file("dataset file"), help="dataset file from 'anyorder dataset'")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="RESULTS.jsonl",
                   help="results file (created, or resumed if it exists)")
    p.add_argument("--container", default=None, metavar="NAME",
                   help="certify in this container only (default: container optimisation)")
    p.add_argument("--workers", type=_non_negative_int, default=None, metavar="N",
                   help="worker processes (default: one per CPU; 0: run here, one set at a time)")
    p.add_argument("--dask", default=None, metavar="local|tcp://HOST:PORT", help="run the tasks on a Dask cluster")
    p.add_argument("--certificates", type=Path, default=None, metavar="DIR",
                   help="write DIR/<id>.json (certificate) or DIR/<id>.attempt.json (refuted attempt)")
    p.add_argument("--cpu-limit", type=positive_float, default=None, metavar="S",
                   help="CPU seconds per item set, of the process doing the work, in place of --time-limit: the "
                        "same answers on a busy machine, and a set out of time keeps what it tried (recorded in "
                        "each row; not with --time-limit or --dask)")


def _run_batch(args: argparse.Namespace) -> int:
    from anyorder.batch import BatchConfig, run_batch
    from anyorder.datasets import read_dataset

    _refuse_overwrite(args.output, _given(args.dataset, args.containers), append=True)
    if args.certificates is not None:
        _check_output_folder(args.certificates, "certificate folder")
    options = _certify_options(args)
    boxes = _catalogue(args)  # a bad catalogue or --container fails here, not in every task
    _check_grids(boxes, args.resolution, args.oracle)
    records = read_dataset(args.dataset)
    config = BatchConfig(
        options, container=args.container, catalogue=tuple(_boxes(args)) if args.containers else (),
        certificates=str(args.certificates) if args.certificates else None, cpu_limit=args.cpu_limit,
    )
    with _progress(args) as show:
        summary = run_batch(records, args.output, config, workers=args.workers, dask=args.dask,
                            base_dir=str(args.dataset.resolve().parent), progress=show)
    sys.stderr.write(
        f"{summary.done} sets run, {summary.skipped} already done, {summary.certified}/{summary.total} certified"
        + (f", {summary.errors} errors" if summary.errors else "") + f" ({summary.seconds:.1f} s): {args.output}\n"
    )
    return EXIT_OK


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="tables and figures of batch results beside the paper's numbers",
        description=(
            "Summarise results files from 'anyorder batch': Table I (NDOP container optimisation), Table II (QOP "
            "in a fixed container), Fig. 11 (container found, offline vs NDOP), Fig. 15 (standard vs "
            "equivalence-class NDOP), Fig. 16 (buffer sizes), each beside the paper's numbers. Prints Markdown; "
            "with -o also writes FOLDER/report.md and the PNGs."
        ),
    )
    p.add_argument("results", type=_input_file("results file"), nargs="+", help="results files (JSON lines)")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="FOLDER", help="write report.md and PNGs here")
    p.add_argument("--force", action="store_true", help="replace an existing report in FOLDER")


def _run_report(args: argparse.Namespace) -> int:
    from anyorder.report import build_report

    if args.output is not None:
        _check_output_folder(args.output, "report folder")
    report = build_report(args.results, args.output, force=args.force)
    sys.stdout.write(report.markdown)
    sys.stdout.flush()
    if args.output is not None:
        names = ", ".join(["report.md", *report.figures])
        sys.stderr.write(f"written to {args.output}: {names}\n")
    return EXIT_OK


# --- registry -----------------------------------------------------------------

_COMMANDS: dict[str, tuple[Callable[[argparse._SubParsersAction], None], Callable[[argparse.Namespace], int]]] = {
    "verify": (_add_verify, _run_verify),
    "certify": (_add_certify, _run_certify),
    "check": (_add_check, _run_check),
    "pack": (_add_pack, _run_pack),
    "simulate": (_add_simulate, _run_simulate),
    "demo": (_add_demo, _run_demo),
    "plan": (_add_plan, _run_plan),
    "view": (_add_view, _run_view),
    "reduce": (_add_reduce, _run_reduce),
    "complexity": (_add_complexity, _run_complexity),
    "dataset": (_add_dataset, _run_dataset),
    "batch": (_add_batch, _run_batch),
    "report": (_add_report, _run_report),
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


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns (and exits with) the status code."""
    import warnings

    def one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
        sys.stderr.write(f"anyorder: warning: {message}\n")

    warnings.showwarning = one_line_warning
    from anyorder.notices import print_notices

    print_notices()
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    try:
        if argv[0] in _COMMANDS:
            # Options may come anywhere, even among a subcommand's positional arguments.
            args = _subparsers(parser)[argv[0]].parse_intermixed_args(argv[1:])
            args.command = argv[0]
        else:
            args = parser.parse_args(argv)  # --help, --version, or a usage error
    except _UnreadableInput as exc:  # every input file is checked here, before any command runs
        sys.stderr.write(f"anyorder: error: {exc}\n")
        return EXIT_INPUT
    if not args.command:
        parser.print_help(sys.stderr)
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
    except BrokenPipeError:
        # The reader left (``anyorder pack ... | head -1``): stop quietly, as a filter does.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:  # a file that became unreadable or unwritable after its checks
        name = f" {exc.filename!r}" if exc.filename else ""
        sys.stderr.write(f"anyorder: error: cannot use{name}: {exc.strerror or exc.__class__.__name__}\n")
        return EXIT_INPUT


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
