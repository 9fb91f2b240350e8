"""The Sharp pair's hot path, compiled (numba): the raw ADC samples, and the firmware's reading.

:func:`fill_samples` generates a cycle's raw conversions for :meth:`SensorPair.adc_windows
<ballbeam_env.sensors.SensorPair.adc_windows>` (held output levels, LED spikes, the transfer
curve, cross-talk, faults): :mod:`ballbeam_env.sensors` documents the model and owns its
state and random draws; this module only computes. About 1–2 µs a cycle instead of ~20 µs in
Python.

:func:`read_windows` does what the Arduino does with a 20 ms cycle's samples (the listing of
Côrte Real (2021), lines 186–250): the mode filter of each window with its tie rule, the calibration
lookup ``range[i]``, the validity test and the fused position ``xt``, in float32 as the AVR holds
them. :mod:`ballbeam_env.sensors` has the same steps as separate, vectorised, validated
public functions (``mode_filter_windows``, ``range_from_code``, ``reading_status``,
``fuse_position``); the tests check this kernel against them. It exists because the separate
calls cost about 15 µs per frame in Python, this one about 1 µs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["STATUS_NAMES", "fill_samples", "mean_position", "modes", "read_windows"]

STATUS_NAMES = ("ok", "too_close", "conflict", "blind")
"""``read_windows``' status codes 0–3, named as :func:`ballbeam_env.sensors.reading_status`."""

# The listing's constants (sensors/firmware.py holds the documented originals; a test checks these).
MIN_RANGE_MM = 65
SET_RANGE_MM = 200
MID_RANGE_MM = 290
MAX_RANGE_MM = 320


@njit(cache=True)
def _mode(windows: np.ndarray, row: int) -> int:
    # Lines 188–199: the first sample, in sample order, whose value's count is strictly the
    # largest so far, i.e. the first sample with the largest count.
    counts = np.zeros(256, dtype=np.int32)
    n = windows.shape[1]
    for j in range(n):
        counts[windows[row, j]] += 1
    best_code = windows[row, 0]
    best_count = counts[best_code]
    for j in range(1, n):
        code = windows[row, j]
        if counts[code] > best_count:
            best_code, best_count = code, counts[code]
    return best_code


@njit(cache=True)
def modes(rows: np.ndarray) -> np.ndarray:
    """The firmware's mode of each row of a (rows, n ≥ 1) array of codes 0–255 (validated by
    the caller: ``sensors.mode_filter_windows``)."""
    out = np.empty(rows.shape[0], dtype=np.intp)
    for r in range(rows.shape[0]):
        out[r] = _mode(rows, r)
    return out


@njit(cache=True)
def read_windows(windows: np.ndarray, lut: np.ndarray) -> tuple[float, float, int, float]:
    """Mode filter, calibration, validity and fusion of one cycle.

    Parameters
    ----------
    windows : numpy.ndarray of uint8, shape (2, n)
        The left and right windows of ADCH codes, in sample order.
    lut : numpy.ndarray of float32, shape (2, 256)
        ``range[i]`` for each mode code, mm (``SensorPair.range_lut``).

    Returns
    -------
    (range_left_mm, range_right_mm, status, xt)
        The two readings, mm (float32 values); the status (0 = ok, then ``STATUS_NAMES``:
        the first of lines 216–219 that drops control); ``xt``, m (float32), 0 unless ok.
    """
    left = lut[0, _mode(windows, 0)]
    right = lut[1, _mode(windows, 1)]
    if left == MIN_RANGE_MM or right == MIN_RANGE_MM:
        return left, right, 1, 0.0
    if left <= SET_RANGE_MM and right <= SET_RANGE_MM:
        return left, right, 2, 0.0
    if left == MAX_RANGE_MM and right == MAX_RANGE_MM:
        return left, right, 3, 0.0
    max_range = np.float32(MAX_RANGE_MM)
    mid_range = np.float32(MID_RANGE_MM)
    thousand = np.float32(1e3)
    if left > SET_RANGE_MM and right > SET_RANGE_MM:
        # Lines 239–242, one float32 rounding per C operation, in the listing's order.
        denominator = (np.float32(2 * MAX_RANGE_MM) - left) - right
        weight_left = (max_range - left) / denominator
        weight_right = (max_range - right) / denominator
        term_left = ((left - mid_range) * weight_left) / thousand
        term_right = (-(right - mid_range) * weight_right) / thousand
        xt = term_left + term_right
    elif left < right:
        xt = (left - mid_range) / thousand  # line 245: the left sensor alone
    else:
        xt = (mid_range - right) / thousand  # line 247: the right sensor alone
    return left, right, 0, xt


# --- the pair's raw samples (SensorPair.adc_windows) ----------------------------------------------
# The scalar parameters of a SensorPair episode, one float64 vector (SensorPair._kernel_params);
# per sensor s the index is FIELD + s * PER_SENSOR.
SPACING_S = 0
"""s between conversions."""
CENTRE_RANGE_M = 1
"""m: face to the ball's near surface with the ball centred."""
CROSSTALK = 2
"""1.0: cross-talk noise on."""
CROSSTALK_NEAR = 3
CROSSTALK_FAR = 4
CROSSTALK_KNEE_MM = 5
CROSSTALK_EXPONENT = 6
SPIKE_COUNT = 7
"""LED pulses per burst (an integer)."""
PER_SENSOR_START = 8
PERIOD_S, PHASE_S, SPIKE_DELAY_S, SPIKE_INTERVAL_S = 0, 1, 2, 3
PEAK_MM, CONTACT_FRACTION, PEAK_CODE, PIVOT_CODE, GAIN, OFFSET_CODE = 4, 5, 6, 7, 8, 9
FAULT_KIND, FAULT_SINCE_S, FAULT_DISTANCE_MM, FAULT_FROZEN_UPDATE = 10, 11, 12, 13
"""FAULT_KIND: 0 none, 1 stuck (no update after FAULT_FROZEN_UPDATE), 2 obstructed (an object
at FAULT_DISTANCE_MM from FAULT_SINCE_S on)."""
PER_SENSOR = 14
N_PARAMS = PER_SENSOR_START + 2 * PER_SENSOR
NO_FAULT, STUCK, OBSTRUCTED = 0, 1, 2

NO_UPDATE = -(2**62)
"""An empty held-output slot or draw block (no real update index comes near it)."""
# held[s, slot] = (update index k, level code, spike heights...); slot 1 the newest.
HELD_K, HELD_LEVEL, HELD_HEIGHTS = 0, 1, 2


@njit(cache=True)
def _first_pulse_at_or_after(t: float, first_s: float, interval_s: float, count: int) -> int:
    """Index (0 … count) of the first of ``count`` pulses ``first_s + m × interval_s`` at or
    after time t."""
    return min(max(int(np.ceil((t - first_s) / interval_s)), 0), count)


@njit(cache=True)
def mean_position(
    hist_t: np.ndarray, hist_x: np.ndarray, n: int, first_s: float, interval_s: float, count: int
) -> float:
    """The mean of the (linearly interpolated) position history ``hist_t[:n], hist_x[:n]`` at
    the ``count`` instants ``first_s + m × interval_s``, m.

    Between two recorded points the history is a straight line, so the pulses that fall in one
    segment add up in closed form (their count and the sum of their times): this equals
    ``np.interp(pulses, t, x).mean()`` to rounding, without an array per update. Outside the
    history the first or last position holds, as ``np.interp`` clamps.
    """
    # The burst lies within the lookback, at the end of the history: a few points suffice.
    lo = max(n - 8, 0)
    while lo > 0 and hist_t[lo] > first_s:
        lo -= 8 if lo >= 8 else lo
    last = n - 1
    # Pulses before the first point and from the last point on read those points.
    before = _first_pulse_at_or_after(hist_t[lo], first_s, interval_s, count)
    after = _first_pulse_at_or_after(hist_t[last], first_s, interval_s, count)
    total = before * hist_x[lo] + (count - after) * hist_x[last]
    m = before
    j = lo  # the last point at or before first_s (bisect_right − 1), at least lo
    while j + 1 < n and hist_t[j + 1] <= first_s:
        j += 1
    while m < after:
        end = _first_pulse_at_or_after(hist_t[j + 1], first_s, interval_s, count)
        if end > m:  # pulses m … end − 1 lie on the straight segment [t_j, t_j+1)
            pulses = end - m
            t_sum = pulses * first_s + interval_s * 0.5 * (m + end - 1) * pulses
            slope = (hist_x[j + 1] - hist_x[j]) / (hist_t[j + 1] - hist_t[j])
            total += pulses * hist_x[j] + slope * (t_sum - pulses * hist_t[j])
            m = end
        j += 1
    return total / count


@njit(cache=True)
def _code(p: np.ndarray, knots: np.ndarray, s: int, distance_mm: float) -> float:
    """The unit's continuous output for one distance (``_TransferCurve.code``, scalar)."""
    q = PER_SENSOR_START + s * PER_SENSOR
    peak_mm = p[q + PEAK_MM]
    if distance_mm < peak_mm:  # the fold-back: a linear fall in distance
        fraction = p[q + CONTACT_FRACTION]
        code = p[q + PEAK_CODE] * (fraction + (1.0 - fraction) * distance_mm / peak_mm)
    else:  # np.interp in u = 1/d through the knots, clamped at both ends
        u = 1.0 / distance_mm
        us, codes = knots[s, 0], knots[s, 1]
        if u <= us[0]:
            code = codes[0]
        elif u >= us[us.size - 1]:
            code = codes[codes.size - 1]
        else:
            j = 0
            while us[j + 1] <= u:
                j += 1
            code = (codes[j + 1] - codes[j]) / (us[j + 1] - us[j]) * (u - us[j]) + codes[j]
    pivot = p[q + PIVOT_CODE]
    return pivot + p[q + GAIN] * (code - pivot) + p[q + OFFSET_CODE]


@njit(cache=True)
def _measure(
    p: np.ndarray, knots: np.ndarray, history: tuple, s: int, k: int, normal: float
) -> int:
    """The output level of update k of sensor s: the mean distance over the LED pulses of the
    burst after update k − 1, through the transfer curve, cross-talk and the 19.5 mV steps."""
    q = PER_SENSOR_START + s * PER_SENSOR
    first_s = p[q + PHASE_S] + (k - 1) * p[q + PERIOD_S]
    first_s += p[q + SPIKE_DELAY_S]  # the burst's first LED pulse
    count = int(p[SPIKE_COUNT])
    hist_t, hist_x, n_hist = history
    x_mean = mean_position(hist_t, hist_x, n_hist, first_s, p[q + SPIKE_INTERVAL_S], count)
    if s == 0:
        distance_mm = (p[CENTRE_RANGE_M] + x_mean) * 1e3
    else:
        distance_mm = (p[CENTRE_RANGE_M] - x_mean) * 1e3
    if p[q + FAULT_KIND] == OBSTRUCTED and first_s >= p[q + FAULT_SINCE_S]:
        distance_mm = min(distance_mm, p[q + FAULT_DISTANCE_MM])
    code = _code(p, knots, s, distance_mm)
    if p[CROSSTALK] != 0.0:
        sigma_code = (
            p[CROSSTALK_NEAR]
            + p[CROSSTALK_FAR] * (distance_mm / p[CROSSTALK_KNEE_MM]) ** p[CROSSTALK_EXPONENT]
        )
        code += sigma_code * normal
    return min(max(int(np.floor(code + 0.5)), 0), 255)


@njit(cache=True)
def _held_slot(
    p: np.ndarray, knots: np.ndarray, history: tuple, state: tuple, s: int, k: int
) -> int:
    """The held slot (0 or 1) of update k of sensor s, measured now if it is not held; −1 when
    its random draws are not in the sensor's current block (the caller draws, then retries)."""
    held, draw_base, normals, heights = state
    for slot in range(2):
        if held[s, slot, HELD_K] == k:
            return slot
    base = draw_base[s]
    if base == NO_UPDATE or k < base or k >= base + normals.shape[1]:
        return -1
    index = k - base
    level = _measure(p, knots, history, s, k, normals[s, index])
    newest = held[s, 1, HELD_K]
    if newest == NO_UPDATE or k > newest:
        held[s, 0, :] = held[s, 1, :]
        slot = 1
    else:  # an older update than both held ones (only right after a reset)
        slot = 0
    held[s, slot, HELD_K] = k
    held[s, slot, HELD_LEVEL] = level
    held[s, slot, HELD_HEIGHTS:] = heights[s, index]
    return slot


@njit(cache=True)
def fill_samples(
    out: np.ndarray,
    t: float,
    runs: np.ndarray,
    p: np.ndarray,
    knots: np.ndarray,
    history: tuple,
    state: tuple,
) -> tuple[int, int]:
    """Fill ``out`` (uint8, flat) with the conversions of ``runs`` from cycle start t, s.

    ``p`` holds the pair's scalars (the layout above), ``knots[s] = (u, code)`` each sensor's
    transfer-curve knots, ``history = (hist_t, hist_x, n)`` the ball's recorded positions and
    ``state = (held, draw_base, normals, heights)`` the held outputs (updated here) and the
    sensors' current blocks of random draws (SensorPair._draws).

    ``runs[r] = (sensor, first index in out, count, offset of its first sample after t, s)``:
    uniform runs of one channel, each filled with the held level by slices, then its LED
    spikes one by one (a 36-sample window holds at most five). Each sample reads the level the
    sensor holds at that instant (its update one period behind the ball), plus a spike when
    one of its LED pulses falls on the sample.

    Returns
    -------
    (sensor, k)
        (−1, 0) when ``out`` is complete; otherwise update k of that sensor needs its random
        draws (``out`` is then incomplete; draw them and call again: the updates measured so
        far are held, so a second pass repeats nothing).
    """
    held = state[0]
    spacing = p[SPACING_S]
    last_pulse = int(p[SPIKE_COUNT]) - 1
    for r in range(runs.shape[0]):
        s = int(runs[r, 0])
        start, count = int(runs[r, 1]), int(runs[r, 2])
        first_s = t + runs[r, 3]
        q = PER_SENSOR_START + s * PER_SENSOR
        period, phase = p[q + PERIOD_S], p[q + PHASE_S]
        delay, interval = p[q + SPIKE_DELAY_S], p[q + SPIKE_INTERVAL_S]
        stuck = p[q + FAULT_KIND] == STUCK
        frozen = int(p[q + FAULT_FROZEN_UPDATE])
        k = int(np.floor((first_s - phase) / period))
        k_last = int(np.floor((first_s + (count - 1) * spacing - phase) / period))
        lo = 0
        while True:
            update_s = phase + k * period
            if k < k_last:  # first sample at or after the next update
                hi = min(max(int(np.ceil((update_s + period - first_s) / spacing)), lo), count)
            else:
                hi = count
            # A stuck sensor holds the level of its last update, with no more LED pulses.
            spikes = not (stuck and k > frozen)
            measured = frozen if not spikes else k
            slot = _held_slot(p, knots, history, state, s, measured)
            if slot < 0:
                return s, measured
            level = held[s, slot, HELD_LEVEL]
            out[start + lo : start + hi] = level
            if spikes:
                # Pulse m at update_s + delay + m interval shows on the first sample at or
                # after it (one sample wide), i.e. on samples lo..hi−1 for pulse times in
                # (first_s + (lo − 1) spacing, first_s + (hi − 1) spacing].
                burst_s = update_s + delay
                m_first = int(np.floor((first_s + (lo - 1) * spacing - burst_s) / interval))
                m_first = max(m_first + 1, 0)
                m_end = int(np.floor((first_s + (hi - 1) * spacing - burst_s) / interval))
                m_end = min(m_end, last_pulse)
                if m_first <= m_end:
                    # In samples; 1e-9: a pulse exactly on a sample instant is caught by it.
                    first_pulse = (burst_s - first_s) / spacing - 1e-9
                    pulse_step = interval / spacing
                    for m in range(m_first, m_end + 1):
                        i = min(max(int(np.ceil(first_pulse + m * pulse_step)), lo), hi - 1)
                        out[start + i] = min(level + held[s, slot, HELD_HEIGHTS + m], 255)
            if k >= k_last:
                break
            k += 1
            lo = hi
    return -1, 0
