"""Run the command line as a hostile user would: a subprocess with a time and a memory limit.

A hang fails the test at its time limit, a blow-up at its memory limit, and
every run is checked for the contract: no traceback, and on an error exactly
one line on stderr.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
# Set 5-0006 of docs/scale/datasets/5.jsonl: about 7 CPU s in the small mailer and 28 s to certify (three
# boxes), so short limits stop it on any machine. The four-item example certifies in under 2 s once cached.
SLOW_ITEMS = ROOT / "tests" / "data" / "five-slow-items.json"
_MAIN = "import sys; from anyorder.cli import main; sys.exit(main())"
# The same command with every time limit in CPU seconds of the process: a test whose limit must expire at one
# stage of the work, not before it, then holds on a loaded machine (a wall-clock limit there counts the waiting).
_MAIN_CPU = ("import sys; from anyorder.cli import main; from anyorder.deadline import cpu_clock\n"
             "with cpu_clock():\n    code = main()\nsys.exit(code)")


@dataclass
class Run:
    """What one command did."""

    code: int
    out: str
    err: str

    @property
    def message(self) -> str:
        """The stderr lines that are not warnings, which the contract says are at most one."""
        lines = [line for line in self.err.splitlines() if line and not line.startswith("anyorder: warning:")]
        assert len(lines) <= 1, f"more than one line on stderr: {self.err!r}"
        return lines[0] if lines else ""


def _limits(memory_mb: int, cpu_seconds: int):
    def apply() -> None:
        limit = memory_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        resource.setrlimit(resource.RLIMIT_CPU, (cpu_seconds, cpu_seconds + 5))

    return apply


def anyorder(*args: object, cwd: Path | None = None, stdin: str | None = None, timeout: float = 90,
             memory_mb: int = 3000, cpu_limits: bool = False) -> Run:
    """Run ``anyorder ARGS`` with limits; fails the test on a hang, a crash or a traceback.

    ``cpu_limits``: the command's ``--time-limit`` counts CPU seconds of its process, not wall seconds.
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    try:
        proc = subprocess.run([sys.executable, "-c", _MAIN_CPU if cpu_limits else _MAIN, *map(str, args)], cwd=cwd,
                              input=stdin, env=env, capture_output=True, text=True, timeout=timeout,
                              preexec_fn=_limits(memory_mb, int(timeout) + 5))
    except subprocess.TimeoutExpired:
        pytest.fail(f"anyorder {' '.join(map(str, args))} still running after {timeout} s")
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}: {proc.stderr[-2000:]}"
    return Run(proc.returncode, proc.stdout, proc.stderr)


def refused(run: Run, *words: str) -> str:
    """Assert a bad-input answer: exit 2, one line on stderr naming the problem (every word in it)."""
    assert run.code == 2, (run.code, run.out[-500:], run.err[-2000:])
    line = run.message
    assert line.startswith("anyorder: error: "), line
    for word in words:
        assert word.lower() in line.lower(), (word, line)
    return line


def python(code: str, *, timeout: float = 60, memory_mb: int = 2000) -> str:
    """Run Python ``code`` under the same limits; its stdout (fails the test on a traceback)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env,
                              preexec_fn=_limits(memory_mb, int(timeout) + 5))
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running after {timeout} s: {code}")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    return proc.stdout


def start_anyorder(*args: object, cwd: Path | None = None, memory_mb: int = 3000, cpu_seconds: int = 120):
    """Start ``anyorder ARGS`` in the background under the same limits (the caller ends it)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    return subprocess.Popen([sys.executable, "-c", _MAIN, *map(str, args)], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=_limits(memory_mb, cpu_seconds))
