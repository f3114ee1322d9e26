"""``python -m armvision.cli``: the same command line as ``armvision``."""

import sys

from armvision.cli import main

if __name__ == "__main__":
    sys.exit(main())
