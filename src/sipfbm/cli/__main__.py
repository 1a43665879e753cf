"""Run the ``sipfbm`` command as ``python -m sipfbm.cli``."""

import sys

from sipfbm.cli.commands import main

sys.exit(main())
