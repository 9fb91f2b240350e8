"""The Quanser BB01's ball-position sensor: its resistive track read by a 12-bit ADC.

The track is a steel rod beside a nickel-chromium wire-wound resistor; the rolling ball is the
wiper of a potentiometer, so the voltage on the rod is linear in the ball's position (BB01
user manual §2.2.1). Quanser's calibration (``config_bb.m``: K_BS = −L/10 m/V) maps the beam's
length L onto 10 V, ±5 V at its ends; the DAQ reads it with a 12-bit ADC over ±10 V
(0.21 mm per code). :class:`TrackSensor` has the role :class:`ballbeam_env.sensors.SensorPair`
has on the UFPA bench: it turns the true ball position into what the DAQ holds, with

* the linear transfer and the unit's gain and offset errors (randomised per episode on demand);
* white voltage noise (the wiper's contact noise; not published, low trust);
* the ADC's quantisation and range (codes 0–4095, 0 V at code 2048, clipped at the rails);
* no latency: the wiper's voltage is the ball's position now, sampled when the DAQ samples.

The sign is the project's: the voltage rises toward +x (Quanser's negative K_BS only reflects
the direction of its own x axis). The SRV02's encoder, the other input the DAQ reads, belongs
to :class:`ballbeam_env.srv02.SRV02Model`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace

import numpy as np

from ballbeam_env.params import BenchParams, bench_params

__all__ = ["TrackSensor", "TrackSensorParams"]


@dataclass(frozen=True)
class TrackSensorParams:
    """The track and the ADC that reads it."""

    span_v: float = 10.0
    """V over the beam's length L: ±5 V at its ends (Quanser ``config_bb.m``: K_BS = −L/10
    m/V, the BB01 manual's −4.25 cm/V)."""
    adc_bits: int = 12
    """ADC resolution (a Q2-USB-class DAQ's analog input)."""
    adc_range_v: float = 10.0
    """±V, the ADC's input range."""
    noise_v: float = 3e-3
    """V RMS of white noise on each sample (the wiper's contact on the winding). Not published:
    chosen at ≈ 0.6 code (0.13 mm) so that a resting ball flickers between neighbouring codes.
    Low trust."""
    gain: float = 1.0
    """This unit's gain over the nominal calibration (1: calibrated)."""
    offset_v: float = 0.0
    """This unit's offset, V (0: calibrated)."""
    gain_spread: float = 0.02
    """± fraction of the gain drawn per episode with ``randomize=True`` (the calibration's
    error; the track's winding is uniform to better than this). Low trust."""
    offset_spread_v: float = 0.02
    """± V of offset drawn per episode with ``randomize=True`` (≈ 0.9 mm). Low trust."""

    def __post_init__(self) -> None:
        for name in ("span_v", "adc_range_v", "gain"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TrackSensorParams.{name}={value!r} must be positive and finite")
        for name in ("noise_v", "gain_spread", "offset_spread_v"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"TrackSensorParams.{name}={value!r} must be finite and >= 0")
        if not self.gain_spread < 1.0:  # every drawn gain, gain (1 ± spread), stays > 0
            raise ValueError(
                f"TrackSensorParams.gain_spread={self.gain_spread!r} must be < 1 (a drawn gain "
                "gain · (1 ± gain_spread) must stay > 0)"
            )
        if not math.isfinite(self.offset_v):
            raise ValueError(f"TrackSensorParams.offset_v={self.offset_v!r} must be finite")
        bits = self.adc_bits
        if not (
            isinstance(bits, numbers.Integral) and not isinstance(bits, bool) and 1 <= bits <= 24
        ):
            raise ValueError(f"TrackSensorParams.adc_bits={self.adc_bits!r}: allowed 1–24")

    @property
    def codes(self) -> int:
        """Number of ADC codes, 2^bits (4096)."""
        return 1 << self.adc_bits

    @property
    def code_step_v(self) -> float:
        """V per code: 2 · 10 V / 4096 = 4.88 mV."""
        return 2.0 * self.adc_range_v / self.codes

    def randomized(self, rng: np.random.Generator) -> TrackSensorParams:
        """A unit drawn within the spreads (gain and offset)."""
        return replace(
            self,
            gain=self.gain * (1.0 + rng.uniform(-self.gain_spread, self.gain_spread)),
            offset_v=self.offset_v + rng.uniform(-self.offset_spread_v, self.offset_spread_v),
        )


class TrackSensor:
    """The BB01's track and ADC, as the DAQ reads them at each sample.

    Parameters
    ----------
    params : TrackSensorParams, optional
        The nominal unit.
    seed : int, optional
        Seed of the noise.
    bench : BenchParams, optional
        The bench (its beam's length sets the calibration); default the ``"quanser"`` preset.
    """

    def __init__(
        self,
        params: TrackSensorParams | None = None,
        seed: int | None = None,
        bench: BenchParams | None = None,
    ) -> None:
        if params is not None and not isinstance(params, TrackSensorParams):
            raise ValueError(f"params={params!r} must be a TrackSensorParams")
        self.params = params if params is not None else TrackSensorParams()
        self.bench = bench if bench is not None else bench_params("quanser")
        # The calibration a lab applies: the nominal V/m, whatever this unit's errors.
        self.volts_per_metre = self.params.span_v / self.bench.beam.length
        self.reset(seed)

    def reset(self, seed: int | None = None, randomize: bool = False) -> None:
        """Fresh noise; with ``randomize`` a new unit (gain, offset) drawn from the spreads."""
        self._rng = np.random.default_rng(seed)
        self.unit_params = self.params.randomized(self._rng) if randomize else self.params

    def _check_x(self, x: float) -> float:
        limit = self.bench.end_stop_x
        if not (math.isfinite(x) and abs(x) <= limit + 1e-9):
            raise ValueError(
                f"x={x!r} must be a finite ball position within the end stops (±{limit:.4f} m)"
            )
        return float(x)

    def voltage(self, x: float) -> float:
        """The track's noise-free voltage with the ball at ``x`` (m), V (this unit)."""
        u = self.unit_params
        return u.gain * self.volts_per_metre * self._check_x(x) + u.offset_v

    def _to_code(self, volts: float) -> int:
        p = self.params
        code = math.floor((volts + p.adc_range_v) / p.code_step_v + 0.5)
        return min(max(code, 0), p.codes - 1)

    def code(self, x: float) -> int:
        """One ADC sample with the ball at ``x``: noise, quantisation, range (0–4095)."""
        volts = self.voltage(x)
        if self.unit_params.noise_v > 0.0:
            volts += self.unit_params.noise_v * float(self._rng.standard_normal())
        return self._to_code(volts)

    def ideal_code(self, x: float) -> int:
        """The code of the nominal, noise-free track (``sensor="ideal"``'s ``"adc"``)."""
        return self._to_code(self.volts_per_metre * self._check_x(x))

    def position(self, code: int) -> float:
        """The ball's position, m, that the calibration reads from ``code`` (nominal V/m)."""
        p = self.params
        if not (isinstance(code, (int, np.integer)) and 0 <= code < p.codes):
            raise ValueError(f"code={code!r} must be an integer ADC code 0–{p.codes - 1}")
        return (int(code) * p.code_step_v - p.adc_range_v) / self.volts_per_metre

    @property
    def position_range(self) -> float:
        """m: the largest |position| a code can read (the ADC's range through the
        calibration, 0.4255 m)."""
        return self.params.adc_range_v / self.volts_per_metre
