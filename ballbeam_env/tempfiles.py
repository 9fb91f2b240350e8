"""The names of temporary files written beside their target and renamed onto it when complete.

One rule for every writer (the video encoder here, the applications' ``atomic_write``), so that
the clean-up after a killed run (``ballbeam_apps.files.remove_stale_temps``) recognises them all.
"""

from __future__ import annotations

import re
import uuid
from pathlib import Path

__all__ = ["TEMP_PATTERN", "temp_name"]

TEMP_PATTERN = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp$")
"""Names of the temporary files of :func:`temp_name`: ``.<name>.<12 hex>.tmp``."""


def temp_name(path: Path) -> Path:
    """A fresh temporary path for ``path``: hidden, in the same directory (so the final rename
    is atomic on the same file system), and matching :data:`TEMP_PATTERN`."""
    return path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
