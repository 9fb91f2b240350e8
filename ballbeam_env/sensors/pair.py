"""The bench's two IR sensors sampled in time: ball positions in, raw ADC windows out.

:class:`SensorPair` runs each unit of :class:`~ballbeam_env.sensors.SensorParams` on its own
clock and turns the ball's position history into the raw 8-bit ADC windows the firmware samples
at the start of every 20 ms frame (Côrte Real (2021) §2.3.2): each sensor's sample-and-hold
clock and one-period latency, its calibrated transfer curve, 19.5 mV output steps, the
periodic LED spikes of Fig. 12, optical cross-talk between the facing sensors, and faults
injected on purpose. The sample loop itself is :mod:`ballbeam_env.sensor_kernel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ballbeam_env import sensor_kernel as _kernel
from ballbeam_env.params import BenchParams, bench_params
from ballbeam_env.sensors.firmware import _RANGE_LUT_MM, LEFT, RIGHT, _check_sensor
from ballbeam_env.sensors.sharp import SensorParams, _curve, calibrated_range_lut, transfer_code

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
        for its own sensors, the procedure of Côrte Real (2021)); False, the listing's table
        whatever the units (a randomised unit is then a *miscalibrated* sensor). Identical for the
        bench's units. Read at every :meth:`reset`, so it may be changed between episodes.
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
        self._periods = (unit.period_left_s, unit.period_right_s)
        self._phases = tuple(float(p) for p in self._rng.uniform(0.0, 1.0, 2) * self._periods)
        same_unit = unit is getattr(self, "_unit", None) and self._lut_of == self.recalibrate
        self._unit = unit
        if not same_unit:  # the unit's curves, table and timing (kept while the unit is)
            self._curves = (_curve(unit, LEFT), _curve(unit, RIGHT))
            self._range_lut = calibrated_range_lut(unit) if self.recalibrate else _RANGE_LUT_MM
            self._lut_of = self.recalibrate
            # Burst timing scales with each sensor's own clock (see spike_timing_period_s).
            scales = [period / unit.spike_timing_period_s for period in self._periods]
            self._spike_delay_s = tuple(unit.spike_first_delay_s * s for s in scales)
            self._spike_interval_s = tuple(unit.spike_interval_s * s for s in scales)
            # Positions older than two periods can no longer be needed by any update.
            self._lookback_s = 2.0 * max(self._periods) + unit.sample_spacing_s
            self._knots = np.array([[c.u_knots, c.code_knots] for c in self._curves])
            self._unit_params = self._pack_kernel_params()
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
        self._kernel_params = self._unit_params.copy()
        for s in (LEFT, RIGHT):  # this episode's clock phases
            q = _kernel.PER_SENSOR_START + s * _kernel.PER_SENSOR
            self._kernel_params[q + _kernel.PHASE_S] = self._phases[s]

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

    # --- faults (the UFPA bench's pathologies on purpose) ------------------------------------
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

    def _adc_windows_into(self, t: float, x: float, out: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """:meth:`adc_windows` into the environment's own buffer ``out`` (known to be a
        C-contiguous (2, samples_per_window) uint8 array: not checked again), t a float."""
        n = self._n_hist
        if t > self._last_t and n < self._hist_t.size and abs(x) <= self._end_stop_m:
            self._hist_t[n] = t  # _record's common case: a later time, room left, x valid
            self._hist_x[n] = x
            self._n_hist = n + 1
            self._last_t = t
        else:
            self._record(t, x)
        self._fill(out.reshape(-1), t, self._runs)
        return out

    def raw_samples(self, t: float, x: float, sensor: int, n_samples: int) -> NDArray[np.uint8]:
        """n consecutive raw conversions of one channel from time t (as Côrte Real (2021) Fig. 12).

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
