"""The compiled kernels' cache follows every kernel source (ballbeam_env.kernel_cache)."""

from __future__ import annotations

from pathlib import Path

from ballbeam_env import kernel_cache


def _package(root: Path) -> list[Path]:
    """A package folder with the kernel sources and a cache file of each."""
    cached = []
    for name in kernel_cache.KERNEL_SOURCES:
        source = root / name
        source.parent.mkdir(parents=True, exist_ok=True)
        source.write_text(f"# {name}\n")
        folder = source.parent / "__pycache__"
        folder.mkdir(exist_ok=True)
        for suffix in ("nbi", "1.nbc"):
            path = folder / f"{source.stem}.kernel-10.py311.{suffix}"
            path.write_bytes(b"cached")
            cached.append(path)
    (root / "__pycache__" / "other.cpython-311.pyc").write_bytes(b"bytecode")
    return cached


def test_an_edit_to_any_kernel_source_removes_every_kernels_cache(tmp_path: Path) -> None:
    cached = _package(tmp_path)
    assert kernel_cache.refresh(tmp_path)  # no stamp yet: the caches' sources are unknown
    assert not any(path.exists() for path in cached)
    cached = _package(tmp_path)
    assert not kernel_cache.refresh(tmp_path)  # the same sources: the caches stay
    assert all(path.exists() for path in cached)
    # frame_table's layout alone: frame_kernel's and batch_kernel's caches go too.
    (tmp_path / "frame_table.py").write_text("# the columns reordered\n")
    assert kernel_cache.refresh(tmp_path)
    assert not any(path.exists() for path in cached)
    assert (tmp_path / "__pycache__" / "other.cpython-311.pyc").exists()  # not numba's
