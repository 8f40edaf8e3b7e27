"""The import directions of docs/design.md, read from the source (ast), so the layout cannot drift back.

Every ``import`` and ``from ... import`` statement counts, at module level or inside a
function; docstring examples do not (they are text).
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "anyorder"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names; relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    here = _module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package[: len(package) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)  # "from pkg import module"
    return out


def _modules(subpackage: str | None = None) -> dict[str, set[str]]:
    root = PACKAGE if subpackage is None else PACKAGE / subpackage
    return {_module_name(p): _imports(p) for p in sorted(root.rglob("*.py"))}


def _within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _offences(subpackage: str, allowed: tuple[str, ...]) -> list[str]:
    own = f"anyorder.{subpackage}"
    return sorted(
        f"{mod} imports {name}"
        for mod, names in _modules(subpackage).items()
        for name in names
        if name.startswith("anyorder") and not _within(name, (own, *allowed)) and name != "anyorder"
    )


def test_the_parser_sees_imports_anywhere_in_a_module():
    imports = _imports(PACKAGE / "certify" / "ndop.py")
    assert "anyorder.certify.sessions" in imports and "anyorder.options.CertifyOptions" in imports
    assert "anyorder.proofs.search_tree" in _imports(PACKAGE / "certify" / "proofgen.py")


def test_encodings_are_pure_translations():
    """No solver loop: encodings import no solver runner, engine, oracle, checker or front end, and no PySAT solver."""
    offences = _offences("encodings", ("anyorder.errors", "anyorder.model", "anyorder.graphs", "anyorder.orders",
                                       "anyorder.limits"))
    solvers = sorted(f"{mod} imports {name}" for mod, names in _modules("encodings").items() for name in names
                     if _within(name, ("pysat.solvers",)))
    assert offences + solvers == []


def test_nothing_imports_the_command_line():
    front_ends = ("anyorder.cli", "anyorder.__main__")
    offences = sorted(mod for mod, names in _modules().items()
                      if mod not in front_ends and any(_within(n, ("anyorder.cli",)) for n in names))
    assert offences == []


def test_the_oracle_knows_no_solver_side():
    """The planners import neither the certifiers, the checker nor a SAT solver."""
    offences = _offences("oracle", ("anyorder.errors", "anyorder.model", "anyorder.graphs", "anyorder.compat",
                                    "anyorder.deadline", "anyorder.disk_cache", "anyorder.instance", "anyorder.encodings.instances",
                                    "anyorder.limits", "anyorder.notices", "anyorder.poses", "anyorder.schema"))
    sat = sorted(f"{mod} imports {name}" for mod, names in _modules("oracle").items() for name in names
                 if _within(name, ("pysat", "ortools")))
    assert offences + sat == []


def test_the_plain_data_modules_stand_alone():
    allowed = {"anyorder.errors": (), "anyorder.graphs": (), "anyorder.model": ("anyorder.errors", "anyorder.graphs")}
    modules = _modules()
    offences = sorted(f"{mod} imports {name}" for mod, ok in allowed.items() for name in modules[mod]
                      if name.startswith("anyorder") and not _within(name, (mod, *ok)))
    assert offences == []


def test_the_checker_imports_only_model_and_errors():
    assert _offences("proofs", ("anyorder.model", "anyorder.errors")) == []


def test_the_replay_shares_no_physics_with_the_planner():
    """The replay judges the planner's plans: it may read plans and certificates, never the oracle's physics."""
    modules = _modules()
    physics = sorted(name for name in modules["anyorder.simulate"] if _within(name, ("anyorder.oracle",)))
    assert physics == []
    light = sorted(name for name in modules["anyorder.replay_defaults"] if name.startswith("anyorder"))
    assert light == []


def test_the_command_line_starts_without_mesh_or_engine_code():
    """``anyorder --help`` and every refusal of bad arguments run before trimesh or pybullet is imported."""
    probe = ("import sys; from anyorder.cli import build_parser; build_parser(); "
             "print(sorted(m for m in ('trimesh', 'pybullet', 'fcl', 'osqp') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(PACKAGE.parent)})
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"
