"""``python -m flycore``: the same as the ``flycore`` command."""

import sys

from flycore.cli import main

sys.exit(main())
