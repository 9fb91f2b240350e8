"""The GS-5515MG's per-physics-step logic, compiled (numba): what MuJoCo's control callback runs.

:class:`ballbeam_env.servo.ServoModel` keeps its servo's whole state in one float64 row (the
layout below) inside the registry of :mod:`ballbeam_env.callbacks`. At every ``mj_step`` the
native control callback finds the row of the stepped ``MjData`` and calls :func:`control` on
it, without entering Python: a Python callback cost 2–3 µs per physics step (ten per frame),
this costs well under 0.1 µs.

The functions here are the servo's rules (frame hold, dead band, range, set-point slewing);
:mod:`ballbeam_env.servo` holds the numbers, the MuJoCo set-up and the documentation of each
flaw. They are plain ``@njit`` functions, cached on disk, so ``func.py_func`` runs the same
code as Python (the tests compare the two).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["N_FIELDS", "control", "read_pulse", "write_target"]

# --- the row's layout ------------------------------------------------------------------------
# Parameters, written by ServoModel._apply_params.
DT = 0
"""s: the physics time step (one call per step)."""
SPEED = 1
"""rad/s: no-load speed of the set-point."""
ACCEL = 2
"""rad/s²: the set-point's acceleration and braking (stall torque on the loaded shaft)."""
FEEDFORWARD = 3
"""s: velocity feed-forward gain kd/k (ctrl = r + (kd/k) ṙ)."""
BANDWIDTH = 4
"""rad/s: the set-point's second-order response without the slew flaw."""
FRAME_S = 5
"""s: PWM frame."""
SLEW = 6
"""1.0: trapezoidal slewing (slew flaw on); 0.0: linear second-order response."""
DEADBAND = 7
"""1.0: the dead band is on."""
DEADBAND_US = 8
PULSE_MIN_US = 9
PULSE_MAX_US = 10
LEVEL_PULSE_US = 11
US_PER_DEG = 12
# State, written by the callback (and by ServoModel.reset / its commands).
NEXT_BOUNDARY = 13
"""s: the next PWM frame boundary (inf without frame hold)."""
APPLY_AT = 14
"""s: when the latched pulse has been read (its falling edge); inf when none is pending."""
NEXT_EVENT = 15
"""s: min(NEXT_BOUNDARY, APPLY_AT): before it the callback only slews."""
PENDING_US = 16
"""µs: the pulse the servo reads at the next frame."""
LATCHED_US = 17
"""µs: the pulse of the current frame (latched at its boundary)."""
SETPOINT_US = 18
"""µs: the pulse the servo holds (after range and dead band)."""
RAMP = 19
"""rad: the moving set-point."""
RATE = 20
"""rad/s: its rate."""
TARGET = 21
"""rad: where the set-point is going (SETPOINT_US as an angle)."""
SLEWING = 22
"""1.0 while the set-point moves."""
CTRL = 23
"""rad: the last value written to the actuator's ctrl."""
PULSES = 24
"""Frames read."""
OUT_OF_RANGE = 25
"""Pulses outside PULSE_MIN_US..PULSE_MAX_US (clipped)."""
IGNORED_BY_DEADBAND = 26
LAST_OUT_OF_RANGE_US = 27
"""µs: the last clipped pulse, NaN if none."""
N_FIELDS = 28

_DEG_TO_RAD = math.pi / 180.0  # as CPython's math.radians: x · (π/180)


@njit(cache=True)
def write_target(row: np.ndarray) -> None:
    """Aim the set-point at SETPOINT_US (``ServoParams.pulse_to_angle``), flag the slew."""
    row[TARGET] = (row[SETPOINT_US] - row[LEVEL_PULSE_US]) / row[US_PER_DEG] * _DEG_TO_RAD
    moving = row[TARGET] != row[RAMP] or row[RATE] != 0.0
    row[SLEWING] = 1.0 if moving else 0.0


@njit(cache=True)
def read_pulse(row: np.ndarray, pulse: float) -> None:
    """The servo decodes a pulse, µs: range clip (counted), dead band, new set-point."""
    row[PULSES] += 1.0
    if pulse < row[PULSE_MIN_US] or pulse > row[PULSE_MAX_US]:
        row[OUT_OF_RANGE] += 1.0
        row[LAST_OUT_OF_RANGE_US] = pulse
        pulse = min(max(pulse, row[PULSE_MIN_US]), row[PULSE_MAX_US])
    if row[DEADBAND] != 0.0 and abs(pulse - row[SETPOINT_US]) <= 0.5 * row[DEADBAND_US]:
        if pulse != row[SETPOINT_US]:
            row[IGNORED_BY_DEADBAND] += 1.0
        return
    row[SETPOINT_US] = pulse
    write_target(row)


@njit(cache=True)
def _frame_event(row: np.ndarray, now: float) -> None:
    # PWM overflow: OCR1A is double-buffered, so the frame's pulse is the value pending at the
    # boundary; the servo has read it at the pulse's falling edge, a width later.
    if now >= row[NEXT_BOUNDARY]:
        row[LATCHED_US] = row[PENDING_US]
        row[APPLY_AT] = row[NEXT_BOUNDARY] + row[LATCHED_US] * 1e-6 - 1e-9
        row[NEXT_BOUNDARY] += row[FRAME_S]
    if now >= row[APPLY_AT]:
        row[APPLY_AT] = math.inf
        read_pulse(row, row[LATCHED_US])
    row[NEXT_EVENT] = min(row[NEXT_BOUNDARY], row[APPLY_AT])


@njit(cache=True)
def _trapezoid_step(row: np.ndarray) -> None:
    # The set-point moves at most at the no-load speed, speeding up and braking at the
    # acceleration the stall torque gives the shaft's load, so that it stops on the target (a
    # reversal first brakes). ctrl = r + (kd/k) ṙ makes the PD act on (ṙ − q̇): the shaft
    # follows the moving set-point instead of lagging it.
    dt, accel = row[DT], row[ACCEL]
    remaining = row[TARGET] - row[RAMP]
    wanted = math.copysign(min(row[SPEED], math.sqrt(2.0 * accel * abs(remaining))), remaining)
    change = wanted - row[RATE]
    limit = accel * dt
    rate = row[RATE] + (change if abs(change) <= limit else math.copysign(limit, change))
    travel = rate * dt
    if abs(remaining) <= abs(travel) and rate * remaining > 0.0:
        row[RAMP] = row[TARGET]
        row[RATE] = 0.0
        row[SLEWING] = 0.0
        row[CTRL] = row[TARGET]
        return
    row[RAMP] += travel
    row[RATE] = rate
    row[CTRL] = row[RAMP] + rate * row[FEEDFORWARD]


@njit(cache=True)
def _linear_step(row: np.ndarray) -> None:
    # Without the slew flaw: a linear, critically damped response of the set-point at
    # BANDWIDTH (no rate or torque limit), so that a step command does not fling the beam.
    w, dt = row[BANDWIDTH], row[DT]
    accel = w * w * (row[TARGET] - row[RAMP]) - 2.0 * w * row[RATE]
    row[RATE] += accel * dt
    row[RAMP] += row[RATE] * dt
    if abs(row[TARGET] - row[RAMP]) < 1e-9 and abs(row[RATE]) < 1e-7:
        row[RAMP], row[RATE], row[SLEWING] = row[TARGET], 0.0, 0.0
    row[CTRL] = row[RAMP] + row[RATE] * row[FEEDFORWARD]


@njit(cache=True)
def control(row: np.ndarray, now: float) -> bool:
    """One physics step of the servo at time ``now``, s; True when CTRL has a new value.

    Outside frame events it does one comparison, plus the set-point's step while it slews.
    """
    if now >= row[NEXT_EVENT]:
        _frame_event(row, now)
    if row[SLEWING] != 0.0:
        if row[SLEW] != 0.0:
            _trapezoid_step(row)
        else:
            _linear_step(row)
        return True
    return False
