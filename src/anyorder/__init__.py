"""anyorder: certify that known items pack into a container whatever order they arrive in.

The main entry points are re-exported here (see :mod:`anyorder.api`)::

    >>> from anyorder import verify_coverage
    >>> verify_coverage(["a", "b"], [[("a", "b")], [("b", "a")]], engine="sat").covered
    True
"""

from anyorder.certify.coverage import ENGINES, verify_coverage, verify_instance
from anyorder.compat import buffer_compatible, class_compatible
from anyorder.errors import AnyorderError, Infeasible, InputError, TimeLimitReached
from anyorder.model import CDG, Container, Counterexample, CoverageInstance, CoverageResult, Item, ItemSet, Plan, Pose

__all__ = [
    "CDG",
    "Arrivals",
    "Certificate",
    "CertifyResult",
    "PackResult",
    "Placement",
    "PlanResult",
    "certify_items",
    "check",
    "load_items",
    "load_items_data",
    "pack",
    "plan",
    "ENGINES",
    "AnyorderError",
    "Container",
    "Counterexample",
    "CoverageInstance",
    "CoverageResult",
    "Infeasible",
    "InputError",
    "Item",
    "ItemSet",
    "Plan",
    "Pose",
    "TimeLimitReached",
    "buffer_compatible",
    "class_compatible",
    "verify_coverage",
    "verify_instance",
]

__version__ = "0.1.0"

# The plan / certify / check / pack API loads meshes and solvers; it is imported on first use so that
# `import anyorder` (and every command line start) stays light.
_LAZY = {"Arrivals": "anyorder.api", "Certificate": "anyorder.api", "CertifyResult": "anyorder.api",
         "PackResult": "anyorder.api", "PlanResult": "anyorder.api", "certify_items": "anyorder.api",
         "check": "anyorder.api", "load_items_data": "anyorder.api", "pack": "anyorder.api", "plan": "anyorder.api",
         "Placement": "anyorder.packing", "load_items": "anyorder.oracle.items"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'anyorder' has no attribute {name!r}")
