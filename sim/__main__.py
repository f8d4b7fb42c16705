"""``python -m sim``: the simulator process (:mod:`sim.main`)."""

from sim.main import main

raise SystemExit(main())
