"""The bench's Arduino on the simulated bench: the faithful firmware loop as a policy.

:class:`FirmwareDrive` runs :class:`~controllers.firmware.FirmwareLoop` — its own reference
generator, its power-on validity wait, its report lines — on an ``obs_mode="adc"``
``BallBeam-v0``, and turns each cycle's ``OCR1A`` into the env's action so that the servo
receives the pulse the firmware wrote. The serial twin steps it by hand (a device, not an
episode); ``ballbeam fit`` records logs with it through :func:`~ballbeam_env.rollout.run_episode`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.firmware import FirmwareLoop, FirmwareParams, FirmwareReport

__all__ = ["FirmwareDrive", "make_twin_env"]


def make_twin_env(bench: Any = None, **kwargs: Any) -> Any:
    """``BallBeam-v0`` as the twin and the fitter drive it: ADC windows, no time limit.

    ``bench`` is a bench file (path) or ``None`` for the nominal bench.
    """
    import gymnasium

    import ballbeam_env  # noqa: F401 - registers the ids

    return gymnasium.make(
        "BallBeam-v0",
        obs_mode="adc",
        reference="constant",
        bench=bench,
        max_episode_steps=-1,
        disable_env_checker=True,
        **kwargs,
    )


class FirmwareDrive:
    """The firmware as a :class:`~ballbeam_env.rollout.Policy` on an ``obs_mode="adc"`` env.

    Parameters
    ----------
    env
        The environment (wrapped or not); its servo's level pulse and tick size convert
        ``OCR1A`` to the action, its sensor pair's calibration table is flashed.
    params
        The firmware's compiled-in values (default the listing's).
    record
        Keep the report lines the firmware prints (:attr:`lines`).
    """

    def __init__(
        self, env: Any, params: FirmwareParams | None = None, *, record: bool = False
    ) -> None:
        self._plant = env.unwrapped
        if self._plant.obs_mode != "adc":
            raise ValueError(f"obs_mode={self._plant.obs_mode!r}; allowed: 'adc'")
        self.loop = FirmwareLoop(params)
        self.record = record
        self.lines: list[str] = []
        self.last: FirmwareReport | None = None
        self._held_x: float | None = None
        self.holding = True

    def reset(self) -> None:
        """Power-on: the firmware restarts (commands are lost), flashed for the bench's units."""
        self.loop.range_lut = np.asarray(self._plant.sensors.range_lut, dtype=np.float32)
        self.loop.reset()
        self.lines = []
        self.last = None
        self.start_holding()

    def start_holding(self) -> None:
        """A person holds the ball where it is until the firmware engages (its 50 valid
        cycles, lines 214–231), as at the bench: the level servo's backlash and droop on the
        ball's side would otherwise roll it away first."""
        self.holding = True
        self._held_x = None

    def hold_ball(self, k: int = 0, plant: Any = None, info: Any = None) -> None:
        """Before a cycle: keep the ball at rest where it was taken (a ``before_act`` hook of
        :func:`~ballbeam_env.rollout.run_episode`)."""
        if not self.holding:
            return
        if self.loop.control:  # engaged last cycle: let go
            self.holding = False
            return
        physics = self._plant.physics
        if self._held_x is None:
            self._held_x = float(physics.ball_position())
        physics.place_ball(self._held_x)

    def cycle(self, obs: np.ndarray) -> tuple[float, str | None]:
        """One 20 ms cycle on the windows ``obs``: (action, the report line or None)."""
        report = self.loop.step(obs[0], obs[1])
        self.last = report
        line = report.serial_line() if report.reported else None
        if line is not None and self.record:
            self.lines.append(line)
        return self.action(report.ocr1a), line

    def action(self, ocr1a: int) -> float:
        """The env's action whose pulse is ``OCR1A`` (0.5 µs ticks) on this servo."""
        servo = self._plant.servo.params
        pulse_us = ocr1a * servo.tick_us
        full_scale_deg = np.degrees(self._plant.command_limit)
        return (pulse_us - servo.level_pulse_us) / (servo.us_per_deg * full_scale_deg)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        action, _ = self.cycle(obs)
        return np.array([action], dtype=np.float32)
