"""Tests of the IR sensor pair: geometry, transfer curve, ADC sampling, randomness.

Expected values come from Côrte Real (2021) (its §2.3.2 measurements) or from the bench
geometry, never from this implementation's own output; the firmware's blocks are tested in
test_sensor_firmware.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ballbeam_env.params import bench_params
from ballbeam_env.sensor_kernel import mean_position
from ballbeam_env.sensors import (
    MIN_RANGE_MM,
    RANGE_LEVEL_MM,
    VOLT_LEVEL_CODE,
    SensorPair,
    SensorParams,
    build_range_lut,
    calibrated_range_lut,
    calibration_codes,
    fuse_positions,
    mode_filter,
    mode_filter_windows,
    range_from_code,
    ranges_from_codes,
    transfer_code,
)

BENCH = bench_params("ufpa")
CENTRE_MM = (BENCH.sensor_face_x - BENCH.ball.radius) * 1e3  # 290 mm: face to ball, centred
T_CYCLE = BENCH.control_period
SAMPLE_S = 104e-6  # Côrte Real (2021) §2.3.2.2.1


def x_for(distance_mm: float, sensor: int) -> float:
    """Ball position putting ``sensor``'s face ``distance_mm`` from the ball's near surface."""
    offset_m = (distance_mm - CENTRE_MM) / 1e3
    return offset_m if sensor == 0 else -offset_m


def still_ball_windows(pair: SensorPair, x: float, n_cycles: int) -> np.ndarray:
    """(n_cycles, 2, 36): a still ball at x sampled every 20 ms from t = 0."""
    return np.stack([pair.adc_windows(k * T_CYCLE, x) for k in range(n_cycles)])


def mm_per_code(distance_mm: float, sensor: int) -> float:
    """One code's worth of distance at a table point, mm: the larger of the moves one code up
    (into the nearer zone) and one code down (into the farther zone), linear in 1/d per zone."""
    levels, codes = RANGE_LEVEL_MM, VOLT_LEVEL_CODE[sensor]
    j = levels.index(distance_mm)
    moves = []
    if j > 0:  # one code down: farther
        inverse_step = (1 / levels[j] - 1 / levels[j - 1]) / (codes[j] - codes[j - 1])
        moves.append(1 / (1 / distance_mm - inverse_step) - distance_mm)
    if j < len(levels) - 1:  # one code up: nearer
        inverse_step = (1 / levels[j + 1] - 1 / levels[j]) / (codes[j + 1] - codes[j])
        moves.append(distance_mm - 1 / (1 / distance_mm + inverse_step))
    return max(moves)


def test_geometry() -> None:
    pair = SensorPair(seed=0)
    assert pair.distances_mm(0.0) == pytest.approx((290.0, 290.0))
    assert pair.distances_mm(-BENCH.sensed_travel) == pytest.approx((65.0, 515.0))
    assert pair.distances_mm(BENCH.sensed_travel) == pytest.approx((515.0, 65.0))
    assert pair.distances_mm(BENCH.end_stop_x) == pytest.approx((580.0, 0.0), abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(-0.29, 0.29))
def test_geometry_property(x: float) -> None:
    left, right = SensorPair(seed=0).distances_mm(x)
    assert left + right == pytest.approx(2 * CENTRE_MM)  # the faces are 610 mm apart less 2R
    assert left - right == pytest.approx(2e3 * x)


@pytest.mark.parametrize("x", [0.2901, -0.2901, 0.31, math.nan, math.inf])
def test_positions_beyond_end_stops_raise(x: float) -> None:
    pair = SensorPair(seed=0)
    with pytest.raises(ValueError, match="x="):
        pair.adc_windows(0.0, x)
    with pytest.raises(ValueError, match="x="):
        pair.distances_mm(x)


def test_positions_beyond_sensed_travel_are_valid() -> None:
    pair = SensorPair(seed=0)
    for k, x in enumerate((0.26, -0.28, BENCH.end_stop_x, -BENCH.end_stop_x)):
        windows = pair.adc_windows(k * T_CYCLE, x)
        assert windows.shape == (2, 36)
        assert windows.dtype == np.uint8


def test_time_going_backwards_raises() -> None:
    pair = SensorPair(seed=0)
    pair.adc_windows(1.0, 0.0)
    pair.adc_windows(1.0, 0.01)  # same instant: allowed
    with pytest.raises(ValueError, match="t="):
        pair.adc_windows(0.98, 0.0)
    pair.reset()
    assert pair.adc_windows(0.0, 0.0).shape == (2, 36)  # after reset time may restart


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("period_left_s", -39.4e-3),
        ("period_right_s", 0.0),
        ("sample_spacing_s", -1e-6),
        ("samples_per_window", 0),
        ("samples_per_window", 36.5),
        ("channel_switch_lag_samples", 2),
        ("spike_count", 0),
        ("spike_height_max_code", 2),  # below the default minimum of 4
        ("spike_height_min_code", -1),
        ("crosstalk_near_code", -0.1),
        ("crosstalk_knee_mm", 0.0),
        ("foldback_peak_mm", 70.0),
        ("foldback_contact_fraction", 1.5),
        ("period_spread_s", 40e-3),
        ("spike_interval_s", 2e-3),  # 32 pulses would outlast the period
        ("gain_left", 0.0),
        ("offset_right_v", math.nan),
        ("crosstalk", "yes"),
    ],
)
def test_invalid_params_name_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        SensorParams(**{name: value})


@pytest.mark.parametrize("sensor", [0, 1])
def test_transfer_through_table_and_datasheet(sensor: int) -> None:
    table = VOLT_LEVEL_CODE[sensor]
    assert transfer_code(np.asarray(RANGE_LEVEL_MM, float), sensor) == pytest.approx(table)
    # Fold-back: the output peaks near 6–7 cm and falls closer in (datasheet Fig. 10).
    distances = np.linspace(0.0, 100.0, 1001)
    peak_mm = distances[np.argmax(transfer_code(distances, sensor))]
    assert 55.0 <= peak_mm <= 70.0
    assert transfer_code(40.0, sensor) < transfer_code(65.0, sensor)
    # Beyond the table: still falling, and at 80 cm inside the datasheet's 0.25–0.55 V.
    far = transfer_code(np.linspace(320.0, 800.0, 49), sensor)
    assert np.all(np.diff(far) < 0)
    assert 0.25 / (5 / 256) <= far[-1] <= 0.55 / (5 / 256)


@pytest.mark.parametrize("sensor", [0, 1])
@pytest.mark.parametrize("crosstalk", [False, True])
def test_still_ball_at_table_distances(sensor: int, crosstalk: bool) -> None:
    params = SensorParams(crosstalk=crosstalk)
    for j, distance_mm in enumerate(RANGE_LEVEL_MM):
        pair = SensorPair(params, seed=100 + j)
        windows = still_ball_windows(pair, x_for(distance_mm, sensor), 10)[:, sensor]
        modes = mode_filter_windows(windows)
        table_code = VOLT_LEVEL_CODE[sensor][j]
        assert np.all(np.abs(modes - table_code) <= 2), (distance_mm, modes)
        typical = int(np.median(modes))
        assert abs(range_from_code(typical, sensor) - distance_mm) <= mm_per_code(
            distance_mm, sensor
        ), distance_mm


def test_ideal_codes_are_the_table() -> None:
    pair = SensorPair(seed=0)
    for sensor in (0, 1):
        for j, distance_mm in enumerate(RANGE_LEVEL_MM):
            codes = pair.ideal_codes(x_for(distance_mm, sensor))
            assert codes[sensor] == VOLT_LEVEL_CODE[sensor][j]
    assert pair.ideal_windows(0.0).shape == (2, 36)


@pytest.mark.parametrize("sensor", [0, 1])
def test_fold_back_near_sensor_reads_lower_at_40_than_at_65(sensor: int) -> None:
    params = SensorParams(crosstalk=False)
    mode_40 = mode_filter(
        still_ball_windows(SensorPair(params, 1), x_for(40, sensor), 3)[-1, sensor]
    )
    mode_65 = mode_filter(
        still_ball_windows(SensorPair(params, 1), x_for(65, sensor), 3)[-1, sensor]
    )
    assert mode_40 < mode_65
    # ... so the firmware takes the too-close ball for a farther one (a valid-looking reading).
    assert range_from_code(mode_40, sensor) > MIN_RANGE_MM


def test_right_window_starts_with_a_left_conversion() -> None:
    # x = −0.1: left at 190 mm (≈ 71 codes), right at 390 mm (≈ 26 codes): far apart.
    for lag, expect_left in ((1, True), (0, False)):
        pair = SensorPair(SensorParams(crosstalk=False, channel_switch_lag_samples=lag), seed=2)
        windows = still_ball_windows(pair, -0.1, 50)
        left_code, right_code = pair.ideal_codes(-0.1)
        spike_max = pair.unit_params.spike_height_max_code
        first = windows[:, 1, 0].astype(int)
        rest = windows[:, 1, 1:].astype(int)
        assert np.all((rest >= right_code) & (rest <= right_code + spike_max))
        held = left_code if expect_left else right_code
        assert np.all((first >= held) & (first <= held + spike_max))


@pytest.mark.parametrize(("sensor", "period_s"), [(0, 39.4e-3), (1, 37.5e-3)])
def test_sample_and_hold_rate(sensor: int, period_s: float) -> None:
    # Ball moving 0.1 m/s toward the far end from 70 to 170 mm: ≥ 1.3 codes per update, so
    # every update changes the mode; the mode must change at the sensor's rate, not the
    # 50 Hz of the windows.
    pair = SensorPair(SensorParams(crosstalk=False), seed=5)
    n_cycles = 50
    t = np.arange(n_cycles) * T_CYCLE
    distances = 70.0 + 100.0 * t
    modes = np.array(
        [
            mode_filter(pair.adc_windows(tk, x_for(d, sensor))[sensor])
            for tk, d in zip(t, distances, strict=True)
        ]
    )
    changes = np.flatnonzero(np.diff(modes) != 0) + 1
    assert 1.0 / period_s - 2 <= len(changes) <= 1.0 / period_s + 2  # ≈ 25 (left), 27 (right)
    assert len(changes) < 0.6 * n_cycles
    estimated_s = (t[changes[-1]] - t[changes[0]]) / (len(changes) - 1)
    assert estimated_s == pytest.approx(period_s, abs=1.0e-3)


@pytest.mark.parametrize("seed", range(6))
def test_a_reading_is_about_one_period_old(seed: int) -> None:
    # The ball jumps (two calls 1 µs apart) at t = 0.5 s; the new distance shows in full only
    # once a whole measurement burst has happened after the jump: no earlier than one period
    # less the quiet time before the burst, no later than two periods (plus a window).
    pair = SensorPair(SensorParams(crosstalk=False), seed=seed)
    x_before, x_after, t_jump = x_for(100.0, 0), x_for(150.0, 0), 0.5
    times = np.arange(0.0, 0.5, T_CYCLE)
    for tk in times:
        assert mode_filter(pair.adc_windows(tk, x_before)[0]) == VOLT_LEVEL_CODE[0][8]
    pair.adc_windows(t_jump - 1e-6, x_before)
    new_code = pair.ideal_codes(x_after)[0]
    tk = t_jump
    while mode_filter(pair.adc_windows(tk, x_after)[0]) != new_code:
        tk += T_CYCLE
        assert tk < 1.0
    delay_s = tk - t_jump
    period_s, quiet_s = 39.4e-3, 52 * SAMPLE_S * 39.4 / 37.5
    assert period_s - quiet_s - T_CYCLE <= delay_s <= 2 * period_s + T_CYCLE


def noise_phase_windows(pair: SensorPair, sensor: int, windows: np.ndarray):
    """Split a still ball's windows of one sensor by where they fall in its own cycle, from the
    source's Fig. 12 timing: 51 quiet samples after an update, then pulses at 52 + 9 m samples
    (m = 0 … 31, timing scaled by the sensor's period over Fig. 12's 37.5 ms)."""
    scale = pair.periods_s[sensor] / 37.5e-3
    first_pulse_s, last_pulse_s = 52 * SAMPLE_S * scale, (52 + 31 * 9) * SAMPLE_S * scale
    first_index = 0 if sensor == 0 else 1  # the right window's sample 0 is a left conversion
    noisy, quiet = [], []
    for k, window in enumerate(windows):
        start_s = k * T_CYCLE + (first_index + 36 * sensor) * SAMPLE_S
        end_s = start_s + (35 - first_index) * SAMPLE_S
        since_s = (start_s - pair.phases_s[sensor]) % pair.periods_s[sensor]
        span = (since_s, since_s + end_s - start_s)
        if first_pulse_s <= span[0] and span[1] <= last_pulse_s:
            noisy.append(window[first_index:])
        elif span[1] < first_pulse_s - SAMPLE_S:
            quiet.append(window[first_index:])
    return np.asarray(noisy, dtype=int), np.asarray(quiet, dtype=int)


@pytest.mark.parametrize("sensor", [0, 1])
def test_spikes(sensor: int) -> None:
    pair = SensorPair(SensorParams(crosstalk=False), seed=11)
    x = x_for(140.0, sensor)
    held = VOLT_LEVEL_CODE[sensor][6]  # the 140 mm code
    windows = still_ball_windows(pair, x, 400)[:, sensor]
    assert np.all(mode_filter_windows(windows) == held)  # the mode ignores the spikes
    noisy, quiet = noise_phase_windows(pair, sensor, windows)
    assert len(noisy) > 100 and len(quiet) >= 10
    spikes = noisy - held
    n_spikes = (spikes != 0).sum(axis=1)
    assert np.mean(n_spikes >= 3) > 0.9  # 35 samples at one spike per ≈ 9: 3–4 each
    assert np.all(spikes[spikes != 0] >= 3)  # upward, at least 3 codes
    for row in spikes:  # one per ≈ 9 samples (9.5 on the left's slower clock)
        gaps = np.diff(np.flatnonzero(row))
        assert np.all((gaps >= 9) & (gaps <= 10))
    assert np.all(noisy.mean(axis=1) - held >= 3 * 3 / 36)  # the mean is biased
    assert np.all(quiet == held)  # the quiet phase is clean


def test_crosstalk_spread_grows_with_distance() -> None:
    def spread(distance_mm: float, crosstalk: bool) -> float:
        pair = SensorPair(SensorParams(crosstalk=crosstalk), seed=21)
        windows = still_ball_windows(pair, x_for(distance_mm, 0), 250)[:, 0]
        return float(np.std(mode_filter_windows(windows)))

    near, far = spread(150.0, True), spread(400.0, True)
    assert far > 2 * near  # a constant code-domain scatter would give a ratio near 1
    assert far >= 1.0  # "degraded" beyond 350 mm: over a code of scatter
    assert spread(150.0, False) == spread(400.0, False) == 0.0


def moving_run(pair: SensorPair, n_cycles: int = 100) -> np.ndarray:
    return np.stack(
        [pair.adc_windows(k * T_CYCLE, 0.2 * math.sin(0.5 * k * T_CYCLE)) for k in range(n_cycles)]
    )


def test_determinism_by_seed() -> None:
    first = moving_run(SensorPair(seed=7))
    assert np.array_equal(first, moving_run(SensorPair(seed=7)))
    assert not np.array_equal(first, moving_run(SensorPair(seed=8)))
    pair = SensorPair(seed=99)
    moving_run(pair)
    pair.reset(seed=7)
    assert np.array_equal(first, moving_run(pair))
    phases = pair.phases_s
    pair.reset()  # a new episode: new phases from the same stream
    assert pair.phases_s != phases


def test_draws_do_not_depend_on_how_often_windows_are_read() -> None:
    # A ball moving linearly: reading the windows in between leaves later windows unchanged.
    sparse, dense = SensorPair(seed=3), SensorPair(seed=3)
    sparse.adc_windows(0.0, -0.1)
    dense.adc_windows(0.0, -0.1)
    for k in range(1, 25):
        dense.adc_windows(k * T_CYCLE, -0.1 + 0.2 * k * T_CYCLE / 0.5)
    assert np.array_equal(sparse.adc_windows(0.5, 0.1), dense.adc_windows(0.5, 0.1))


def test_unit_spread() -> None:
    rng = np.random.default_rng(0)
    draws = [SensorParams().randomized(rng) for _ in range(300)]
    gains = np.array([[d.gain_left, d.gain_right] for d in draws])
    offsets = np.array([[d.offset_left_v, d.offset_right_v] for d in draws])
    periods = np.array([d.periods_s for d in draws])
    # Datasheet: ΔVo 1.65–2.15 V around 1.9 V; Vo(80 cm) 0.25–0.55 V; 38.3 ± 9.6 ms.
    assert np.all(np.abs(gains - 1) <= 0.25 / 1.9) and np.ptp(gains) > 0.2
    assert np.all(np.abs(offsets) <= 0.15) and np.ptp(offsets) > 0.25
    assert np.all(np.abs(periods - 38.3e-3) <= 9.6e-3) and np.ptp(periods) > 15e-3
    # Off by default; on, the drawn units are used and reported.
    assert SensorPair(seed=1).unit_params == SensorParams()
    pair = SensorPair(seed=1, randomize=True)
    assert pair.unit_params != SensorParams()
    assert pair.periods_s == pair.unit_params.periods_s
    codes = pair.ideal_codes(0.0)
    assert np.array_equal(
        codes, np.floor([pair.transfer_code(290.0, s) + 0.5 for s in (0, 1)]).ravel()
    )


def test_the_bench_units_recalibrated_give_the_firmware_table_bit_for_bit() -> None:
    # the calibration procedure of Côrte Real (2021) on the bench's own sensors records the
    # listing's voltLevel table, so the recalibrated mapping is the firmware's, to the bit.
    assert calibration_codes(SensorParams()) == VOLT_LEVEL_CODE
    firmware = build_range_lut()
    for lut in (
        calibrated_range_lut(SensorParams()),
        calibrated_range_lut(SensorParams(crosstalk=False, foldback_peak_mm=55.0)),
        SensorPair(seed=1).range_lut,
        SensorPair(seed=1, recalibrate=False).range_lut,
    ):
        assert lut.shape == (2, 256) and lut.dtype == np.float32
        assert lut.tobytes() == firmware.tobytes()
        assert not lut.flags.writeable
    for sensor in (0, 1):
        assert SensorPair(seed=1).range_lut[sensor].tolist() == [
            range_from_code(c, sensor) for c in range(256)
        ]


@pytest.mark.parametrize("seed", range(8))
def test_a_recalibrated_unit_reads_its_calibration_distances(seed: int) -> None:
    pair = SensorPair(seed=seed, randomize=True)
    unit = pair.unit_params
    assert (unit.gain_left, unit.offset_left_v) != (1.0, 0.0)
    fixed = SensorPair(seed=seed, randomize=True, recalibrate=False)
    assert fixed.unit_params == unit  # same draw, the listing's table
    assert fixed.range_lut.tobytes() == build_range_lut().tobytes()
    miscalibration_mm = 0.0
    for sensor in (0, 1):
        for j, distance_mm in enumerate(RANGE_LEVEL_MM):
            # The code this unit holds for a still ball there (no noise, on the 19.5 mV steps).
            code = int(pair.ideal_codes(x_for(distance_mm, sensor))[sensor])
            assert code == calibration_codes(unit)[sensor][j]
            # The recalibrated firmware maps it back to the distance (float32 1/(1/d)) ...
            assert pair.range_lut[sensor, code] == pytest.approx(distance_mm, rel=1e-6)
            # ... and the listing's table, on this unit, generally does not.
            miscalibration_mm = max(
                miscalibration_mm, abs(range_from_code(code, sensor) - distance_mm)
            )
    # Gain ±13 %, offset ±0.15 V = ±7.7 codes: several mm wrong at least one table point.
    assert miscalibration_mm > 3.0
    # The switch is read at each reset.
    pair.recalibrate = False
    pair.reset()
    assert pair.range_lut.tobytes() == build_range_lut().tobytes()
    pair.recalibrate = True
    pair.reset()
    assert pair.range_lut.tobytes() == calibrated_range_lut(pair.unit_params).tobytes()
    with pytest.raises(ValueError, match="recalibrate"):
        SensorPair(recalibrate="yes")  # type: ignore[arg-type]


def test_raw_trace_matches_fig12_timing() -> None:
    # Côrte Real (2021) §2.3.2.2.1 (right sensor): update at sample 135, quiet to 186, 32 pulses
    # from 187 to 466 one per 9 samples, quiet from 471 until the next update at 496.
    pair = SensorPair(SensorParams(crosstalk=False), seed=4)
    period, phase = pair.periods_s[1], pair.phases_s[1]
    update_s = phase + math.ceil((0.1 - phase) / period) * period
    t0 = update_s - (135 - 0.5) * SAMPLE_S  # an update half a sample after sample 134
    x = x_for(140.0, 1)
    pair.adc_windows(0.0, x)
    trace = pair.raw_samples(t0, x, 1, 640).astype(int)
    held = VOLT_LEVEL_CODE[1][6]
    spikes = np.flatnonzero(trace != held)
    in_burst = spikes[(spikes >= 135) & (spikes < 496)]
    assert len(in_burst) == 32
    assert in_burst[0] == 187 and in_burst[-1] == 466
    assert np.all(np.diff(in_burst) == 9)
    assert np.all(trace[135:187] == held) and np.all(trace[467:496] == held)


def test_reading_changes_only_in_frames_where_its_sensor_updated() -> None:
    # A Sharp unit holds its output between updates (datasheet timing chart, Côrte Real (2021) Fig.
    # 13), and the mode filter removes the LED spikes, so a sensor's filtered code can change from
    # one 20 ms frame to the next only if an update fell between the two windows' centres
    # (ball moving: updates that do not change the code are common at long range).
    pair = SensorPair(seed=7)
    params = pair.params
    frame_s, n_frames = 0.02, 400
    centre_s = (
        0.5 * (params.samples_per_window - 1) * params.sample_spacing_s,
        1.5 * params.samples_per_window * params.sample_spacing_s,
    )
    times = np.arange(n_frames) * frame_s
    x = 0.18 * np.sin(2 * np.pi * times / 4.0)  # 4 s sweeps over most of the travel
    codes = np.array(
        [mode_filter_windows(pair.adc_windows(t, xi)) for t, xi in zip(times, x, strict=True)]
    )
    for sensor in (0, 1):
        period, phase = pair.periods_s[sensor], pair.phases_s[sensor]
        update = np.floor((times + centre_s[sensor] - phase) / period)
        updated = np.diff(update) > 0
        changed = np.diff(codes[:, sensor]) != 0
        assert changed.sum() > 50  # the test sees many changes
        assert not np.any(changed & ~updated)
        assert updated.sum() == pytest.approx((n_frames - 1) * frame_s / period, abs=1.0)


def test_fused_reading_is_noisiest_near_the_centre() -> None:
    # Côrte Real (2021) §4.3.2.1, §5.2.1: the position is least certain in the central region (both
    # sensors at mid range, weighted handover, cross-talk), best close to a sensor.
    def spread_mm(x: float) -> float:
        pair = SensorPair(seed=31)
        modes = mode_filter_windows(still_ball_windows(pair, x, 300))
        xt = fuse_positions(ranges_from_codes(modes[:, 0], 0), ranges_from_codes(modes[:, 1], 1))
        assert not np.isnan(xt).any()
        return float(np.std(xt)) * 1e3

    centre = min(spread_mm(x) for x in (-0.03, 0.0, 0.03))
    assert centre > 2 * max(spread_mm(-0.2), spread_mm(0.2))


def test_mean_position_equals_interpolating_every_pulse() -> None:
    pair = SensorPair(seed=3)
    rng = np.random.default_rng(0)
    t = 0.0
    for _ in range(300):
        pair._record(t, 0.2 * math.sin(3.0 * t))
        t += 0.02
        n = pair._n_hist
        for _ in range(3):
            first = t - rng.uniform(0.0, 0.09)
            interval = rng.uniform(1e-5, 3e-4)
            count = int(rng.integers(1, 40))
            pulses = first + np.arange(count) * interval
            expected = np.interp(pulses, pair._hist_t[:n], pair._hist_x[:n]).mean()
            # Closed form per straight segment: equal up to float rounding (1e-12 m).
            mean = mean_position(pair._hist_t, pair._hist_x, n, first, interval, count)
            assert mean == pytest.approx(expected, abs=1e-12)
