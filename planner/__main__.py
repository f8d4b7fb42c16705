"""``python -m planner``: the central planner process (:mod:`planner.main`)."""

from planner.main import main

raise SystemExit(main())
