"""``ballbeam export-c``: the C port of lqr_fast against the Python, the AVR budgets.

The host library is checked against the Python controller on the same observations (an
episode of the Python controller replayed): in binary64 (``REAL=double``) the C port equals it
to the last bit; in binary32 (the AVR's arithmetic) the rounding changes an action by less than
1e-4 (1/25 of a Timer1 tick) on more than 92 % of the frames (measured: 94-95 %); on the
others a threshold flipped (the dead-band compensator's push, one dead band, 0.0225). The
benchmark scores the binary32 build with the AVR's capacities, the code that is flashed. The
AVR builds are measured with avr-size and simavr. Learned policies:
``tests/test_export_c_policy.py``.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ballbeam_env  # noqa: F401
from ballbeam_apps.export_c import export_c
from ballbeam_env.rollout import run_episode
from controllers import make_controller
from controllers.base import is_policy_path

FLASH_BUDGET = 32256  # bytes: the Uno's flash less its bootloader
RAM_BUDGET = 1536  # bytes of .data + .bss: 2 KB less room for the stack
CYCLE_BUDGET = 160_000  # cycles per control step: 10 ms at 16 MHz, half the 20 ms loop

TOOLS = ("cc", "make", "avr-gcc", "avr-size", "simavr")


def _tools() -> None:
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        pytest.fail(f"missing tools {missing}: bash scripts/system_packages.sh --dev installs them")


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    _tools()
    out = tmp_path_factory.mktemp("lqr_fast_c")
    export_c("lqr_fast", out)
    return out


def _build(src: Path, dest: Path, *make_args: str) -> Path:
    """A copy of the export built with ``make host ARGS`` (each build in its own folder)."""
    shutil.copytree(src, dest)
    subprocess.run(["make", "-C", str(dest), "host", *make_args], check=True, capture_output=True)
    return dest


def _frames(controller: str) -> list[tuple[np.ndarray, float, float]]:
    """An episode of the square test under ``controller``: (obs, x_ref, action) per frame."""
    env = gym.make("BallBeam-v0", reference="square")
    ctrl = make_controller(controller, env)
    frames: list[tuple[np.ndarray, float, float]] = []

    def act(obs: np.ndarray, info: dict) -> np.ndarray:
        action = ctrl.act(obs, info)
        frames.append((np.array(obs, dtype=np.float32), float(info["x_ref"]), float(action[0])))
        return action

    ctrl.reset()
    run_episode(env, act, seed=0)
    env.close()
    return frames


@pytest.fixture(scope="module")
def episode() -> list[tuple[np.ndarray, float, float]]:
    """The Python lqr_fast's episode of the square test: (obs, x_ref, action) per frame."""
    frames = _frames("lqr_fast")
    assert len(frames) == 1500
    return frames


def _replay(controller: str, frames: list[tuple[np.ndarray, float, float]]) -> np.ndarray:
    """``controller``'s actions on the recorded observations, less the recorded actions."""
    env = gym.make("BallBeam-v0", reference="square")
    ctrl = make_controller(controller, env)
    ctrl.reset()
    diff = np.array([float(ctrl.act(o, {"x_ref": r})[0]) - a for o, r, a in frames])
    env.close()
    return diff


def test_binary64_build_equals_the_python_controller(export_dir, episode, tmp_path):
    diff = _replay(f"c:{_build(export_dir, tmp_path / 'd', 'REAL=double')}", episode)
    assert np.max(np.abs(diff)) <= 1e-9


@pytest.mark.parametrize("capacity", ["host", "avr"])
def test_binary32_build_within_its_rounding(export_dir, episode, tmp_path, capacity):
    folder = _build(export_dir, tmp_path / capacity, f"CAPACITY={capacity}")
    diff = np.abs(_replay(f"c:{folder}", episode))
    flipped = diff > 1e-4
    assert flipped.mean() <= 0.08, f"{flipped.sum()} of {diff.size} frames differ by > 1e-4"
    assert diff.max() <= 0.03  # one dead-band push (4.5 µs = 0.0225) and a tick


def test_benchmark_scores_within_five_percent(export_dir, tmp_path):
    _build(export_dir, tmp_path / "lib", "CAPACITY=avr")
    out = tmp_path / "bench"
    subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", "bench", "--controllers",
         "lqr_fast,c:lib", "--scenarios", "square,random_steps", "--seeds", "3", "--jobs",
         "1", "--no-video", "--no-progress", "--out", str(out)],
        check=True, cwd=tmp_path, capture_output=True,
    )  # fmt: skip
    rows = json.loads((out / "benchmark.json").read_text())["summary"]
    score = {(r["scenario"], r["controller"]): r for r in rows}
    for scenario in ("square", "random_steps"):
        py, c = score[(scenario, "lqr_fast")], score[(scenario, "c:lib")]
        assert c["losses"] == py["losses"] == 0
        ratio = c["mean_abs_error_mm"] / py["mean_abs_error_mm"]
        assert abs(ratio - 1.0) <= 0.05, (scenario, ratio)


def _avr_size(elf: Path) -> dict[str, int]:
    text = subprocess.run(["avr-size", "-A", str(elf)], check=True, capture_output=True, text=True)
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\.\w+)\s+(\d+)", text.stdout, re.M) if m}


def test_whole_firmware_fits_the_uno(export_dir):
    subprocess.run(["make", "-C", str(export_dir), "avr"], check=True, capture_output=True)
    size = _avr_size(export_dir / "build" / "controller.elf")
    assert size[".text"] + size[".data"] <= FLASH_BUDGET
    assert size[".data"] + size[".bss"] <= RAM_BUDGET


def _simavr(folder: Path) -> tuple[int, int, np.ndarray]:
    """(worst, mean) cycles of ctl_step over the recorded frames in simavr, and its actions."""
    subprocess.run(["make", "-C", str(folder), "cycles"], check=True, capture_output=True)
    run = subprocess.run(
        ["simavr", "-m", "atmega328p", "-f", "16000000", "build/cycles.elf"],
        cwd=folder, capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    out = run.stdout + run.stderr
    match = re.search(r"cycles max (\d+) mean (\d+) frames (\d+)", out)
    assert match, out
    worst, mean, frames = (int(g) for g in match.groups())
    actions = np.array([int(v) for v in re.findall(r"a (-?\d+)", out)]) / 1e6
    assert frames == actions.size == 150
    assert 0 < mean <= worst
    return worst, mean, actions


def _recorded(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """The frames ``make cycles`` replays (cycles_obs.h): observations and references."""
    text = (folder / "cycles_obs.h").read_text()

    def array(name: str) -> np.ndarray:
        body = text[text.index(f"{name}[") :]
        body = body[body.index("=") + 1 : body.index(";")]
        return np.array(re.findall(r"[-+]?\d[\d.eE+-]*", body), dtype=np.float32)

    x_ref = array("CYC_XREF")
    return array("CYC_OBS").reshape(x_ref.size, -1), x_ref


def _avr_equals_host(folder: Path, tmp_path: Path, avr_actions: np.ndarray) -> None:
    """The AVR build's actions are the host library's (CAPACITY=avr) on the same frames, to
    the printed millionth: the AVR's binary32 arithmetic is the host's."""
    host = _build(folder, tmp_path / "host_avr_capacity", "CAPACITY=avr")
    env = gym.make("BallBeam-v0")
    ctrl = make_controller(f"c:{host}", env)
    ctrl.reset()
    obs, x_ref = _recorded(folder)
    actions = np.array(
        [float(ctrl.act(o, {"x_ref": float(r)})[0]) for o, r in zip(obs, x_ref, strict=True)]
    )
    env.close()
    assert np.max(np.abs(actions - avr_actions)) <= 1e-6


def test_control_step_cycles_in_simavr(export_dir, tmp_path):
    worst, _, actions = _simavr(export_dir)
    assert worst <= CYCLE_BUDGET
    _avr_equals_host(export_dir, tmp_path, actions)


def test_unsupported_controller_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not supported"):
        export_c("pd", tmp_path / "pd")


def test_c_controller_needs_a_built_library(tmp_path):
    export_c("lqr_fast", tmp_path / "x")
    env = gym.make("BallBeam-v0")
    with pytest.raises(FileNotFoundError, match="make -C"):
        make_controller(f"c:{tmp_path / 'x'}", env)
    env.close()


def test_command_line_writes_the_folder(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", "export-c", "--controller", "lqr_fast",
         "--out", "lqr"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert "make -C lqr host" in run.stdout
    for name in ("Makefile", "ctl_params.h", "firmware.c", "controller.json", "cycles_obs.h"):
        assert (tmp_path / "lqr" / name).is_file()
    refused = subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", "export-c", "--controller", "pd",
         "--out", "pd"],
        cwd=tmp_path, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert refused.returncode != 0
    assert "not supported" in refused.stderr


def test_c_spec_is_not_a_policy_path():
    assert not is_policy_path("c:some/dir")
    assert is_policy_path("some/dir/model.zip")
