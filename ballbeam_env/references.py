"""Reference signals x_ref(t) for the ball, in metres (+ toward the right sensor).

The periodic waves are the firmware's own (Côrte Real (2021), Appendix A, lines 150–173): with the
phase ``tf = (t mod period) / period``,

=========  ======================================================
square     +A for tf < ½, −A after (Côrte Real (2021) Fig. 42: 20 s, 175 mm)
sine       A sin(2π tf) (Côrte Real (2021) Fig. 43: 10 s, 200 mm)
triangle   (4 tf − 1) A for tf < ½, (3 − 4 tf) A after
sawtooth   (2 tf − 1) A
=========  ======================================================

plus ``constant`` and ``random_steps`` (set-points drawn within ±175 mm, each held 3–8 s), the
training default. Every reference must stay inside the sensed travel, |x_ref| ≤ 225 mm
(Côrte Real (2021) §4.2.1), or it is refused.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ballbeam_env.checks import finite, mapping
from ballbeam_env.params import bench_params

__all__ = ["Reference", "REFERENCE_NAMES", "make_reference"]


class Reference:
    """A reference signal: ``ref(t)`` in metres; ``reset(rng)`` at each episode."""

    name: str = "reference"

    def __call__(self, t: float) -> float:
        raise NotImplementedError

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode (random references draw their sequence here)."""

    def describe(self) -> dict[str, float | str]:
        """Name and parameters (a dataclass's public fields), for ``info`` and result tables."""
        described: dict[str, float | str] = {"name": self.name}
        if dataclasses.is_dataclass(self):
            for spec in dataclasses.fields(self):
                if not spec.name.startswith("_"):
                    described[spec.name] = getattr(self, spec.name)
        return described


@dataclass
class _Periodic(Reference):
    amplitude: float
    period: float
    offset: float = 0.0

    def _phase(self, t: float) -> float:
        return (t % self.period) / self.period


class _Square(_Periodic):
    name = "square"

    def __call__(self, t: float) -> float:
        return self.offset + (self.amplitude if self._phase(t) < 0.5 else -self.amplitude)


class _Sine(_Periodic):
    name = "sine"

    def __call__(self, t: float) -> float:
        return self.offset + self.amplitude * math.sin(2.0 * math.pi * self._phase(t))


class _Triangle(_Periodic):
    name = "triangle"

    def __call__(self, t: float) -> float:
        tf = self._phase(t)
        wave = 4.0 * tf - 1.0 if tf < 0.5 else 3.0 - 4.0 * tf
        return self.offset + self.amplitude * wave


class _Sawtooth(_Periodic):
    name = "sawtooth"

    def __call__(self, t: float) -> float:
        return self.offset + self.amplitude * (2.0 * self._phase(t) - 1.0)


@dataclass
class _Constant(Reference):
    value: float = 0.0
    name = "constant"

    def __call__(self, t: float) -> float:
        return self.value


@dataclass
class _RandomSteps(Reference):
    """Set-points drawn uniformly in ±amplitude, each held for a uniform hold_min–hold_max s."""

    amplitude: float = 0.175
    hold_min: float = 3.0
    hold_max: float = 8.0
    name = "random_steps"
    _times: np.ndarray = field(default_factory=lambda: np.zeros(1), repr=False)
    _values: np.ndarray = field(default_factory=lambda: np.zeros(1), repr=False)
    _rng: np.random.Generator | None = field(default=None, repr=False)
    _segment: tuple[float, float, float] = field(
        default=(math.inf, -math.inf, 0.0), repr=False, compare=False
    )
    """(start, end, value) of the last segment read: the next call's, at a step's later time."""

    # Enough segments for 10 minutes; extended on demand for longer episodes.
    _BLOCK = 128

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._times = np.zeros(1)
        self._values = np.zeros(0)
        self._segment = (math.inf, -math.inf, 0.0)
        self._extend()

    def _extend(self) -> None:
        rng = self._rng if self._rng is not None else np.random.default_rng(0)
        holds = rng.uniform(self.hold_min, self.hold_max, self._BLOCK)
        values = rng.uniform(-self.amplitude, self.amplitude, self._BLOCK)
        self._times = np.concatenate([self._times, self._times[-1] + np.cumsum(holds)])
        self._values = np.concatenate([self._values, values])

    def __call__(self, t: float) -> float:
        start, end, value = self._segment
        if start <= t < end:  # the segment of the last call (an env's steps: most calls)
            return value
        if not self._values.size:
            self.reset(np.random.default_rng(0))
        while t >= self._times[-1]:
            self._extend()
        i = int(np.searchsorted(self._times, t, side="right")) - 1
        value = float(self._values[i])
        if i >= 0:
            self._segment = (float(self._times[i]), float(self._times[i + 1]), value)
        return value


@dataclass
class _Callable(Reference):
    function: Callable[[float], float]
    travel: float
    name = "callable"

    def describe(self) -> dict[str, float | str]:
        return {"name": self.name}  # a function has no parameters to report

    def __call__(self, t: float) -> float:
        value = float(self.function(t))
        if not (math.isfinite(value) and abs(value) <= self.travel):
            raise ValueError(
                f"reference callable returned x_ref={value!r} m at t={t:.3f} s; allowed: a finite "
                f"value within ±{self.travel} m (the sensed travel)"
            )
        return value


# name -> (class, defaults). Periodic defaults: the experiments of Côrte Real (2021) (§5.2) for
# square and sine,
# the firmware's defaults (150 mm, 20 s; lines 22, 27) for the others.
_PERIODIC = {
    "square": (_Square, {"amplitude": 0.175, "period": 20.0, "offset": 0.0}),
    "sine": (_Sine, {"amplitude": 0.200, "period": 10.0, "offset": 0.0}),
    "triangle": (_Triangle, {"amplitude": 0.150, "period": 20.0, "offset": 0.0}),
    "sawtooth": (_Sawtooth, {"amplitude": 0.150, "period": 20.0, "offset": 0.0}),
}
REFERENCE_NAMES = ("random_steps", "square", "sine", "triangle", "sawtooth", "constant")


def make_reference(
    reference: str | Callable[[float], float] | Reference = "random_steps",
    reference_kwargs: dict | None = None,
    travel: float | None = None,
) -> Reference:
    """Build a :class:`Reference` from a name (and its keyword arguments) or a callable.

    Parameters
    ----------
    reference : str or callable
        One of :data:`REFERENCE_NAMES`, a callable t (s) → x_ref (m), or a :class:`Reference`.
    reference_kwargs : dict, optional
        ``amplitude`` (m), ``period`` (s), ``offset`` (m) for the periodic waves; ``value`` (m)
        for ``constant``; ``amplitude``, ``hold_min``, ``hold_max`` (s) for ``random_steps``.
    travel : float, optional
        m, the bound on |x_ref|: the bench's sensed travel (default: the UFPA bench's).

    Raises
    ------
    ValueError
        Unknown name or keyword (the message lists the allowed ones), or a reference that
        leaves the sensed travel (|offset| + amplitude > 225 mm), or a non-positive period.
    """
    kwargs = mapping("reference_kwargs", reference_kwargs)
    if travel is None:
        travel = bench_params("ufpa").sensed_travel
    if isinstance(reference, Reference):
        if kwargs:
            raise ValueError("reference_kwargs must be empty when reference is a Reference")
        return reference
    if callable(reference) and not isinstance(reference, str):
        if kwargs:
            raise ValueError("reference_kwargs must be empty when reference is a callable")
        return _Callable(reference, travel)
    if reference not in REFERENCE_NAMES:
        raise ValueError(
            f"reference={reference!r} is not a known reference; allowed values: "
            f"{', '.join(REFERENCE_NAMES)}, or a callable t -> metres"
        )
    if reference == "constant":
        allowed = {"value": 0.0}
    elif reference == "random_steps":
        allowed = {"amplitude": 0.175, "hold_min": 3.0, "hold_max": 8.0}
    else:
        allowed = dict(_PERIODIC[reference][1])
    unknown = set(kwargs) - set(allowed)
    if unknown:
        raise ValueError(
            f"reference_kwargs has {sorted(unknown)} not understood by reference={reference!r}; "
            f"allowed keys: {sorted(allowed)}"
        )
    values = {
        key: finite(f"reference_kwargs[{key!r}]", kwargs.get(key, default))
        for key, default in allowed.items()
    }
    if reference == "constant":
        _check_travel("value", abs(values["value"]), travel)
        return _Constant(values["value"])
    if reference == "random_steps":
        if values["amplitude"] < 0:
            raise ValueError(f"reference_kwargs['amplitude']={values['amplitude']} must be >= 0")
        _check_travel("amplitude", values["amplitude"], travel)
        if not 0 < values["hold_min"] <= values["hold_max"]:
            raise ValueError(
                f"reference_kwargs hold_min={values['hold_min']}, hold_max={values['hold_max']}: "
                "allowed 0 < hold_min <= hold_max (s)"
            )
        return _RandomSteps(values["amplitude"], values["hold_min"], values["hold_max"])
    if values["amplitude"] < 0:
        raise ValueError(f"reference_kwargs['amplitude']={values['amplitude']} must be >= 0")
    if values["period"] <= 0:
        raise ValueError(f"reference_kwargs['period']={values['period']} must be > 0 s")
    _check_travel("amplitude", abs(values["offset"]) + values["amplitude"], travel)
    cls = _PERIODIC[reference][0]
    return cls(values["amplitude"], values["period"], values["offset"])


def _check_travel(name: str, extent: float, travel: float) -> None:
    if extent > travel + 1e-12:
        raise ValueError(
            f"reference_kwargs[{name!r}] puts the reference {extent:.3f} m from the middle; "
            f"allowed: |offset| + amplitude <= {travel} m (the sensed travel)"
        )
