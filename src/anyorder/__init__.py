"""anyorder: certify that known items pack into a container whatever order they arrive in.

The main entry points are re-exported here::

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
