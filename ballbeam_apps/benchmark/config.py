"""What a benchmark run depends on (:class:`BenchmarkConfig`) and its error."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ballbeam_apps.benchmark.scenarios import DEFAULT_SCENARIOS, SCENARIOS
from ballbeam_env.params import bench_params

__all__ = ["BenchmarkConfig", "BenchmarkError", "DEFAULT_CONTROLLERS", "DT"]

DEFAULT_CONTROLLERS = ("pd", "ppo", "lqr_fast")
"""The default comparison: the firmware of Côrte Real (2021), the shipped policy, and the most
accurate classical controller (the LQR of Nascimento (2021) tracking a reference model); the
first two make the side-by-side video."""
DT = bench_params("ufpa").control_period
"""s: the environment's control period (one PWM frame)."""


class BenchmarkError(Exception):
    """Bad input or an environment problem found before or while benchmarking.

    The command line prints the message and exits with status 2.
    """


@dataclasses.dataclass
class BenchmarkConfig:
    """Everything a benchmark run depends on (the command line's options)."""

    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    out: Path = Path("results")
    video: bool = True
    jobs: int = 2
    seeds: int | None = None
    """Seeds per scenario for every scenario (None: each scenario's default)."""
    episodes: dict[str, int] = dataclasses.field(default_factory=dict)
    """Per-scenario seed counts, overriding ``seeds``."""
    duration: float | None = None
    """s: cap on every episode's duration (None: each scenario's own)."""
    tap_velocity: float = -0.3
    video_fps: float = 25.0
    video_size: tuple[int, int] = (640, 480)
    video_preset: str = "veryfast"
    """x264 speed preset of the mp4s (``ultrafast`` … ``veryslow``)."""
    video_strip: bool = True
    """A strip chart of x(t) and x_ref(t) so far under each video panel."""
    progress: bool = True
    force: bool = False
    bench: dict | None = None
    """A bench file's table (:func:`ballbeam_env.bench_file.to_document`) under every scenario
    (None: the nominal bench)."""

    def episodes_for(self, scenario: str) -> int:
        """Number of seeds for ``scenario``."""
        if scenario in self.episodes:
            return self.episodes[scenario]
        if self.seeds is not None:
            return self.seeds
        return SCENARIOS[scenario].episodes

    def duration_for(self, scenario: str) -> float:
        """Episode duration for ``scenario``, s."""
        own = SCENARIOS[scenario].duration
        return own if self.duration is None else min(own, self.duration)
