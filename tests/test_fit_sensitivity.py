"""What a square-wave log can tell: the servo's speed leaves it unchanged (docs/fitting.md)."""

from __future__ import annotations

import numpy as np
import pytest

from ballbeam_apps.fitting.features import FEATURE_NAMES, ROW_NAMES, features, step_rows
from ballbeam_apps.fitting.log import parse_log
from ballbeam_apps.fitting.simulate import FIT_PARAMETERS, bench_from_vector, simulate_log

SPEED = [p.name for p in FIT_PARAMETERS].index("servo.speed_deg_per_s")


@pytest.fixture(scope="module")
def logs() -> dict[float, list[str]]:
    """30 s of the firmware's default square wave (two steps) on the prior's centre, at three
    servo speeds: the prior's lowest, one above the set-point's peak rate, the highest."""
    centre = np.array([0.5 * (p.low + p.high) for p in FIT_PARAMETERS])
    out = {}
    for speed in (FIT_PARAMETERS[SPEED].low, 225.0, FIT_PARAMETERS[SPEED].high):
        values = centre.copy()
        values[SPEED] = speed
        out[speed] = simulate_log(bench_from_vector(values), seed=5, seconds=30.0)
    return out


def test_servo_speed_above_the_set_points_peak_rate_changes_no_report_line(logs) -> None:
    # A step's move of the commanded tilt (Kp · 2 · peak ≈ 7.7°) and the engagement's (≤ 12.3°)
    # never bring the set-point's trapezoid up to 225 °/s here: every line is the same as at
    # 246 °/s. At the prior's lowest speed the slew limit does act (the check can see it).
    low, mid, high = (logs[k] for k in sorted(logs))
    assert len(mid) == len(high) == 1500
    assert mid == high
    assert low != high


def test_step_rows_are_what_the_features_average(logs) -> None:
    log = parse_log("\n".join(next(iter(logs.values()))))
    means, resid, n_plus, n_minus = step_rows(log)
    # 30 s: the first hold starts where the ball was put (not a step), then one step each way
    assert (n_plus, n_minus) == (1, 1)
    assert resid.shape == (2, len(ROW_NAMES)) and np.allclose(resid, 0.0)
    plus, minus = means[: len(ROW_NAMES)], means[len(ROW_NAMES) :]
    x = features(log)
    for j, name in enumerate(ROW_NAMES):
        if f"{name}_mean" not in FEATURE_NAMES:  # a trace: the sensitivity study's only
            assert name.startswith(("x_at_", "theta_at_"))
            continue
        assert x[FEATURE_NAMES.index(f"{name}_mean")] == pytest.approx(0.5 * (plus[j] + minus[j]))
        assert x[FEATURE_NAMES.index(f"{name}_half_diff")] == pytest.approx(
            0.5 * (plus[j] - minus[j])
        )
