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

from ballbeam_env import servo_kernel as k

__all__ = ["GEO_FIELDS", "after_frame", "before_frame", "geometry"]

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
