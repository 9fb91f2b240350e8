"""Each Sharp unit's update clock, found from the frames in which its reading changed.

A GP2Y0A21YK0F holds its output between updates, one every P ≈ 38 ms on its own oscillator
(Côrte Real (2021) §2.3.2.2.3; datasheet 38.3 ± 9.6 ms), and each update shows the distance
measured over the LED burst that followed the previous one (datasheet timing chart, Côrte Real
(2021) Fig. 13). The firmware samples at the start of every 20 ms frame, so a reading is 0–P
older than its update, plus the update's own age: P less the burst's centre. A controller that
assumes the mean age misplaces a ball moving at 1 m/s by up to ±20 mm.

The reading itself says when updates happen: the mode-filtered code can change only in a frame
in which the unit updated (``tests/test_sensors.py``), though an update often leaves the code
as it was. :class:`UpdateClock` keeps the set of clocks (u₀, P), updates at u₀ + k P, that
agree with every frame in which the reading changed. Each such frame says: an update fell in
the window (a, b] between the two samplings, i.e. a < u₀ + k P ≤ b for some whole k. In the
(u₀, P) plane that is a strip; the feasible set is a convex polygon per consistent numbering k
of the changes, clipped by each new strip. Several numberings can survive a few changes (two
changes 120 ms apart fit three updates of 40 ms as well as four of 30 ms); a wrong one dies as
soon as a change falls where it has no update, and a change that no polygon explains (a fault,
a glitch) restarts the clock from that change.

One wrong clock is not refuted by changes alone for many seconds: the frame's alias, of
frequency 1/T − 1/P (P = 39.4 ms and 40.6 ms put updates into almost the same frames; they
part one frame in ≈ 2.6 s). While both fit, :meth:`UpdateClock.last_update` answers None and
the caller falls back to the mean age. (Counting the frames in which a clock has an update but
a fast ball's reading did not change does separate them, but dropped the right clock often
enough to cost more than it gained: worst 2 % settling 2.2–2.8 s against 1.5–1.7 s.)

Only the firmware's own knowledge is used: the frame period, the ADC window's timing and the
datasheet's period range. The drawn unit's period and phase are never read.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["UpdateClock", "window_centres_s"]


def window_centres_s(sensor_params: object) -> tuple[float, float]:
    """s after the frame's start at which each sensor's window sees an update, (left, right).

    The mode filter takes the majority of a window's samples, so an update counts for the frame
    whose window it reaches before the window's middle conversion: sample (n − 1)/2 of the left
    window, and of the right window's own conversions (its first ``channel_switch_lag_samples``
    samples are still left conversions).

    Parameters
    ----------
    sensor_params : SensorParams
        ``env.unwrapped.sensors.params``.
    """
    n = sensor_params.samples_per_window
    lag = sensor_params.channel_switch_lag_samples
    spacing = sensor_params.sample_spacing_s
    return (0.5 * (n - 1) * spacing, (n + lag + 0.5 * (n - lag - 1)) * spacing)


class UpdateClock:
    """The update clocks (u₀, P) of one sensor consistent with the changes of its reading.

    Parameters
    ----------
    period_min_s, period_max_s : float
        s: the range the unit's period may have (the datasheet's 38.3 ± 9.6 ms); the smallest
        must exceed the longest window given to :meth:`add_change`, so that a window holds at
        most one update.
    max_hypotheses : int
        How many numberings to keep while several fit (the narrowest in P are kept).

    Raises
    ------
    ValueError
        If the periods are not 0 < min < max, or ``max_hypotheses`` < 1.
    """

    EDGE_S = 5e-5
    """s: a change must put its update this far inside its window; a clock that only grazes
    the windows' edges (an update exactly on every boundary, e.g. P = 2 frames) is not kept."""

    def __init__(self, period_min_s: float, period_max_s: float, max_hypotheses: int = 64) -> None:
        if not (0.0 < period_min_s < period_max_s and math.isfinite(period_max_s)):
            raise ValueError(
                f"period_min_s={period_min_s!r}, period_max_s={period_max_s!r}: allowed "
                "0 < period_min_s < period_max_s (s)"
            )
        if not isinstance(max_hypotheses, int) or max_hypotheses < 1:
            raise ValueError(f"max_hypotheses={max_hypotheses!r}: allowed an integer >= 1")
        self.period_min_s, self.period_max_s = float(period_min_s), float(period_max_s)
        self.max_hypotheses = max_hypotheses
        self.polygons: list[NDArray[np.float64]] = []
        """Feasible sets, each an (m, 2) array of (u₀, P) vertices in order."""
        self.restarts = 0
        """How many times a change fitted no clock and the clock started again from it."""

    def reset(self) -> None:
        """Forget every change (a new episode: new phases)."""
        self.polygons = []
        self.restarts = 0

    @staticmethod
    def _clip(
        poly: NDArray[np.float64], k: int, bound: float, above: bool
    ) -> NDArray[np.float64] | None:
        # Sutherland–Hodgman against one half-plane: u₀ + k P ≥ bound (above) or ≤ bound.
        side = poly[:, 0] + k * poly[:, 1] - bound
        if not above:
            side = -side
        out = []
        n = len(poly)
        for i in range(n):
            p, q, sp, sq = poly[i], poly[(i + 1) % n], side[i], side[(i + 1) % n]
            if sp >= 0.0:
                out.append(p)
            if (sp >= 0.0) != (sq >= 0.0):
                out.append(p + sp / (sp - sq) * (q - p))
        return np.array(out) if len(out) >= 3 else None

    def add_change(self, a: float, b: float) -> None:
        """The reading changed between the samplings at a and b (s): an update fell in (a, b]."""
        if not self.polygons:
            lo, hi = self.period_min_s, self.period_max_s
            self.polygons = [np.array([[a, lo], [b, lo], [b, hi], [a, hi]], dtype=float)]
            return
        kept = []
        for poly in self.polygons:
            u0, period = poly[:, 0], poly[:, 1]
            for k in range(
                math.floor(np.min((a - u0) / period)), math.floor(np.max((b - u0) / period)) + 2
            ):
                p = self._clip(poly, k, a + self.EDGE_S, above=True)
                if p is not None:
                    p = self._clip(p, k, b - self.EDGE_S, above=False)
                if p is not None:
                    kept.append(p)
        if not kept:  # no clock explains this change: start again from it
            self.restarts += 1
            self.polygons = []
            self.add_change(a, b)
            return
        if len(kept) > self.max_hypotheses:
            kept.sort(key=lambda p: float(np.ptp(p[:, 1])))
            kept = kept[: self.max_hypotheses]
        self.polygons = kept

    def last_update(
        self, t: float, spread_max_s: float = 6e-3, period_spread_max_s: float = 1e-3
    ) -> tuple[float, float] | None:
        """The latest update at or before t and the period, if the clocks agree on them.

        Parameters
        ----------
        t : float
            s, on the clock of :meth:`add_change`.
        spread_max_s, period_spread_max_s : float
            s: the largest spread of that update's time, and of the period, over every
            feasible clock for which the answer counts as known.

        Returns
        -------
        (float, float) or None
            (update time, period), s; None while the clock is not known that well.
        """
        if not self.polygons:
            return None
        times, periods = [], []
        for poly in self.polygons:
            k = math.floor((t - float(poly[:, 0].mean())) / float(poly[:, 1].mean()))
            times.append(poly[:, 0] + k * poly[:, 1])
            periods.append(poly[:, 1])
        u, p = np.concatenate(times), np.concatenate(periods)
        # An update within the spread of t is numbered by the clocks' centre: it may be one period
        # off on that frame (a reading then looks one period too old or too new). Answering None
        # instead, and leaving such frames uncorrected, settled worse (2.2-2.8 s against 1.5-1.7 s
        # worst case on Côrte Real (2021)'s square test): the reading then jumps between two ages.
        if np.ptp(u) > spread_max_s or np.ptp(p) > period_spread_max_s:
            return None
        return float(u.mean()), float(p.mean())
