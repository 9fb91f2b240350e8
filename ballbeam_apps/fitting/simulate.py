"""Firmware logs made by the simulator: what the fit compares a saved log with.

:data:`FIT_PARAMETERS` lists what ``ballbeam fit`` fits, each with the range it is drawn from
(the prior of the simulation-based fit, and the acceptance test's hidden benches): the servo's
and rolling resistance's ranges are :class:`~ballbeam_env.randomization.Randomization`'s, the
sensor periods :class:`~ballbeam_env.sensors.SensorParams`' datasheet spread; the two that
domain randomisation does not draw (the sensors' noise, the beam's level) have ranges chosen
here, each with its reason. :func:`simulate_log` runs the faithful firmware loop
(:class:`~ballbeam_apps.firmware_drive.FirmwareDrive`) on a bench and returns its report lines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballbeam_apps.firmware_drive import FirmwareDrive, make_twin_env
from ballbeam_env.bench_file import BenchFile, FittedValue
from ballbeam_env.randomization import Randomization
from ballbeam_env.rollout import run_episode
from ballbeam_env.sensors import SensorParams
from ballbeam_env.servo import ServoParams
from controllers.firmware import FirmwareParams

__all__ = ["FIT_PARAMETERS", "FitParameter", "bench_from_vector", "draw_vector", "simulate_log"]

CYCLE_S = 0.020


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter: its bench-file name, its prior range and the range's source."""

    name: str
    low: float
    high: float
    unit: str
    source: str

    @property
    def span(self) -> float:
        return self.high - self.low


def _parameters() -> tuple[FitParameter, ...]:
    r, servo, sensors = Randomization(), ServoParams(), SensorParams()
    speed = servo.speed_deg_per_s
    p_lo = sensors.period_nominal_s - sensors.period_spread_s
    p_hi = sensors.period_nominal_s + sensors.period_spread_s
    near = sensors.crosstalk_near_code
    return (
        FitParameter("servo.deadband_us", *r.deadband_us, "µs", "Randomization.deadband_us"),
        FitParameter("servo.backlash_deg", *r.backlash_deg, "°", "Randomization.backlash_deg"),
        FitParameter(
            "servo.droop_deg_per_m", *r.droop_deg_per_m, "°/m", "Randomization.droop_deg_per_m"
        ),
        FitParameter(
            "servo.speed_deg_per_s",
            speed * (1 - r.speed_fraction),
            speed * (1 + r.speed_fraction),
            "°/s",
            "Randomization.speed_fraction",
        ),
        FitParameter(
            "servo.level_pulse_us",
            servo.level_pulse_us - 10.0,
            servo.level_pulse_us + 10.0,
            "µs",
            "chosen: ±1° of level error (a beam levelled by eye against the firmware's 1860 µs)",
        ),
        FitParameter("sensors.period_left_s", p_lo, p_hi, "s", "SensorParams period spread"),
        FitParameter("sensors.period_right_s", p_lo, p_hi, "s", "SensorParams period spread"),
        FitParameter(
            "sensors.crosstalk_near_code",
            0.5 * near,
            2.0 * near,
            "codes",
            "chosen: half to twice the modelled cross-talk (its far part scales with it)",
        ),
        FitParameter(
            "plant.rolling_resistance",
            *r.rolling_resistance,
            "",
            "Randomization.rolling_resistance",
        ),
    )


FIT_PARAMETERS: tuple[FitParameter, ...] = _parameters()
"""What ``ballbeam fit`` fits, in this order."""


def draw_vector(rng: np.random.Generator) -> np.ndarray:
    """One bench drawn uniformly within :data:`FIT_PARAMETERS`' ranges."""
    return np.array([rng.uniform(p.low, p.high) for p in FIT_PARAMETERS])


def bench_from_vector(
    values: np.ndarray,
    uncertainties: np.ndarray | None = None,
    source: str = "simulated",
    extra: list[dict] | None = None,
) -> BenchFile:
    """A :class:`BenchFile` of these parameter values (the cross-talk's far part scaled too)."""
    params = {}
    nominal = SensorParams()
    for i, p in enumerate(FIT_PARAMETERS):
        u = None if uncertainties is None else float(uncertainties[i])
        params[p.name] = FittedValue(
            float(values[i]), u, source, dict(extra[i]) if extra is not None else {}
        )
        if p.name == "sensors.crosstalk_near_code":
            scale = float(values[i]) / nominal.crosstalk_near_code
            far_u = (
                None if u is None else u * nominal.crosstalk_far_code / nominal.crosstalk_near_code
            )
            params["sensors.crosstalk_far_code"] = FittedValue(
                nominal.crosstalk_far_code * scale,
                far_u,
                source,
                {"note": "scaled with sensors.crosstalk_near_code (one noise scale is fitted)"},
            )
    return BenchFile(params)


def simulate_log(
    bench: BenchFile | None,
    seed: int,
    seconds: float = 60.0,
    firmware: FirmwareParams | None = None,
) -> list[str]:
    """The report lines of ``seconds`` of control on ``bench`` (None: nominal).

    The firmware powers on with the ball at rest at a random place (``seed``), waits its 51
    valid cycles, engages, and reports every cycle; the log is what it prints from then on
    (``seconds`` of it, if the ball stays on).
    """
    env = make_twin_env(bench)
    try:
        drive = FirmwareDrive(env, firmware, record=True)
        steps = int(round(seconds / CYCLE_S)) + drive.loop.params.valid_limit + 1
        run_episode(env, drive, seed=seed, steps=steps, before_act=drive.hold_ball)
        return list(drive.lines[: int(round(seconds / CYCLE_S))])
    finally:
        env.close()
