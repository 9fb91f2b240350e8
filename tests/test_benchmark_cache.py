"""The benchmark's episode cache: damaged recordings are simulated again; the key's code hash.

Each damage is written into the cache of a real (one-second) run; the rerun must simulate that
episode again, say so, and score exactly what the clean run scored. The code hash is checked on
temporary copies of the packages (the installed ones are never edited).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ballbeam_apps.benchmark import BenchmarkConfig, plan_episodes, run_benchmark
from ballbeam_apps.benchmark import cache as benchmark_cache
from ballbeam_apps.benchmark.report import summary_text

SMALL = {
    "controllers": ("pd",),
    "scenarios": ("square",),
    "seeds": 1,
    "duration": 1.0,
    "video": False,
    "jobs": 1,
    "progress": False,
}
"""``ballbeam bench --controllers pd --scenarios square --seeds 1 --duration 1 --no-video``."""


def _untimed(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the wall and compute timings (the only numbers that vary between runs)."""
    return [
        {k: v for k, v in r.items() if not k.startswith("act_") and k != "wall_s"} for r in rows
    ]


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("cache") / "clean"
    results = run_benchmark(BenchmarkConfig(out=out, **SMALL))
    (path,) = (out / ".cache" / "episodes").glob("*.npz")
    return out, results, path


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with np.load(path) as data:
        return {n: data[n] for n in data.files if n != "meta"}, json.loads(str(data["meta"]))


def _write(path: Path, arrays: dict[str, np.ndarray], meta: Any) -> None:
    with path.open("wb") as handle:
        np.savez(handle, meta=np.array(json.dumps(meta)), **arrays)


def _rewrite(change: Callable[[dict[str, np.ndarray], dict[str, Any]], None]) -> Callable:
    def damage(path: Path) -> None:
        arrays, meta = _read(path)
        change(arrays, meta)
        _write(path, arrays, meta)

    return damage


def _cut(arrays: dict[str, np.ndarray], meta: dict[str, Any], steps: int, claim: bool) -> None:
    for name, a in arrays.items():
        arrays[name] = a[: steps + 1] if a.shape[0] == meta["steps"] + 1 else a[:steps]
    if claim:
        meta["steps"] = steps


def _set(name: str, index: int, value: float) -> Callable:
    def change(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        arrays[name][index] = value

    return _rewrite(change)


def _flip_a_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside an array's stored bytes: the zip's CRC fails
    path.write_bytes(bytes(data))


DAMAGES: dict[str, Callable[[Path], None]] = {
    "truncated file": lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
    "empty file": lambda p: p.write_bytes(b""),
    "not a zip": lambda p: p.write_bytes(b"PK\x03\x04 not really" * 64),
    "flipped byte": _flip_a_byte,
    "missing array": _rewrite(lambda a, m: a.pop("theta")),
    "arrays shorter than the episode": _rewrite(lambda a, m: _cut(a, m, 20, claim=False)),
    "episode shorter, no reason": _rewrite(lambda a, m: _cut(a, m, 20, claim=True)),
    "meta of another key": _rewrite(lambda a, m: m.update(key="0" * 24)),
    "meta of another seed": _rewrite(lambda a, m: m.update(seed=1)),
    "meta of another bench": _rewrite(lambda a, m: m["env_config"].update(sensor="ideal")),
    "meta not JSON": lambda p: _write_raw_meta(p, "{"),
    "meta not a dict": lambda p: _write_raw_meta(p, "[1, 2]"),
    "x float32": _rewrite(lambda a, m: a.update(x=a["x"].astype(np.float32))),
    "qpos of another model": _rewrite(lambda a, m: a.update(qpos=a["qpos"][:, :-1])),
    "action 2-D": _rewrite(lambda a, m: a.update(action=a["action"][:, None])),
    "NaN in x": _set("x", 10, np.nan),
    "NaN in qpos": _set("qpos", 3, np.nan),
    "NaN in t": _set("t", 7, np.nan),
    "inf in x_sensed": _set("x_sensed", 5, np.inf),
    "time jumps": _set("t", 30, 99.0),
    "tap outside": _rewrite(lambda a, m: m.update(tap_index=10_000)),
    "duration infinite": _rewrite(lambda a, m: m.update(duration=float("inf"))),
    "wall time a text": _rewrite(lambda a, m: m.update(wall_s="fast")),
}


OTHER_EPISODE = ("meta of another seed", "meta of another bench")
"""Damages that leave a whole recording of the key, only not of the episode planned."""


def _write_raw_meta(path: Path, meta: str) -> None:
    arrays, _ = _read(path)
    with path.open("wb") as handle:
        np.savez(handle, meta=np.array(meta), **arrays)


def test_a_whole_cached_recording_is_used(
    clean: tuple[Path, dict[str, Any], Path], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    shutil.copytree(clean[0], out)
    again = run_benchmark(BenchmarkConfig(out=out, **SMALL))
    assert again["meta"]["episodes_run"] == 0
    assert again["meta"]["episodes_resimulated"] == 0
    assert "simulated again" not in summary_text(again, out)


@pytest.mark.parametrize("damage", DAMAGES, ids=list(DAMAGES))
def test_a_damaged_cached_recording_is_simulated_again(
    damage: str, clean: tuple[Path, dict[str, Any], Path], tmp_path: Path
) -> None:
    out_clean, first, clean_file = clean
    out = tmp_path / "out"
    shutil.copytree(out_clean, out)
    path = out / clean_file.relative_to(out_clean)
    DAMAGES[damage](path)
    (episode,) = plan_episodes(BenchmarkConfig(**SMALL))[0].values()
    assert benchmark_cache.load_recording(path, episode) is None
    # Without the episode (the videos', the scoring's reads) only its key is known.
    assert (benchmark_cache.load_recording(path) is None) == (damage not in OTHER_EPISODE)
    again = run_benchmark(BenchmarkConfig(out=out, **SMALL))
    assert again["meta"]["episodes_run"] == 1
    assert again["meta"]["episodes_resimulated"] == 1
    assert "1 damaged cached episode(s) simulated again" in summary_text(again, out)
    assert _untimed(again["episodes"]) == _untimed(first["episodes"])
    assert _untimed(again["summary"]) == _untimed(first["summary"])
    # The file is a whole recording again, equal to the clean one but for the timings.
    arrays, meta = _read(path)
    clean_arrays, clean_meta = _read(clean_file)
    assert sorted(arrays) == sorted(clean_arrays)
    for name in benchmark_cache.RECORDED:
        if name != "act_us":
            np.testing.assert_array_equal(arrays[name], clean_arrays[name])
    assert {**meta, "wall_s": 0} == {**clean_meta, "wall_s": 0}
    assert not list(out.rglob("*.tmp"))


def test_the_progress_line_counts_the_damaged_episodes(
    clean: tuple[Path, dict[str, Any], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_clean, _, clean_file = clean
    out = tmp_path / "out"
    shutil.copytree(out_clean, out)
    DAMAGES["truncated file"](out / clean_file.relative_to(out_clean))
    run_benchmark(BenchmarkConfig(out=out, **{**SMALL, "progress": True}))
    assert "(0 cached, 1 to run, 1 of them damaged in the cache)" in capsys.readouterr().err


def test_an_episode_that_stopped_early_for_a_reason_is_whole(
    clean: tuple[Path, dict[str, Any], Path],
) -> None:
    arrays, meta = _read(clean[2])
    key = clean[2].stem
    _cut(arrays, meta, 20, claim=True)
    assert benchmark_cache.recording_problem({"arrays": arrays, "meta": meta}, key) is not None
    lost = {**meta, "termination": "ball_left_sensed_travel"}
    assert benchmark_cache.recording_problem({"arrays": arrays, "meta": lost}, key) is None
    # After a physics warning the state is untrusted: NaN there is what was recorded.
    warned = {**meta, "truncation": "physics_warning"}
    arrays["x"][-1] = np.nan
    assert benchmark_cache.recording_problem({"arrays": arrays, "meta": warned}, key) is None
    assert benchmark_cache.recording_problem({"arrays": arrays, "meta": lost}, key) is not None


# --- the code a recording depends on ---------------------------------------------------------

KERNELS = ("servo_kernel.py", "sensor_kernel.py", "linkage.py", "srv02.py", "track_sensor.py")
NOT_HASHED = ("scoring.py", "report.py", "plots.py", "video.py", "run.py", "cli.py", "cache.py")
"""The benchmark's modules that work on recordings (editing them keeps the cache)."""


def test_the_code_hash_covers_every_source_of_a_recording() -> None:
    import ballbeam_env
    import controllers

    names = set(benchmark_cache.code_files())
    env_root = Path(ballbeam_env.__file__).parent
    env_sources = {
        f"ballbeam_env/{p.relative_to(env_root).as_posix()}" for p in env_root.rglob("*.py")
    }
    assert {f"ballbeam_env/{k}" for k in KERNELS} <= names
    assert {n for n in env_sources if "__pycache__" not in n} <= names
    assert any(n.startswith("ballbeam_env/sensors/") for n in names)
    assert any(n.startswith("ballbeam_env/rendering/") for n in names)
    asset_dir = benchmark_cache.source_dirs()["ballbeam_env/assets"]
    assets = {
        f"ballbeam_env/assets/{p.name}"
        for p in asset_dir.iterdir()
        if p.is_file() and p.suffix not in (".md", ".pyc")
    }
    assert "ballbeam_env/assets/ballbeam.xml" in assets
    assert assets <= names
    ctl_root = Path(controllers.__file__).parent
    ctl_files = {
        f"controllers/{p.relative_to(ctl_root).as_posix()}"
        for p in ctl_root.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }
    assert {"controllers/policies/ppo.zip", "controllers/policies/ppo_residual.zip"} <= ctl_files
    assert ctl_files <= names
    assert set(benchmark_cache.RECORDING_SOURCES) <= names
    assert not {f"ballbeam_apps/benchmark/{m}" for m in NOT_HASHED} & names
    assert not [n for n in names if n.endswith((".pyc", ".md"))]


@pytest.fixture
def copies(tmp_path: Path) -> dict[str, Path]:
    """Copies of the packages' folders, as :func:`code_files` finds the installed ones."""
    ignore = shutil.ignore_patterns("__pycache__")
    return {
        name: Path(shutil.copytree(path, tmp_path / name.replace("/", "_"), ignore=ignore))
        for name, path in benchmark_cache.source_dirs().items()
    }


HASHED = (
    *(("ballbeam_env", k) for k in KERNELS),
    ("ballbeam_env", "sensors/sharp.py"),
    ("ballbeam_env", "rendering/frames.py"),
    ("ballbeam_env", "env.py"),
    ("ballbeam_env/assets", "ballbeam.xml"),
    ("controllers", "policies/ppo.zip"),
    ("controllers", "policies/ppo_residual.zip"),
    ("controllers", "firmware/pd.py"),
    ("ballbeam_apps", "benchmark/episodes.py"),
    ("ballbeam_apps", "controller_specs.py"),
)


def test_editing_a_source_of_a_recording_changes_every_key(copies: dict[str, Path]) -> None:
    config = BenchmarkConfig(**SMALL)
    installed = benchmark_cache.code_version()
    assert benchmark_cache.code_version(copies) == installed
    keys = set(plan_episodes(config, code=installed)[0])
    for package, name in HASHED:
        path = copies[package] / name
        original = path.read_bytes()
        path.write_bytes(original + b"\n")
        edited = benchmark_cache.code_version(copies)
        assert edited != installed, name
        assert not set(plan_episodes(config, code=edited)[0]) & keys, name
        path.write_bytes(original)
    new_module = copies["ballbeam_env"] / "sensors" / "extra.py"
    new_module.write_text("GAIN = 2.0\n", encoding="utf-8")
    assert benchmark_cache.code_version(copies) != installed
    new_module.unlink()
    assert benchmark_cache.code_version(copies) == installed


def test_upgrading_a_library_changes_the_code_hash(monkeypatch: pytest.MonkeyPatch) -> None:
    installed = benchmark_cache.code_version()
    real = benchmark_cache.versions

    def upgraded(names: Any) -> dict[str, str]:
        return {**real(names), "mujoco": "99.0.0"}

    monkeypatch.setattr(benchmark_cache, "versions", upgraded)
    assert benchmark_cache.code_version() != installed


def test_editing_the_benchmarks_scoring_keeps_the_cache(copies: dict[str, Path]) -> None:
    installed = benchmark_cache.code_version()
    for name in (*NOT_HASHED, "scenarios.py"):
        path = copies["ballbeam_apps"] / "benchmark" / name
        path.write_bytes(path.read_bytes() + b"\n# edited\n")
    (copies["ballbeam_env/assets"] / "README.md").write_text("edited", encoding="utf-8")
    assert benchmark_cache.code_version(copies) == installed
