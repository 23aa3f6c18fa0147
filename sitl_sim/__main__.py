"""``python -m sitl_sim``: the ``sitl-sim`` command line."""

from sitl_sim.process.cli import main

raise SystemExit(main())
