"""The benchmark's episodes: the plan and one recorded run (stored by :mod:`.cache`).

Every episode's recording is cached under a hash of everything that determines it
(:attr:`Episode.key`: controller, env configuration, seed, duration, tap, and the source code
that makes a recording, :func:`~ballbeam_apps.benchmark.cache.code_version`), written
atomically, so that an interrupted run leaves no half-written file and a rerun resumes where it
stopped.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ballbeam_apps.benchmark.cache import FORMAT, RECORDED, cache_path, code_version, save_recording
from ballbeam_apps.benchmark.config import DT, BenchmarkConfig
from ballbeam_apps.benchmark.scenarios import SCENARIOS, flaw_variants
from ballbeam_apps.controller_specs import (
    build_controller,
    controller_env_overrides,
    is_policy_path,
)
from ballbeam_apps.files import file_hash

__all__ = [
    "Episode",
    "Row",
    "episode_job",
    "make_env",
    "plan_episodes",
    "record_episode",
    "worker_init",
]


@dataclasses.dataclass(frozen=True)
class Episode:
    """One controller on one scenario (variant) for one seed; ``key`` names its recording."""

    controller: str
    """As given: a registered name or a policy file path."""
    label: str
    """Short name used in tables and file names."""
    scenario: str
    variant: str
    """Flaw variant (``"nominal"`` …) for the flaw sweep, else ``""``."""
    seed: int
    duration: float
    env_config: str
    """Canonical JSON of the environment's configuration (see :func:`make_env`)."""
    tap_time: float | None
    tap_velocity: float
    identity: str
    """Canonical JSON of the controller's identity (name, or policy path and hash)."""
    code_version: str
    """Hash of the source files that make a recording (:func:`.cache.code_version`)."""

    @property
    def key(self) -> str:
        """Hash of everything that determines the recording (not the label or scenario name)."""
        payload = json.dumps(
            {
                "controller": self.identity,
                "env": self.env_config,
                "seed": self.seed,
                "duration": round(self.duration, 9),
                "tap_time": self.tap_time,
                "tap_velocity": self.tap_velocity if self.tap_time is not None else None,
                "code": self.code_version,
                "dt": DT,
                "format": FORMAT,
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:24]


@dataclasses.dataclass(frozen=True)
class Row:
    """One table row: a controller on a scenario (variant); ``keys`` its episodes."""

    scenario: str
    variant: str
    label: str
    keys: tuple[str, ...]


def canonical(obj: Any) -> str:
    """Compact, key-sorted JSON: equal configurations give equal strings (and hashes)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def make_env(env_config: dict[str, Any]) -> Any:
    """A ``BallBeamEnv`` from a JSON-able configuration (usable in spawned workers).

    Keys: ``reference``, ``reference_kwargs``, ``servo``, ``sensor``, ``obs_mode``,
    ``randomize``, ``reset_noise_scale``, and ``servo_changes`` / ``sensor_changes`` (fields of
    ``ServoParams`` / ``SensorParams`` to change from the bench's defaults).
    """
    from ballbeam_env.env import BallBeamEnv
    from ballbeam_env.sensors import SensorParams
    from ballbeam_env.servo import ServoParams

    config = dict(env_config)
    servo_changes = config.pop("servo_changes", None) or {}
    sensor_changes = config.pop("sensor_changes", None) or {}
    kwargs: dict[str, Any] = dict(config)
    if kwargs.get("bench") is not None:
        from ballbeam_env.bench_file import from_document

        kwargs["bench"] = from_document(kwargs["bench"])
    if servo_changes:
        base = ServoParams.ideal() if kwargs.get("servo") == "ideal" else ServoParams()
        kwargs["servo_params"] = base.replace(**servo_changes)
    if sensor_changes:
        kwargs["sensor_params"] = dataclasses.replace(SensorParams(), **sensor_changes)
    return BallBeamEnv(**kwargs)


def record_episode(episode: Episode) -> dict[str, Any]:
    """Simulate one episode; the recording as arrays plus a ``meta`` dict.

    The episode runs through :func:`ballbeam_env.rollout.run_episode` (its arrays, with
    ``qpos`` for the videos; see :data:`RECORDED`). The disturbance test's tap is a velocity
    impulse on the ball where it is, given before the controller acts at the first step at or
    after ``episode.tap_time``. The episode stops early if the ball is lost
    (``meta["termination"]``) or MuJoCo warns (``meta["truncation"]``).
    """
    from ballbeam_env.rollout import run_episode

    env_config = json.loads(episode.env_config)
    env = make_env(env_config)
    tap: dict[str, int] = {}

    def before_act(k: int, plant: Any, info: dict[str, Any]) -> None:
        if episode.tap_time is None or tap or info["t"] < episode.tap_time - 1e-9:
            return
        physics = plant.physics  # seated, rolling: only the velocity jumps
        physics.place_ball(physics.ball_position(), physics.ball_velocity() + episode.tap_velocity)
        tap["index"] = k

    try:
        controller = build_controller(episode.controller, env)
        rollout = run_episode(
            env,
            controller,
            seed=episode.seed,
            steps=int(round(episode.duration / DT)),
            record_qpos=True,
            before_act=before_act,
        )
    finally:
        env.close()
    tap_index = tap.get("index")
    meta = {
        "key": episode.key,
        "controller": episode.controller,
        "label": episode.label,
        "seed": episode.seed,
        "duration": episode.duration,
        "steps": rollout.steps,
        "termination": rollout.termination,
        "truncation": rollout.truncation,
        "tap_index": tap_index,
        "tap_velocity": episode.tap_velocity if tap_index is not None else None,
        "wall_s": rollout.wall_s,
        "randomization": rollout.randomization,
        "env_config": env_config,
    }
    arrays = {name: rollout.arrays[name] for name in RECORDED}
    return {"arrays": arrays, "meta": meta}


def episode_job(episode: Episode, cache_dir: str) -> tuple[str, float]:
    """Worker entry point: simulate, store atomically, return (key, wall seconds)."""
    start = time.perf_counter()
    recording = record_episode(episode)
    save_recording(cache_path(Path(cache_dir), episode.key), recording)
    return episode.key, time.perf_counter() - start


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def worker_init() -> None:
    """Set up a process that runs episodes: one thread, SIGTERM as an interrupt.

    One thread per process: the machine's cores are the pool's, and a controller's compute time
    (torch inference) is then measured the same way in every run. SIGTERM becomes a Ctrl-C, so
    that files in progress are removed, not left half-written.
    """
    import signal
    import threading

    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)


# --- the plan ---------------------------------------------------------------------------------


def _labels(controllers: Sequence[str]) -> dict[str, str]:
    labels: dict[str, str] = {}
    for spec in controllers:
        if is_policy_path(spec):
            base = "policy-" + re.sub(r"[^A-Za-z0-9_-]+", "-", Path(spec).stem).strip("-")
        else:
            base = spec
        label, i = base, 2
        while label in labels.values():
            label, i = f"{base}-{i}", i + 1
        labels[spec] = label
    return labels


def plan_episodes(
    config: BenchmarkConfig, code: str | None = None
) -> tuple[dict[str, Episode], list[Row]]:
    """The episodes to run (by key: a shared configuration runs once) and the table rows.

    ``code`` is the :func:`code_version` to key the episodes with (default: computed).
    """
    code = code or code_version()
    labels = _labels(config.controllers)
    episodes: dict[str, Episode] = {}
    rows: list[Row] = []
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        duration = config.duration_for(name)
        variants = flaw_variants() if scenario.variants else {"": {}}
        for variant, changes in variants.items():
            for spec in config.controllers:
                env_config: dict[str, Any] = {
                    "reference": scenario.reference,
                    "reference_kwargs": dict(scenario.reference_kwargs),
                    "servo": "gs5515mg",
                    "sensor": "sharp",
                    "obs_mode": "sensor",
                    "randomize": scenario.randomize,
                    # Every scenario starts the ball at rest in the middle, as G_mf's
                    # theoretical response does.
                    "reset_noise_scale": 0.0,
                }
                env_config.update(controller_env_overrides(spec))
                env_config.update(json.loads(json.dumps(changes)))
                if config.bench is not None:  # the file's content keys the cache, not its path
                    env_config["bench"] = config.bench
                if is_policy_path(spec):
                    path = Path(spec).resolve()
                    identity = canonical({"policy": str(path), "sha256": file_hash(path)})
                else:
                    identity = canonical({"name": spec})
                tap_time = (
                    None
                    if scenario.tap_fraction is None
                    else round(scenario.tap_fraction * duration / DT) * DT
                )
                keys = []
                for seed in range(config.episodes_for(name)):
                    episode = Episode(
                        controller=spec,
                        label=labels[spec],
                        scenario=name,
                        variant=variant,
                        seed=seed,
                        duration=duration,
                        env_config=canonical(env_config),
                        tap_time=tap_time,
                        tap_velocity=config.tap_velocity,
                        identity=identity,
                        code_version=code,
                    )
                    episodes.setdefault(episode.key, episode)
                    keys.append(episode.key)
                rows.append(Row(name, variant, labels[spec], tuple(keys)))
    return episodes, rows
