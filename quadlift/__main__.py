"""``python -m quadlift``: the same command line as the ``quadlift`` console script."""

import sys

from quadlift.cli import main

sys.exit(main())
