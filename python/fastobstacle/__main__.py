"""``python -m fastobstacle`` is the ``fastobstacle`` command."""

from fastobstacle.cli import main

raise SystemExit(main())
