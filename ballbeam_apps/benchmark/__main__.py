"""``python -m ballbeam_apps.benchmark``: the same as ``ballbeam bench``."""

import sys

from ballbeam_apps.benchmark.cli import main

sys.exit(main())
