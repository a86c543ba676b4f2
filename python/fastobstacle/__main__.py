"""``python -m fastobstacle`` is the ``fastobstacle`` command."""

from .cli import main

raise SystemExit(main())
