"""The benchmark's cache of recordings: the code they depend on, storing, checked loading.

A recording is cached as ``<key>.npz`` (:attr:`~ballbeam_apps.benchmark.episodes.Episode.key`),
written atomically. Its key covers the source files that can change a recording
(:func:`code_files`). A cached file is used only if it is complete and is the recording of its
key (:func:`recording_problem`); anything else (a truncated file, a missing or short array, a
wrong dtype, shape or NaN, a meta of another episode) is simulated again, never used.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import json
import math
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ballbeam_apps.benchmark.config import DT, BenchmarkError
from ballbeam_apps.files import atomic_write, versions

if TYPE_CHECKING:
    from ballbeam_apps.benchmark.episodes import Episode

__all__ = [
    "FORMAT",
    "LIBRARIES",
    "RECORDED",
    "RECORDING_SOURCES",
    "cache_path",
    "code_files",
    "code_version",
    "load_recording",
    "read_recording",
    "recording_problem",
    "save_recording",
    "source_dirs",
]

FORMAT = 2
"""Version of the cache file's layout (part of every key: a new layout invalidates the cache)."""
SAMPLES = ("t", "x", "x_ref", "x_sensed", "theta", "theta_cmd")
"""Per-sample arrays (``steps + 1`` float64 entries); only ``x_sensed`` may hold NaN."""
PER_STEP = ("action", "act_us")
"""Per-step arrays (``steps`` float32 entries)."""
RECORDED = (*SAMPLES, "qpos", *PER_STEP)
"""The arrays of a recording the cache keeps (the rollout's reward is not scored)."""
RECORDING_SOURCES = ("ballbeam_apps/controller_specs.py", "ballbeam_apps/benchmark/episodes.py")
"""The applications' files that make a recording (the controller from its spec; the env, the
episode loop and the tap). The rest of the benchmark (scoring, tables, plots, videos, this
cache) works on recordings and is not hashed."""
LIBRARIES = ("mujoco", "numpy", "numba", "scipy", "control", "gymnasium", "torch")
"""The libraries a recording is computed with: their versions (and Python's) are hashed too."""
_UNREADABLE = (
    OSError,
    ValueError,
    KeyError,
    EOFError,
    TypeError,
    MemoryError,
    zipfile.BadZipFile,
    zlib.error,
)
"""What reading a damaged ``.npz`` raises (json's decode error is a ValueError; a damaged
header can claim an array too large to allocate)."""


def cache_path(cache_dir: Path, key: str) -> Path:
    """The cache file of the recording ``key``."""
    return cache_dir / f"{key}.npz"


def save_recording(path: Path, recording: dict[str, Any]) -> None:
    """Store a recording atomically (``meta`` as a JSON string beside the arrays)."""
    with atomic_write(path, "wb") as handle:
        np.savez(handle, meta=np.array(json.dumps(recording["meta"])), **recording["arrays"])


def load_recording(path: Path, episode: Episode | None = None) -> dict[str, Any] | None:
    """The cached recording at ``path``, or None if absent, unreadable or not a whole one.

    The recording must pass :func:`recording_problem` for the key of its file name (and for
    ``episode``, when given); a None is simulated again.
    """
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in RECORDED if name in data.files}
    except _UNREADABLE:
        return None
    recording = {"arrays": arrays, "meta": meta}
    if recording_problem(recording, path.stem, episode) is not None:
        return None
    return recording


def read_recording(cache_dir: Path, key: str) -> dict[str, Any]:
    """The recording ``key``, which the run has just checked or written (scoring, plots)."""
    recording = load_recording(cache_path(cache_dir, key))
    if recording is None:
        raise BenchmarkError(
            f"the cached episode {str(cache_path(cache_dir, key))!r} vanished or was damaged "
            "during the run; rerun to simulate it again"
        )
    return recording


@functools.lru_cache(maxsize=4)
def _nq(preset: str) -> int | None:
    """The bench ``preset``'s ``nq`` (the columns of ``qpos``), None for no known bench."""
    from ballbeam_env.params import PRESETS
    from ballbeam_env.physics import load_model

    return int(load_model(PRESETS[preset]).nq) if preset in PRESETS else None


def _real(value: Any) -> bool:
    """A finite JSON number (not a bool)."""
    return type(value) in (int, float) and math.isfinite(value)


def recording_problem(
    recording: dict[str, Any], key: str, episode: Episode | None = None
) -> str | None:
    """What makes ``recording`` unusable as the recording ``key`` (of ``episode``), or None.

    Checked: the meta is this key's (and ``episode``'s: controller, seed, duration, bench);
    it ran the whole duration unless it says why it stopped; every array of :data:`RECORDED`
    is there with its dtype and the length of the steps taken (``qpos``: the bench's ``nq``
    columns); time advances by :data:`DT` a step; no NaN or infinity except in ``x_sensed``
    (and, after a physics warning, in the state the warning made untrustworthy).
    """
    meta, arrays = recording.get("meta"), recording.get("arrays")
    if not isinstance(meta, dict) or not isinstance(arrays, dict):
        return "its meta is not a mapping"
    if meta.get("key") != key:
        return f"its meta is episode {meta.get('key')!r}'s"
    if episode is not None:
        env_config = json.loads(episode.env_config)
        expected = (episode.controller, episode.seed, episode.duration, env_config)
        found = tuple(meta.get(k) for k in ("controller", "seed", "duration", "env_config"))
        if found != expected:
            return "its meta describes another episode"
    steps, duration = meta.get("steps"), meta.get("duration")
    if type(steps) is not int or not _real(duration) or duration < 0:
        return "its meta has no steps or duration"
    planned = int(round(duration / DT))
    stopped = meta.get("termination") is not None or meta.get("truncation") is not None
    if not (0 <= steps <= planned) or (steps < planned and not stopped):
        return f"{steps} steps of {planned} without a reason to stop"
    tap = meta.get("tap_index")
    if tap is not None and not (type(tap) is int and 0 <= tap < steps):
        return f"tap_index {tap!r} outside the {steps} steps"
    missing = [name for name in RECORDED if name not in arrays]
    if missing:
        return f"missing arrays {missing}"
    shapes = {name: ((steps + 1,), np.float64) for name in SAMPLES}
    env_config = meta.get("env_config")
    preset = env_config.get("preset", "ufpa") if isinstance(env_config, dict) else None
    nq = _nq(preset) if isinstance(preset, str) else None
    if nq is None:
        return "its meta has no bench configuration"
    shapes["qpos"] = ((steps + 1, nq), np.float32)
    shapes.update({name: ((steps,), np.float32) for name in PER_STEP})
    for name, (shape, dtype) in shapes.items():
        a = arrays[name]
        if a.shape != shape or a.dtype != dtype:
            return f"{name} is {a.dtype}{list(a.shape)}, not {np.dtype(dtype)}{list(shape)}"
    untrusted = {"x", "theta", "qpos"} if meta.get("truncation") == "physics_warning" else set()
    for name in RECORDED:
        a = arrays[name]
        if name == "x_sensed":
            bad = np.isinf(a).any()
        else:
            bad = name not in untrusted and not np.isfinite(a).all()
        if bad:
            return f"{name} holds NaN or infinity"
    t = arrays["t"]
    if steps and not np.allclose(np.diff(t), DT, rtol=0.0, atol=1e-6):
        return "t does not advance by one control period a step"
    if not _real(meta.get("wall_s")):
        return "its meta has no wall time"
    return None


# --- the code a recording depends on ------------------------------------------------------------


def source_dirs() -> dict[str, Path]:
    """The installed folders of the packages :func:`code_files` reads."""
    import ballbeam_apps
    import ballbeam_env
    import controllers

    assets = importlib.resources.files("ballbeam_env.assets")
    return {
        "ballbeam_env": Path(ballbeam_env.__file__).resolve().parent,
        "ballbeam_env/assets": Path(str(assets)).resolve(),
        "controllers": Path(controllers.__file__).resolve().parent,
        "ballbeam_apps": Path(ballbeam_apps.__file__).resolve().parent,
    }


def code_files(packages: Mapping[str, Path] | None = None) -> dict[str, Path]:
    """The source files that can change a recording, by name (``ballbeam_env/servo.py``).

    Every Python source of :mod:`ballbeam_env` (recursively: its kernels, sensors and
    rendering), every MJCF and other file of its assets (not their README), every file of
    :mod:`controllers` (the shipped policy and its card included), and
    :data:`RECORDING_SOURCES`.

    Parameters
    ----------
    packages : mapping, optional
        The folders of ``ballbeam_env``, ``ballbeam_env/assets``, ``controllers`` and
        ``ballbeam_apps`` (default: the installed packages'; a test passes copies).
    """
    dirs = dict(packages) if packages is not None else source_dirs()
    files: dict[str, Path] = {}

    def add(prefix: str, pattern: str, keep: Any = lambda p: True) -> None:
        root = dirs[prefix]
        for path in root.rglob(pattern):
            if path.is_file() and "__pycache__" not in path.parts and keep(path):
                files[f"{prefix}/{path.relative_to(root).as_posix()}"] = path

    add("ballbeam_env", "*.py")
    add("ballbeam_env/assets", "*", lambda p: p.suffix != ".md")
    add("controllers", "*", lambda p: p.suffix != ".pyc")
    for name in RECORDING_SOURCES:
        files[name] = dirs["ballbeam_apps"] / name.removeprefix("ballbeam_apps/")
    return dict(sorted(files.items()))


def code_version(packages: Mapping[str, Path] | None = None) -> str:
    """Hash of the names and bytes of :func:`code_files` and the versions of :data:`LIBRARIES`.

    Part of every episode's key: editing any of the files (or upgrading a library)
    invalidates the cached episodes; editing the benchmark's scoring, tables, plots or videos
    does not: they work on the recordings.
    """
    digest = hashlib.sha256(json.dumps(versions(LIBRARIES), sort_keys=True).encode())
    for name, path in code_files(packages).items():
        data = path.read_bytes()
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()[:16]
