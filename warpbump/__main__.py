"""``python -m warpbump``: the same command line as the ``warpbump`` script."""

import sys

from warpbump.cli.main import main

sys.exit(main())
