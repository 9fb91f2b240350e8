"""The Sharp units' update clocks (controllers/sensor_clock.py), found from reading changes."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_env.rollout import run_episode
from ballbeam_env.sensors import SensorParams
from controllers import make_controller
from controllers.sensor_clock import UpdateClock, window_centres_s

FRAME_S = 0.02
DATASHEET = (38.3e-3 - 9.6e-3, 38.3e-3 + 9.6e-3)


def _changes(phase_s: float, period_s: float, n_frames: int, seen: float, seed: int) -> list:
    """Windows (a, b] of the frames in which an update happened and, with probability ``seen``,
    changed the reading (an update often leaves the code as it was)."""
    rng = np.random.default_rng(seed)
    out = []
    for n in range(1, n_frames):
        a, b = (n - 1) * FRAME_S, n * FRAME_S
        k = math.floor((b - phase_s) / period_s)
        if phase_s + k * period_s > a and rng.random() < seen:
            out.append((a, b))
    return out


@pytest.mark.parametrize(
    ("period_s", "seen"), [(37.5e-3, 0.6), (35.0e-3, 0.3), (29.0e-3, 0.5), (33.1e-3, 0.9)]
)
def test_clock_finds_period_and_phase_from_changes_alone(period_s: float, seen: float) -> None:
    # Over 8 s (170-280 updates, a random share of them seen) the clock pins the period to
    # 0.05 ms and the last update to 3 ms, far finer than the 20 ms frame: the beat of the two
    # periods moves the updates across the frame's windows. (Not for every period: a ratio to
    # the frame of small integers, 30 ms = 3/2 T, repeats the same frames and pins nothing
    # finer than their pattern; and see the alias below.)
    phase_s = 0.0123
    clock = UpdateClock(*DATASHEET)
    for a, b in _changes(phase_s, period_s, 400, seen, seed=3):
        clock.add_change(a, b)
    t = 400 * FRAME_S + 0.011
    last = clock.last_update(t)
    assert last is not None
    update_s, period_est = last
    true_update = phase_s + math.floor((t - phase_s) / period_s) * period_s
    assert period_est == pytest.approx(period_s, abs=5e-5)
    assert update_s == pytest.approx(true_update, abs=3e-3)
    assert clock.restarts == 0


def test_the_frames_alias_is_left_undecided() -> None:
    # P = 44 ms and its alias 1/(1/T − 1/P) = 36.7 ms put updates into nearly the same frames:
    # 8 s of changes do not tell them apart, and the clock says so instead of guessing.
    clock = UpdateClock(*DATASHEET)
    for a, b in _changes(0.0123, 44.0e-3, 400, 0.8, seed=3):
        clock.add_change(a, b)
    periods = sorted(float(p[:, 1].mean()) for p in clock.polygons)
    assert periods == pytest.approx([1.0 / (1.0 / FRAME_S - 1.0 / 44.0e-3), 44.0e-3], abs=5e-5)
    assert clock.last_update(8.011) is None


def test_clock_is_unknown_until_the_changes_decide_it() -> None:
    clock = UpdateClock(*DATASHEET)
    assert clock.last_update(0.0) is None
    clock.add_change(0.0, FRAME_S)  # one change: any phase in the window, any period
    assert clock.last_update(FRAME_S) is None


def test_a_change_no_clock_explains_restarts_the_clock() -> None:
    clock = UpdateClock(*DATASHEET)
    for a, b in _changes(0.005, 37.5e-3, 150, 0.7, seed=1):
        clock.add_change(a, b)
    assert clock.last_update(3.0) is not None
    # A unit of another period from now on (a replaced sensor): the first contradiction
    # restarts the clock, which then finds the new one.
    later = [(a + 3.0, b + 3.0) for a, b in _changes(0.011, 31.3e-3, 400, 0.7, seed=2)]
    for a, b in later:
        clock.add_change(a, b)
    assert clock.restarts >= 1
    assert clock.last_update(11.0)[1] == pytest.approx(31.3e-3, abs=5e-5)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"period_min_s": 0.04, "period_max_s": 0.03}, "period_min_s"),
        ({"period_min_s": 0.0, "period_max_s": 0.03}, "period_min_s"),
        ({"period_min_s": 0.02, "period_max_s": 0.03, "max_hypotheses": 0}, "max_hypotheses"),
    ],
)
def test_bad_clock_arguments_name_the_parameter(kwargs: dict, named: str) -> None:
    with pytest.raises(ValueError, match=named):
        UpdateClock(**kwargs)


def test_window_centres_are_the_middle_conversions_of_each_channel() -> None:
    p = SensorParams()
    left, right = window_centres_s(p)
    assert left == pytest.approx(17.5 * p.sample_spacing_s)
    # The right window's first sample is still a left conversion: its 35 own conversions are
    # samples 37-71, centred on sample 54.
    assert right == pytest.approx(54.0 * p.sample_spacing_s)


def _true_age(env: gymnasium.Env, sensor: int, frame: int) -> float:
    """The age, at the start of frame + 1, of what the sensor holds at frame's window centre."""
    pair = env.unwrapped.sensors
    period, phase = pair.periods_s[sensor], pair.phases_s[sensor]
    centre = window_centres_s(pair.params)[sensor]
    update = phase + math.floor((frame * FRAME_S + centre - phase) / period) * period
    unit = pair.unit_params
    burst = unit.spike_first_delay_s + 0.5 * (unit.spike_count - 1) * unit.spike_interval_s
    content = update - period + burst * period / unit.spike_timing_period_s
    return (frame + 1) * FRAME_S - content


@pytest.mark.parametrize("randomize", [False, True])
def test_controller_knows_each_readings_age(randomize: bool) -> None:
    """``lqr_fast`` (``reading_age="clock"``) gives the near sensor's reading its age to within
    2 ms once its clocks are known, on the nominal units and on drawn ones (periods 28.7-47.9
    ms), where the fixed model takes every reading to be D = 3 frames (60 ms) old; the true ages
    spread over 40-70 ms. An update that falls within the clock's spread of a window's centre
    may be numbered one period off on that frame: at most 2 % of the frames."""
    env = gymnasium.make(
        "BallBeam-v0", reference="square", randomize=randomize, max_episode_steps=1000
    )
    ctrl = make_controller("lqr_fast", env)
    assert ctrl.reading_age == "clock" and ctrl.clocks is not None
    errors, ages = [], []
    frame = 0

    def act(obs: np.ndarray, info: dict) -> np.ndarray:
        # The controller's age of this frame's reading beside the true one.
        nonlocal frame
        action = ctrl.act(obs, info)
        age = ctrl.reading_age_s
        left, right = float(obs[0]) * 1e3, float(obs[1]) * 1e3
        if frame > 250 and age is not None and obs[3] > 0.5 and min(left, right) <= 200.0:
            sensor = 0 if left < right else 1
            true = _true_age(env, sensor, frame)
            errors.append(age - true)
            ages.append(true)
        frame += 1
        return action

    run = run_episode(env, act, seed=5, steps=750)  # ctrl is fresh: reset already
    assert run.steps == 750 and not (run.terminated or run.truncated)
    errors = np.abs(np.asarray(errors))
    assert len(errors) > 250  # known on most frames
    assert np.mean(errors < 2e-3) > 0.98
    assert np.ptp(ages) > 15e-3  # the ages really do vary


def test_reading_age_mean_keeps_the_fixed_delay() -> None:
    env = gymnasium.make("BallBeam-v0")
    ctrl = make_controller("lqr_fast", env, reading_age="mean")
    assert ctrl.clocks is None
    obs, info = env.reset(seed=0)
    ctrl.act(obs, info)
    assert ctrl.reading_age_s is None
    with pytest.raises(ValueError, match="reading_age"):
        make_controller("lqr_fast", env, reading_age="exact")
