"""The UFPA bench's per-frame scalar work, compiled (numba): one call before and one after the
frame's physics, instead of some twenty Python calls.

The same arithmetic, in the same order, as the Python it stands for, so that the results are
bit-identical (tests/test_frame_kernel.py compares the two on random states):

* :func:`before_frame`: the ball's x for the sensors (``BallBeamPhysics.ball_position``,
  clamped to the end stops), the servo's command (``ServoModel.command_angle``: the pulse in
  whole Timer1 ticks, the beam released, a step taken by an ``mj_forward`` taken back) and the
  rolling resistance (``BallBeamPhysics.apply_rolling_resistance``);
* :func:`after_frame`: the read-outs (x, ẋ, θ, θ̇), whether the ball is on the beam
  (``ball_on_beam``) and MuJoCo's warnings (``has_warnings``).

``geo`` packs the bench's geometry (:data:`GEO_FIELDS`, filled by :func:`geometry`); the
servo's state and parameters are the data's ``userdata`` and the model's numeric
(:mod:`ballbeam_env.servo_kernel`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ballbeam_env import frame_table as ft
from ballbeam_env import native_step
from ballbeam_env import sensor_kernel as sk
from ballbeam_env import servo_kernel as k

__all__ = [
    "GEO_FIELDS",
    "OUT_FIELDS",
    "after_frame",
    "before_frame",
    "end_into",
    "geometry",
    "step_frame",
]

GEO_FIELDS = (
    "beam_qpos",
    "beam_dof",
    "ball_qpos",
    "ball_dof",
    "ball_body",
    "pivot_x",
    "pivot_z",
    "joint_x",
    "offset_y",
    "joint_z",
    "rest_z",
    "half_spacing",
    "radius",
    "end_stop_x",
    "below_seat",
    "gravity",
    "hold_eq",
    "actuator",
    "sensed_travel",
    "centre_range",
)
(
    BEAM_QPOS,
    BEAM_DOF,
    BALL_QPOS,
    BALL_DOF,
    BALL_BODY,
    PIVOT_X,
    PIVOT_Z,
    JOINT_X,
    OFFSET_Y,
    JOINT_Z,
    REST_Z,
    HALF_SPACING,
    RADIUS,
    END_STOP_X,
    BELOW_SEAT,
    GRAVITY,
    HOLD_EQ,
    ACTUATOR,
    SENSED_TRAVEL,
    CENTRE_RANGE,
) = range(len(GEO_FIELDS))

_RAD_TO_DEG = 180.0 / math.pi  # CPython's math.degrees: x · (180/π)


def geometry(physics: object, actuator: int, below_seat: float) -> np.ndarray:
    """The ``geo`` vector of a :class:`~ballbeam_env.physics.BallBeamPhysics`."""
    p = physics.params  # type: ignore[attr-defined]
    values = {
        "beam_qpos": physics._beam_qpos,  # type: ignore[attr-defined]  # noqa: SLF001
        "beam_dof": physics._beam_dof,  # type: ignore[attr-defined]  # noqa: SLF001
        "ball_qpos": physics._ball_qpos,  # type: ignore[attr-defined]  # noqa: SLF001
        "ball_dof": physics._ball_dof,  # type: ignore[attr-defined]  # noqa: SLF001
        "ball_body": physics._ball_body,  # type: ignore[attr-defined]  # noqa: SLF001
        "pivot_x": physics._pivot[0],  # type: ignore[attr-defined]  # noqa: SLF001
        "pivot_z": physics._pivot[2],  # type: ignore[attr-defined]  # noqa: SLF001
        "joint_x": physics._jx,  # type: ignore[attr-defined]  # noqa: SLF001
        "offset_y": physics._dy,  # type: ignore[attr-defined]  # noqa: SLF001
        "joint_z": physics._jz,  # type: ignore[attr-defined]  # noqa: SLF001
        "rest_z": p.ball_rest_z,
        "half_spacing": 0.5 * p.ball.contact_spacing,
        "radius": p.ball.radius,
        "end_stop_x": p.end_stop_x,
        "below_seat": below_seat,
        "gravity": p.gravity,
        "hold_eq": physics._hold_eq,  # type: ignore[attr-defined]  # noqa: SLF001
        "actuator": actuator,
        "sensed_travel": p.sensed_travel,
        "centre_range": p.sensor_face_x - p.ball.radius,  # as SensorPair's
    }
    return np.array([float(values[name]) for name in GEO_FIELDS])


@njit(cache=True)
def _ball_xyz(qpos: np.ndarray, g: np.ndarray) -> tuple[float, float, float]:
    theta = qpos[int(g[BEAM_QPOS])]
    c, s = math.cos(theta), math.sin(theta)
    a = int(g[BALL_QPOS])
    px, py, pz = qpos[a], qpos[a + 1], qpos[a + 2]
    px -= g[PIVOT_X]
    pz -= g[PIVOT_Z]
    return c * px - s * pz + g[JOINT_X], py + g[OFFSET_Y], s * px + c * pz + g[JOINT_Z]


@njit(cache=True)
def _ball_velocity(qpos: np.ndarray, qvel: np.ndarray, g: np.ndarray) -> float:
    theta = qpos[int(g[BEAM_QPOS])]
    c, s = math.cos(theta), math.sin(theta)
    a, v = int(g[BALL_QPOS]), int(g[BALL_DOF])
    px, pz = qpos[a] - g[PIVOT_X], qpos[a + 2] - g[PIVOT_Z]
    vx, vz = qvel[v], qvel[v + 2]
    return c * vx - s * vz - qvel[int(g[BEAM_DOF])] * (s * px + c * pz)


@njit(cache=True)
def before_frame(
    qpos: np.ndarray,
    qvel: np.ndarray,
    xfrc: np.ndarray,
    eq_active: np.ndarray,
    ctrl: np.ndarray,
    state: np.ndarray,
    params: np.ndarray,
    g: np.ndarray,
    now: float,
    theta_cmd: float,
    command: np.ndarray,
    body_mass: np.ndarray,
    rolling_resistance: float,
) -> float:
    """Command the servo, set the rolling resistance; the ball's x (clamped), m.

    ``command = (us_per_deg, tick_us, pulse_resolution, level_pulse_us, frame_hold)``.
    """
    x = _ball_xyz(qpos, g)[0]
    limit = g[END_STOP_X]
    x = min(max(x, -limit), limit)
    # ServoModel.command_angle and _command.
    offset_us = command[0] * (theta_cmd * _RAD_TO_DEG)
    if command[2] != 0.0:
        ticks = offset_us / command[1]
        offset_us = math.trunc(ticks + math.copysign(1e-3, ticks)) * command[1]
    pulse_us = command[3] + offset_us
    eq_active[int(g[HOLD_EQ])] = 0
    if state[k.LAST_TIME] == now and k.take_back(state, now):
        ctrl[int(g[ACTUATOR])] = state[k.CTRL]
    state[k.PENDING_US] = pulse_us
    if command[4] == 0.0:
        k.read_pulse(params, state, pulse_us)
    # BallBeamPhysics.apply_rolling_resistance.
    if rolling_resistance > 0.0:
        theta = qpos[int(g[BEAM_QPOS])]
        c, s = math.cos(theta), math.sin(theta)
        m = body_mass[int(g[BALL_BODY])]
        v = _ball_velocity(qpos, qvel, g)
        force = -rolling_resistance * m * g[GRAVITY] * c * math.tanh(v / 5e-3)
        b = int(g[BALL_BODY])
        xfrc[b, 0] = force * c
        xfrc[b, 1] = 0.0
        xfrc[b, 2] = -force * s
    return x


@njit(cache=True)
def after_frame(
    qpos: np.ndarray, qvel: np.ndarray, warnings: np.ndarray, g: np.ndarray
) -> tuple[float, float, float, float, bool, bool]:
    """(x, ẋ, θ, θ̇, on the beam, any MuJoCo warning) after the frame."""
    x, y, z = _ball_xyz(qpos, g)
    dz = z - g[REST_Z]
    on_beam = (
        abs(y) < g[HALF_SPACING]
        and -g[BELOW_SEAT] < dz < g[RADIUS]
        and abs(x) <= g[END_STOP_X] + g[BELOW_SEAT]
    )
    warned = False
    for i in range(warnings.shape[0]):
        if warnings[i] != 0:
            warned = True
    theta = qpos[int(g[BEAM_QPOS])]
    rate = qvel[int(g[BEAM_DOF])]
    return x, _ball_velocity(qpos, qvel, g), theta, rate, on_beam, warned


# --- the whole frame around the physics (BallBeamEnv's compiled step) ---------------------------
# The reward's parameters, one vector (RewardWeights' fields, rewards.tolerance's value at the
# margin) and the exponent 2.0 of its Gaussian: CPython's ``v ** 2`` is libm's pow(v, 2.0),
# which differs from v·v in the last bit for about 0.1 % of values; a constant exponent would
# let LLVM fold it into v·v, one read from this vector stays a call of pow.
(RW_TRACKING, RW_TILT, RW_SMOOTH, RW_BOUND, RW_MARGIN, RW_AT_MARGIN, RW_SQUARE) = range(7)
OBS_SENSOR, OBS_STATE, OBS_ADC = 0, 1, 2
"""``mode`` of :func:`end_frame`: which observation it writes (``adc``: none, the windows are)."""
ENDED_NO, ENDED_LEFT_BEAM, ENDED_LEFT_TRAVEL = 0, 1, 2
""":func:`end_frame`'s termination code: none, ``ball_left_beam``, ``ball_left_sensed_travel``."""


@njit(cache=True)
def begin_frame(
    servo: tuple,
    now: float,
    theta_cmd: float,
    command: np.ndarray,
    body_mass: np.ndarray,
    rolling_resistance: float,
    windows: np.ndarray,
    pair: tuple,
    n_hist: int,
    last_t: float,
) -> tuple[float, int, int, int]:
    """:func:`before_frame`, then the Sharp pair's windows at ``now`` for the ball's x.

    ``servo = (qpos, qvel, xfrc, eq_active, ctrl, state, params, g)``: :func:`before_frame`'s
    first arguments; ``pair = (runs, p, knots, hist_t, hist_x, held, draw_base, normals,
    heights)``: the pair's sample runs, parameters, history and draws (``SensorPair._fill``).
    The pair's sampling is ``SensorPair._adc_windows_into`` (the position recorded in its
    history, then :func:`~ballbeam_env.sensor_kernel.fill_samples` into ``windows``).

    Returns
    -------
    (x, n_hist, sensor, k)
        The ball's x (clamped); the history's new length, or −1 when the position was not
        recorded (not the common case of a later time, room left and a valid x: the caller
        records it and fills the windows itself); (sensor, k) as ``fill_samples`` (sensor ≥ 0:
        the windows are incomplete until that update's draws are made).
    """
    x = before_frame(*servo, now, theta_cmd, command, body_mass, rolling_resistance)
    g = servo[7]
    runs, p, knots, hist_t, hist_x, held, draw_base, normals, heights = pair
    if not (now > last_t and n_hist < hist_t.shape[0] and abs(x) <= g[END_STOP_X]):
        return x, -1, -1, 0
    hist_t[n_hist] = now
    hist_x[n_hist] = x
    n_hist += 1
    sensor, k = sk.fill_samples(
        windows.reshape(windows.size),
        now,
        runs,
        p,
        knots,
        (hist_t, hist_x, n_hist),
        (held, draw_base, normals, heights),
    )
    return x, n_hist, sensor, k


@njit(cache=True)
def _tolerance(x: float, w: np.ndarray) -> float:
    # rewards.tolerance, the same operations (the square: see RW_SQUARE).
    d = abs(x) - w[RW_BOUND]
    if d <= 0.0:
        return 1.0
    scale = math.sqrt(-2.0 * math.log(w[RW_AT_MARGIN]))
    return math.exp(-0.5 * (d * scale / w[RW_MARGIN]) ** w[RW_SQUARE])


@njit(cache=True)
def end_frame(
    qpos: np.ndarray,
    qvel: np.ndarray,
    warnings: np.ndarray,
    g: np.ndarray,
    windows: np.ndarray,
    lut: np.ndarray,
    ideal_x: float,
    w: np.ndarray,
    obs: np.ndarray,
    mode: int,
    x_ref: float,
    value: float,
    last_action: float,
) -> tuple[float, float, float, float, float, float, int, float, float, float, float, int, bool]:
    """After the frame's physics: the read-outs, the firmware's reading of ``windows`` (or, for
    ideal sensors, ``ideal_x``'s true distances when ``ideal_x`` is finite), the observation
    written into ``obs`` (``mode``), the reward (``rewards.reward``) and the termination.

    Returns
    -------
    (x, θ, range_left, range_right, x_fused, reading_valid, status, reward_tracking,
    reward_tilt, reward_smooth, reward, ended, warned)
        Ranges in m; ``status`` as :func:`~ballbeam_env.sensor_kernel.read_windows`; ``ended``
        a termination code (``ENDED_*``); ``warned``: a MuJoCo warning.
    """
    x, v, theta, rate, on_beam, warned = after_frame(qpos, qvel, warnings, g)
    if math.isfinite(ideal_x):  # SensorPair.distances_mm; the true x fused, always valid
        range_left = (g[CENTRE_RANGE] + ideal_x) * 1e3 * 1e-3
        range_right = (g[CENTRE_RANGE] - ideal_x) * 1e3 * 1e-3
        x_fused, status = ideal_x, 0
    else:
        left_mm, right_mm, status, x_fused = sk.read_windows(windows, lut)
        range_left, range_right = left_mm * 1e-3, right_mm * 1e-3
    valid = 1.0 if status == 0 else 0.0
    if mode == OBS_SENSOR:
        obs[0], obs[1], obs[2] = range_left, range_right, x_fused
        obs[3], obs[4], obs[5] = valid, x_ref, value
    elif mode == OBS_STATE:
        obs[0], obs[1], obs[2], obs[3], obs[4] = x, v, theta, rate, x_ref
    # rewards.reward
    tracking = w[RW_TRACKING] * _tolerance(x - x_ref, w)
    tilt = w[RW_TILT] * (1.0 - value * value)
    change = 0.5 * (value - last_action)
    smooth = w[RW_SMOOTH] * (1.0 - change * change)
    total = tracking + tilt + smooth
    ended = ENDED_NO
    if not on_beam:
        ended = ENDED_LEFT_BEAM
    elif abs(x) > g[SENSED_TRAVEL]:
        ended = ENDED_LEFT_TRAVEL
    return (
        x,
        theta,
        range_left,
        range_right,
        x_fused,
        valid,
        status,
        tracking,
        tilt,
        smooth,
        total,
        ended,
        warned,
    )


# --- the whole frame in one call (BallBeamEnv.step) ---------------------------------------------
OUT_FIELDS = ("x", "n_hist", "sensor", "k", "stepped")
""":func:`step_frame`'s values in ``out``: :func:`begin_frame`'s, whether the frame was simulated
(1.0) or stopped before its physics (0.0), then :func:`end_frame`'s 13 from :data:`OUT_END`."""
OUT_X, OUT_N_HIST, OUT_SENSOR, OUT_K, OUT_STEPPED = range(len(OUT_FIELDS))
OUT_END = len(OUT_FIELDS)
N_OUT = OUT_END + 13


@njit(cache=True, nogil=True)
def step_frame(
    p: np.ndarray,
    d: np.ndarray,
    g: np.ndarray,
    command: np.ndarray,
    w: np.ndarray,
    windows: np.ndarray,
    obs: np.ndarray,
    out: np.ndarray,
    physics: tuple[int, int, int, int],
    mode: int,
    now: float,
    theta_cmd: float,
    rolling_resistance: float,
    n_hist: int,
    last_t: float,
    x_ref: float,
    value: float,
    last_action: float,
) -> None:
    """:func:`begin_frame`, the frame's physics and :func:`end_frame` in one call, for the bench
    of the address row ``p`` and size row ``d`` (:mod:`ballbeam_env.frame_table`); ``x_ref``
    is the reference at the frame's end, ``physics = (mj_step, model, data, nstep)``
    (``native_step.physics``'s arguments).

    Writes :data:`OUT_FIELDS` into ``out``: :func:`begin_frame`'s values and, when the windows
    were complete, ``stepped`` 1.0, the frame simulated and :func:`end_frame`'s values from
    ``out[OUT_END]``. When they were not (``stepped`` 0.0: the caller's Python finishes them),
    nothing is simulated.
    """
    servo = ft.servo_views(p, d, g)
    x, n, sensor, kk = begin_frame(
        servo,
        now,
        theta_cmd,
        command,
        ft.mass_view(p, d),
        rolling_resistance,
        windows,
        ft.pair_views(p, d),
        n_hist,
        last_t,
    )
    out[OUT_X], out[OUT_N_HIST], out[OUT_SENSOR], out[OUT_K] = x, n, sensor, kk
    if n < 0 or sensor >= 0:
        out[OUT_STEPPED] = 0.0
        return
    native_step.physics(physics[0], physics[1], physics[2], physics[3])
    end_into(p, d, g, windows, w, obs, mode, x_ref, value, last_action, out)
    out[OUT_STEPPED] = 1.0


@njit(cache=True, nogil=True)
def end_into(
    p: np.ndarray,
    d: np.ndarray,
    g: np.ndarray,
    windows: np.ndarray,
    w: np.ndarray,
    obs: np.ndarray,
    mode: int,
    x_ref: float,
    value: float,
    last_action: float,
    out: np.ndarray,
) -> None:
    """:func:`end_frame` (after the frame's physics, the Sharp pair's ``windows``) for the bench
    of the address row ``p`` and size row ``d``, its 13 values into ``out`` from
    :data:`OUT_END`."""
    servo = ft.servo_views(p, d, g)
    r = end_frame(
        servo[0],
        servo[1],
        ft.warnings_view(p, d),
        g,
        windows,
        ft.lut_view(p),
        math.nan,
        w,
        obs,
        mode,
        x_ref,
        value,
        last_action,
    )
    e = OUT_END
    out[e], out[e + 1], out[e + 2], out[e + 3], out[e + 4] = r[0], r[1], r[2], r[3], r[4]
    out[e + 5], out[e + 6], out[e + 7], out[e + 8], out[e + 9] = r[5], r[6], r[7], r[8], r[9]
    out[e + 10], out[e + 11], out[e + 12] = r[10], r[11], r[12]
