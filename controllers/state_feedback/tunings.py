"""The tunings of the bench controller (:data:`TUNINGS`): ``"paper"``, ``"bench"``, ``"fast"``.

``"paper"`` is Nascimento (2021)'s numbers mapped to the sampled model by z = e^{sT};
``"bench"`` and ``"fast"`` are retuned on the simulated bench (``docs/controllers.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ballbeam_env.checks import vector
from controllers.state_feedback.tables import (
    NASCIMENTO_DESIGNS,
    NASCIMENTO_OBSERVER_POLES,
    NascimentoDesign,
)

__all__ = ["ESTIMATORS", "METHODS", "READING_AGES", "TUNINGS", "Tuning", "s_plane_poles"]

Estimator = Literal["observer", "kalman"]
ReadingAge = Literal["mean", "clock"]

METHODS: tuple[str, ...] = ("place", "lqr")
ESTIMATORS: tuple[str, ...] = ("observer", "kalman")
READING_AGES: tuple[str, ...] = ("mean", "clock")


def _design(key: str) -> NascimentoDesign:
    return next(d for d in NASCIMENTO_DESIGNS if d.key == key)


@dataclass(frozen=True)
class Tuning:
    """One set of design choices; s-plane poles are mapped by z = e^{sT} on the bench's T."""

    poles: tuple[complex, ...]
    """``place``: four controller poles for Nascimento (2021)'s four modes, 1/s (the servo's fifth
    stays where it is, z = e^{−T/τ})."""
    q_diag: tuple[float, ...]
    """``lqr``: state weight on (x, ξ, θ_s, ω_c) — the paper's (r, ṙ, α, α̇); θ_c weighs 0."""
    r: float
    """``lqr``: input weight on u = α̈, (rad/s²)⁻²."""
    estimator: Estimator
    """``"observer"`` (placed poles) or ``"kalman"`` (steady-state Kalman filter)."""
    observer_poles: tuple[float, ...] = NASCIMENTO_OBSERVER_POLES
    """Observer poles for (x, ξ, θ_s, δ), 1/s; the delay states go to z = 0."""
    kalman_sigma: tuple[float, float, float, float] = (2e-3, 0.1, 3e-3, 1e-3)
    """Kalman filter standard deviations: the position reading, m (one ADC code at mid-range
    is 2.7 mm); and per frame, the random walk of ξ, m/s (large on purpose: the ball's
    velocity takes what the linear model misses — the gear play's flank flips, the servo
    lagging by gravity when it lowers the ball's side, the centripetal term), of θ_s, rad
    (the dead band's ±0.4°, over a few frames), and of δ, rad (the angle offset wanders by
    0.06° a frame: it settles in about a second)."""
    reference_poles: tuple[complex, ...] | None = None
    """Four s-plane poles, 1/s, of the *reference model* (two degrees of freedom): the design
    model closed by a gain placed there (the servo's fifth pole kept), its command generator
    clamped to ±``reference_angle_deg``; the feedback K then tracks the model's state and its
    α̈ is fed forward. ``None``: the paper's reference feed (K alone acts on the set-point)."""
    reference_angle_deg: float = 12.0
    """°: the reference model's angle clamp (the feedback keeps the firmware's ±15° for its
    corrections around it)."""
    deadband_push_fraction: float = 0.5
    """The dead-band compensator pushes a correction past the servo's band when it is at least
    this fraction of the half band (4 µs on the bench); smaller ones are sent as they are and
    ignored by the servo. The ignored range is a dead zone of the loop: with ``"fast"``'s gain
    of 0.043° per mm of position error, 0.5 (2 µs, 0.2°) lets the ball rest up to ≈ 5 mm off
    the set-point, most of the 2 % band of a 350 mm step."""
    reading_age: ReadingAge = "mean"
    """How old the estimator takes each Sharp reading to be: ``"mean"``, the sensors' mean
    latency rounded to whole frames (D frames, :func:`sensor_latency`); ``"clock"``, its own
    age, from each unit's update clock found online (:class:`~controllers.sensor_clock.
    UpdateClock`): the reading is shifted to the nominal age D T by the estimated velocity,
    y + v̂ (age − D T), before the filter sees it. Only the Sharp pair has a clock; with
    ``sensor="ideal"`` or ``obs_mode="state"`` both are the same."""
    source: str = ""
    """Where the numbers come from."""


_PAPER_PLACE = _design("place-3")
_PAPER_LQR = _design("lqr-Q2-R0.002")
_BENCH_LQR = _design("lqr-Q1-R0.002")

TUNINGS: dict[str, Tuning] = {
    "paper": Tuning(
        poles=_PAPER_PLACE.poles,
        q_diag=_PAPER_LQR.q_diag,
        r=_PAPER_LQR.r,
        estimator="observer",
        source=(
            f"Nascimento (2021): poles {_PAPER_PLACE.source}; Q, R {_PAPER_LQR.source}; "
            "observer §5.1 (−8, −8, −10, −10)"
        ),
    ),
    "bench": Tuning(
        poles=_PAPER_PLACE.poles,
        q_diag=_BENCH_LQR.q_diag,
        r=_BENCH_LQR.r,
        estimator="kalman",
        source=(
            f"retuned on the simulated bench: Kalman filter; poles {_PAPER_PLACE.source}; "
            f"Q, R {_BENCH_LQR.source}"
        ),
    ),
    "fast": Tuning(
        poles=_PAPER_PLACE.poles,
        q_diag=(20.0, 8.0, 0.0, 0.0),
        r=_BENCH_LQR.r,
        estimator="kalman",
        kalman_sigma=(2e-3, 0.1, 3e-3, 5e-4),
        reference_poles=(-10.0, -11.0, -12.0, -13.0),
        reference_angle_deg=12.0,
        deadband_push_fraction=0.1,
        reading_age="clock",
        source=(
            "retuned on the simulated bench for fast transfers (docs/controllers.md): a "
            "reference model (poles −10 … −13 /s, ±12°) tracked by the LQR Q = diag(20, 8, 0, "
            f"0), R = {_BENCH_LQR.r} (place: poles {_PAPER_PLACE.source}); Kalman filter with "
            "σ_δ = 5e-4 rad, each reading at its own age (the sensors' clocks); dead-band "
            "corrections pushed from 0.4 µs"
        ),
    ),
}
"""The selectable tunings: ``"paper"`` (Nascimento (2021)'s numbers), ``"bench"`` (retuned) and
``"fast"`` (the bench retuning's estimator with a reference model: a two-degree-of-freedom
design)."""


def s_plane_poles(name: str, value: object, n: int) -> NDArray[np.complex128]:
    """n s-plane poles, 1/s, in the open left half-plane (a stable design), or a ValueError."""
    p = vector(name, value, n, complex)
    if not np.all(p.real < 0.0):
        raise ValueError(f"{name}={value!r} must lie in the left half-plane (Re < 0), 1/s")
    return p
