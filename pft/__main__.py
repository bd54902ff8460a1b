"""``python -m pft``: the ``pft`` command line."""

from pft.cli import main

raise SystemExit(main())
