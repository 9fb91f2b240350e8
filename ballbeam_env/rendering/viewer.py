"""``render_mode="human"``: MuJoCo's interactive viewer playing the episode in real time.

:class:`HumanViewer` opens ``mujoco.viewer.launch_passive`` on a copy of the environment's
state, with the reference marker at x_ref, a text overlay (time, x_ref, x) and the strip chart
of x(t) and x_ref(t) (:class:`~ballbeam_env.rendering.strip.StripChart`), and paces the
environment's steps to the wall clock. It takes the place of Gymnasium's own
``MujocoRenderer`` (``env.mujoco_renderer``): ``env.render()`` and ``env.close()`` reach it.

The viewer needs a display: GLFW opens a window on X11 (``DISPLAY``) or Wayland
(``WAYLAND_DISPLAY``). :func:`display_problem` says why there is none, and the environment
raises it at ``make``. The window has its own GLFW context and does not use ``MUJOCO_GL``, so
it works beside an offscreen renderer of any backend in the same process, OSMesa included
(``MUJOCO_GL=osmesa`` with a display: the window through GLFW, ``rgb_array`` frames through
OSMesa).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from ballbeam_env.rendering.gl import RenderingUnavailableError
from ballbeam_env.rendering.overlays import format_overlay
from ballbeam_env.rendering.strip import StripChart

__all__ = ["HumanViewer", "Pacer", "check_display", "display_problem"]

_ADVICE = (
    'render_mode="human" opens a window and needs a display; run under a desktop session or '
    "a virtual X server (`xvfb-run -a python ...`, Debian package xvfb), or use "
    'render_mode="rgb_array" for offscreen frames (OSMesa, no display needed)'
)
#: s: longest wait for the viewer's window to open or to close.
WINDOW_TIMEOUT = 10.0
_STRIP_HEIGHT = 110  # px, the strip chart at the bottom of the window
_STRIP_SPAN = 20.0  # s of history the window's strip shows (a page; then a new one)


def _x11_reachable(display: str) -> bool:
    """Whether an X server answers at ``display`` (``XOpenDisplay``; True if Xlib is missing,
    so GLFW gives its own error)."""
    name = ctypes.util.find_library("X11")
    if name is None:
        return True
    try:
        xlib = ctypes.CDLL(name)
    except OSError:
        return True
    xlib.XOpenDisplay.restype = ctypes.c_void_p
    xlib.XOpenDisplay.argtypes = [ctypes.c_char_p]
    xlib.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = xlib.XOpenDisplay(display.encode())
    if not handle:
        return False
    xlib.XCloseDisplay(handle)
    return True


def display_problem() -> str | None:
    """None if a window can be opened here, else one line saying why not and what to do.

    Checks ``DISPLAY`` / ``WAYLAND_DISPLAY`` (empty counts as unset), that an X server answers
    at ``DISPLAY`` (a few ms) and that the ``glfw`` package MuJoCo's viewer needs imports.
    """
    display = os.environ.get("DISPLAY", "").strip()
    wayland = os.environ.get("WAYLAND_DISPLAY", "").strip()
    if not display and not wayland:
        return f"no display: neither DISPLAY nor WAYLAND_DISPLAY is set. {_ADVICE}"
    if display and not wayland and not _x11_reachable(display):
        return f"no X server answers at DISPLAY={display!r}. {_ADVICE}"
    try:
        import glfw  # noqa: F401 - MuJoCo's viewer needs it (a dependency of mujoco)
    except Exception as exc:  # noqa: BLE001 - ImportError, or a missing libglfw
        return f"MuJoCo's viewer needs the glfw package ({type(exc).__name__}: {exc}). {_ADVICE}"
    return None


def check_display() -> None:
    """Raise :class:`~ballbeam_env.rendering.gl.RenderingUnavailableError` when
    :func:`display_problem` finds no display (its message names ``DISPLAY`` and
    ``render_mode="rgb_array"``)."""
    problem = display_problem()
    if problem is not None:
        raise RenderingUnavailableError(problem)


class Pacer:
    """Keeps simulated time in step with the wall clock: :meth:`wait` sleeps off the lead.

    A jump back in simulated time (a reset) or a lag of more than ``max_lag`` seconds (a slow
    step, a paused debugger) restarts the clock instead of racing to catch up.

    ``clock`` and ``sleep`` are injectable for tests (defaults: ``time.monotonic``,
    ``time.sleep``).
    """

    def __init__(
        self,
        *,
        max_lag: float = 0.25,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.max_lag = float(max_lag)
        self._clock, self._sleep = clock, sleep
        self._origin: tuple[float, float] | None = None  # (sim time, wall time)
        self._last_sim = -np.inf

    def wait(self, sim_time: float) -> float:
        """Sleep until the wall clock reaches ``sim_time``; returns the seconds slept."""
        now = self._clock()
        if self._origin is None or sim_time < self._last_sim:
            self._origin = (sim_time, now)
        self._last_sim = sim_time
        lead = (sim_time - self._origin[0]) - (now - self._origin[1])
        if lead < -self.max_lag:  # too far behind: start again from here
            self._origin = (sim_time, now)
            return 0.0
        if lead > 0.0:
            self._sleep(lead)
            return lead
        return 0.0


class HumanViewer:
    """The window of ``render_mode="human"``: replaces the env's ``mujoco_renderer``.

    Parameters
    ----------
    env : BallBeamEnv
        Read at each :meth:`render`: ``model``, ``data``, ``physics``, the reference ``_x_ref``.

    The window opens at the first :meth:`render`. Each call copies the state (``qpos``,
    ``qvel``, ``time``) into the viewer's own ``MjData`` and computes its poses there, under
    ``callbacks_suspended`` (the servo's control callback never runs on it): the environment's
    data is read, never written, so a viewed episode is the episode it would have been. Closing
    the window ends the display, not the episode: later renders do nothing.
    """

    def __init__(self, env: Any) -> None:
        self._env = env
        self._handle: Any = None
        self._data: Any = None
        self._pacer = Pacer()
        self._strip: StripChart | None = None
        self._closed_by_user = False
        self._lock = threading.Lock()

    # -- the window --
    def _open(self) -> None:
        import mujoco
        import mujoco.viewer

        from ballbeam_env.callbacks import callbacks_suspended

        check_display()
        model = self._env.model
        self._data = mujoco.MjData(model)
        self._copy_state()
        # launch_passive waits, without a timeout, for a window its thread may fail to open
        # (no GLX on the display...): it runs in a helper thread here, waited on for a bounded
        # time. It also runs mj_forward on the viewer's data: without the servo's callback.
        opened: list[Any] = []

        def launch() -> None:
            try:
                with callbacks_suspended():
                    opened.append(
                        mujoco.viewer.launch_passive(
                            model, self._data, show_left_ui=False, show_right_ui=False
                        )
                    )
            except Exception as exc:  # noqa: BLE001 - reported below
                opened.append(exc)

        launcher = threading.Thread(target=launch, name="ballbeam-viewer-launch", daemon=True)
        launcher.start()
        launcher.join(WINDOW_TIMEOUT)
        if not opened or isinstance(opened[0], Exception):
            cause = f" ({type(opened[0]).__name__}: {opened[0]})" if opened else ""
            raise RenderingUnavailableError(
                f"MuJoCo's viewer did not open a window within {WINDOW_TIMEOUT:g} s{cause} on "
                f"DISPLAY={os.environ.get('DISPLAY')!r}. {_ADVICE}"
            )
        handle = opened[0]
        # The free camera framed like the scene's front camera: beam level across the window.
        handle.cam.lookat[:] = (0.0, 0.0, 0.205)
        handle.cam.distance = 0.85
        handle.cam.azimuth = 90.0
        handle.cam.elevation = -14.0
        self._handle = handle

    def _copy_state(self) -> None:
        import mujoco

        src, dst = self._env.data, self._data
        dst.qpos[:] = src.qpos
        dst.qvel[:] = src.qvel
        dst.time = src.time
        mujoco.mj_kinematics(self._env.model, dst)  # poses (the marker site's included)
        mujoco.mj_camlight(self._env.model, dst)

    @property
    def is_open(self) -> bool:
        """Whether the window is showing."""
        return self._handle is not None and self._handle.is_running()

    def render(self, render_mode: str | None = "human") -> None:
        """Show the environment's current state and wait for the wall clock (real time)."""
        if render_mode != "human":
            raise ValueError(f"render_mode={render_mode!r}: this viewer shows only 'human'")
        if self._closed_by_user:
            return None
        with self._lock:
            if self._handle is None:
                self._open()
            elif not self._handle.is_running():
                self._closed_by_user = True
                warnings.warn(
                    "the viewer window was closed: the episode goes on without display",
                    RuntimeWarning,
                    stacklevel=2,
                )
                return None
            env = self._env
            t = float(env.data.time)
            x_ref = float(env._x_ref)
            x = float(env.physics.ball_position())
            with self._handle.lock():
                self._copy_state()
            self._overlay(t, x, x_ref)
            self._handle.sync()
        self._pacer.wait(t)
        return None

    def _overlay(self, t: float, x: float, x_ref: float) -> None:
        import mujoco

        handle = self._handle
        text = format_overlay(t, extra=[f"x_ref = {x_ref * 1e3:+.0f} mm", f"x = {x * 1e3:+.0f} mm"])
        handle.set_texts(
            (mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, text, "")
        )
        width = int(handle.viewport.width) if handle.viewport is not None else 0
        if width < 80:
            return
        if self._strip is None or self._strip.width != width:
            self._strip = StripChart(
                width,
                _STRIP_HEIGHT,
                duration=_STRIP_SPAN,
                x_range=float(self._env.physics.params.sensed_travel),
            )
        self._strip.add(t, x, x_ref)
        rect = mujoco.MjrRect(0, 0, width, _STRIP_HEIGHT)
        handle.set_images((rect, self._strip.image()))

    def close(self) -> None:
        """Close the window and wait (at most :data:`WINDOW_TIMEOUT`) until it is gone."""
        handle, self._handle = self._handle, None
        if handle is None:
            return
        handle.close()
        deadline = time.monotonic() + WINDOW_TIMEOUT
        # The viewer's thread destroys the window after its render loop ends; exiting the
        # process before that makes Xlib abort (GLXBadDrawable).
        with contextlib.suppress(Exception):
            while handle._sim() is not None and time.monotonic() < deadline:
                time.sleep(0.01)
