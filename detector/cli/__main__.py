"""``python -m detector.cli``: the same as the ``collision-testbed`` command."""

import sys

from detector.cli.commands import main

sys.exit(main())
