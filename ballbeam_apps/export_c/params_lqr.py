"""The numbers of ``lqr_fast`` (a :class:`~controllers.state_feedback.BenchStateFeedback`) as C.

Every number is read from the Python controller built for the environment (its design model,
gains, estimator, clocks and the servo's pulse path), never retyped; :func:`lqr_definitions`
refuses a configuration the C port does not implement (another observation mode, the current
estimator form, an observer without the update clocks' Sharp pair...).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ballbeam_env.sensors import MAX_RANGE_MM, SET_RANGE_MM
from controllers.state_feedback import BenchStateFeedback

__all__ = ["CLOCK_CAPACITY", "CLOCK_DEDUP", "c_array", "c_number", "lqr_definitions"]

CLOCK_CAPACITY: dict[str, tuple[int, int, int]] = {
    # (hypotheses kept, vertices per polygon, polygons left by one change)
    "host": (64, 64, 192),
    "avr": (3, 8, 4),
}
"""The update clocks' fixed capacities. The host's hold everything the Python keeps (its
``max_hypotheses`` is 64; polygons reach ~40 vertices); the AVR's fit its 2 KB of RAM: in an
episode the clocks hold 1-4 numberings except for a few frames after a change that restarts
them."""


CLOCK_DEDUP: tuple[float, float] = (1e-5, 1e-7)
"""s: on the AVR a clipped polygon's vertex within (1e-5 in u₀, 1e-7 in P) of the previous
one is left out. Sutherland-Hodgman leaves such near-duplicates (polygons of up to ~40
vertices in an episode, ≤ 7 without them); 1e-5 s is five binary32 ulps of u₀ at 30 s."""


def c_number(value: float) -> str:
    """A C literal of ``value`` that round-trips in binary64 (cast to ctl_real where used)."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot export the non-finite number {value!r} to C")
    return f"((ctl_real){value!r})"


def c_array(name: str, values: np.ndarray, ctype: str = "ctl_real") -> str:
    """A CTL_FLASH array definition (1-D or 2-D) with round-tripping literals."""
    arr = np.asarray(values)
    dims = "".join(f"[{n}]" for n in arr.shape)

    def row(v: np.ndarray) -> str:
        if v.ndim == 1:
            items = [repr(float(x)) if ctype in ("ctl_real", "float") else str(int(x)) for x in v]
            return "{" + ", ".join(items) + "}"
        return "{" + ",\n    ".join(row(r) for r in v) + "}"

    return f"static const {ctype} {name}{dims} CTL_FLASH = {row(arr)};"


def _refuse(what: str, why: str) -> None:
    raise ValueError(f"export-c: {what} is not supported by the C port ({why})")


def lqr_definitions(ctrl: Any, env: Any) -> tuple[list[str], list[str]]:
    """(macro lines, array lines) of ``ctl_params.h`` for a :class:`BenchStateFeedback`.

    Raises
    ------
    ValueError
        For a controller or environment the C port does not implement (the message says which
        part and why).
    """
    if not isinstance(ctrl, BenchStateFeedback):
        _refuse(f"controller {type(ctrl).__name__}", "only BenchStateFeedback is ported")
    m = ctrl.model
    if m.obs_mode != "sensor":
        _refuse(f"obs_mode={m.obs_mode!r}", "the firmware hands the controller its readings")
    if ctrl.current_form:
        _refuse("a current-form estimator (D = 0)", "the bench's readings are delayed")
    est = ctrl._estimator  # noqa: SLF001 - the estimator's clocks are read, not changed
    servo = ctrl._servo  # noqa: SLF001
    clock = est.clocks is not None
    if m.deadband_us > 0 and servo.deadband_us != m.deadband_us:
        _refuse("a dead band that differs between model and servo", "one number expected")
    n_w = int(ctrl.Phi_a.shape[0])
    macros = [
        "#define CTL_HAS_LQR 1",
        f"#define LQR_NW {n_w}",
        f"#define LQR_D ((ctl_real){int(m.delay)})",
        f"#define LQR_T {c_number(m.T)}",
        f"#define LQR_KAPPA {c_number(m.kappa)}",
        f"#define LQR_TAU {c_number(m.tau)}",
        f"#define LQR_DROOP {c_number(m.droop)}",
        f"#define LQR_BACKLASH_ON {int(bool(m.backlash))}",
        f"#define LQR_BACKLASH {c_number(m.backlash)}",
        f"#define LQR_BACKLASH_BAND {c_number(m.backlash_band)}",
        f"#define LQR_BALL_TORQUE_GAIN {c_number(m.ball_torque_gain)}",
        f"#define LQR_THETA_MAX {c_number(m.theta_max)}",
        f"#define LQR_RATE_MAX {c_number(m.rate_max)}",
        f"#define LQR_ACCEL_MAX {c_number(m.accel_max)}",
        f"#define LQR_COMMAND_LIMIT {c_number(m.command_limit)}",
        f"#define LQR_HAS_KREF {int(ctrl.K_ref is not None)}",
        f"#define LQR_REF_ANGLE {c_number(ctrl.reference_angle)}",
        f"#define LQR_DEADBAND {int(m.deadband_us > 0.0)}",
        f"#define LQR_PUSH {c_number(ctrl.deadband_push_fraction)}",
        f"#define LQR_RAD_TO_DEG {c_number(180.0 / math.pi)}",
        f"#define LQR_DEG_TO_RAD {c_number(math.pi / 180.0)}",
        f"#define SET_RANGE_MM {c_number(SET_RANGE_MM)}",
        f"#define MAX_RANGE_MM {c_number(MAX_RANGE_MM)}",
        f"#define LQR_CLOCK {int(clock)}",
    ]
    if clock:
        sp = env.unwrapped.sensors.params
        windows = est._clock_windows  # noqa: SLF001
        lo, hi = est.clocks[0].period_min_s, est.clocks[0].period_max_s
        macros += [
            f"#define CLK_WIN0 {c_number(windows[0])}",
            f"#define CLK_WIN1 {c_number(windows[1])}",
            f"#define CLK_PMIN {c_number(lo)}",
            f"#define CLK_PMAX {c_number(hi)}",
            f"#define CLK_BURST {c_number(sp.burst_centre_fraction)}",
            f"#define CLK_EDGE {c_number(type(est.clocks[0]).EDGE_S)}",
            f"#define CLK_SPREAD {c_number(6e-3)}",
            f"#define CLK_PSPREAD {c_number(1e-3)}",
        ]
    k_ref = ctrl.K_ref if ctrl.K_ref is not None else np.zeros((1, 5))
    phi_p, gamma_p = ctrl._Phi_p, ctrl._Gamma_p  # noqa: SLF001
    arrays = [
        c_array("LQR_PHI_A", ctrl.Phi_a),
        c_array("LQR_GAMMA_A", ctrl.Gamma_a[:, 0]),
        c_array("LQR_C_A", ctrl.C_a[0]),
        c_array("LQR_L", ctrl.L[:, 0]),
        c_array("LQR_K", ctrl.K[0]),
        c_array("LQR_KREF", k_ref[0]),
        c_array("LQR_PHI_P", phi_p),
        c_array("LQR_GAMMA_P", gamma_p[:, 0]),
    ]
    return macros, arrays
