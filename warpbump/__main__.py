"""``python -m warpbump``: the same command line as the ``warpbump`` script."""

import sys

from warpbump.cli import main

sys.exit(main())
