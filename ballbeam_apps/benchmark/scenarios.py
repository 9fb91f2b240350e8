"""The benchmark's scenarios: a reference, a bench configuration and how each is scored.

The square and sine tests are those of Côrte Real (2021) §5.2 (Figs. 42-43); the others add
random set-points, a tap on the ball at rest, the bench's flaws switched off one at a time and
randomised benches. ``docs/benchmark.md`` says what each scenario and metric means.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = [
    "COMPOUND_VARIANTS",
    "DEFAULT_SCENARIOS",
    "SCENARIOS",
    "SCENARIO_NAMES",
    "Scenario",
    "flaw_variants",
]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One benchmark scenario: a reference, a bench configuration and how to score it."""

    name: str
    title: str
    description: str
    duration: float
    """s, one episode (Côrte Real (2021)'s tests: two square periods or four sine periods, 40 s)."""
    episodes: int
    """Default number of seeds (episodes per controller and variant)."""
    kind: str
    """``"steps"`` (piecewise-constant reference), ``"sine"`` or ``"disturbance"``."""
    reference: str
    reference_kwargs: dict[str, float]
    randomize: bool = False
    variants: bool = False
    """Whether the scenario is the flaw sweep (one variant per flaw switched off)."""
    theory: bool = False
    """Whether the theoretical response of G_mf is scored and plotted beside the runs."""
    plot: bool = True
    video: bool = False
    tap_fraction: float | None = None
    """Disturbance test: the tap comes at this fraction of the duration."""


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "square",
            "Square wave, period 20 s, ±175 mm (Côrte Real (2021) Fig. 42)",
            "the square test of Côrte Real (2021): 2 periods (40 s), ball starting at rest "
            "in the middle",
            40.0,
            3,
            "steps",
            "square",
            {"amplitude": 0.175, "period": 20.0},
            theory=True,
            video=True,
        ),
        Scenario(
            "sine",
            "Sine wave, period 10 s, ±200 mm (Côrte Real (2021) Fig. 43)",
            "the sine test of Côrte Real (2021): 4 periods (40 s), ball starting at rest "
            "in the middle",
            40.0,
            3,
            "sine",
            "sine",
            {"amplitude": 0.200, "period": 10.0},
            theory=True,
            video=True,
        ),
        Scenario(
            "random_steps",
            "Random set-points within ±175 mm, held 3–8 s",
            "random set-points (the episode's seed draws them), 30 s",
            30.0,
            3,
            "steps",
            "random_steps",
            {"amplitude": 0.175, "hold_min": 3.0, "hold_max": 8.0},
            theory=True,
        ),
        Scenario(
            "disturbance",
            "Tap on the ball at rest on +100 mm",
            "ball brought to +100 mm, then at 40 % of the episode a tap (velocity impulse, "
            "--tap-velocity, default -0.3 m/s); 20 s",
            20.0,
            3,
            "disturbance",
            "constant",
            {"value": 0.100},
            video=True,
            tap_fraction=0.4,
        ),
        Scenario(
            "flaws",
            "Square test with one flaw of the bench switched off at a time",
            "the square test with each servo/sensor flaw switched off in turn (and the ideal "
            "servo, the ideal sensor, both): which flaw costs each controller most",
            40.0,
            1,
            "steps",
            "square",
            {"amplitude": 0.175, "period": 20.0},
            variants=True,
            plot=True,
        ),
        Scenario(
            "robust",
            "Square test on randomised benches",
            "the square test on N randomised benches (randomize=True; seed i = bench i)",
            40.0,
            10,
            "steps",
            "square",
            {"amplitude": 0.175, "period": 20.0},
            randomize=True,
        ),
    )
}
SCENARIO_NAMES = tuple(SCENARIOS)
DEFAULT_SCENARIOS = SCENARIO_NAMES


def flaw_variants() -> dict[str, dict[str, Any]]:
    """The flaw sweep's bench variants: name -> environment configuration changes.

    ``nominal`` (every flaw on), then one variant per switch that exists: every boolean field of
    :class:`~ballbeam_env.servo.ServoParams` and :class:`~ballbeam_env.sensors.SensorParams`
    (found by introspection, so a switch added there joins the sweep), the sensors' LED spikes
    (heights 0) and ADC channel-switch lag, and the ideal servo, the ideal sensor and both.
    """
    from ballbeam_env.sensors import SensorParams
    from ballbeam_env.servo import ServoParams

    variants: dict[str, dict[str, Any]] = {"nominal": {}}
    for field in dataclasses.fields(ServoParams):
        if isinstance(getattr(ServoParams(), field.name), bool):
            variants[f"no_{field.name}"] = {"servo_changes": {field.name: False}}
    sensor_defaults = SensorParams()
    for field in dataclasses.fields(SensorParams):
        if isinstance(getattr(sensor_defaults, field.name), bool):
            variants[f"no_{field.name}"] = {"sensor_changes": {field.name: False}}
    if hasattr(sensor_defaults, "spike_height_max_code"):
        variants["no_spikes"] = {
            "sensor_changes": {"spike_height_min_code": 0, "spike_height_max_code": 0}
        }
    if getattr(sensor_defaults, "channel_switch_lag_samples", 0):
        variants["no_adc_channel_lag"] = {"sensor_changes": {"channel_switch_lag_samples": 0}}
    variants["ideal_servo"] = {"servo": "ideal"}
    variants["ideal_sensor"] = {"sensor": "ideal"}
    variants["ideal_both"] = {"servo": "ideal", "sensor": "ideal"}
    return variants


# Variants that switch off more than one flaw: shown, but not ranked as "the costliest flaw".
COMPOUND_VARIANTS = ("ideal_servo", "ideal_sensor", "ideal_both")
