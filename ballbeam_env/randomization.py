"""Per-episode domain randomisation: the ranges (:class:`Randomization`) and the draws.

Only what the benches' numbers do not pin down is drawn: Côrte Real (2021) measured one ball,
one servo and two sensors once, with a ruler or from a datasheet; Nascimento (2021) takes the
SRV02's numbers from Quanser's nominal values. Every draw is uniform within its range (the
sources give bounds, not distributions). The sensors' own spreads are drawn by the sensor
models (:meth:`ballbeam_env.sensors.SensorParams.randomized`,
:meth:`ballbeam_env.track_sensor.TrackSensorParams.randomized`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ballbeam_env import checks

if TYPE_CHECKING:  # the package exports Randomization: importing it must stay light (no MuJoCo)
    import mujoco

    from ballbeam_env.servo import ServoParams
    from ballbeam_env.srv02 import SRV02Params

__all__ = ["Randomization", "draw_plant", "sensor_unit_info"]


@dataclasses.dataclass(frozen=True)
class Randomization:
    """Per-episode domain randomisation ranges (``randomize=True``), uniform draws.

    Checked when built (``ValueError`` naming the field), so that no draw can give a
    non-physical bench: every number finite, every range ``(low, high)`` with low <= high
    (two real numbers; a list or an array is kept as a tuple of floats), the fractions in
    [0, 1) (a drawn mass, speed or efficiency stays > 0), the rolling resistance, dead band and
    damping >= 0, the droop > 0, the backlash in [0, 10)° (what :class:`ServoParams` allows), the
    switches True or False. :meth:`check_servo` checks the ranges against a bench's servo (the
    SRV02's drawn efficiency at most 1).
    """

    ball_mass_fraction: float = 0.05
    """± fraction of the 110 g ball (its radius, hence K, is measured with a caliper: kept)."""
    rolling_resistance: tuple[float, float] = (0.0002, 0.003)
    """Rolling-resistance coefficient range (steel ball on aluminium edges; not measured)."""
    backlash_deg: tuple[float, float] = (1.2, 2.2)
    """Gear play range, ° (Côrte Real (2021) measured 1.7° with a ruler)."""
    deadband_us: tuple[float, float] = (6.0, 10.0)
    """Dead band range, µs (datasheet 8 µs)."""
    speed_fraction: float = 0.15
    """± fraction of the 214 °/s no-load speed (supply voltage, wear)."""
    droop_deg_per_m: tuple[float, float] = (3.0, 5.0)
    """Droop range, °/m (Côrte Real (2021): 4 °/m from a ruler at 320 mm)."""
    sensors: bool = True
    """Draw the sensors' gains, offsets and periods within the datasheet's spread (the BB01's
    track: gain and offset within ``TrackSensorParams``' spreads)."""
    recalibrate_sensors: bool = True
    """The UFPA bench: True, a randomised bench is *recalibrated*: its firmware's ``voltLevel``
    table is the drawn units' own codes at the ``rangeLevel`` distances (the calibration
    procedure of Côrte Real (2021), :func:`~ballbeam_env.sensors.calibrated_range_lut`), so only
    the table's own error (piecewise-linear zones, code steps) remains, as on the nominal bench.
    False: the firmware keeps the listing's table (lines 37–41) for any units (a
    *miscalibrated* bench: with noise-free codes the fused position errs by up to ~50 mm within
    ±225 mm, against ≤ 5 mm recalibrated and 2.5 mm on the nominal bench). Reported as
    ``info["randomization"]["recalibrate_sensors"]``.
    """
    srv02_efficiency_fraction: float = 0.10
    """BB01: ± fraction of the SRV02 motor's efficiency η_m, i.e. of its torque per volt (the
    unit-to-unit spread of a DC motor; Quanser's 0.69 is a nominal value)."""
    srv02_damping: tuple[float, float] = (0.010, 0.020)
    """BB01: range of the SRV02's viscous damping B_eq, N·m·s/rad (Quanser's nominal 0.015;
    bearings and gear mesh vary). The position loop keeps its nominal tuning."""

    def __post_init__(self) -> None:
        for name in ("ball_mass_fraction", "speed_fraction", "srv02_efficiency_fraction"):
            object.__setattr__(self, name, _fraction(name, getattr(self, name)))
        # Each range's bounds: (lowest allowed, low bound included, highest allowed) and why.
        bounds = {
            "rolling_resistance": (0.0, True, math.inf, "a coefficient >= 0"),
            "backlash_deg": (0.0, True, 10.0, "a gear play in [0, 10)° (ServoParams)"),
            "deadband_us": (0.0, True, math.inf, "a dead band >= 0 µs"),
            "droop_deg_per_m": (0.0, False, math.inf, "a droop > 0 °/m (a finite stiffness)"),
            "srv02_damping": (0.0, True, math.inf, "a viscous damping >= 0 N·m·s/rad"),
        }
        for name, (lowest, closed, highest, what) in bounds.items():
            value = _range(name, getattr(self, name))
            low, high = value
            if not ((low >= lowest if closed else low > lowest) and high < highest):
                raise ValueError(
                    f"Randomization.{name}={value!r}: every draw must be {what}; "
                    f"allowed ranges lie in {'[' if closed else '('}{lowest:g}, {highest:g})"
                )
            object.__setattr__(self, name, value)
        for name in ("sensors", "recalibrate_sensors"):
            checks.flag(f"Randomization.{name}", getattr(self, name))

    def check_servo(self, servo: ServoParams | SRV02Params) -> None:
        """Refuse ranges that would draw a non-physical ``servo`` (a bench's nominal servo):
        the SRV02's efficiency η_m · (1 + ``srv02_efficiency_fraction``) above 1."""
        efficiency = getattr(servo, "motor_efficiency", None)
        if efficiency is None:
            return  # the GS-5515MG: every draw is within ServoParams' ranges already
        highest = efficiency * (1.0 + self.srv02_efficiency_fraction)
        if highest > 1.0:
            raise ValueError(
                f"Randomization.srv02_efficiency_fraction={self.srv02_efficiency_fraction!r} "
                f"draws a motor efficiency up to {highest:.3f} > 1 from the nominal "
                f"{efficiency:g}; allowed: at most {1.0 / efficiency - 1.0:.4f}"
            )


def _fraction(name: str, value: object) -> float:
    """A ± fraction of a nominal value: in [0, 1), so that 1 ± it stays > 0."""
    v = checks.finite(f"Randomization.{name}", value)
    if not 0.0 <= v < 1.0:
        raise ValueError(
            f"Randomization.{name}={value!r} must be in [0, 1): a draw of 1 ± {v:g} times the "
            "nominal value must stay > 0"
        )
    return v


def _range(name: str, value: object) -> tuple[float, float]:
    """``value`` as ``(low, high)``: two finite real numbers, low <= high."""
    what = "a range (low, high) of two finite real numbers"
    arr = checks.real_array(f"Randomization.{name}", value, what)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"Randomization.{name}={value!r} must be {what}")
    low, high = float(arr[0]), float(arr[1])
    if low > high:
        raise ValueError(f"Randomization.{name}={value!r}: low {low:g} > high {high:g}")
    return low, high


def draw_plant(
    r: Randomization,
    rng: np.random.Generator,
    model: mujoco.MjModel,
    ball_body: int,
    nominal_mass: float,
    nominal_inertia: np.ndarray,
    nominal_servo: ServoParams | SRV02Params,
) -> tuple[float, ServoParams | SRV02Params, dict[str, float]]:
    """Draw one episode's ball and servo; write the ball's mass and inertia into ``model``.

    The draws come in a fixed order (ball mass, rolling resistance, then the servo's numbers),
    so a seed gives the same bench every time.

    Returns
    -------
    (rolling_resistance, servo_params, info)
        The rolling-resistance coefficient, the servo's parameters to set, and the drawn
        values by name (``info["randomization"]``).
    """
    from ballbeam_env.srv02 import SRV02Params

    mass_factor = 1.0 + rng.uniform(-r.ball_mass_fraction, r.ball_mass_fraction)
    model.body_mass[ball_body] = nominal_mass * mass_factor
    model.body_inertia[ball_body] = nominal_inertia * mass_factor
    rolling_resistance = float(rng.uniform(*r.rolling_resistance))
    info: dict[str, float] = {
        "ball_mass": float(model.body_mass[ball_body]),
        "rolling_resistance": rolling_resistance,
    }
    if isinstance(nominal_servo, SRV02Params):
        # The motor differs from the datasheet; the lab's loop keeps its nominal tuning.
        spread = r.srv02_efficiency_fraction
        srv02 = nominal_servo.with_gains().replace(
            motor_efficiency=nominal_servo.motor_efficiency * (1.0 + rng.uniform(-spread, spread)),
            equivalent_damping=float(rng.uniform(*r.srv02_damping)),
        )
        info["motor_efficiency"] = srv02.motor_efficiency
        info["equivalent_damping"] = srv02.equivalent_damping
        return rolling_resistance, srv02, info
    params = nominal_servo.replace(
        backlash_deg=float(rng.uniform(*r.backlash_deg)),
        deadband_us=float(rng.uniform(*r.deadband_us)),
        speed_deg_per_s=nominal_servo.speed_deg_per_s
        * (1.0 + rng.uniform(-r.speed_fraction, r.speed_fraction)),
        droop_deg_per_m=float(rng.uniform(*r.droop_deg_per_m)),
    )
    info["backlash_deg"] = params.backlash_deg
    info["deadband_us"] = params.deadband_us
    info["speed_deg_per_s"] = params.speed_deg_per_s
    info["droop_deg_per_m"] = params.droop_deg_per_m
    return rolling_resistance, params, info


def sensor_unit_info(unit: Any, *, track: bool, recalibrate: bool) -> dict[str, float]:
    """The drawn sensor units by name (``info["randomization"]``): the track's gain and
    offset, or the Sharp pair's gains, offsets and periods and whether it was recalibrated."""
    if track:
        return {"track_gain": unit.gain, "track_offset_v": unit.offset_v}
    return {
        "sensor_gain_left": unit.gain_left,
        "sensor_gain_right": unit.gain_right,
        "sensor_offset_left_v": unit.offset_left_v,
        "sensor_offset_right_v": unit.offset_right_v,
        "sensor_period_left_s": unit.period_left_s,
        "sensor_period_right_s": unit.period_right_s,
        "recalibrate_sensors": recalibrate,
    }
