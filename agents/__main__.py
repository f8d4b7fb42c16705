"""``python -m agents``: one robot's agent process (:mod:`agents.main`)."""

from agents.main import main

raise SystemExit(main())
