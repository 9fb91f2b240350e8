"""The two Sharp GP2Y0A21YK0F IR sensors and the Arduino's ADC, as the bench's firmware sees them.

Two halves, one module, so that nothing is written twice:

**Firmware blocks** (seed 1 Appendix A; "line N" is a line of that listing). The mode filter,
the calibration mapping with the firmware's own tables, the validity test and the
handover/fusion between the sensors. The firmware port (:mod:`controllers.pd_predictor`) and
the Gymnasium environment import these; each has a scalar form with the firmware's exact
arithmetic (avr-gcc ``float`` = IEEE binary32, evaluated here with :class:`numpy.float32`, one
rounding per C operation, in C's order) and a vectorised form built on the same code.

**The sensor model** (seed 1 §2.3.2): :class:`SensorParams` and :class:`SensorPair`, which turn
the ball's position history into the raw 8-bit ADC windows the firmware samples at the start of
every 20 ms frame: each sensor's own sample-and-hold clock and one-period latency, its
calibrated transfer curve with the datasheet's fold-back and far-field law, 19.5 mV output
steps, the periodic LED spikes of Fig. 12, optical cross-talk between the facing sensors, and
unit-to-unit spread for domain randomisation.

Conventions: sensor index 0 is the left sensor (at −x), 1 the right (at +x); distances in mm
from the sensor face to the ball's near surface, as the firmware speaks them; codes are
``ADCH`` values 0–255 (8 bits of a 5 V reference). See ``docs/sensors.md`` for every modelling
choice and how far to trust it.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, fields, replace
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ballbeam_env import sensor_kernel as _kernel
from ballbeam_env.params import BenchParams, bench_params

__all__ = [
    "LEFT",
    "MAX_RANGE_MM",
    "MID_RANGE_MM",
    "MIN_RANGE_MM",
    "RANGE_LEVEL_MM",
    "RIGHT",
    "SET_RANGE_MM",
    "VOLT_LEVEL_CODE",
    "SensorPair",
    "SensorParams",
    "build_range_lut",
    "calibrated_range_lut",
    "calibration_codes",
    "fuse_position",
    "fuse_positions",
    "mode_filter",
    "mode_filter_windows",
    "range_from_code",
    "ranges_from_codes",
    "readings_valid",
    "readings_valid_array",
    "transfer_code",
]

LEFT = 0
"""Index of the left sensor (at −x; firmware ``i = 0``, ADC channel 0)."""
RIGHT = 1
"""Index of the right sensor (at +x; firmware ``i = 1``, ADC channel 1)."""

# --- firmware constants (Appendix A lines 31–41) -----------------------------------------------
MIN_RANGE_MM = 65
"""``minRange`` (line 33): the closest mapped distance; codes at or above the table's top read
this, and the validity test drops control on it."""
SET_RANGE_MM = 200
"""``setRange`` (line 34): both readings above it → weighted fusion; both at or below → conflict."""
MID_RANGE_MM = 290
"""``midRange`` (line 35): either sensor's reading with the ball centred."""
MAX_RANGE_MM = 320
"""``maxRange`` (line 36): the farthest mapped distance; codes below the table's bottom read it."""
RANGE_LEVEL_MM: tuple[int, ...] = (320, 290, 260, 230, 200, 170, 140, 110, 100, 90, 80, 75, 70, 65)
"""``rangeLevel`` (lines 37–38): the calibration distances, mm, far to near."""
VOLT_LEVEL_CODE: tuple[tuple[int, ...], tuple[int, ...]] = (
    (30, 42, 53, 60, 67, 79, 91, 109, 117, 125, 137, 143, 148, 154),  # left (line 40)
    (31, 36, 42, 48, 56, 65, 75, 93, 100, 109, 121, 126, 133, 140),  # right (line 41)
)
"""``voltLevel`` (lines 39–41): the ADCH code each sensor reads at each ``RANGE_LEVEL_MM``."""

_F32 = np.float32
_Range = np.float32 | NDArray[np.float32]
"""A float32 range, mm, or an array of them (the firmware's ``range[i]``)."""
_N_CODES = 256
"""ADCH holds 8 bits (ADLAR left-adjusted result, line 122)."""


# --- small validators ------------------------------------------------------------------------
def _check_sensor(sensor: object) -> int:
    try:
        index = operator.index(sensor)  # type: ignore[arg-type]
    except TypeError:
        index = None
    if index not in (LEFT, RIGHT):
        raise ValueError(
            f"sensor={sensor!r} is not a sensor index; allowed values: 0 (left), 1 (right)"
        )
    return index


def _check_code(code: object) -> int:
    try:
        value = operator.index(code)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"code={code!r} is not an integer ADC code; allowed: 0–255") from None
    if not 0 <= value < _N_CODES:
        raise ValueError(f"code={code!r} is outside the 8-bit ADCH range; allowed: 0–255")
    return value


def _check_codes(codes: ArrayLike, name: str) -> NDArray[np.intp]:
    """Integer array of codes 0–255 (any shape); ``ValueError`` naming ``name`` otherwise."""
    array = np.asarray(codes)
    if array.dtype == np.uint8:
        return array.astype(np.intp)
    if array.size and not np.issubdtype(array.dtype, np.integer):
        raise ValueError(
            f"{name} must hold integer ADC codes 0–255, got dtype {array.dtype} ({codes!r:.60})"
        )
    if array.size and (array.min() < 0 or array.max() >= _N_CODES):
        raise ValueError(f"{name} holds codes outside 0–255 (min {array.min()}, max {array.max()})")
    return array.astype(np.intp)


# --- mode filter (lines 186–199) ---------------------------------------------------------------
def mode_filter_windows(windows: ArrayLike) -> NDArray[np.intp]:
    """The firmware's mode filter applied to every window along the last axis.

    Lines 188–199: for each sample ``j`` in sample order, count how many samples equal it; the
    mode becomes ``dataSet[j]`` when that count is *strictly* greater than the best so far. So on
    a tie the value whose first occurrence comes first in the window wins. Counting every code
    once (a 256-bin histogram per window) and taking the first sample with the largest count
    gives exactly that value: :func:`ballbeam_env.sensor_kernel.modes`, the code the
    environment's reading runs too.

    Parameters
    ----------
    windows : array_like of int, shape (..., n)
        ADCH codes 0–255, ``n ≥ 1`` samples per window (36 on the bench).

    Returns
    -------
    numpy.ndarray of int, shape (...)
        The mode of each window.

    Raises
    ------
    ValueError
        If a window is empty or holds anything but integer codes 0–255.
    """
    codes = _check_codes(windows, "windows")
    if codes.ndim == 0 or codes.shape[-1] == 0:
        raise ValueError(
            f"windows must have at least one sample along its last axis, got shape {codes.shape}"
        )
    return _kernel.modes(codes.reshape(-1, codes.shape[-1])).reshape(codes.shape[:-1])


def mode_filter(window: ArrayLike) -> int:
    """The firmware's mode of one window of ADCH codes (lines 186–199), with its tie rule.

    Parameters
    ----------
    window : array_like of int, shape (n,)
        One sensor's window of codes 0–255 in sample order (36 on the bench).

    Returns
    -------
    int
        The first value, in sample order, whose count is strictly greater than that of every
        value before it (the firmware's ``count > modeCount`` update).

    Raises
    ------
    ValueError
        If ``window`` is not one-dimensional and non-empty, or holds anything but codes 0–255.
    """
    codes = _check_codes(window, "window")
    if codes.ndim != 1 or codes.size == 0:
        raise ValueError(f"window must be one-dimensional and non-empty, got shape {codes.shape}")
    return int(_kernel.modes(codes[None, :])[0])


# --- calibration mapping (lines 126–133, 201–212) ----------------------------------------------
def build_range_lut(
    range_level_mm: tuple[int, ...] = RANGE_LEVEL_MM,
    volt_level_code: tuple[tuple[int, ...], ...] = VOLT_LEVEL_CODE,
) -> NDArray[np.float32]:
    """The firmware's ``range[i]`` for every ADCH code, as a lookup table.

    A literal, vectorised transcription of setup's lines 128–133 (``invLevel``, ``stepZone``
    in float32) and of the loop's lines 203–211, evaluated once for all 256 codes:

    - ``code ≥ voltLevel[i][last]`` → ``minRange`` (tested first, so the table's top code
      itself is a clamp, not a mapped value);
    - else ``code < voltLevel[i][0]`` → ``maxRange``;
    - else, for every zone ``j`` (no ``break``: a later matching zone overwrites an earlier
      one), if ``voltLevel[i][j] ≤ code < voltLevel[i][j+1]``:
      ``range = 1 / ((code − voltLevel[i][j]) · stepZone[i][j] + invLevel[j])``.

    Equal neighbouring codes make a zone empty (its ``stepZone`` is ±inf on the AVR, as here,
    and never used). A code never falls through every branch, whatever the table: a code that
    reaches the loop satisfies ``voltLevel[0] ≤ code < voltLevel[last]``, so the sequence of
    table codes must cross it upwards somewhere, and that zone matches. The firmware's "keep
    the previous ``range[i]``" path is therefore unreachable; the table would hold NaN there,
    and ``tests/test_sensors.py`` checks on random tables that it never does.

    Parameters
    ----------
    range_level_mm : tuple of int, length L ≥ 2
        ``rangeLevel``, mm (positive).
    volt_level_code : tuple of S tuples of int, each length L
        ``voltLevel``, one row per sensor.

    Returns
    -------
    numpy.ndarray of float32, shape (S, 256)
        ``lut[i, code]`` = the firmware's ``range[i]``, mm.

    Raises
    ------
    ValueError
        On tables of the wrong shape or non-positive distances.
    """
    levels = np.asarray(range_level_mm)
    volts = np.asarray(volt_level_code)
    if levels.ndim != 1 or levels.size < 2 or not np.issubdtype(levels.dtype, np.integer):
        raise ValueError(f"range_level_mm must be ≥ 2 integers, got {range_level_mm!r}")
    if np.any(levels <= 0):
        raise ValueError(f"range_level_mm must be positive distances, got {range_level_mm!r}")
    if (
        volts.ndim != 2
        or volts.shape[1] != levels.size
        or not np.issubdtype(volts.dtype, np.integer)
    ):
        raise ValueError(
            f"volt_level_code must be rows of {levels.size} integers, got {volt_level_code!r}"
        )
    one = _F32(1.0)
    inv_level = one / levels.astype(_F32)  # line 130: (float) 1 / rangeLevel[j]
    with np.errstate(divide="ignore", invalid="ignore"):  # equal neighbours: ±inf, as on AVR
        step_zone = (inv_level[1:] - inv_level[:-1]) / np.diff(volts, axis=1).astype(_F32)
    codes = np.arange(_N_CODES)
    lut = np.full((volts.shape[0], _N_CODES), np.nan, dtype=_F32)
    for i, row in enumerate(volts):
        for j in range(levels.size - 1):  # line 209, every zone, later matches overwrite
            match = (codes >= row[j]) & (codes < row[j + 1])
            offset = (codes[match] - row[j]).astype(_F32)  # int → float, exact
            lut[i, match] = one / (offset * step_zone[i, j] + inv_level[j])  # line 211
        lut[i, codes < row[0]] = MAX_RANGE_MM  # lines 206–207
        lut[i, codes >= row[-1]] = MIN_RANGE_MM  # lines 203–204, tested first: wins
    return lut


_RANGE_LUT_MM = build_range_lut()
_RANGE_LUT_MM.setflags(write=False)


def range_from_code(code: int, sensor: int) -> float:
    """The firmware's distance for one mode code (lines 201–212), mm.

    Exactly the AVR's float32 result (e.g. left code 60, the 230 mm table point, gives
    ``1 / (float)(1/230) = 230.00002`` mm, while the 320 mm point gives exactly 320.0 and so
    counts as "blind" in :func:`readings_valid`). Codes at or above the table's top return
    ``MIN_RANGE_MM``; codes below its bottom ``MAX_RANGE_MM``. No code falls through (see
    :func:`build_range_lut`), so there is no "previous value" to keep.

    Parameters
    ----------
    code : int
        The window's mode, ADCH 0–255.
    sensor : int
        0 = left, 1 = right.

    Returns
    -------
    float
        ``range[sensor]``, mm (a float32 value, returned as a Python float).

    Raises
    ------
    ValueError
        If ``code`` is not an integer 0–255 or ``sensor`` not 0 or 1.
    """
    return float(_RANGE_LUT_MM[_check_sensor(sensor), _check_code(code)])


def ranges_from_codes(codes: ArrayLike, sensor: ArrayLike) -> NDArray[np.float32]:
    """Vectorised :func:`range_from_code` (the same lookup table).

    Parameters
    ----------
    codes : array_like of int, any shape
        ADCH codes 0–255.
    sensor : int or array_like of int, broadcastable with ``codes``
        0 = left, 1 = right; e.g. ``ranges_from_codes(modes, [0, 1])`` for a (2,) pair.

    Returns
    -------
    numpy.ndarray of float32, the broadcast shape
        Distances, mm.
    """
    sensors = np.asarray(sensor)
    if sensors.size and not (
        np.issubdtype(sensors.dtype, np.integer) and np.isin(sensors, (LEFT, RIGHT)).all()
    ):
        raise ValueError(f"sensor={sensor!r} must hold sensor indices; allowed values: 0, 1")
    return _RANGE_LUT_MM[sensors, _check_codes(codes, "codes")]


# --- validity (lines 216–219) and fusion (lines 233–250) -------------------------------------
# The formulas are written once on float32 operands, scalars or arrays alike (``|``, ``&`` and
# ``~`` act on numpy bools of either kind); the public functions only choose how to branch.
def _dropped(left: _Range, right: _Range) -> np.bool_ | NDArray[np.bool_]:
    """Lines 216–219: the firmware's condition for switching control off."""
    return (
        (left == MIN_RANGE_MM)  # line 216: ball too close to the left sensor
        | (right == MIN_RANGE_MM)  # line 217: ... or to the right one
        | ((left <= SET_RANGE_MM) & (right <= SET_RANGE_MM))  # line 218: conflict
        | ((left == MAX_RANGE_MM) & (right == MAX_RANGE_MM))  # line 219: both blind
    )


def _both_far(left: _Range, right: _Range) -> np.bool_ | NDArray[np.bool_]:
    """Line 238: both readings in the transition band → weighted fusion."""
    return (left > SET_RANGE_MM) & (right > SET_RANGE_MM)


def _xt_weighted(left: _Range, right: _Range) -> _Range:
    """Lines 239–242, one float32 rounding per C operation, in the listing's order."""
    max_range, mid_range, thousand = _F32(MAX_RANGE_MM), _F32(MID_RANGE_MM), _F32(1e3)
    denominator = (_F32(2 * MAX_RANGE_MM) - left) - right  # line 240, left to right
    weight_left = (max_range - left) / denominator
    weight_right = (max_range - right) / denominator
    # line 241: xt += 2 (0.5 − i) (range[i] − midRange) weight / 1e3. 2 (0.5 − i) is ±1
    # exactly, so the sign flips without a rounding; xt starts at 0 (line 236).
    term_left = ((left - mid_range) * weight_left) / thousand
    term_right = (-(right - mid_range) * weight_right) / thousand
    return term_left + term_right


def _xt_from_left(left: _Range) -> _Range:
    """Line 245: the left sensor alone."""
    return (left - _F32(MID_RANGE_MM)) / _F32(1e3)


def _xt_from_right(right: _Range) -> _Range:
    """Line 247: the right sensor alone."""
    return (_F32(MID_RANGE_MM) - right) / _F32(1e3)


def readings_valid_array(range_left_mm: ArrayLike, range_right_mm: ArrayLike) -> NDArray[np.bool_]:
    """Vectorised :func:`readings_valid`: True where the firmware would keep control on.

    Parameters
    ----------
    range_left_mm, range_right_mm : array_like of float, broadcastable
        ``range[0]``, ``range[1]``, mm (rounded to float32, as the AVR holds them).

    Returns
    -------
    numpy.ndarray of bool
    """
    left = np.asarray(range_left_mm, dtype=_F32)
    right = np.asarray(range_right_mm, dtype=_F32)
    return ~_dropped(left, right)


def readings_valid(range_left_mm: float, range_right_mm: float) -> bool:
    """True when the firmware would *not* drop control on this pair of readings (lines 216–219).

    Control drops when either reading equals ``MIN_RANGE_MM`` (ball too close), when both are
    at or below ``SET_RANGE_MM`` (conflict), or when both equal ``MAX_RANGE_MM`` (blind). The
    validity *counter* (50 valid cycles before control returns) belongs to the firmware loop.

    Parameters
    ----------
    range_left_mm, range_right_mm : float
        ``range[0]``, ``range[1]``, mm, e.g. from :func:`range_from_code` (rounded to float32,
        as the AVR holds them).

    Returns
    -------
    bool
    """
    return not _dropped(_F32(range_left_mm), _F32(range_right_mm))


def reading_status(range_left_mm: float, range_right_mm: float) -> str:
    """Why the firmware would keep or drop control on this pair (lines 216–219), in words.

    Returns
    -------
    str
        ``"ok"``; ``"too_close"`` (a reading at ``MIN_RANGE_MM``: the ball in a sensor's blind
        zone, or folded back); ``"conflict"`` (both at or below ``SET_RANGE_MM``: something
        besides the ball is in front of a sensor); ``"blind"`` (both at ``MAX_RANGE_MM``: no
        ball seen). The first that applies, in the listing's order; ``"ok"`` exactly when
        :func:`readings_valid` is True.
    """
    left, right = _F32(range_left_mm), _F32(range_right_mm)
    if left == MIN_RANGE_MM or right == MIN_RANGE_MM:
        return "too_close"
    if left <= SET_RANGE_MM and right <= SET_RANGE_MM:
        return "conflict"
    if left == MAX_RANGE_MM and right == MAX_RANGE_MM:
        return "blind"
    return "ok"


def fuse_positions(range_left_mm: ArrayLike, range_right_mm: ArrayLike) -> NDArray[np.float32]:
    """Vectorised :func:`fuse_position`: position readings ``xt``, m, float32.

    Where the pair is not valid (:func:`readings_valid_array` False) the firmware never
    computes ``xt``; the result there is NaN.

    Parameters
    ----------
    range_left_mm, range_right_mm : array_like of float, broadcastable
        ``range[0]``, ``range[1]``, mm.

    Returns
    -------
    numpy.ndarray of float32
        ``xt``, m, + toward the right sensor.
    """
    left = np.asarray(range_left_mm, dtype=_F32)
    right = np.asarray(range_right_mm, dtype=_F32)
    with np.errstate(divide="ignore", invalid="ignore"):  # invalid pairs may divide 0 by 0
        weighted = _xt_weighted(left, right)
    nearest = np.where(left < right, _xt_from_left(left), _xt_from_right(right))  # line 243
    xt = np.where(_both_far(left, right), weighted, nearest)
    return np.where(_dropped(left, right), _F32(np.nan), xt).astype(_F32)


def fuse_position(range_left_mm: float, range_right_mm: float) -> float:
    """The firmware's position reading ``xt`` for one valid pair of readings (lines 238–250), m.

    Where both readings exceed ``SET_RANGE_MM`` the two are weighted, each by
    ``(maxRange − range[i]) / (2 maxRange − range[0] − range[1])`` (the nearer sensor weighs
    more); otherwise the nearer sensor alone gives the position. Every operation is one float32
    rounding in the listing's order.

    Parameters
    ----------
    range_left_mm, range_right_mm : float
        ``range[0]``, ``range[1]``, mm (rounded to float32, as the AVR holds them).

    Returns
    -------
    float
        ``xt``, m (a float32 value), + toward the right sensor: ``range_left − 290 mm`` from the
        left sensor alone, ``290 mm − range_right`` from the right, or their weighted blend when
        both read more than 200 mm.

    Raises
    ------
    ValueError
        If the pair is not valid (:func:`readings_valid` is False): the firmware never fuses
        such a pair (it drops control and sets ``xt = 0``), and the weights may divide 0 by 0.
    """
    left, right = _F32(range_left_mm), _F32(range_right_mm)
    if _dropped(left, right):
        raise ValueError(
            f"range_left_mm={range_left_mm!r}, range_right_mm={range_right_mm!r} is not a valid "
            "pair (readings_valid is False): the firmware drops control instead of fusing it"
        )
    if _both_far(left, right):
        return float(_xt_weighted(left, right))
    return float(_xt_from_left(left) if left < right else _xt_from_right(right))


# --- the sensor model ------------------------------------------------------------------------
_CONVERSION_S = 104e-6
"""One ATmega328 conversion: 13 ADC clocks at 16 MHz / 128 (prescaler, line 123) = 104 µs,
the spacing seed 1 quotes for Fig. 12 (§2.3.2.2.1)."""


@dataclass(frozen=True)
class SensorParams:
    """The two GP2Y0A21YK0F sensors and the ADC sampling, each field with its seed source.

    Defaults are the bench's own two sensors (seed 1); :meth:`randomized` draws another pair
    of units within the datasheet's spread. Geometry (sensor faces, ball radius, end stops) is
    the bench's and lives in :class:`ballbeam_env.params.BenchParams`.

    Raises
    ------
    ValueError
        From ``__post_init__``, naming the field, on any value outside its documented range.
    """

    # --- update clocks (§2.3.2.2.3) -----------------------------------------------------------
    period_left_s: float = 39.4e-3
    """s: the left sensor's update period, measured on the bench (§2.3.2.2.3)."""
    period_right_s: float = 37.5e-3
    """s: the right sensor's update period, measured on the bench (§2.3.2.2.3; Fig. 12 agrees:
    updates at samples 135 and 496, 361 × 104 µs = 37.5 ms)."""
    period_nominal_s: float = 38.3e-3
    """s: the datasheet's measuring period, centre of the unit spread (§2.3.2.2.3, Fig. 13)."""
    period_spread_s: float = 9.6e-3
    """s: the datasheet's ± tolerance on the period; :meth:`randomized` draws uniformly within
    it (§2.3.2.2.3, Fig. 13)."""

    # --- ADC sampling (§4.3.1.1, firmware lines 119–124, 177–184) ------------------------------
    sample_spacing_s: float = _CONVERSION_S
    """s: time between two ADC conversions, 104 µs (§2.3.2.2.1; 13 ADC clocks at 125 kHz)."""
    samples_per_window: int = 36
    """Samples per sensor per 20 ms cycle (§4.3.1.1; firmware line 178, ``dataSet[36]``)."""
    channel_switch_lag_samples: int = 1
    """Conversions of the old channel at the start of the right window, 0 or 1. The firmware
    writes ADMUX after the left window (line 184) while the free-running ADC is already
    converting; per the ATmega328 datasheet that conversion still uses the old channel, so the
    right window's first sample is a left conversion (SPEC.md, "ADC window")."""
    right_window_delay_s: float = 0.0
    """s: extra time between the left window's last sample and the right window's first,
    beyond one sample spacing. 0 as SPEC.md has it (72 back-to-back conversions); see
    ``docs/sensors.md`` for why the real firmware may leave a gap here."""

    # --- output steps (§2.3.2.2.4) ------------------------------------------------------------
    supply_v: float = 5.0
    """V: the sensors' supply and the ADC reference (AVcc, REFS0, line 122). The sensor's output
    moves in steps of supply/256 = 19.53 mV (§2.3.2.2.4), the same as one ADCH code."""

    # --- spikes (§2.3.2.2.1, Fig. 12) ---------------------------------------------------------
    spike_first_delay_s: float = 52 * _CONVERSION_S
    """s: first LED spike after an update: update at sample 135, quiet to 186, first pulse at
    187 (52 samples, 5.41 ms; §2.3.2.2.1), on the right sensor of Fig. 12."""
    spike_interval_s: float = 9 * _CONVERSION_S
    """s: spike spacing: 32 pulses from sample 187 to 466, (466 − 187)/31 = 9 samples, 0.936 ms
    (§2.3.2.2.1, §4.3.1.1 "a cada 9 amostras")."""
    spike_count: int = 32
    """Spikes per measurement burst (§2.3.2.2.1: 32 pulses)."""
    spike_timing_period_s: float = 37.5e-3
    """s: period of the sensor on which the spike timing was measured (Fig. 12 is the right
    sensor). A sensor of period P has its burst timing scaled by P / this: one oscillator clocks
    the whole measuring cycle (the datasheet's period spread is that oscillator's spread)."""
    spike_height_min_code: int = 4
    """Smallest spike, codes above the held output (upward; ≥ 3 codes, issue 4; the choice of
    sign and size is argued in ``docs/sensors.md``)."""
    spike_height_max_code: int = 10
    """Largest spike, codes; each spike's height is drawn uniformly in [min, max]."""

    # --- cross-talk (§2.3.2.2.2) --------------------------------------------------------------
    crosstalk: bool = True
    """Optical interference between the facing sensors (§2.3.2.2.2): with both on, a still
    ball's reading varies from update to update. False: each update reads the clean curve."""
    crosstalk_near_code: float = 0.4
    """codes: standard deviation of the per-update perturbation at short range ("precision
    reduced at short distance", §2.3.2.2.2)."""
    crosstalk_far_code: float = 0.6
    """codes: the distance-growing part of the standard deviation at ``crosstalk_knee_mm``."""
    crosstalk_knee_mm: float = 350.0
    """mm: where the distance-growing part takes over ("degraded beyond 350 mm", §2.3.2.2.2)."""
    crosstalk_exponent: float = 4.0
    """σ(d) = near + far (d / knee)^exponent: the ball's returned light falls as d⁻⁴ (a small
    target: illumination and collection each ∝ d⁻²), the stray light from the opposite LED
    does not, and a PSD's centroid error grows with stray/signal for small ratios."""

    # --- transfer beyond the calibration table (datasheet, seed 1 Figs. 10–11) ---------------
    datasheet_vo_80cm_v: float = 0.4
    """V: typical output at 80 cm (GP2Y0A21YK0F datasheet, electro-optical characteristics)."""
    datasheet_delta_vo_v: float = 1.9
    """V: typical output change from 80 cm to 10 cm (datasheet). With ``datasheet_vo_80cm_v``
    it fixes the datasheet's inverse-distance law V = a/L + b (Fig. 11, near-linear in 1/L);
    its intercept b = 0.129 V is kept beyond 320 mm, its slope re-fitted to the table's end."""
    datasheet_vo_80cm_spread_v: float = 0.15
    """V: the datasheet's ± spread of the 80 cm output (0.25–0.55 V): the offset spread."""
    datasheet_delta_vo_spread_v: float = 0.25
    """V: the datasheet's ± spread of the 80 → 10 cm change (1.65–2.15 V): the gain spread."""
    foldback_peak_mm: float = 60.0
    """mm: where the output peaks before folding back ("peak near 6–7 cm", datasheet Fig. 10
    of seed 1). Between it and 65 mm the table's last zone is continued in 1/d."""
    foldback_contact_fraction: float = 0.25
    """Output at contact (0 mm) as a fraction of the peak; below the peak the output falls
    linearly in distance to it (assumed: the datasheet's curve is not tabulated below 10 cm)."""

    # --- this pair of units (domain randomisation; 1 and 0 are the bench's own) ---------------
    gain_left: float = 1.0
    """Left unit's gain on the output swing about its 80 cm level (1 = the bench's sensor)."""
    gain_right: float = 1.0
    """Right unit's gain (1 = the bench's sensor)."""
    offset_left_v: float = 0.0
    """V: left unit's output offset (0 = the bench's sensor)."""
    offset_right_v: float = 0.0
    """V: right unit's output offset (0 = the bench's sensor)."""

    def __post_init__(self) -> None:
        def require(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{name}={getattr(self, name)!r} is invalid; allowed: {allowed}")

        for spec in fields(self):
            value = getattr(self, spec.name)
            if spec.name == "crosstalk":
                require(isinstance(value, (bool, np.bool_)), spec.name, "True or False")
            elif spec.type in ("int",):
                require(
                    isinstance(value, (int, np.integer)) and not isinstance(value, bool),
                    spec.name,
                    "an integer",
                )
            else:
                require(
                    isinstance(value, (int, float, np.number))
                    and not isinstance(value, bool)
                    and math.isfinite(value),
                    spec.name,
                    "a finite number",
                )
        for name in (
            "period_left_s",
            "period_right_s",
            "period_nominal_s",
            "sample_spacing_s",
            "supply_v",
            "spike_interval_s",
            "spike_timing_period_s",
            "crosstalk_knee_mm",
            "datasheet_vo_80cm_v",
            "datasheet_delta_vo_v",
            "gain_left",
            "gain_right",
        ):
            require(getattr(self, name) > 0, name, "> 0")
        for name in (
            "period_spread_s",
            "right_window_delay_s",
            "spike_first_delay_s",
            "crosstalk_near_code",
            "crosstalk_far_code",
            "crosstalk_exponent",
            "datasheet_vo_80cm_spread_v",
            "datasheet_delta_vo_spread_v",
        ):
            require(getattr(self, name) >= 0, name, "≥ 0")
        require(
            self.period_spread_s < self.period_nominal_s,
            "period_spread_s",
            f"< period_nominal_s = {self.period_nominal_s}",
        )
        require(
            self.datasheet_delta_vo_spread_v < self.datasheet_delta_vo_v,
            "datasheet_delta_vo_spread_v",
            f"< datasheet_delta_vo_v = {self.datasheet_delta_vo_v}",
        )
        require(self.samples_per_window >= 1, "samples_per_window", "≥ 1")
        require(self.channel_switch_lag_samples in (0, 1), "channel_switch_lag_samples", "0 or 1")
        require(
            self.spike_count >= 1,
            "spike_count",
            "≥ 1 (the LED pulses are also the measurement; spike_height_max_code = 0 hides them)",
        )
        burst_end_s = self.spike_first_delay_s + (self.spike_count - 1) * self.spike_interval_s
        if not burst_end_s + self.sample_spacing_s < self.spike_timing_period_s:
            raise ValueError(
                f"spike_first_delay_s + (spike_count − 1) × spike_interval_s = {burst_end_s!r} s "
                f"is invalid; allowed: a burst that ends a sample before the next update, i.e. "
                f"< spike_timing_period_s − sample_spacing_s = "
                f"{self.spike_timing_period_s - self.sample_spacing_s!r} s"
            )
        require(0 <= self.spike_height_min_code <= 255, "spike_height_min_code", "0–255")
        require(
            self.spike_height_min_code <= self.spike_height_max_code <= 255,
            "spike_height_max_code",
            f"spike_height_min_code ({self.spike_height_min_code})–255",
        )
        require(
            0 < self.foldback_peak_mm < MIN_RANGE_MM,
            "foldback_peak_mm",
            f"0 < value < {MIN_RANGE_MM} mm (the table's near end)",
        )
        require(0 <= self.foldback_contact_fraction <= 1, "foldback_contact_fraction", "0–1")

    # --- derived numbers ----------------------------------------------------------------------
    @property
    def code_step_v(self) -> float:
        """V per code: supply / 256 = 19.53 mV (§2.3.2.2.4)."""
        return self.supply_v / _N_CODES

    @property
    def far_intercept_v(self) -> float:
        """V: intercept b of the datasheet's law V = a/L + b from its typical 80 cm output and
        80 → 10 cm change: b = Vo(80) − ΔVo (1/80) / (1/10 − 1/80) = 0.129 V."""
        inverse_80, inverse_10 = 1.0 / 800.0, 1.0 / 100.0
        return self.datasheet_vo_80cm_v - self.datasheet_delta_vo_v * inverse_80 / (
            inverse_10 - inverse_80
        )

    @property
    def periods_s(self) -> tuple[float, float]:
        """s: (left, right) update periods."""
        return (self.period_left_s, self.period_right_s)

    @property
    def burst_centre_fraction(self) -> float:
        """The centre of the LED burst that follows an update (its first pulse, then half the
        pulses' span), as a fraction of the period: the burst is timed on a sensor of period
        ``spike_timing_period_s`` and scales with the unit's own (one oscillator)."""
        centre_s = self.spike_first_delay_s + 0.5 * (self.spike_count - 1) * self.spike_interval_s
        return centre_s / self.spike_timing_period_s

    def randomized(self, rng: np.random.Generator) -> SensorParams:
        """Another pair of units, drawn within the datasheet's spread (domain randomisation).

        Per sensor, uniformly and independently: gain in 1 ± ΔVo spread / ΔVo (±13 %), output
        offset in ± the 80 cm spread (±0.15 V), period in 38.3 ± 9.6 ms. The datasheet gives
        only bounds, so uniform is the least-committal choice. Everything else is kept.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the draws (six of them, in the order gain, offset, period, left first).

        Returns
        -------
        SensorParams
            A copy with ``gain_*``, ``offset_*_v`` and ``period_*_s`` drawn.
        """
        gain_spread = self.datasheet_delta_vo_spread_v / self.datasheet_delta_vo_v
        gains = rng.uniform(1.0 - gain_spread, 1.0 + gain_spread, size=2)
        offsets = rng.uniform(-self.datasheet_vo_80cm_spread_v, self.datasheet_vo_80cm_spread_v, 2)
        periods = rng.uniform(
            self.period_nominal_s - self.period_spread_s,
            self.period_nominal_s + self.period_spread_s,
            size=2,
        )
        return replace(
            self,
            gain_left=float(gains[0]),
            gain_right=float(gains[1]),
            offset_left_v=float(offsets[0]),
            offset_right_v=float(offsets[1]),
            period_left_s=float(periods[0]),
            period_right_s=float(periods[1]),
        )


class _TransferCurve:
    """Distance → continuous output code of one sensor unit (before the 19.5 mV steps).

    From the far field to the fold-back peak the curve is piecewise linear in u = 1/d (the
    datasheet's near-linear law, seed 1 Fig. 11) through the knots
    ``u = 0, 1/320, …, 1/65, 1/peak`` with codes ``b, voltLevel…, peak``: the far law
    ``b + a/d`` (linear in 1/d) between infinity and 320 mm, the firmware's table between 320
    and 65 mm (so the firmware's own mapping, linear in 1/d per zone, inverts it), and the
    table's last zone continued in 1/d up to the peak. Below the peak, a linear fall in d to
    ``contact_fraction × peak`` at contact. Then the unit's gain about its 80 cm output and its
    offset.
    """

    __slots__ = (
        "contact_fraction",
        "gain",
        "offset_code",
        "peak_code",
        "peak_mm",
        "pivot_code",
        "code_knots",
        "u_knots",
    )

    def __init__(self, params: SensorParams, sensor: int) -> None:
        table = np.asarray(VOLT_LEVEL_CODE[sensor], dtype=float)
        levels = np.asarray(RANGE_LEVEL_MM, dtype=float)
        far_intercept_code = params.far_intercept_v / params.code_step_v
        last_zone_slope = (table[-1] - table[-2]) / (1.0 / levels[-1] - 1.0 / levels[-2])
        self.peak_mm = params.foldback_peak_mm
        self.peak_code = table[-1] + last_zone_slope * (1.0 / self.peak_mm - 1.0 / levels[-1])
        self.u_knots = np.concatenate(([0.0], 1.0 / levels, [1.0 / self.peak_mm]))
        self.code_knots = np.concatenate(([far_intercept_code], table, [self.peak_code]))
        self.contact_fraction = params.foldback_contact_fraction
        gain, offset_v = (
            (params.gain_left, params.offset_left_v)
            if sensor == LEFT
            else (params.gain_right, params.offset_right_v)
        )
        self.gain = gain
        self.offset_code = offset_v / params.code_step_v
        # The datasheet defines the spread by the 80 cm output and the 80 → 10 cm change, so
        # the gain scales the swing about the unit's nominal 80 cm output.
        self.pivot_code = float(np.interp(1.0 / 800.0, self.u_knots, self.code_knots))

    # The two formulas below are written once and evaluated on floats (one update at a time,
    # the simulation's hot path) or on arrays (figures, tests) alike.
    def _folded(self, distance_mm: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Below the peak: a linear fall in distance to ``contact_fraction × peak`` at 0 mm."""
        fall = self.contact_fraction + (1.0 - self.contact_fraction) * distance_mm / self.peak_mm
        return self.peak_code * fall

    def _unit(self, code: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """The unit's gain about its nominal 80 cm output, then its offset."""
        return self.pivot_code + self.gain * (code - self.pivot_code) + self.offset_code

    def code(self, distance_mm: ArrayLike) -> NDArray[np.float64]:
        """Continuous output, codes (1 code = 19.53 mV), for distances ≥ 0 mm, any shape."""
        distance = np.asarray(distance_mm, dtype=float)
        with np.errstate(divide="ignore"):
            inverse = 1.0 / distance  # 0 mm → inf → clamps to the peak knot, then folds
        code = np.interp(inverse, self.u_knots, self.code_knots)
        folded = distance < self.peak_mm
        if np.any(folded):
            code = np.where(folded, self._folded(distance), code)
        return self._unit(code)


@lru_cache(maxsize=32)
def _curve(params: SensorParams, sensor: int) -> _TransferCurve:
    return _TransferCurve(params, sensor)


def transfer_code(
    distance_mm: ArrayLike, sensor: int, params: SensorParams | None = None
) -> NDArray[np.float64]:
    """A sensor's noiseless output, in ADC codes (continuous, before the 19.5 mV steps).

    Parameters
    ----------
    distance_mm : array_like of float, any shape
        Face to the ball's near surface, mm, ≥ 0.
    sensor : int
        0 = left, 1 = right (each has its own calibration row).
    params : SensorParams, optional
        The units (gain, offset, fold-back, far law); default the bench's.

    Returns
    -------
    numpy.ndarray of float, the shape of ``distance_mm``
        Output voltage / 19.53 mV. Equals ``VOLT_LEVEL_CODE[sensor][j]`` at
        ``RANGE_LEVEL_MM[j]`` for the bench's units.

    Raises
    ------
    ValueError
        On a negative or non-finite distance or a bad sensor index.
    """
    sensor = _check_sensor(sensor)
    distance = np.asarray(distance_mm, dtype=float)
    if not np.all(np.isfinite(distance) & (distance >= 0)):
        raise ValueError(f"distance_mm={distance_mm!r} must be finite and ≥ 0 mm")
    return _curve(params if params is not None else SensorParams(), sensor).code(distance)


def calibration_codes(params: SensorParams | None = None) -> tuple[tuple[int, ...], ...]:
    """The ``voltLevel`` table a bench's builder would record for a pair of units.

    Seed 1's calibration: a still ball at each ``RANGE_LEVEL_MM`` distance, the code the
    firmware reads there. Without noise that is the unit's transfer curve at the distance on
    the output's 19.5 mV steps (round half up, as the model's output and
    :meth:`SensorPair.ideal_codes` have it); the mode filter removes the LED spikes and the
    cross-talk averages out. For the bench's own units this gives back ``VOLT_LEVEL_CODE``.

    Parameters
    ----------
    params : SensorParams, optional
        The units (their gains and offsets); default the bench's.

    Returns
    -------
    tuple of 2 tuples of int
        One row per sensor (left, right), one ADCH code 0–255 per ``RANGE_LEVEL_MM`` entry.
    """
    unit = params if params is not None else SensorParams()
    levels = np.asarray(RANGE_LEVEL_MM, dtype=float)
    return tuple(
        tuple(int(c) for c in np.clip(np.floor(_curve(unit, s).code(levels) + 0.5), 0, 255))
        for s in (LEFT, RIGHT)
    )


@lru_cache(maxsize=32)
def calibrated_range_lut(params: SensorParams | None = None) -> NDArray[np.float32]:
    """The firmware's ``range[i]`` lookup table with a unit pair's own calibration.

    :func:`build_range_lut` on ``RANGE_LEVEL_MM`` and :func:`calibration_codes` ``(params)``:
    the firmware of a bench recalibrated for these units. For the bench's own units it is
    bit-for-bit the table of :func:`range_from_code`.

    Parameters
    ----------
    params : SensorParams, optional
        The units; default the bench's.

    Returns
    -------
    numpy.ndarray of float32, shape (2, 256), read-only
        ``lut[i, code]`` = distance, mm, as :func:`build_range_lut`.
    """
    lut = build_range_lut(RANGE_LEVEL_MM, calibration_codes(params))
    lut.setflags(write=False)
    return lut


_DRAW_BLOCK = 128
"""Updates per block of random draws (≈ 5 s of one sensor)."""


@dataclass(frozen=True)
class SensorFault:
    """A fault injected with :meth:`SensorPair.set_fault`."""

    kind: str
    """"stuck" or "obstructed"."""
    since_s: float
    """s: when it started."""
    distance_mm: float | None
    """mm: the obstacle's distance ("obstructed")."""
    frozen_update: int
    """Index of the last update before the fault (what a "stuck" sensor holds)."""


class SensorPair:
    """The bench's two IR sensors and the Arduino's ADC: ball positions in, raw windows out.

    Each sensor runs its own clock (period P, random phase drawn at construction and at
    :meth:`reset`). At every update it outputs the distance measured during the burst of LED
    pulses since its previous update (the mean of the ball's distance at the 32 pulse
    instants), through its transfer curve, a per-update cross-talk perturbation and the
    19.5 mV output steps, and holds that level until the next update; the burst's pulses show
    on the output as upward spikes one sample wide. The ADC samples both outputs as
    :meth:`adc_windows` describes. The ball's position between calls is interpolated linearly;
    after the latest call it is held (an update inside the current window uses a burst whose
    last few pulses may lie a few ms after the call: there the ball is taken where it was at
    the call). All randomness comes from one :class:`numpy.random.Generator`.

    Parameters
    ----------
    params : SensorParams, optional
        Default: the bench's two sensors.
    seed : int or numpy.random.Generator or None
        Seed of the generator (same seed and calls, same windows).
    randomize : bool
        Draw the units (gain, offset, period) with :meth:`SensorParams.randomized` at
        construction and at every :meth:`reset` (unless ``reset`` says otherwise).
    bench : BenchParams, optional
        Geometry (sensor faces, ball radius); default ``bench_params("ufpa")``.
    recalibrate : bool
        The firmware's calibration table (:attr:`range_lut`) at each :meth:`reset`: True, the
        table recorded for the units in use (:func:`calibrated_range_lut`: a bench calibrated
        for its own sensors, seed 1's procedure); False, seed 1's table whatever the units (a
        randomised unit is then a *miscalibrated* sensor). Identical for the bench's units.
        Read at every :meth:`reset`, so it may be changed between episodes.
    """

    def __init__(
        self,
        params: SensorParams | None = None,
        seed: int | np.random.Generator | None = None,
        *,
        randomize: bool = False,
        bench: BenchParams | None = None,
        recalibrate: bool = True,
    ) -> None:
        if params is None:
            params = SensorParams()
        if not isinstance(params, SensorParams):
            raise ValueError(f"params={params!r} must be a SensorParams")
        if not isinstance(recalibrate, (bool, np.bool_)):
            raise ValueError(f"recalibrate={recalibrate!r} is invalid; allowed: True or False")
        self.recalibrate: bool = bool(recalibrate)
        self.params: SensorParams = params
        self.bench: BenchParams = bench if bench is not None else bench_params("ufpa")
        # Face to the ball's near surface with the ball centred: 305 − 15 = 290 mm.
        self._centre_range_m = self.bench.sensor_face_x - self.bench.ball.radius
        self._end_stop_m = self.bench.end_stop_x
        self._randomize = bool(randomize)
        self._rng = np.random.default_rng(seed)
        self._spacing_s = params.sample_spacing_s
        self._window = params.samples_per_window
        self._runs = np.array(self._sample_runs(params), dtype=np.float64)
        self.reset(randomize=self._randomize)

    # --- set-up -------------------------------------------------------------------------------
    @staticmethod
    def _sample_runs(params: SensorParams) -> tuple[tuple[int, int, int, float], ...]:
        """(sensor, first flat index, count, time of first sample after t) of the 2n samples:
        uniform runs of one channel, so each is filled with slices, not per sample."""
        n, lag = params.samples_per_window, params.channel_switch_lag_samples
        spacing, gap = params.sample_spacing_s, params.right_window_delay_s
        runs = [(LEFT, 0, n, 0.0)]
        if lag and gap == 0.0:
            runs = [(LEFT, 0, n + lag, 0.0)]  # the late channel switch extends the left run
        elif lag:
            runs.append((LEFT, n, lag, n * spacing + gap))
        runs.append((RIGHT, n + lag, n - lag, (n + lag) * spacing + gap))
        return tuple(run for run in runs if run[2] > 0)

    def reset(
        self, seed: int | np.random.Generator | None = None, randomize: bool | None = None
    ) -> None:
        """Start a new episode: fresh clock phases, history and held outputs cleared.

        After a reset time may restart anywhere (e.g. at 0).

        Parameters
        ----------
        seed : int or numpy.random.Generator or None
            Re-seed the generator; None continues its stream.
        randomize : bool or None
            Draw new units (:meth:`SensorParams.randomized`); None keeps the constructor's
            choice. Without it the units are ``params`` itself. The calibration table
            (:attr:`range_lut`) follows the units as ``recalibrate`` says.
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if randomize is None:
            randomize = self._randomize
        unit = self.params.randomized(self._rng) if randomize else self.params
        self._unit = unit
        self._periods = (unit.period_left_s, unit.period_right_s)
        self._phases = tuple(float(p) for p in self._rng.uniform(0.0, 1.0, 2) * self._periods)
        self._curves = (_curve(unit, LEFT), _curve(unit, RIGHT))
        self._range_lut = calibrated_range_lut(unit) if self.recalibrate else _RANGE_LUT_MM
        # Burst timing scales with each sensor's own clock (see spike_timing_period_s).
        scales = [period / unit.spike_timing_period_s for period in self._periods]
        self._spike_delay_s = tuple(unit.spike_first_delay_s * s for s in scales)
        self._spike_interval_s = tuple(unit.spike_interval_s * s for s in scales)
        # Positions older than two periods can no longer be needed by any update.
        self._lookback_s = 2.0 * max(self._periods) + unit.sample_spacing_s
        self._hist_t = np.empty(64)
        self._hist_x = np.empty(64)
        self._n_hist = 0
        self._last_t = -math.inf
        # Two held updates per sensor: held[s, slot] = (index k, level code, spike heights),
        # slot 1 the newest (sensor_kernel's layout). A window needs at most the one held at
        # its start and the next.
        self._held = np.zeros((2, 2, _kernel.HELD_HEIGHTS + unit.spike_count), dtype=np.int64)
        self._held[:, :, _kernel.HELD_K] = _kernel.NO_UPDATE
        # Per-sensor random streams, consumed by update index (see _draws): the current block
        # of each sensor's draws, from update index draw_base[s] on.
        self._streams = self._rng.spawn(2)
        self._draw_base = np.full(2, _kernel.NO_UPDATE, dtype=np.int64)
        self._draw_normals = np.zeros((2, _DRAW_BLOCK))
        self._draw_heights = np.zeros((2, _DRAW_BLOCK, unit.spike_count), dtype=np.int64)
        self._faults: list[SensorFault | None] = [None, None]
        self._kernel_params = self._pack_kernel_params()
        self._knots = np.array([[c.u_knots, c.code_knots] for c in self._curves])

    def _pack_kernel_params(self) -> NDArray[np.float64]:
        """This episode's scalars in sensor_kernel's layout (faults: none)."""
        unit, k = self._unit, _kernel
        p = np.zeros(k.N_PARAMS)
        p[k.SPACING_S] = self._spacing_s
        p[k.CENTRE_RANGE_M] = self._centre_range_m
        p[k.CROSSTALK] = float(unit.crosstalk)
        p[k.CROSSTALK_NEAR] = unit.crosstalk_near_code
        p[k.CROSSTALK_FAR] = unit.crosstalk_far_code
        p[k.CROSSTALK_KNEE_MM] = unit.crosstalk_knee_mm
        p[k.CROSSTALK_EXPONENT] = unit.crosstalk_exponent
        p[k.SPIKE_COUNT] = unit.spike_count
        for s in (LEFT, RIGHT):
            q, curve = k.PER_SENSOR_START + s * k.PER_SENSOR, self._curves[s]
            p[q + k.PERIOD_S] = self._periods[s]
            p[q + k.PHASE_S] = self._phases[s]
            p[q + k.SPIKE_DELAY_S] = self._spike_delay_s[s]
            p[q + k.SPIKE_INTERVAL_S] = self._spike_interval_s[s]
            p[q + k.PEAK_MM] = curve.peak_mm
            p[q + k.CONTACT_FRACTION] = curve.contact_fraction
            p[q + k.PEAK_CODE] = curve.peak_code
            p[q + k.PIVOT_CODE] = curve.pivot_code
            p[q + k.GAIN] = curve.gain
            p[q + k.OFFSET_CODE] = curve.offset_code
        return p

    # --- public views -------------------------------------------------------------------------
    @property
    def unit_params(self) -> SensorParams:
        """The units in use this episode (``params``, or the draw of a randomised reset)."""
        return self._unit

    @property
    def range_lut(self) -> NDArray[np.float32]:
        """(2, 256) float32, read-only: the firmware's ``range[i]`` (mm) for each mode code,
        with this episode's calibration (see ``recalibrate``); the layout of
        :func:`build_range_lut`. ``range_lut[i, code]`` is the bench's reading."""
        return self._range_lut

    @property
    def phases_s(self) -> tuple[float, float]:
        """s: (left, right) clock phases: sensor i updates at ``phases_s[i] + k periods_s[i]``."""
        return self._phases

    @property
    def periods_s(self) -> tuple[float, float]:
        """s: (left, right) update periods of the units in use."""
        return self._periods

    def transfer_code(self, distance_mm: ArrayLike, sensor: int) -> NDArray[np.float64]:
        """This episode's unit's noiseless continuous output code (see :func:`transfer_code`)."""
        return transfer_code(distance_mm, sensor, self._unit)

    # --- faults (issue 10: seed 1's pathologies on purpose) ------------------------------------
    def set_fault(
        self,
        sensor: int,
        kind: str | None,
        since_s: float = 0.0,
        distance_mm: float | None = None,
    ) -> None:
        """Inject a sensor fault from time ``since_s`` on (cleared by :meth:`reset`).

        Parameters
        ----------
        sensor : int
            0 = left, 1 = right.
        kind : {"stuck", "obstructed"} or None
            ``"stuck"``: the sensor stops updating — its output holds the level of its last
            update before ``since_s``, with no more LED spikes (a hung or unpowered measuring
            circuit). ``"obstructed"``: an object ``distance_mm`` from the face (a hand, a
            cable) is nearer than the ball, so the sensor reads it — two close readings then
            conflict, as the firmware's validity logic checks (lines 216–219). ``None`` clears
            the fault.
        since_s : float
            s, when the fault starts.
        distance_mm : float, optional
            The obstacle's distance for ``"obstructed"``, > 0 mm.

        Raises
        ------
        ValueError
            For an unknown ``kind``, a bad ``sensor``, or a missing/invalid ``distance_mm``.
        """
        sensor = _check_sensor(sensor)
        if kind is None:
            self._faults[sensor] = None
        elif kind in ("stuck", "obstructed"):
            if not math.isfinite(since_s):
                raise ValueError(f"since_s={since_s!r} must be a finite time in s")
            if kind == "obstructed" and not (
                distance_mm is not None and math.isfinite(distance_mm) and distance_mm > 0
            ):
                raise ValueError(
                    f"distance_mm={distance_mm!r}: an obstructed sensor needs the obstacle's "
                    "distance from the face, a finite number > 0 mm"
                )
            frozen = math.floor((since_s - self._phases[sensor]) / self._periods[sensor])
            self._faults[sensor] = SensorFault(kind, float(since_s), distance_mm, frozen)
        else:
            raise ValueError(
                f"kind={kind!r} is not a sensor fault; allowed values: 'stuck', 'obstructed', None"
            )
        fault, k = self._faults[sensor], _kernel
        q = k.PER_SENSOR_START + sensor * k.PER_SENSOR
        p = self._kernel_params
        p[q + k.FAULT_KIND] = (
            k.NO_FAULT if fault is None else k.STUCK if fault.kind == "stuck" else k.OBSTRUCTED
        )
        if fault is not None:
            p[q + k.FAULT_SINCE_S] = fault.since_s
            p[q + k.FAULT_DISTANCE_MM] = fault.distance_mm if fault.distance_mm else 0.0
            p[q + k.FAULT_FROZEN_UPDATE] = fault.frozen_update
        # Updates already measured for the future would not carry the fault: forget them.
        self._held[sensor, :, k.HELD_K] = k.NO_UPDATE

    @property
    def faults(self) -> tuple[SensorFault | None, SensorFault | None]:
        """The (left, right) faults in force."""
        return (self._faults[0], self._faults[1])

    # --- geometry -----------------------------------------------------------------------------
    def _check_x(self, x: ArrayLike) -> NDArray[np.float64]:
        position = np.asarray(x, dtype=float)
        if not np.all(np.abs(position) <= self._end_stop_m):  # also rejects NaN
            raise ValueError(
                f"x={x!r} m is beyond the end stops; allowed: −{self._end_stop_m:g} ≤ x ≤ "
                f"{self._end_stop_m:g} m (ball touching a sensor face). Positions beyond the "
                f"sensed travel (±{self.bench.sensed_travel:g} m) are valid."
            )
        return position

    def distances_mm(self, x: ArrayLike) -> tuple[float, float] | tuple[NDArray, NDArray]:
        """Geometry only: distance from each sensor face to the ball's near surface, mm.

        Parameters
        ----------
        x : float or array_like of float
            Ball position, m, + toward the right sensor, within the end stops.

        Returns
        -------
        (left, right) : floats, or arrays of the shape of ``x``
            290 mm each with the ball centred; 65 mm at |x| = 225 mm; 0 at an end stop.

        Raises
        ------
        ValueError
            If ``x`` is beyond the end stops (|x| > ``bench.end_stop_x``) or not finite.
        """
        position = self._check_x(x)
        left = (self._centre_range_m + position) * 1e3
        right = (self._centre_range_m - position) * 1e3
        if position.ndim == 0:
            return float(left), float(right)
        return left, right

    def ideal_codes(self, x: float) -> NDArray[np.uint8]:
        """(2,) uint8: the steady level each sensor would hold for a still ball at x: transfer
        curve and output steps only (no clock, latency, cross-talk or spikes)."""
        left, right = self.distances_mm(x)
        codes = [self._curves[i].code(d) for i, d in ((LEFT, left), (RIGHT, right))]
        return np.clip(np.floor(np.asarray(codes) + 0.5), 0, 255).astype(np.uint8)

    def ideal_windows(self, x: float) -> NDArray[np.uint8]:
        """(2, samples_per_window) uint8: :meth:`ideal_codes` repeated over each window."""
        return np.repeat(self.ideal_codes(x)[:, None], self._window, axis=1)

    # --- sampling -----------------------------------------------------------------------------
    def adc_windows(
        self, t: float, x: float, out: NDArray[np.uint8] | None = None
    ) -> NDArray[np.uint8]:
        """The two raw ADC windows of the 20 ms cycle that starts at time t, ball at x then.

        Sample j of the cycle is taken at ``t + j × 104 µs`` (j = 0 … 71): the left window is
        samples 0–35, the right window 36–71; the right window's first sample is still a left
        conversion (``channel_switch_lag_samples``). Each sample reads the output level the
        sensor holds at that instant (its update one period behind the ball), plus a spike when
        one of its LED pulses falls on the sample.

        Parameters
        ----------
        t : float
            s, start of the cycle; never less than the previous call's (after :meth:`reset`
            any value).
        x : float
            m, ball position at t, within the end stops; positions between calls are
            interpolated linearly.
        out : numpy.ndarray of uint8, shape (2, 36), C-contiguous, optional
            Write the windows here (no allocation; the environment's hot path) instead of a
            fresh array.

        Returns
        -------
        numpy.ndarray of uint8, shape (2, 36)
            ``[left window, right window]``, ADCH codes in sample order (``out`` if given).

        Raises
        ------
        ValueError
            If t goes backwards or is not finite, x is beyond the end stops, or ``out`` is not
            a C-contiguous uint8 array of shape (2, samples_per_window).
        """
        shape = (2, self._window)
        if out is None:
            out = np.empty(shape, dtype=np.uint8)
        elif not (
            isinstance(out, np.ndarray)
            and out.dtype == np.uint8
            and out.shape == shape
            and out.flags.c_contiguous
            and out.flags.writeable
        ):
            raise ValueError(
                f"out must be a writeable C-contiguous uint8 array of shape {shape}, got "
                f"{type(out).__name__} {getattr(out, 'dtype', '')} {getattr(out, 'shape', '')}"
            )
        self._record(t, x)
        self._fill(out.reshape(-1), float(t), self._runs)
        return out

    def raw_samples(self, t: float, x: float, sensor: int, n_samples: int) -> NDArray[np.uint8]:
        """n consecutive raw conversions of one channel from time t (as seed 1 Fig. 12).

        Same model and history as :meth:`adc_windows` (and shares its clock of calls: t must
        not go backwards); for diagnostics and figures.

        Parameters
        ----------
        t : float
            s, time of the first conversion.
        x : float
            m, ball position at t.
        sensor : int
            0 = left, 1 = right.
        n_samples : int
            Number of conversions, 104 µs apart.

        Returns
        -------
        numpy.ndarray of uint8, shape (n_samples,)
        """
        sensor = _check_sensor(sensor)
        if not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
            raise ValueError(f"n_samples={n_samples!r} must be an integer ≥ 0")
        self._record(t, x)
        out = np.empty(int(n_samples), dtype=np.uint8)
        if n_samples:
            self._fill(out, float(t), np.array([[sensor, 0, int(n_samples), 0.0]]))
        return out

    def _record(self, t: float, x: float) -> None:
        """Validate (t, x) and append it to the position history."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t={t!r} s must be finite")
        if t < self._last_t:
            raise ValueError(
                f"t={t!r} s goes backwards; allowed: t ≥ {self._last_t!r} s (the previous "
                "call), or call reset() first"
            )
        try:
            position = float(x)
        except (TypeError, ValueError):
            raise ValueError(f"x={x!r} must be a position in m") from None
        if not abs(position) <= self._end_stop_m:  # scalar fast path of _check_x (NaN too)
            self._check_x(position)
        n = self._n_hist
        if n and t == self._last_t:
            self._hist_x[n - 1] = position  # same instant: the latest position wins
            return
        if n == self._hist_t.size:
            # Keep the last point older than the lookback (to interpolate across it).
            keep_from = max(int(np.searchsorted(self._hist_t[:n], t - self._lookback_s)) - 1, 0)
            kept = n - keep_from
            if kept == n:  # everything still needed: grow
                self._hist_t = np.concatenate((self._hist_t, np.empty(n)))
                self._hist_x = np.concatenate((self._hist_x, np.empty(n)))
            else:
                self._hist_t[:kept] = self._hist_t[keep_from:n]
                self._hist_x[:kept] = self._hist_x[keep_from:n]
                n = kept
        self._hist_t[n] = t
        self._hist_x[n] = position
        self._n_hist = n + 1
        self._last_t = t

    def _draws(self, sensor: int, k: int) -> None:
        """Make update k's randomness current: a standard normal (cross-talk) and the burst's
        spike heights, codes, in ``_draw_normals[sensor]`` / ``_draw_heights[sensor]`` from
        update index ``_draw_base[sensor]`` on.

        Each sensor has its own stream (spawned from the pair's generator at reset), consumed in
        order of update index, in blocks of ``_DRAW_BLOCK`` updates, whether or not an update is
        ever observed. So an update's draws depend only on the seed, the update's index and the
        first update observed after the reset, not on how often the windows are sampled.
        """
        base = int(self._draw_base[sensor])
        if base == _kernel.NO_UPDATE or k < base:  # first update of the episode (k < base:
            base = k - _DRAW_BLOCK  # not with t non-decreasing; a fresh block keeps it defined)
        if k >= base + _DRAW_BLOCK:
            unit, stream = self._unit, self._streams[sensor]
            while k >= base + _DRAW_BLOCK:
                base += _DRAW_BLOCK
                normals = stream.standard_normal(_DRAW_BLOCK)
                heights = stream.integers(
                    unit.spike_height_min_code,
                    unit.spike_height_max_code,
                    size=(_DRAW_BLOCK, unit.spike_count),
                    endpoint=True,
                )
            self._draw_base[sensor] = base
            self._draw_normals[sensor] = normals
            self._draw_heights[sensor] = heights

    def _fill(self, out: NDArray[np.uint8], t: float, runs: NDArray[np.float64]) -> None:
        """Fill ``out`` with the conversions of ``runs`` (sensor, first index, count, offset
        after t) from cycle start t (:func:`ballbeam_env.sensor_kernel.fill_samples`), drawing
        each sensor's next block of randomness when the kernel asks for it."""
        while True:
            sensor, k = _kernel.fill_samples(
                out,
                t,
                runs,
                self._kernel_params,
                self._knots,
                (self._hist_t, self._hist_x, self._n_hist),
                (self._held, self._draw_base, self._draw_normals, self._draw_heights),
            )
            if sensor < 0:
                return
            self._draws(sensor, k)
