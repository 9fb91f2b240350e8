"""Files the applications write: atomic writes, directory locks, content hashes, versions.

A result file is either its old content or the complete new one, whatever happens (an
exception, a kill, a power cut): every writer goes through :func:`atomic_write` or
:func:`save_atomic`.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from ballbeam_env.tempfiles import TEMP_PATTERN, temp_name

__all__ = [
    "TEMP_PATTERN",
    "atomic_write",
    "save_atomic",
    "remove_stale_temps",
    "locked",
    "file_hash",
    "versions",
]


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", **open_kwargs: Any) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success rename it onto ``path``.

    The data is flushed and fsynced before the rename, so ``path`` is either its old content
    or the complete new one. On an exception inside the block the temporary file is deleted
    and ``path`` left as it was.

    Parameters
    ----------
    path : path-like
        The target file; its directory must exist.
    mode : {"w", "wb"}
        Text or binary.
    **open_kwargs
        Passed to :func:`open` (e.g. ``newline=""`` for CSV, ``encoding``).

    Examples
    --------
    >>> with atomic_write("results/benchmark.md") as f:  # doctest: +SKIP
    ...     f.write("| ... |")
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode={mode!r}; allowed: 'w', 'wb'")
    target = Path(path)
    tmp = temp_name(target)
    if mode == "w":
        open_kwargs.setdefault("encoding", "utf-8")
    try:
        with open(tmp, mode, **open_kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def save_atomic(save: Callable[[str], None], path: str | os.PathLike[str]) -> None:
    """Call ``save(temporary path)`` (e.g. an SB3 ``save``), then rename it onto ``path``.

    For writers that take a file name rather than a handle; the temporary file follows
    :data:`TEMP_PATTERN` and is removed if ``save`` fails.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(target)
    try:
        save(str(tmp))
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def remove_stale_temps(directories: Iterable[Path]) -> int:
    """Delete the temporary files a killed run left in ``directories``; returns how many.

    Only names of :data:`TEMP_PATTERN` are removed; the caller holds the folder's lock.
    """
    removed = 0
    for directory in directories:
        if not directory.is_dir():
            continue
        for entry in directory.iterdir():
            if entry.is_file() and TEMP_PATTERN.match(entry.name):
                with contextlib.suppress(OSError):
                    entry.unlink()
                    removed += 1
    return removed


@contextlib.contextmanager
def locked(directory: Path, busy: Callable[[], Exception]) -> Iterator[None]:
    """Hold an exclusive lock on ``directory`` (a file ``lock`` inside it) for the block.

    ``busy()`` builds the exception raised when another process holds the lock.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock, still atomic writes
        yield
        return
    handle = open(directory / "lock", "a+")  # noqa: SIM115 - held for the block
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            raise busy() from exc
        yield
    finally:
        handle.close()  # releases the lock


@functools.lru_cache(maxsize=32)
def file_hash(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def versions(packages: Iterable[str]) -> dict[str, str]:
    """Python's version and each installed package's (``"not installed"`` for a missing one)."""
    out = {"python": sys.version.split()[0]}
    for name in packages:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out
