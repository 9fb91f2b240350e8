"""The Sharp GP2Y0A21YK0F model of Côrte Real (2021) §2.3.2: the units and their transfer curve.

:class:`SensorParams` holds the two sensors and the ADC sampling, each number with its source;
:func:`transfer_code` is a unit's noiseless output (the calibration table between 320 and 65 mm,
the datasheet's far-field law beyond, the fold-back below the peak); :func:`calibration_codes`
and :func:`calibrated_range_lut` are the table a bench's builder would record for a pair of
units. :class:`~ballbeam_env.sensors.SensorPair` samples these units in time. See
``docs/sensors.md`` for every modelling choice and how far to trust it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ballbeam_env import checks
from ballbeam_env.sensors.firmware import (
    _N_CODES,
    LEFT,
    MIN_RANGE_MM,
    RANGE_LEVEL_MM,
    RIGHT,
    VOLT_LEVEL_CODE,
    _check_sensor,
    build_range_lut,
)

_CONVERSION_S = 104e-6
"""One ATmega328 conversion: 13 ADC clocks at 16 MHz / 128 (prescaler, line 123) = 104 µs,
the spacing Côrte Real (2021) quotes for Fig. 12 (§2.3.2.2.1)."""


@dataclass(frozen=True)
class SensorParams:
    """The two GP2Y0A21YK0F sensors and the ADC sampling, each field with its source.

    Defaults are the bench's own two sensors (Côrte Real (2021)); :meth:`randomized` draws another
    pair of units within the datasheet's spread. Geometry (sensor faces, ball radius, end stops) is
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
    right window's first sample is a left conversion (``docs/sensors.md``, "ADC windows")."""
    right_window_delay_s: float = 0.0
    """s: extra time between the left window's last sample and the right window's first,
    beyond one sample spacing. 0: 72 back-to-back conversions; see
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
    """Smallest spike, codes above the held output (upward; ≥ 3 codes; the choice of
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

    # --- transfer beyond the calibration table (datasheet, Côrte Real (2021) Figs. 10–11) ---------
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
    of Côrte Real (2021)). Between it and 65 mm the table's last zone is continued in 1/d."""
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
                checks.finite(spec.name, value)
        checks.attributes(
            self,
            positive=(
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
            ),
            non_negative=(
                "period_spread_s",
                "right_window_delay_s",
                "spike_first_delay_s",
                "crosstalk_near_code",
                "crosstalk_far_code",
                "crosstalk_exponent",
                "datasheet_vo_80cm_spread_v",
                "datasheet_delta_vo_spread_v",
            ),
        )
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
    datasheet's near-linear law, Côrte Real (2021) Fig. 11) through the knots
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

    The calibration of Côrte Real (2021): a still ball at each ``RANGE_LEVEL_MM`` distance, the code
    the firmware reads there. Without noise that is the unit's transfer curve at the distance on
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
