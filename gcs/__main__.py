"""``python -m gcs``: the ``gcs`` command line."""

from gcs.cli.main import main

raise SystemExit(main())
