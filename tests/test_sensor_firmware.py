"""Tests of the firmware's sensor blocks: tables, mode filter, calibration mapping, validity,
fusion, and the compiled reading against them.

Expected values come from Côrte Real (2021)'s Appendix A listing, with the firmware arithmetic
redone by hand or by a literal float32 transcription here, never from this implementation's own
output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ballbeam_env import sensor_kernel
from ballbeam_env.params import bench_params
from ballbeam_env.sensor_kernel import STATUS_NAMES, read_windows
from ballbeam_env.sensors import (
    MAX_RANGE_MM,
    MID_RANGE_MM,
    MIN_RANGE_MM,
    RANGE_LEVEL_MM,
    SET_RANGE_MM,
    VOLT_LEVEL_CODE,
    SensorPair,
    SensorParams,
    build_range_lut,
    calibrated_range_lut,
    fuse_position,
    fuse_positions,
    mode_filter,
    mode_filter_windows,
    range_from_code,
    ranges_from_codes,
    reading_status,
    readings_valid,
)

BENCH = bench_params("ufpa")
CENTRE_MM = (BENCH.sensor_face_x - BENCH.ball.radius) * 1e3  # 290 mm: face to ball, centred
T_CYCLE = BENCH.control_period
F32 = np.float32


def test_tables_are_the_listings() -> None:
    # Appendix A lines 33–41, retyped from the source.
    assert (MIN_RANGE_MM, SET_RANGE_MM, MID_RANGE_MM, MAX_RANGE_MM) == (65, 200, 290, 320)
    assert RANGE_LEVEL_MM == (320, 290, 260, 230, 200, 170, 140, 110, 100, 90, 80, 75, 70, 65)
    assert VOLT_LEVEL_CODE[0] == (30, 42, 53, 60, 67, 79, 91, 109, 117, 125, 137, 143, 148, 154)
    assert VOLT_LEVEL_CODE[1] == (31, 36, 42, 48, 56, 65, 75, 93, 100, 109, 121, 126, 133, 140)
    # The geometry the firmware assumes (midRange, minRange) is the bench's.
    assert CENTRE_MM == pytest.approx(MID_RANGE_MM)
    assert CENTRE_MM - BENCH.sensed_travel * 1e3 == pytest.approx(MIN_RANGE_MM)


@pytest.mark.parametrize(
    ("window", "expected"),
    [
        ([5, 7, 7, 5], 5),  # tie: 5 is seen first, 7's equal count is not strictly greater
        ([7, 5, 5, 7], 7),
        ([1, 2, 3], 1),  # all counts 1: the first sample
        ([3, 9, 9, 3, 9], 9),  # 9 overtakes with a strictly larger count
        ([0] * 18 + [255] * 18, 0),
        ([255] * 18 + [0] * 18, 255),
        ([42] * 3 + [50] + [42] * 8 + [49] + [42] * 9 + [52] + [42] * 13, 42),  # spiky window
    ],
)
def test_mode_filter_hand_made(window: list[int], expected: int) -> None:
    assert mode_filter(window) == expected
    assert mode_filter(np.asarray(window, dtype=np.uint8)) == expected


def firmware_mode(data: list[int]) -> int:
    """Lines 188–199, transcribed literally."""
    mode_count, mode_value = 0, 0
    for j in range(len(data)):
        count = sum(1 for k in range(len(data)) if data[j] == data[k])
        if count > mode_count:
            mode_count, mode_value = count, data[j]
    return mode_value


@settings(max_examples=150, deadline=None)
@given(st.lists(st.lists(st.integers(0, 5), min_size=36, max_size=36), min_size=1, max_size=4))
def test_mode_filter_matches_listing(windows: list[list[int]]) -> None:
    # A small alphabet makes ties common.
    expected = [firmware_mode(w) for w in windows]
    assert [mode_filter(w) for w in windows] == expected
    assert mode_filter_windows(np.asarray(windows, dtype=np.uint8)).tolist() == expected


@pytest.mark.parametrize("window", [[], [1.5, 2.0], [256, 1], [-1, 3], [[1, 2], [3, 4]]])
def test_mode_filter_bad_input(window: object) -> None:
    with pytest.raises(ValueError, match="window"):
        mode_filter(window)


def test_range_from_code_hand_values() -> None:
    # Clamps (lines 203–207): at or above the table's top code → 65, below its bottom → 320.
    assert range_from_code(154, 0) == MIN_RANGE_MM
    assert range_from_code(255, 0) == MIN_RANGE_MM
    assert range_from_code(140, 1) == MIN_RANGE_MM
    assert range_from_code(29, 0) == MAX_RANGE_MM
    assert range_from_code(0, 1) == MAX_RANGE_MM
    # The table's bottom code is mapped, 1 / (float)(1/320) = 320 exactly in float32.
    assert range_from_code(30, 0) == 320.0
    # Halfway through a zone, linear in 1/d: the harmonic mean of the zone's ends.
    assert range_from_code(36, 0) == pytest.approx(2 * 290 * 320 / (290 + 320), rel=1e-6)
    assert range_from_code(39, 1) == pytest.approx(2 * 290 * 260 / (290 + 260), rel=1e-6)
    # Zone 12 of the left table, 5/6 of the way from 148 (70 mm) to 154 (65 mm).
    inverse = 1 / 70 + 5 / 6 * (1 / 65 - 1 / 70)
    assert range_from_code(153, 0) == pytest.approx(1 / inverse, rel=1e-6)
    # float32, as on the AVR: the 230 mm point comes back as 1/(float)(1/230) = 230.00002.
    float32_230 = float(F32(1) / (F32(1) / F32(230)))
    assert float32_230 != 230.0
    assert range_from_code(60, 0) == float32_230
    assert range_from_code(100, 1) == 100.0


def firmware_range(code: int, volts: list[int], levels: tuple[int, ...]) -> float:
    """Lines 128–133 and 203–211 transcribed literally in float32; NaN = falls through."""
    inv = [F32(1) / F32(r) for r in levels]
    with np.errstate(divide="ignore", invalid="ignore"):
        step = [(inv[j] - inv[j - 1]) / F32(volts[j] - volts[j - 1]) for j in range(1, len(inv))]
    if code >= volts[-1]:
        return float(MIN_RANGE_MM)
    if code < volts[0]:
        return float(MAX_RANGE_MM)
    result = math.nan  # the firmware would keep its previous range[i]
    for j in range(len(levels) - 1):
        if volts[j] <= code < volts[j + 1]:
            result = float(F32(1) / (F32(code - volts[j]) * step[j] + inv[j]))
    return result


def test_lookup_table_matches_listing_on_bench_tables() -> None:
    lut = build_range_lut()
    for sensor in (0, 1):
        expected = [
            firmware_range(c, list(VOLT_LEVEL_CODE[sensor]), RANGE_LEVEL_MM) for c in range(256)
        ]
        assert lut[sensor].tolist() == expected
        assert [range_from_code(c, sensor) for c in range(256)] == expected
        assert ranges_from_codes(np.arange(256), sensor).tolist() == expected
        # Physics: a nearer ball reads a higher code, so range never increases with the code.
        assert np.all(np.diff(lut[sensor]) <= 0)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.integers(0, 255), min_size=len(RANGE_LEVEL_MM), max_size=len(RANGE_LEVEL_MM)))
def test_lookup_table_on_any_table(volts: list[int]) -> None:
    # Non-monotonic tables and equal neighbours included: the vectorised table equals the
    # literal loop (later matching zones win), and no code ever falls through every branch.
    lut = build_range_lut(RANGE_LEVEL_MM, (tuple(volts),))
    expected = [firmware_range(c, volts, RANGE_LEVEL_MM) for c in range(256)]
    assert not any(math.isnan(r) for r in expected)
    np.testing.assert_array_equal(lut[0], np.asarray(expected, dtype=F32))


@pytest.mark.parametrize(("code", "sensor"), [(256, 0), (-1, 1), (3.0, 0), (10, 2), (10, -1)])
def test_range_from_code_bad_input(code: object, sensor: object) -> None:
    with pytest.raises(ValueError, match="code|sensor"):
        range_from_code(code, sensor)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("left", "right", "valid"),
    [
        (65.0, 300.0, False),  # ball at the left sensor
        (300.0, 65.0, False),
        (150.0, 180.0, False),  # both ≤ 200: conflict
        (200.0, 200.0, False),
        (320.0, 320.0, False),  # both blind
        (320.0, 150.0, True),
        (200.0, 250.0, True),
        (290.0, 290.0, True),
    ],
)
def test_readings_valid(left: float, right: float, valid: bool) -> None:
    assert readings_valid(left, right) is valid


def test_fuse_position_hand_values() -> None:
    # Weighted (both > 200): weights (320 − r)/(640 − r0 − r1) = 0.75 and 0.25.
    assert fuse_position(260.0, 300.0) == pytest.approx(0.75 * -0.030 + 0.25 * -0.010, abs=1e-7)
    assert fuse_position(290.0, 290.0) == 0.0
    # One sensor at or below 200: the nearer one alone.
    assert fuse_position(100.0, 320.0) == pytest.approx(-0.190, abs=1e-7)
    assert fuse_position(320.0, 100.0) == pytest.approx(0.190, abs=1e-7)
    assert fuse_position(150.0, 250.0) == pytest.approx(-0.140, abs=1e-7)
    # float32 result, like the AVR.
    assert fuse_position(100.0, 320.0) == float(F32(100.0 - 290.0) / F32(1e3))


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.2249, 0.2249))
def test_fuse_position_recovers_the_geometry(x: float) -> None:
    # Ideal readings of a ball at x (the far sensor clamped at maxRange) fuse back to x: the
    # handover and the weights are consistent with the bench's geometry.
    near_left = CENTRE_MM + x * 1e3
    near_right = CENTRE_MM - x * 1e3
    left, right = min(near_left, MAX_RANGE_MM), min(near_right, MAX_RANGE_MM)
    assert fuse_position(left, right) == pytest.approx(x, abs=2e-6)
    assert fuse_positions(np.array([left]), np.array([right]))[0] == pytest.approx(x, abs=2e-6)


def test_fuse_position_rejects_invalid_pair() -> None:
    with pytest.raises(ValueError, match="valid"):
        fuse_position(320.0, 320.0)
    assert np.isnan(fuse_positions([320.0, 290.0], [320.0, 290.0])[0])


_UNITS_FOR_TABLES = [SensorParams(), SensorParams().randomized(np.random.default_rng(5))]


@settings(max_examples=300, deadline=None)
@given(
    windows=st.lists(
        st.lists(st.integers(0, 255), min_size=36, max_size=36), min_size=2, max_size=2
    ),
    near=st.tuples(st.integers(0, 255), st.integers(0, 255)),
    repeats=st.integers(0, 36),
    table=st.sampled_from([0, 1]),
)
def test_read_windows_equals_the_firmware_functions(
    windows: list[list[int]], near: tuple[int, int], repeats: int, table: int
) -> None:
    # Mostly random windows would always fall into "conflict" or "blind": overwrite the first
    # `repeats` samples of each with a code, so that every status and every fusion branch
    # (weighted, left alone, right alone) occurs.
    raw = np.array(windows, dtype=np.uint8)
    raw[0, :repeats], raw[1, :repeats] = near
    lut = calibrated_range_lut(_UNITS_FOR_TABLES[table])
    left_mm, right_mm, status, xt = read_windows(raw, lut)
    codes = mode_filter_windows(raw)
    expected_left = float(lut[0, codes[0]])
    expected_right = float(lut[1, codes[1]])
    assert (left_mm, right_mm) == (expected_left, expected_right)
    assert STATUS_NAMES[status] == reading_status(expected_left, expected_right)
    if status == 0:
        assert xt == fuse_position(expected_left, expected_right)  # float32, bit for bit
    else:
        assert xt == 0.0
    # The table the env uses for the bench's units is the firmware's own.
    if table == 0:
        assert expected_left == range_from_code(int(codes[0]), 0)


def test_read_windows_constants_are_the_listings() -> None:
    assert (
        sensor_kernel.MIN_RANGE_MM,
        sensor_kernel.SET_RANGE_MM,
        sensor_kernel.MID_RANGE_MM,
        sensor_kernel.MAX_RANGE_MM,
    ) == (MIN_RANGE_MM, SET_RANGE_MM, MID_RANGE_MM, MAX_RANGE_MM)


def test_adc_windows_into_a_buffer_equals_a_fresh_array_and_checks_the_buffer() -> None:
    fresh, buffered = SensorPair(seed=8), SensorPair(seed=8)
    buffer = np.empty((2, 36), dtype=np.uint8)
    for k in range(40):
        t, x = k * T_CYCLE, 0.15 * math.sin(2.0 * k * T_CYCLE)
        expected = fresh.adc_windows(t, x)
        assert buffered.adc_windows(t, x, out=buffer) is buffer
        assert np.array_equal(buffer, expected)
    for bad in (np.empty((2, 35), np.uint8), np.empty((2, 36), np.int32), np.empty((36, 2)).T):
        with pytest.raises(ValueError, match="out must be"):
            buffered.adc_windows(1.0, 0.0, out=bad)
