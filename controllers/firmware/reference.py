"""The firmware's reference generator (Côrte Real (2021), Appendix A, lines 18–27, 148–173)."""

from __future__ import annotations

import numpy as np

from controllers.firmware.avr import F32, FOUR, HALF, MILLION, ONE, PI, THOUSAND, THREE, TWO, ZERO
from controllers.firmware.params import FirmwareParams

__all__ = ["ReferenceGenerator"]


def _reference_period_us(period_s: float) -> int:
    """``Tr = commandValue * 1e6`` (line 570): float32 product truncated to unsigned long."""
    return int(F32(period_s) * MILLION)


class ReferenceGenerator:
    """The reference generator, lines 18–27 and 148–173 (firmware names ``tr``, ``Tr``, ``tf``).

    Parameters
    ----------
    params
        Wave, period, peak and initial ``xr`` are taken from it.
    """

    __slots__ = ("wave", "peak", "xr", "tr", "Tr", "tf", "_step")

    def __init__(self, params: FirmwareParams) -> None:
        self.tr = 0  # line 23: unsigned long, µs
        self.tf = ZERO  # line 25
        self.Tr = _reference_period_us(params.reference_period)  # line 22
        self.xr = F32(params.xr_mm) / THOUSAND  # line 26
        self.configure(params)

    def configure(self, params: FirmwareParams) -> None:
        """Load wave, peak and the cycle's time step; leaves ``tr``, ``Tr`` and ``xr`` alone."""
        self.wave = params.wave
        self.peak = F32(params.peak_mm) / THOUSAND  # line 558: peak = commandValue / 1e3
        self._step = F32(params.sample_period) * MILLION  # line 150: T*1e6, float

    def advance(self) -> np.float32:
        """One cycle, lines 150–173; returns ``xr`` in m."""
        # Line 150: unsigned long += float is formed in float32 and truncated back.
        tr = int(F32(self.tr) + self._step)
        if tr >= self.Tr:  # lines 151–152: one subtraction, unsigned
            tr -= self.Tr
        self.tr = tr
        tf = F32(tr) / F32(self.Tr)  # line 153
        self.tf = tf
        wave = self.wave
        if wave == 1:  # line 156
            self.xr = np.sin(TWO * PI * tf) * self.peak
        elif wave == 2:  # lines 159–162
            self.xr = self.peak if tf < HALF else -self.peak
        elif wave == 3:  # lines 165–168
            if tf < HALF:
                self.xr = (FOUR * tf - ONE) * self.peak
            else:
                self.xr = (THREE - FOUR * tf) * self.peak
        elif wave == 4:  # line 171
            self.xr = (TWO * tf - ONE) * self.peak
        # wave 0 (no case): xr keeps its value.
        return self.xr

    def restart(self) -> None:
        """Line 229: ``tr = 0`` when control engages."""
        self.tr = 0

    def set_period(self, period_s: float) -> None:
        """The ``period`` command, lines 569–571: new ``Tr``, same phase (float32)."""
        phase = F32(self.tr) / F32(self.Tr)
        self.Tr = _reference_period_us(period_s)
        self.tr = int(phase * F32(self.Tr))
