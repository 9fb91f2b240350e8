"""Summary statistics of a firmware log: what the fit regresses the bench's numbers on.

The log holds the firmware's fused reading ``xt``, its estimates ``y``, ``x``, ``xp`` and the
commanded tilt ``theta``, 50 per second; no true position. The statistics are:

- **Sensor clocks.** The reading changes only when the sensor in use updates (beyond ±90 mm a
  single sensor gives ``xt``: the right one for x > 0). While the ball moves every update
  changes the code, so the mean number of cycles between changes there is the period in
  cycles (one per side). At rest, the share of updates that still change the code and the size
  of those changes measure the noise.
- **Square response**, per half-period of the square wave after the first (the first starts
  where the ball was put): the step metrics of :func:`ballbeam_env.metrics.step_metrics` on
  ``x`` (overshoot, settling to 5 %, rise time, steady-state error), the ripple
  (:func:`~ballbeam_env.metrics.oscillation_amplitude`) and the mean, spread and activity of
  ``theta`` over the hold's last 4 s (the second half of a shorter hold), and the tilt's
  peak. Averaged over the half-periods of each sign, then as the mean and half the difference
  of the two signs (the level offset and the droop's and backlash's sides show in the
  difference). :func:`step_rows` adds the step-locked traces, ``x`` and ``theta``
  (sign-normalised) at fixed lags after the step (:data:`ROW_NAMES`), for the sensitivity
  study (``scripts/fit_sensitivity.py``); the regression does not use them (see
  docs/fitting.md).
"""

from __future__ import annotations

import math

import numpy as np

from ballbeam_apps.fitting.log import CYCLE_S, ParsedLog, Segment
from ballbeam_env.metrics import oscillation_amplitude, reference_steps, step_metrics

__all__ = [
    "FEATURE_NAMES",
    "ROW_NAMES",
    "features",
    "sensor_periods",
    "square_metrics",
    "step_rows",
]

_SIDE_MM = 100.0  # beyond this |xt|, one sensor alone gives the reading
_MOVING_MM_PER_S = 120.0
_TAIL_S = 4.0
_STEP_NAMES = (
    "overshoot",
    "settling_s",
    "rise_s",
    "error_mm",
    "ripple_mm",
    "theta_mean",
    "theta_std",
    "theta_activity",
    "theta_peak",
    "x_tail_std",
)
_X_LAGS = (5, 10, 15, 20, 25, 30, 40, 50, 70, 100, 150)
_THETA_LAGS = (0, 1, 2, 3, 4, 6, 8, 10, 15, 20, 30, 50)
_TRACE_NAMES = tuple(f"x_at_{k}" for k in _X_LAGS) + tuple(f"theta_at_{k}" for k in _THETA_LAGS)
ROW_NAMES = _STEP_NAMES + _TRACE_NAMES
"""The statistics of one half-period (:func:`step_rows`), before the two signs are combined."""
_SENSOR_NAMES = ("period_s", "gap_moving", "rest_change_share", "rest_step_mm")
_BAND_HZ = (14.0, 25.0)  # the aliases of 1/P for the datasheet's periods (and beyond)
_NFFT = 2**18  # zero-padded: 0.0002 Hz bins
FEATURE_NAMES: tuple[str, ...] = tuple(
    [f"{s}_{side}" for side in ("left", "right") for s in _SENSOR_NAMES]
    + [f"{n}_{k}" for n in _STEP_NAMES for k in ("mean", "half_diff")]
)


def _sensor_stats(seg: Segment, side: int) -> tuple[float, float, float, float, float]:
    """(cycles moving, changes moving, rest updates…) for one side (−1 left, +1 right)."""
    xt, x = seg.column("xt"), seg.column("x")
    ok = np.isfinite(xt[1:]) & np.isfinite(xt[:-1])
    on_side = (side * xt[1:] > _SIDE_MM) & (side * xt[:-1] > _SIDE_MM) & ok
    changed = (xt[1:] != xt[:-1]) & ok
    speed = np.full(len(x) - 1, np.nan)
    k = 5
    if len(x) > 2 * k:
        v = np.abs(x[2 * k :] - x[: -2 * k]) / (2 * k * CYCLE_S)
        speed[k - 1 : k - 1 + len(v)] = v
    moving = on_side & (speed > _MOVING_MM_PER_S)
    resting = on_side & (speed < 10.0)
    step = np.abs(xt[1:] - xt[:-1])
    return (
        float(moving.sum()),
        float((changed & moving).sum()),
        float(resting.sum()),
        float((changed & resting).sum()),
        float(step[changed & resting].sum()),
    )


def _changes(seg: Segment, side: int) -> tuple[np.ndarray, np.ndarray]:
    """Cycles on one side's sensor (−1 left, +1 right) and whether the reading changed."""
    xt = seg.column("xt")
    ok = np.isfinite(xt[1:]) & np.isfinite(xt[:-1])
    on = (side * xt[1:] > _SIDE_MM) & (side * xt[:-1] > _SIDE_MM) & ok
    return on, (xt[1:] != xt[:-1]) & on


def sensor_periods(log: ParsedLog) -> tuple[float, float]:
    """The (left, right) sensors' update periods, s, from when their readings change.

    A reading changes only in a cycle in which its sensor updated, so the change indicator
    carries the update clock, sampled at 50 Hz: its spectrum peaks at the alias ``f`` of 1/P,
    which is ``1/P`` or ``50 Hz − 1/P`` — both possible within the datasheet's spread. The
    the candidate whose update grid (period refined, phase fitted) best explains which cycles
    changed decides (:func:`_grid_fit`). NaN where a side has too few changes.
    """
    out = []
    freqs = np.fft.rfftfreq(_NFFT, CYCLE_S)
    band = (freqs >= _BAND_HZ[0]) & (freqs <= _BAND_HZ[1])
    for side in (-1, 1):
        power = np.zeros(int(band.sum()))
        best: tuple[int, Segment | None] = (0, None)
        for seg in log.segments:
            on, changed = _changes(seg, side)
            if changed.sum() < 20 or seg.cycles > _NFFT:
                continue
            z = np.where(on, changed - changed[on].mean(), 0.0)
            power += np.abs(np.fft.rfft(z, _NFFT)[band]) ** 2
            if changed.sum() > best[0]:
                best = (int(changed.sum()), seg)
        if best[1] is None:
            out.append(np.nan)
            continue
        f = float(freqs[band][int(np.argmax(power))])
        on, changed = _changes(best[1], side)
        candidates = [p for p in (1.0 / f, 1.0 / (1.0 / CYCLE_S - f)) if 0.025 <= p <= 0.055]
        if not candidates:
            out.append(np.nan)
            continue
        out.append(max(_grid_fit(on, changed, p) for p in candidates)[1])
    return out[0], out[1]


def _grid_fit(on: np.ndarray, changed: np.ndarray, period: float) -> tuple[float, float]:
    """The update grid near ``period`` (its phase free) that best explains which cycles on
    this side changed: (log-likelihood, period). A cycle changes with probability ``q`` when
    the grid puts an update in it and ``e`` when not (both fitted; the true grid has e ≈ 0)."""
    t = (np.flatnonzero(on) + 1) * CYCLE_S
    c = changed[on]
    periods = period * (1.0 + np.linspace(-4e-4, 4e-4, 41))
    fractions = np.linspace(0.0, 1.0, 64, endpoint=False)
    best = (-np.inf, period)
    for p in periods:
        phi = fractions[:, None] * p
        u = (np.floor((t - phi) / p) - np.floor((t - CYCLE_S - phi) / p)) > 0
        n11 = (u & c).sum(axis=1)
        n10 = (u & ~c).sum(axis=1)
        n01 = (~u & c).sum(axis=1)
        n00 = (~u & ~c).sum(axis=1)
        q = np.clip(n11 / np.maximum(n11 + n10, 1), 1e-4, 1 - 1e-4)
        e = np.clip(n01 / np.maximum(n01 + n00, 1), 1e-4, 1 - 1e-4)
        ll = n11 * np.log(q) + n10 * np.log(1 - q) + n01 * np.log(e) + n00 * np.log(1 - e)
        # The complementary grid fits as well with q and e swapped: an update must be what
        # makes a change (q > e).
        ll = np.where(q > e, ll, -np.inf)
        if ll.max() > best[0]:
            best = (float(ll.max()), float(p))
    return best


def _step_rows(seg: Segment) -> list[tuple[float, list[float]]]:
    """(target sign, statistics) of each complete half-period after the first."""
    xr, x, theta = seg.column("xr"), seg.column("x"), seg.column("theta")
    good = np.isfinite(xr)
    if good.sum() < 10:
        return []
    idx = np.flatnonzero(good)
    t = idx * CYCLE_S
    steps = reference_steps(t, xr[idx])
    half = 0.5 * float(seg.settings.get("period", 20.0))
    tail_s = min(_TAIL_S, 0.5 * half)  # a short period: each hold's second half
    rows = []
    for i, s in enumerate(steps):
        last = i == len(steps) - 1
        duration = (s.stop - s.start) * CYCLE_S
        if duration < min(_TAIL_S + 2.0, 0.9 * half) or abs(s.y_final - s.y0) < 50.0:
            continue
        if last and len(steps) > 1:
            prev = steps[i - 1]
            if duration < 0.9 * (prev.stop - prev.start) * CYCLE_S:
                continue  # the log ends mid-hold
        sl = idx[s.start : s.stop]
        ts, xs, th = t[s.start : s.stop], x[sl], theta[sl]
        fin = np.isfinite(xs)
        m = step_metrics(ts[fin], xs[fin], s.y0, s.y_final, band=0.05, t0=ts[0])
        tail = ts >= ts[-1] - tail_s
        tail_th = th[tail][np.isfinite(th[tail])]
        tail_x = xs[tail][np.isfinite(xs[tail])]
        sign = math.copysign(1.0, s.y_final)
        head = th[: int(1.0 / CYCLE_S)]
        rows.append(
            (
                sign,
                [
                    m.overshoot,
                    min(m.settling_time, duration),
                    min(m.rise_time, duration),
                    sign * m.steady_state_error,
                    oscillation_amplitude(tail_x) if tail_x.size else np.nan,
                    sign * float(np.mean(tail_th)) if tail_th.size else np.nan,
                    float(np.std(tail_th)) if tail_th.size else np.nan,
                    float(np.mean(np.abs(np.diff(tail_th)))) if tail_th.size > 1 else np.nan,
                    float(np.nanmax(np.abs(head))) if np.isfinite(head).any() else np.nan,
                    float(np.std(tail_x)) if tail_x.size else np.nan,
                    *_at(sign * xs, _X_LAGS),
                    *_at(sign * th, _THETA_LAGS),
                ],
            )
        )
    return rows


def _at(trace: np.ndarray, lags: tuple[int, ...]) -> list[float]:
    """The trace at these lags (cycles after the step; NaN beyond it)."""
    return [float(trace[k]) if k < len(trace) else np.nan for k in lags]


def features(log: ParsedLog) -> np.ndarray:
    """The log's statistics, in :data:`FEATURE_NAMES` order (NaN where a log lacks one)."""
    out: list[float] = []
    periods = sensor_periods(log)
    for side, period in zip((-1, 1), periods, strict=True):
        totals = np.zeros(5)
        for seg in log.segments:
            if seg.cycles > 20:
                totals += _sensor_stats(seg, side)
        moving, changes, rest, rest_changes, rest_step = totals
        gap = moving / changes if changes > 0 else np.nan
        out += [
            period,
            gap,
            (rest_changes / rest) * gap if rest > 0 and np.isfinite(gap) else np.nan,
            rest_step / rest_changes if rest_changes > 0 else np.nan,
        ]
    rows = [r for seg in log.segments for r in _step_rows(seg)]
    by_sign = {}
    for sign in (-1.0, 1.0):
        values = np.array([v[: len(_STEP_NAMES)] for s, v in rows if s == sign])
        by_sign[sign] = (
            np.nanmean(values, axis=0) if len(values) else np.full(len(_STEP_NAMES), np.nan)
        )
    for j in range(len(_STEP_NAMES)):
        pos, neg = by_sign[1.0][j], by_sign[-1.0][j]
        out += [0.5 * (pos + neg), 0.5 * (pos - neg)]
    return np.array(out, dtype=float)


def step_rows(log: ParsedLog) -> tuple[np.ndarray, np.ndarray, int, int]:
    """The half-periods' statistics (:data:`ROW_NAMES`: those :func:`features` averages, then
    the step-locked traces): (the mean of the + steps then of the − steps, each step's residual
    from its sign's mean, the numbers of + and − steps). For the sensitivity study
    (``scripts/fit_sensitivity.py``)."""
    rows = [r for seg in log.segments for r in _step_rows(seg)]
    means, resid, counts = [], [], []
    for sign in (1.0, -1.0):
        a = np.array([v for s, v in rows if s == sign]).reshape(-1, len(ROW_NAMES))
        m = np.nanmean(a, axis=0) if len(a) else np.full(len(ROW_NAMES), np.nan)
        means.append(m)
        resid.append(a - m)
        counts.append(len(a))
    return np.concatenate(means), np.concatenate(resid), counts[0], counts[1]


def square_metrics(log: ParsedLog) -> dict[str, float]:
    """Overshoot (fraction), settling time to 5 % (s) and ripple (mm, half peak-to-peak over
    each hold's last 4 s) of the firmware's ``x``, averaged over the half-periods used."""
    rows = [v for seg in log.segments for _, v in _step_rows(seg)]
    if not rows:
        return {"overshoot": np.nan, "settling_s": np.nan, "ripple_mm": np.nan}
    a = np.array(rows)
    return {
        "overshoot": float(np.nanmean(a[:, 0])),
        "settling_s": float(np.nanmean(a[:, 1])),
        "ripple_mm": float(np.nanmean(a[:, 4])),
    }
