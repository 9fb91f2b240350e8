"""numba's on-disk cache of the compiled kernels, kept in step with all their sources.

numba checks a cached function against its own source file only. The kernels call each other
across files (``frame_kernel`` calls ``sensor_kernel`` and ``servo_kernel``, the vector env's
``batch_kernel`` calls ``frame_kernel``) and read ``frame_table``'s layout constants, which
are compiled in: after an edit to one of those files alone, another file's cached code would
still hold the old code or layout (an edit to ``frame_table``'s columns was shown to make the
compiled frame read the wrong arrays). So at import, a hash of every kernel source is compared
with the one the caches were built with (a stamp in the package's ``__pycache__``); where it
differs, the kernels' cache files are removed, and numba compiles them again on first use.

An installed package's sources change only all together (an upgrade), which numba notices
itself; this matters for a checkout being edited. Caches kept elsewhere (``NUMBA_CACHE_DIR``)
are not looked after.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["KERNEL_SOURCES", "refresh"]

KERNEL_SOURCES = (
    "native_step.py",
    "frame_table.py",
    "sensor_kernel.py",
    "servo_kernel.py",
    "frame_kernel.py",
    "vector/batch_kernel.py",
)
"""The files of ``ballbeam_env`` whose functions numba caches, relative to the package."""

_STAMP = "ballbeam_kernels.sha256"


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for name in KERNEL_SOURCES:
        h.update(name.encode())
        try:
            h.update((root / name).read_bytes())
        except OSError:
            h.update(b"<missing>")
    return h.hexdigest()


def refresh(root: Path | None = None) -> bool:
    """Remove the kernels' cache files when any kernel source changed since they were made
    (``root``: the package folder, by default this one); True if it removed any. Nothing is
    raised for a folder that cannot be written (an installed package): its sources do not
    change."""
    root = Path(__file__).parent if root is None else Path(root)
    stamp = root / "__pycache__" / _STAMP
    digest = _digest(root)
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    removed = False
    for name in KERNEL_SOURCES:
        source = root / name
        for cached in (source.parent / "__pycache__").glob(f"{source.stem}.*.nb[ic]"):
            try:
                cached.unlink()
                removed = True
            except OSError:
                pass
    try:
        stamp.parent.mkdir(exist_ok=True)
        partial = stamp.with_suffix(f".{os.getpid()}.tmp")
        partial.write_text(digest)
        partial.replace(stamp)  # whole or not at all
    except OSError:
        pass
    return removed
