"""Kill and rerun: a ``ballbeam train`` or ``ballbeam bench`` killed mid-run (SIGKILL, no
clean-up) leaves every output it had finished intact and no half-written file, and a rerun
resumes from them instead of starting over.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest

# The installed console entry point, run as a module of the installed package.
CLI = [sys.executable, "-c", "import sys; from ballbeam_apps.cli import main; sys.exit(main())"]
TIMEOUT_S = 240.0


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [*CLI, *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        start_new_session=True,  # so that the kill reaches its worker processes too
    )


def _kill_when(proc: subprocess.Popen, ready: Callable[[], bool]) -> None:
    """SIGKILL the process group as soon as ``ready()`` holds (fail if the run ends first)."""
    deadline = time.monotonic() + TIMEOUT_S
    while not ready():
        if proc.poll() is not None:
            output = proc.stdout.read() if proc.stdout else ""
            pytest.fail(f"the run ended (rc {proc.returncode}) before the kill:\n{output}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("the run never reached the point where it is killed")
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    if proc.stdout:
        proc.stdout.close()


def _finish(args: list[str], cwd: Path) -> str:
    done = subprocess.run(
        [*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S, check=False
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout + done.stderr


def _no_temporary_files_left(folder: Path) -> None:
    leftovers = [p for p in folder.rglob("*") if ".tmp" in p.name or p.name.endswith("~")]
    # A temporary file may exist if the kill fell in the middle of its write; it must never
    # look like a finished output (a final extension without the hidden-file dot).
    for path in leftovers:
        assert not path.name.endswith((".zip", ".json", ".csv", ".md", ".mp4", ".pkl")) or (
            path.name.startswith(".")
        ), f"a temporary file with a final name: {path}"


def test_killed_training_keeps_its_checkpoints_and_resumes(tmp_path: Path) -> None:
    run = tmp_path / "runs" / "k"
    args = [
        "train",
        "--algo", "ppo", "--timesteps", "3072", "--n-envs", "1", "--vec-env", "dummy",
        "--checkpoint-freq", "512", "--no-eval", "--no-progress", "--seed", "3",
        "--set", "n_steps=256", "batch_size=64", "n_epochs=1",
        "--log-dir", str(tmp_path / "runs"), "--run-name", "k",
    ]  # fmt: skip
    states = run / "checkpoints"

    def two_checkpoints() -> bool:  # killed while it works on the third
        return len(list(states.glob("state_*_steps.json"))) >= 2

    _kill_when(_start(args, tmp_path), two_checkpoints)
    _no_temporary_files_left(run)
    assert not (run / "final").exists(), "the killed run must not look finished"
    # Every checkpoint that has its state file is whole: the model loads as a zip archive and
    # its normalisation statistics are there.
    complete = sorted(
        int(p.name.split("_")[1]) for p in states.glob("state_*_steps.json")
    )
    for steps in complete:
        with zipfile.ZipFile(states / f"model_{steps}_steps.zip") as archive:
            assert archive.testzip() is None
        assert (states / f"vecnormalize_{steps}_steps.pkl").stat().st_size > 0
        assert json.loads((states / f"state_{steps}_steps.json").read_text())["num_timesteps"] == (
            steps
        )

    out = _finish([*args, "--resume"], tmp_path)
    assert f"from {max(complete)} steps" in out, out  # resumed, not restarted
    card = json.loads((run / "final" / "final_model.json").read_text())
    assert card["num_timesteps"] >= 3072
    _no_temporary_files_left(run)


def test_killed_benchmark_keeps_finished_episodes_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "results"
    args = [
        "bench", "--controllers", "pd", "--scenarios", "square,random_steps", "--seeds", "3",
        "--duration", "6", "--no-video", "--jobs", "1", "--no-progress", "--out", str(out),
    ]  # fmt: skip
    cache = out / ".cache" / "episodes"

    def some_episodes_done() -> bool:  # killed with the rest of the six still to simulate
        return cache.is_dir() and len(list(cache.glob("*.npz"))) >= 2

    _kill_when(_start(args, tmp_path), some_episodes_done)
    _no_temporary_files_left(out)
    done_before = len(list(cache.glob("*.npz")))
    assert done_before < 6, "the run finished before the kill: nothing was interrupted"
    assert not (out / "benchmark.md").exists(), "a killed run must not write its table"

    _finish(args, tmp_path)
    for name in ("benchmark.md", "benchmark.csv", "benchmark.json"):
        assert (out / name).stat().st_size > 0
    # The rerun simulated only what the killed run had not finished.
    meta = json.loads((out / "benchmark.json").read_text())["meta"]
    assert (meta["episodes_run"], meta["episodes_cached"]) == (6 - done_before, done_before)
    _no_temporary_files_left(out)
