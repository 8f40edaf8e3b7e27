"""``python -m anyorder``: the command line (see :mod:`anyorder.cli`)."""

from anyorder.cli import main

raise SystemExit(main())
