"""``render_mode="human"``: refused at make without a display; under Xvfb a window shows the bench.

The window test starts its own X server (Xvfb, Debian package ``xvfb``, in
``scripts/system_packages.sh --dev``) on a display number Xvfb picks itself (``-displayfd``),
waits a bounded time for it, and always stops it.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers the environments, sets the GL backend
from ballbeam_env.rendering import RenderingUnavailableError
from ballbeam_env.rendering.strip import _BACKGROUND as _STRIP_BACKGROUND
from ballbeam_env.rendering.viewer import Pacer, display_problem

XVFB_START_TIMEOUT = 15.0  # s
CHILD_TIMEOUT = 120.0  # s


# --- no display ------------------------------------------------------------------------------


def test_make_refuses_human_without_a_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RenderingUnavailableError) as err:
        gym.make("BallBeam-v0", render_mode="human")
    message = str(err.value)
    assert "DISPLAY" in message and 'render_mode="rgb_array"' in message
    assert "\n" not in message  # one line


def test_make_refuses_a_display_nobody_answers(monkeypatch: pytest.MonkeyPatch) -> None:
    number = next(n for n in range(4000, 4100) if not Path(f"/tmp/.X11-unix/X{n}").exists())
    monkeypatch.setenv("DISPLAY", f":{number}")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert f"DISPLAY=':{number}'" in (display_problem() or "")
    with pytest.raises(RenderingUnavailableError, match='render_mode="rgb_array"'):
        gym.make("BallBeam-v0", render_mode="human")


@pytest.mark.filterwarnings("ignore:.*render_mode='window'")  # Gymnasium's, before ours
def test_render_modes_listed() -> None:
    env = gym.make("BallBeam-v0")
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    env.close()
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("BallBeam-v0", render_mode="window")


# --- real-time pacing ------------------------------------------------------------------------


class _FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def test_pacer_sleeps_off_the_lead_of_simulated_time() -> None:
    clock = _FakeClock()
    pacer = Pacer(clock=clock, sleep=clock.sleep)
    assert pacer.wait(0.02) == 0.0  # the first call starts the clock
    clock.now += 0.005  # a step took 5 ms of wall time
    assert pacer.wait(0.04) == pytest.approx(0.015)
    clock.now += 0.030  # a slow step: 10 ms behind, no sleep
    assert pacer.wait(0.06) == 0.0
    clock.now += 0.001
    assert pacer.wait(0.08) == pytest.approx(0.009)  # catches up the 10 ms
    # A reset (time back to 0.02) restarts the clock instead of waiting for nothing.
    assert pacer.wait(0.02) == 0.0
    assert pacer.wait(0.04) == pytest.approx(0.02)


def test_pacer_restarts_after_a_long_lag() -> None:
    clock = _FakeClock()
    pacer = Pacer(max_lag=0.25, clock=clock, sleep=clock.sleep)
    pacer.wait(0.0)
    clock.now += 2.0  # a debugger pause
    assert pacer.wait(0.02) == 0.0
    assert pacer.wait(0.04) == pytest.approx(0.02)  # paced again from the pause on


# --- a window under Xvfb ---------------------------------------------------------------------


@pytest.fixture
def xvfb() -> Iterator[str]:
    """A virtual X server on a free display number (Xvfb chooses it: -displayfd)."""
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=(write_fd,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    try:
        ready, _, _ = select.select([read_fd], [], [], XVFB_START_TIMEOUT)
        number = os.read(read_fd, 64).decode().strip() if ready else ""
        assert number.isdigit(), f"Xvfb gave no display number within {XVFB_START_TIMEOUT} s"
        yield f":{number}"
    finally:
        os.close(read_fd)
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


_CHILD = textwrap.dedent(
    """
    import json, os, sys
    import numpy as np
    import gymnasium as gym
    import ballbeam_env
    from PIL import ImageGrab

    out = sys.argv[1]
    actions = np.sin(np.arange(60) / 9.0) * 0.3
    shown = gym.make("BallBeam-v0", render_mode="human", reference="square")
    plain = gym.make("BallBeam-v0", reference="square")
    offscreen = gym.make("BallBeam-v0", render_mode="rgb_array", reference="square")
    trajectories = []
    for env in (shown, plain):
        obs, _ = env.reset(seed=3)
        rows = [obs]
        for a in actions:
            rows.append(env.step(np.array([a]))[0])
        trajectories.append(np.array(rows))
    shot = np.asarray(ImageGrab.grab(xdisplay=os.environ["DISPLAY"]).convert("RGB"))
    np.save(out + "/shot.npy", shot)
    offscreen.reset(seed=3)
    frame = offscreen.render()
    viewer = shown.unwrapped.mujoco_renderer
    window_open = viewer.is_open
    viewer._handle.close()  # as if the user closed the window: the episode goes on
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for a in actions[:3]:
            shown.step(np.array([a]))
    user_closed = [str(w.message) for w in caught if "window was closed" in str(w.message)]
    for env in (shown, plain, offscreen):
        env.close()
    print(json.dumps({
        "same_episode": bool(np.array_equal(*trajectories)),
        "window_open": bool(window_open),
        "closed": not viewer.is_open,
        "user_closed_warnings": len(user_closed),
        "offscreen_std": float(frame.std()),
        "backend": os.environ.get("MUJOCO_GL"),
    }))
    """
)


@pytest.mark.parametrize("backend", ["osmesa", ""])
def test_window_shows_the_bench_under_xvfb(xvfb: str, tmp_path: Path, backend: str) -> None:
    """A human-mode episode opens a window showing the beam and the ball, the episode is the
    one an unrendered env runs, and an offscreen renderer works in the same process, with
    MUJOCO_GL=osmesa (the window through GLFW beside OSMesa) or unset (GLFW for both)."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env.update(DISPLAY=xvfb)
    env.pop("WAYLAND_DISPLAY", None)
    if backend:
        env.update(MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    script = tmp_path / "child.py"
    script.write_text(_CHILD)
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=CHILD_TIMEOUT,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["window_open"] and report["closed"]
    assert report["user_closed_warnings"] == 1  # said once, then the episode runs on
    assert report["same_episode"], "viewing changed the episode"
    assert report["offscreen_std"] > 20
    assert report["backend"] == (backend or None)

    shot = np.load(tmp_path / "shot.npy").astype(int)
    r, g, b = shot[..., 0], shot[..., 1], shot[..., 2]
    # The strip chart at the window's bottom (its dark background) draws x in the ball's
    # colour: it is left out of the scene's pixels, and must be there too.
    strip_rows = (np.abs(shot - np.array(_STRIP_BACKGROUND)).sum(axis=2) == 0).mean(axis=1) > 0.3
    assert strip_rows.sum() > 50, "no strip chart in the window"
    scene = ~strip_rows[:, None]
    # The ball's amber paint (material ball_paint, 1.00 0.70 0.05): red high, blue low.
    ball = (r > 180) & (r - b > 120) & (g > 90) & (g < 230) & scene
    # The beam's aluminium: a bright neutral grey.
    beam = (np.ptp(shot, axis=2) <= 25) & (shot.mean(axis=2) > 150)
    assert ball.sum() > 100, f"ball pixels: {ball.sum()}"
    assert beam.sum() > 3000, f"beam pixels: {beam.sum()}"
    # The ball is above (or on) the beam's row band, not somewhere else in the window.
    beam_rows = np.nonzero(beam.any(axis=1))[0]
    ball_rows = np.nonzero(ball.any(axis=1))[0]
    assert beam_rows.min() - 60 < ball_rows.mean() < beam_rows.max()
