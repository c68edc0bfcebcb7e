"""``python -m app``: the ``citrus-planner`` command line (for an environment whose scripts
directory is not on PATH)."""

import sys

from app.cli import main

sys.exit(main())
