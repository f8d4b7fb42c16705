"""``python -m stack``: the ``pdmp`` command line (:mod:`stack.cli`)."""

from stack.cli import main

raise SystemExit(main())
