"""``python -m gearjax``: the same command line as ``gearjax``."""

import sys

from ._cli import main

if __name__ == "__main__":
    sys.exit(main())
