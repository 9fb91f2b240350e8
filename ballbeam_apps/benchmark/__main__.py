"""``python -m ballbeam_apps.benchmark``: the same as ``ballbeam bench``."""

import sys

from ballbeam_apps.benchmark.cli import main

if __name__ == "__main__":
    sys.exit(main())
