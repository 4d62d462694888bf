"""``python -m solver``: the command line (see :mod:`solver.cli`)."""

import sys

from .cli import main

sys.exit(main())
