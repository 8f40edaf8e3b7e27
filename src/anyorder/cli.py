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


# --- registry -----------------------------------------------------------------

_COMMANDS: dict[str, tuple[Callable[[argparse._SubParsersAction], None], Callable[[argparse.Namespace], int]]] = {
    "verify": (_add_verify, _run_verify),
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
