"""Run the ``sipfbm`` command as ``python -m sipfbm.cli``."""

import sys

from sipfbm.cli.commands import main

if __name__ == "__main__":  # importing the module (the API reference does) runs nothing
    sys.exit(main())
