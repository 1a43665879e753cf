"""``python -m sipfbm.cli``: the ``sipfbm`` command."""

import sys

from sipfbm.cli.commands import main

sys.exit(main())
