"""The GS-5515MG's per-physics-step logic, compiled (numba): what MuJoCo's control callback runs.

The servo lives in MuJoCo's own structs, so that every copy of a bench carries it: its
parameters in the model (the custom numeric ``ballbeam_servo``, written by
:class:`ballbeam_env.servo.ServoModel`), its state in the ``MjData`` (``userdata``, sized by
the MJCF's ``<size nuserdata=.../>``). At every ``mj_step`` the native control callback
(:mod:`ballbeam_env.callbacks`) recognises a bench's data by its model and calls :func:`step`
on the two arrays, without entering Python: a Python callback cost 2–3 µs per physics step
(ten per frame), this costs well under 0.1 µs.

The functions here are the servo's rules (frame hold, dead band, range, set-point slewing);
:mod:`ballbeam_env.servo` holds the numbers, the MuJoCo set-up and the documentation of each
flaw. They are plain ``@njit`` functions, cached on disk, so ``func.py_func`` runs the same
code as Python (the tests compare the two).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "N_PARAMS",
    "N_STATE",
    "BENCH_MAGIC",
    "SERVO_MAGIC",
    "control",
    "read_pulse",
    "reset",
    "step",
    "take_back",
    "write_target",
]

# --- the parameters: the model's numeric "ballbeam_servo" (written by ServoModel._apply_params)
MAGIC = 0
"""SERVO_MAGIC while a servo drives this model; BENCH_MAGIC on a bench without one (the MJCF's
value, and after close()): the callback leaves its data alone and passes it to no other."""
ACTUATOR = 1
"""Index of the actuator whose ctrl the servo writes."""
DT = 2
"""s: the physics time step (one call per step)."""
SPEED = 3
"""rad/s: no-load speed of the set-point."""
ACCEL = 4
"""rad/s²: the set-point's acceleration and braking (stall torque on the loaded shaft)."""
FEEDFORWARD = 5
"""s: velocity feed-forward gain kd/k (ctrl = r + (kd/k) ṙ)."""
BANDWIDTH = 6
"""rad/s: the set-point's second-order response without the slew flaw."""
FRAME_S = 7
"""s: PWM frame."""
SLEW = 8
"""1.0: trapezoidal slewing (slew flaw on); 0.0: linear second-order response."""
DEADBAND = 9
"""1.0: the dead band is on."""
DEADBAND_US = 10
PULSE_MIN_US = 11
PULSE_MAX_US = 12
LEVEL_PULSE_US = 13
US_PER_DEG = 14
FRAME_HOLD = 15
"""1.0: pulses are read at frame boundaries; 0.0: at once."""
LEVEL_US = 16
"""µs: the level pulse as the servo holds it (whole ticks when the resolution flaw is on)."""
LEVEL_ANGLE = 17
"""rad: LEVEL_US as an angle."""
N_PARAMS = 18

SERVO_MAGIC = 7.0317461e11
"""Marks a model whose servo is on (params[MAGIC]) and an initialised state (state[READY])."""
BENCH_MAGIC = 7.0317462e11
"""Marks a bench's model without a servo (params[MAGIC]; assets/ballbeam.xml)."""

# --- the state: the MjData's userdata (the MJCF's <size nuserdata="N_STATE"/>) ---------------
READY = 0
"""SERVO_MAGIC once initialised; 0 (a fresh MjData, mj_resetData): the callback initialises
the servo at level from the model's parameters, as ServoModel.reset does."""
LAST_TIME = 1
"""s: the data's time at the last step; a call at the same time does nothing (NaN: none)."""
NEXT_BOUNDARY = 2
"""s: the next PWM frame boundary (inf without frame hold)."""
APPLY_AT = 3
"""s: when the latched pulse has been read (its falling edge); inf when none is pending."""
NEXT_EVENT = 4
"""s: min(NEXT_BOUNDARY, APPLY_AT): before it the callback only slews."""
PENDING_US = 5
"""µs: the pulse the servo reads at the next frame."""
LATCHED_US = 6
"""µs: the pulse of the current frame (latched at its boundary)."""
SETPOINT_US = 7
"""µs: the pulse the servo holds (after range and dead band)."""
RAMP = 8
"""rad: the moving set-point."""
RATE = 9
"""rad/s: its rate."""
TARGET = 10
"""rad: where the set-point is going (SETPOINT_US as an angle)."""
SLEWING = 11
"""1.0 while the set-point moves."""
CTRL = 12
"""rad: the last value written to the actuator's ctrl."""
PULSES = 13
"""Frames read."""
OUT_OF_RANGE = 14
"""Pulses outside PULSE_MIN_US..PULSE_MAX_US (clipped)."""
IGNORED_BY_DEADBAND = 15
LAST_OUT_OF_RANGE_US = 16
"""µs: the last clipped pulse, NaN if none."""
N_FIELDS = 17
"""Fields NEXT_BOUNDARY..LAST_OUT_OF_RANGE_US are the servo's; then their copy before the last
step (so that a command given after an mj_forward at the same time can take that step back)."""
SAVED = N_FIELDS
N_STATE = N_FIELDS + (N_FIELDS - NEXT_BOUNDARY)
"""Size of the state (the MJCF's nuserdata must equal it)."""

_DEG_TO_RAD = math.pi / 180.0  # as CPython's math.radians: x · (π/180)


@njit(cache=True)
def write_target(p: np.ndarray, s: np.ndarray) -> None:
    """Aim the set-point at SETPOINT_US (``ServoParams.pulse_to_angle``), flag the slew."""
    s[TARGET] = (s[SETPOINT_US] - p[LEVEL_PULSE_US]) / p[US_PER_DEG] * _DEG_TO_RAD
    moving = s[TARGET] != s[RAMP] or s[RATE] != 0.0
    s[SLEWING] = 1.0 if moving else 0.0


@njit(cache=True)
def read_pulse(p: np.ndarray, s: np.ndarray, pulse: float) -> None:
    """The servo decodes a pulse, µs: range clip (counted), dead band, new set-point."""
    s[PULSES] += 1.0
    if pulse < p[PULSE_MIN_US] or pulse > p[PULSE_MAX_US]:
        s[OUT_OF_RANGE] += 1.0
        s[LAST_OUT_OF_RANGE_US] = pulse
        pulse = min(max(pulse, p[PULSE_MIN_US]), p[PULSE_MAX_US])
    if p[DEADBAND] != 0.0 and abs(pulse - s[SETPOINT_US]) <= 0.5 * p[DEADBAND_US]:
        if pulse != s[SETPOINT_US]:
            s[IGNORED_BY_DEADBAND] += 1.0
        return
    s[SETPOINT_US] = pulse
    write_target(p, s)


@njit(cache=True)
def reset(p: np.ndarray, s: np.ndarray, now: float) -> None:
    """The servo at level at time ``now``, s: set-point and pending pulse at LEVEL_US, the next
    pulse read at the first frame boundary at or after ``now``, no step taken yet."""
    level = p[LEVEL_US]
    s[PENDING_US] = level
    s[LATCHED_US] = level
    s[SETPOINT_US] = level
    s[PULSES] = 0.0
    s[OUT_OF_RANGE] = 0.0
    s[IGNORED_BY_DEADBAND] = 0.0
    s[LAST_OUT_OF_RANGE_US] = math.nan
    s[RAMP] = p[LEVEL_ANGLE]
    s[TARGET] = p[LEVEL_ANGLE]
    s[CTRL] = p[LEVEL_ANGLE]
    s[RATE] = 0.0
    s[SLEWING] = 0.0
    # The servo decodes a pulse's width once the pulse has ended (its falling edge).
    s[APPLY_AT] = math.inf
    if p[FRAME_HOLD] != 0.0:
        frame = p[FRAME_S]
        s[NEXT_BOUNDARY] = math.ceil(now / frame - 1e-9) * frame - 1e-9
    else:
        s[NEXT_BOUNDARY] = math.inf
    s[NEXT_EVENT] = s[NEXT_BOUNDARY]
    write_target(p, s)
    s[LAST_TIME] = math.nan
    s[READY] = SERVO_MAGIC


@njit(cache=True)
def _frame_event(p: np.ndarray, s: np.ndarray, now: float) -> None:
    # PWM overflow: OCR1A is double-buffered, so the frame's pulse is the value pending at the
    # boundary; the servo has read it at the pulse's falling edge, a width later.
    if now >= s[NEXT_BOUNDARY]:
        s[LATCHED_US] = s[PENDING_US]
        s[APPLY_AT] = s[NEXT_BOUNDARY] + s[LATCHED_US] * 1e-6 - 1e-9
        s[NEXT_BOUNDARY] += p[FRAME_S]
    if now >= s[APPLY_AT]:
        s[APPLY_AT] = math.inf
        read_pulse(p, s, s[LATCHED_US])
    s[NEXT_EVENT] = min(s[NEXT_BOUNDARY], s[APPLY_AT])


@njit(cache=True)
def _trapezoid_step(p: np.ndarray, s: np.ndarray) -> None:
    # The set-point moves at most at the no-load speed, speeding up and braking at the
    # acceleration the stall torque gives the shaft's load, so that it stops on the target (a
    # reversal first brakes). ctrl = r + (kd/k) ṙ makes the PD act on (ṙ − q̇): the shaft
    # follows the moving set-point instead of lagging it.
    dt, accel = p[DT], p[ACCEL]
    remaining = s[TARGET] - s[RAMP]
    wanted = math.copysign(min(p[SPEED], math.sqrt(2.0 * accel * abs(remaining))), remaining)
    change = wanted - s[RATE]
    limit = accel * dt
    rate = s[RATE] + (change if abs(change) <= limit else math.copysign(limit, change))
    travel = rate * dt
    if abs(remaining) <= abs(travel) and rate * remaining > 0.0:
        s[RAMP] = s[TARGET]
        s[RATE] = 0.0
        s[SLEWING] = 0.0
        s[CTRL] = s[TARGET]
        return
    s[RAMP] += travel
    s[RATE] = rate
    s[CTRL] = s[RAMP] + rate * p[FEEDFORWARD]


@njit(cache=True)
def _linear_step(p: np.ndarray, s: np.ndarray) -> None:
    # Without the slew flaw: a linear, critically damped response of the set-point at
    # BANDWIDTH (no rate or torque limit), so that a step command does not fling the beam.
    w, dt = p[BANDWIDTH], p[DT]
    accel = w * w * (s[TARGET] - s[RAMP]) - 2.0 * w * s[RATE]
    s[RATE] += accel * dt
    s[RAMP] += s[RATE] * dt
    if abs(s[TARGET] - s[RAMP]) < 1e-9 and abs(s[RATE]) < 1e-7:
        s[RAMP], s[RATE], s[SLEWING] = s[TARGET], 0.0, 0.0
    s[CTRL] = s[RAMP] + s[RATE] * p[FEEDFORWARD]


@njit(cache=True)
def control(p: np.ndarray, s: np.ndarray, now: float) -> bool:
    """One physics step of the servo at time ``now``, s; True when CTRL has a new value.

    Outside frame events it does one comparison, plus the set-point's step while it slews.
    """
    if now >= s[NEXT_EVENT]:
        _frame_event(p, s, now)
    if s[SLEWING] != 0.0:
        if p[SLEW] != 0.0:
            _trapezoid_step(p, s)
        else:
            _linear_step(p, s)
        return True
    return False


@njit(cache=True)
def step(p: np.ndarray, s: np.ndarray, now: float) -> bool:
    """What the control callback runs for a bench's MjData at time ``now``, s; True when the
    actuator's ctrl must be set to s[CTRL].

    A zeroed state (a fresh MjData, mj_resetData) is initialised at level first. A call at the
    time of the last step (mj_forward, mj_kinematics, a set_state) does nothing: the servo
    advances only with simulated time. Before stepping, the state is saved (see
    :func:`take_back`).
    """
    if s[READY] != SERVO_MAGIC:
        reset(p, s, now)
        changed = True  # the actuator holds the level set-point from now on
    elif now == s[LAST_TIME]:
        return False
    else:
        changed = False
    for i in range(NEXT_BOUNDARY, N_FIELDS):
        s[SAVED + i - NEXT_BOUNDARY] = s[i]
    s[LAST_TIME] = now
    return control(p, s, now) or changed


@njit(cache=True)
def take_back(s: np.ndarray, now: float) -> bool:
    """Undo the step taken at time ``now`` (by an mj_forward before a command at that time), so
    that the next mj_step takes it with the command; True when one was undone (then the
    actuator's ctrl must be set to s[CTRL] again)."""
    if s[READY] != SERVO_MAGIC or now != s[LAST_TIME]:
        return False
    for i in range(NEXT_BOUNDARY, N_FIELDS):
        s[i] = s[SAVED + i - NEXT_BOUNDARY]
    s[LAST_TIME] = math.nan
    return True
