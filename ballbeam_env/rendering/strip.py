"""A strip chart under the scene: x(t) and x_ref(t) so far, drawn as the episode runs.

The square-wave figure of Côrte Real (2021) (Fig. 42, reference and measured ball position
against time) building up live under each video frame. :class:`StripChart` draws its axes once
and then only the new segment of each curve per :meth:`~StripChart.add`, so a frame costs an
array copy, not a plot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ballbeam_env.checks import positive_int
from ballbeam_env.rendering.overlays import _check_color, _check_frame, _text_mask

__all__ = ["BALL_COLOR", "REFERENCE_COLOR", "StripChart", "stack_strip"]

#: The curve colours: x in the ball's amber, x_ref in the reference marker's red (the same
#: colours as in the scene, ``assets/ballbeam.xml`` materials ``ball_paint`` and ``marker``).
BALL_COLOR = (255, 196, 20)
REFERENCE_COLOR = (235, 40, 40)
_BACKGROUND = (22, 24, 28)
_GRID = (70, 74, 82)
_AXIS_TEXT = (200, 204, 210)
_LABEL = 12  # font size of the axis labels, px


def _blend_text(canvas: np.ndarray, text: str, left: int, top: int, color: Sequence[int]) -> int:
    """Draw ``text`` with its box's top-left at (left, top), clipped; returns its width."""
    mask = _text_mask(text, _LABEL)
    h, w = mask.shape
    y0, x0 = max(top, 0), max(left, 0)
    y1, x1 = min(top + h, canvas.shape[0]), min(left + w, canvas.shape[1])
    if y1 > y0 and x1 > x0:
        region = canvas[y0:y1, x0:x1].astype(np.float32)
        cover = mask[y0 - top : y1 - top, x0 - left : x1 - left, None]
        region += (np.asarray(color, np.float32) - region) * cover
        canvas[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
    return w


class StripChart:
    """x(t) and x_ref(t) of one episode so far, as an ``(height, width, 3)`` uint8 image.

    Parameters
    ----------
    width, height : int
        Image size, px (``width``: the frame's, so :func:`stack_strip` can put it under it).
    duration : float
        s: the time axis spans ``t0 .. t0 + duration`` (the episode's length); a point later
        than that starts a new page (the axis shifts by ``duration``).
    x_range : float
        m: the position axis spans ``-x_range .. +x_range`` (the bench's sensed travel);
        points outside are drawn at the edge.
    t0 : float
        s: the time at the left edge.

    Examples
    --------
    >>> strip = StripChart(640, 120, duration=40.0, x_range=0.25)
    >>> for t, x, x_ref in samples:  # doctest: +SKIP
    ...     strip.add(t, x, x_ref)
    ...     frame = stack_strip(scene_frame, strip.image())
    """

    def __init__(
        self,
        width: int,
        height: int = 120,
        *,
        duration: float,
        x_range: float,
        t0: float = 0.0,
    ) -> None:
        self.width = positive_int("width", width, "number of pixels")
        self.height = positive_int("height", height, "number of pixels")
        if self.height < 40 or self.width < 80:
            raise ValueError(f"width={width}, height={height}: a strip needs at least 80 x 40 px")
        for name, value in (("duration", duration), ("x_range", x_range)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value!r} must be a finite number > 0")
        if not math.isfinite(t0):
            raise ValueError(f"t0={t0!r} must be a finite time in seconds")
        self.duration, self.x_range, self.t0 = float(duration), float(x_range), float(t0)
        self._colors = tuple(
            _check_color(name, c).astype(np.uint8)
            for name, c in (("x", BALL_COLOR), ("x_ref", REFERENCE_COLOR))
        )
        # The plot area: a left margin for the mm labels (a strip under 80 px high has none),
        # a line at the top for the legend.
        self._labels = self.height >= 80
        self._left, self._right = (44 if self._labels else 6), self.width - 8
        self._top, self._bottom = 16, self.height - 6
        self._axes = self._draw_axes()
        self.reset(t0)

    # -- mapping --
    def _col(self, t: float) -> float:
        span = self._right - self._left
        return self._left + (t - self.t0) / self.duration * span

    def _row(self, x: float) -> float:
        x = min(max(x, -self.x_range), self.x_range)
        return self._top + (self.x_range - x) / (2 * self.x_range) * (self._bottom - self._top)

    def _draw_axes(self) -> np.ndarray:
        canvas = np.empty((self.height, self.width, 3), np.uint8)
        canvas[:] = _BACKGROUND
        # Grid lines every 100 mm (50 mm on a short axis), labelled, and at the axis's ends.
        step = 0.1 if self.x_range >= 0.15 else 0.05
        n = math.floor(self.x_range / step + 1e-9)
        ticks = step * np.arange(-n, n + 1)
        for x in (-self.x_range, self.x_range):
            canvas[int(round(self._row(x))), self._left : self._right + 1] = _GRID
        for x in ticks:
            row = int(round(self._row(float(x))))
            canvas[row, self._left : self._right + 1] = _GRID
            if self._labels:
                label = f"{x * 1e3:+.0f}" if abs(x) > 1e-12 else "0 mm"
                _blend_text(canvas, label, 2, row - _LABEL // 2, _AXIS_TEXT)
        canvas[self._top : self._bottom + 1, self._left] = _GRID
        left = self._left + 4
        for text, color in (("x (ball)", BALL_COLOR), ("x_ref", REFERENCE_COLOR)):
            canvas[7:9, left : left + 14] = color
            left += 18 + _blend_text(canvas, text, left + 18, 1, _AXIS_TEXT) + 14
        if self.width >= 320:
            label = f"{self.duration:.0f} s"
            width = _text_mask(label, _LABEL).shape[1]
            _blend_text(canvas, label, self._right - width, 1, _AXIS_TEXT)
        canvas.setflags(write=False)
        return canvas

    # -- drawing --
    def reset(self, t0: float | None = None) -> None:
        """Clear the curves (a new episode, or a new page from ``t0``)."""
        if t0 is not None:
            self.t0 = float(t0)
        self._canvas = self._axes.copy()
        self._last: tuple[float, float, float] | None = None

    def _segment(self, c0: float, r0: float, c1: float, r1: float, color: np.ndarray) -> None:
        """A 2 px thick line; short ones (most: one control step) point by point, as numpy's
        per-call overhead would cost more than the pixels."""
        n = int(max(abs(c1 - c0), abs(r1 - r0))) + 1
        canvas, width, height = self._canvas, self.width, self.height
        if n <= 16:
            for i in range(n + 1):
                col = round(c0 + (c1 - c0) * i / n)
                if 0 <= col < width:
                    row = min(max(round(r0 + (r1 - r0) * i / n), 0), height - 1)
                    canvas[row : row + 2, col] = color
            return
        cols = np.rint(np.linspace(c0, c1, n + 1)).astype(int)
        rows = np.rint(np.linspace(r0, r1, n + 1)).astype(int)
        ok = (cols >= 0) & (cols < width)
        cols, rows = cols[ok], np.clip(rows[ok], 0, height - 1)
        canvas[rows, cols] = color
        canvas[np.minimum(rows + 1, height - 1), cols] = color

    def add(self, t: float, x: float, x_ref: float) -> None:
        """Append one sample: the curves are extended from the previous sample to this one.

        A ``t`` earlier than the last one starts the curves again (a new episode); one past
        the axis's end starts a new page.
        """
        t, x, x_ref = float(t), float(x), float(x_ref)
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(x_ref)):
            raise ValueError(f"t={t!r}, x={x!r}, x_ref={x_ref!r} must be finite")
        if self._last is not None and t < self._last[0]:
            self.reset(t)
        elif t > self.t0 + self.duration * (1 + 1e-9):  # not for a rounding error at the end
            self.reset(self.t0 + self.duration * math.floor((t - self.t0) / self.duration))
        c1 = self._col(t)
        if self._last is None:
            self._last = (t, x, x_ref)
        t_prev, x_prev, ref_prev = self._last
        c0 = self._col(t_prev)
        # The reference first, so the ball's curve stays on top where they meet.
        self._segment(c0, self._row(ref_prev), c1, self._row(x_ref), self._colors[1])
        self._segment(c0, self._row(x_prev), c1, self._row(x), self._colors[0])
        self._last = (t, x, x_ref)

    def image(self) -> np.ndarray:
        """The strip as it stands: a new ``(height, width, 3)`` uint8 array."""
        return self._canvas.copy()

    def pixel(self, t: float, x: float) -> tuple[int, int]:
        """(col, row) of the point (t, x) in :meth:`image` (for tests and annotations)."""
        return int(round(self._col(float(t)))), int(round(self._row(float(x))))


def stack_strip(frame: np.ndarray, strip: np.ndarray) -> np.ndarray:
    """The frame with the strip under it: ``(H + h, W, 3)`` uint8, a new array."""
    frame = _check_frame("frame", frame)
    strip = _check_frame("strip", strip)
    if strip.shape[1] != frame.shape[1]:
        raise ValueError(
            f"strip width {strip.shape[1]} differs from the frame's {frame.shape[1]}: make the "
            "StripChart with the frame's width"
        )
    return np.concatenate([frame, strip], axis=0)
