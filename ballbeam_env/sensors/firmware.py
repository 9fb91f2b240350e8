"""The firmware's sensor blocks, as Côrte Real (2021) lists them (Appendix A, "line N").

The constants of lines 31–41, the mode filter, the calibration mapping with the firmware's own
tables, the validity test and the handover/fusion between the two sensors. The firmware port
(in the controllers package) and the Gymnasium environment import these; each has a scalar
form with the firmware's exact arithmetic (avr-gcc ``float`` = IEEE binary32, evaluated here
with :class:`numpy.float32`, one rounding per C operation, in C's order) and a vectorised form
built on the same code.

Conventions: sensor index 0 is the left sensor (at −x), 1 the right (at +x); distances in mm
from the sensor face to the ball's near surface, as the firmware speaks them; codes are
``ADCH`` values 0–255 (8 bits of a 5 V reference).
"""

from __future__ import annotations

import operator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ballbeam_env import sensor_kernel as _kernel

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
    zones = levels.size - 1
    for i, row in enumerate(volts):
        # Line 209, every zone: match[j, code]; later matches overwrite, so the last one holds.
        match = (codes >= row[:-1, None]) & (codes < row[1:, None])
        found = match.any(axis=0)
        j = (zones - 1 - np.argmax(match[::-1], axis=0))[found]
        offset = (codes[found] - row[j]).astype(_F32)  # int → float, exact
        lut[i, found] = one / (offset * step_zone[i, j] + inv_level[j])  # line 211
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
