"""How to certify: one frozen options object, validated once where it is built.

The command line (``anyorder certify``, ``anyorder batch``) and batch configs
build a :class:`CertifyOptions`; it is passed whole through the pipeline,
container optimisation and the NDOP / QOP solvers, none of which validates an
option again.  Each field with a fixed set of values has one ``Literal`` type and
one tuple of its choices (``MODES``, ``ENGINES``, ...), which the command line's
``choices=`` read too.  Adding an option touches this module, the command line
and the code that uses it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from anyorder.errors import InputError

Mode = Literal["ndop", "qop"]
Engine = Literal["recursive", "sat", "cpsat"]
Strategy = Literal["cheapest-first", "large-to-small"]
ClassesMode = Literal["auto", "none"]
OracleKind = Literal["heightmap", "synthetic"]
Minimize = Literal["none", "pairs", "reversed-edges", "prefix"]

MODES: tuple[Mode, ...] = get_args(Mode)
ENGINES: tuple[Engine, ...] = get_args(Engine)
STRATEGIES: tuple[Strategy, ...] = get_args(Strategy)
CLASSES: tuple[ClassesMode, ...] = get_args(ClassesMode)
ORACLES: tuple[OracleKind, ...] = get_args(OracleKind)
MINIMIZE: tuple[Minimize, ...] = get_args(Minimize)


def check_choice(what: str, value: object, choices: tuple[str, ...]) -> None:
    """Refuse a value outside its field's choices with an :class:`InputError`.

    Examples
    --------
    >>> check_choice("engine", "sat", ENGINES)
    >>> check_choice("engine", "z3", ENGINES)
    Traceback (most recent call last):
    anyorder.errors.InputError: unknown engine 'z3' (choose from recursive, sat, cpsat)
    """
    if value not in choices:
        raise InputError(f"unknown {what} {value!r} (choose from {', '.join(choices)})")


def _check_int(what: str, value: object, least: int, optional: bool = False) -> None:
    if optional and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        bound = "non-negative" if least == 0 else f"at least {least}"
        raise InputError(f"the {what} must be {'None or ' if optional else ''}an integer {bound}, got {value!r}")


@dataclass(frozen=True)
class OracleOptions:
    """Which offline planner to build, and its settings.

    Attributes
    ----------
    kind : {"heightmap", "synthetic"}
        The geometric heightmap planner, or the artificial oracle of the scaling
        experiments (no geometry).
    keep_probability : float
        Synthetic oracle: each edge of the full CDG kept with this probability.
    seed : int
        Synthetic oracle seed.
    resolution : float or None
        Heightmap planner: cell size in metres (None: the planner's default).

    Examples
    --------
    >>> OracleOptions("synthetic", keep_probability=0.0).build().name
    'synthetic'
    """

    kind: OracleKind = "heightmap"
    keep_probability: float = 0.5
    seed: int = 0
    resolution: float | None = None

    def __post_init__(self) -> None:
        check_choice("oracle", self.kind, ORACLES)
        if not isinstance(self.keep_probability, (int, float)) or not 0.0 <= self.keep_probability <= 1.0:
            raise InputError(f"--keep-probability must lie in [0, 1], got {self.keep_probability}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise InputError(f"the seed must be an integer, got {self.seed!r}")
        if self.resolution is not None and not self.resolution > 0:
            raise InputError(f"the resolution must be positive, got {self.resolution!r}")

    def build(self, seed: int | None = None) -> Any:
        """The oracle these settings describe (``seed`` overrides the synthetic oracle's seed)."""
        if self.kind == "synthetic":
            from anyorder.oracle.synthetic import SyntheticOracle

            return SyntheticOracle(self.keep_probability, seed=self.seed if seed is None else seed)
        from anyorder.oracle.planner import HeightmapPlanner

        return HeightmapPlanner() if self.resolution is None else HeightmapPlanner(resolution=self.resolution)


@dataclass(frozen=True)
class CertifyOptions:
    """Every option of one certification, validated once on construction.

    Attributes
    ----------
    mode : {"ndop", "qop"}
        NDOP: the whole arrival order is known before packing; QOP: items are
        revealed one at a time and never moved.
    engine : {"recursive", "sat", "cpsat"}
        Coverage engine (NDOP).
    strategy : {"cheapest-first", "large-to-small"}
        Container optimisation; ``large-to-small`` needs a time limit when it runs
        (``time_limit``, or a batch's CPU limit, which becomes it in the worker).
    buffer : int
        k-item buffer.
    classes : {"auto", "none"}
        ``auto``: items of one class (same source by default) are identical.
    max_plans : int or None
        NDOP: give up on a container after this many plans.
    max_nodes : int or None
        QOP: give up on a container past this many tree nodes.
    time_limit : float or None
        Seconds overall (for one item set).
    counterexamples : int
        NDOP: distinct counterexamples drawn per round.
    workers : int
        NDOP: plan a round's counterexamples on a pool of this many processes.
    dask : str or None
        NDOP: plan them on a Dask cluster instead (``"local"`` or ``tcp://HOST:PORT``).
    minimize : {"none", "pairs", "reversed-edges", "prefix"}
        NDOP: hand the oracle smallest counterexamples (``docs/encodings.md``,
        "Minimal counterexamples"; ``docs/results.md`` measures what they change).
    oracle : OracleOptions
        The offline planner to build (the command line and batch build it).

    Examples
    --------
    >>> CertifyOptions(mode="qop", buffer=1).replace(buffer=2).buffer
    2
    >>> CertifyOptions(engine="z3")
    Traceback (most recent call last):
    anyorder.errors.InputError: unknown engine 'z3' (choose from recursive, sat, cpsat)
    """

    mode: Mode = "ndop"
    engine: Engine = "sat"
    strategy: Strategy = "cheapest-first"
    buffer: int = 0
    classes: ClassesMode = "auto"
    max_plans: int | None = 50
    max_nodes: int | None = 5000
    time_limit: float | None = None
    counterexamples: int = 1
    workers: int = 1
    dask: str | None = None
    minimize: Minimize = "none"
    oracle: OracleOptions = field(default_factory=OracleOptions)

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, MODES)
        check_choice("engine", self.engine, ENGINES)
        check_choice("strategy", self.strategy, STRATEGIES)
        check_choice("classes", self.classes, CLASSES)
        check_choice("minimize", self.minimize, MINIMIZE)
        _check_int("buffer", self.buffer, 0)
        _check_int("plan cap", self.max_plans, 0, optional=True)
        _check_int("node cap", self.max_nodes, 0, optional=True)
        _check_int("number of counterexamples per round", self.counterexamples, 1)
        _check_int("number of workers", self.workers, 1)
        if self.dask is not None:
            from anyorder.certify.planners import check_dask_address

            if not isinstance(self.dask, str):
                raise InputError(f"dask must be 'local' or a scheduler address, got {self.dask!r}")
            check_dask_address(self.dask)
        if self.time_limit is not None and (isinstance(self.time_limit, bool) or not self.time_limit > 0):
            raise InputError(f"the time limit must be positive, got {self.time_limit!r}")
        if not isinstance(self.oracle, OracleOptions):
            raise InputError(f"oracle settings must be OracleOptions, got {type(self.oracle).__name__}")

    def replace(self, **changes: Any) -> CertifyOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON data (batch tasks carry options to worker processes this way).

        Examples
        --------
        >>> opts = CertifyOptions(buffer=1, oracle=OracleOptions("synthetic"))
        >>> CertifyOptions.from_json(opts.to_json()) == opts
        True
        """
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CertifyOptions:
        """The inverse of :meth:`to_json`; unknown keys are refused."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"unknown certify options: {', '.join(unknown)}")
        fields = dict(data)
        if "oracle" in fields:
            fields["oracle"] = OracleOptions(**fields["oracle"])
        return cls(**fields)


def require_strategy_limit(options: CertifyOptions) -> None:
    """Refuse ``large-to-small`` without a time limit: it returns the best found in time, so it needs one.

    Raises
    ------
    InputError
        When ``options.strategy`` is ``large-to-small`` and ``options.time_limit`` is None.

    Examples
    --------
    >>> require_strategy_limit(CertifyOptions(strategy="large-to-small", time_limit=5))
    >>> require_strategy_limit(CertifyOptions(strategy="large-to-small"))
    Traceback (most recent call last):
    ...
    anyorder.errors.InputError: the large-to-small strategy needs a time limit
    """
    if options.strategy == "large-to-small" and options.time_limit is None:
        raise InputError("the large-to-small strategy needs a time limit")
