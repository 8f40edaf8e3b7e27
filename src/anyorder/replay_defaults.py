"""What the physics replay calls moved, and how it steps: light, so that ``--help`` needs no engine or mesh code.

:mod:`anyorder.simulate` replays with these defaults, and ``anyorder simulate`` shows them.

Examples
--------
>>> DEFAULT_DISTANCE_TOLERANCE, DEFAULT_ANGLE_TOLERANCE, DEFAULT_SETTLE
(0.01, 10.0, 1.5)
"""

from __future__ import annotations

DEFAULT_DISTANCE_TOLERANCE = 0.01  # metres the centre of mass may end from where it was put
DEFAULT_ANGLE_TOLERANCE = 10.0  # degrees the item may turn
DEFAULT_TIME_STEP = 0.001  # seconds per physics step
DEFAULT_SETTLE = 1.5  # seconds of settling after each placement
