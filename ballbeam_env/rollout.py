"""One episode loop: a controller (anything with ``reset()`` and ``act(obs, info)``) on an env.

Every place that runs a controller on ``BallBeam-v0`` or ``BallBeamQuanser-v0`` — the
benchmark, training's evaluation, the reports, the scripts and the tests — calls
:func:`run_episode`, in the way SB3's ``evaluate_policy`` and MuJoCo's ``rollout`` serve their
libraries: one loop, one recording format, one rule for how an episode ends.

The recording holds the reset's sample first, then one sample per step (``n + 1`` samples for
``n`` steps); per-step quantities (``action``, ``reward``, ``act_us``) have ``n`` entries. A
controller's ``act`` is timed alone (``act_us``), so its compute cost can be compared.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

__all__ = ["Policy", "Rollout", "run_episode", "SAMPLE_FIELDS"]

SAMPLE_FIELDS = ("t", "x", "x_ref", "x_sensed", "theta", "theta_cmd")
"""Per-sample arrays of every recording: time (s), true ball position (m), reference (m), the
fused sensor reading the controller saw (m; NaN when invalid or not observed), beam angle and
commanded angle (rad)."""


class Policy(Protocol):
    """What :func:`run_episode` drives: the controllers' interface (``controllers.Controller``)."""

    def reset(self) -> None: ...

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any: ...


@dataclass
class _CallablePolicy:
    """A plain function ``(obs, info) -> action`` as a :class:`Policy` (tests, fixed actions)."""

    fn: Callable[[np.ndarray, dict[str, Any]], Any]

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        return self.fn(obs, info)


@dataclass
class Rollout:
    """One recorded episode (SI units; the reset's sample first)."""

    arrays: dict[str, np.ndarray]
    """``t``, ``x``, ``x_ref``, ``x_sensed``, ``theta``, ``theta_cmd`` (``n + 1`` samples);
    ``action`` (first component, float32), ``reward`` and ``act_us`` (``n``); ``qpos``
    (``n + 1`` × nq, float32) when asked for; one array per probe (``n + 1``)."""
    seed: int | None
    terminated: bool = False
    truncated: bool = False
    termination: str | None = None
    """``info["termination"]`` of the last step (why the episode ended early), else None."""
    truncation: str | None = None
    """``info["truncation"]`` of the last step, ``"truncated"`` for a time limit, else None."""
    wall_s: float = 0.0
    """Wall time of the loop (controller and environment), s."""
    randomization: dict[str, float] = field(default_factory=dict)
    """The drawn bench of a randomised reset (``info["randomization"]``), else empty."""
    last_info: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    @property
    def steps(self) -> int:
        """Environment steps taken."""
        return int(self.arrays["action"].size)

    @property
    def lost(self) -> bool:
        """The ball was lost (the episode terminated before its end)."""
        return self.terminated


def _as_policy(policy: Policy | Callable[[np.ndarray, dict[str, Any]], Any]) -> Policy:
    if callable(getattr(policy, "act", None)) and callable(getattr(policy, "reset", None)):
        return policy  # type: ignore[return-value]
    if callable(policy):
        return _CallablePolicy(policy)
    raise TypeError(
        f"policy={policy!r} must have reset() and act(obs, info), or be a function "
        "(obs, info) -> action"
    )


def run_episode(
    env: Any,
    policy: Policy | Callable[[np.ndarray, dict[str, Any]], Any],
    *,
    seed: int | None = None,
    steps: int | None = None,
    options: Mapping[str, Any] | None = None,
    record_qpos: bool = False,
    probes: Mapping[str, Callable[[Any], float]] | None = None,
    before_act: Callable[[int, Any, dict[str, Any]], None] | None = None,
) -> Rollout:
    """Run ``policy`` on ``env`` for one episode and record it.

    Parameters
    ----------
    env : gymnasium.Env
        A ``BallBeam-v0`` or ``BallBeamQuanser-v0`` (wrapped or not).
    policy : Policy or callable
        ``reset()`` is called after the env's reset, then ``act(obs, info)`` once per step; a
        plain function ``(obs, info) -> action`` is accepted too.
    seed : int, optional
        The env's reset seed.
    steps : int, optional
        At most this many steps (default: the env's ``max_episode_steps``). The episode ends
        earlier when the env terminates or truncates.
    options : mapping, optional
        Passed to ``env.reset``.
    record_qpos : bool
        Also record ``physics.data.qpos`` per sample (for videos).
    probes : mapping of name -> function(env) -> float, optional
        Extra per-sample read-outs, called after the reset and after every step with the
        unwrapped env (e.g. ``{"horn_rate": lambda e: e.physics.horn_rate()}``).
    before_act : function(k, env, info), optional
        Called before the policy acts at step ``k`` with the unwrapped env and the latest
        ``info``: a disturbance (a tap on the ball) or a change of the plant goes here.

    Returns
    -------
    Rollout
    """
    policy = _as_policy(policy)
    plant = env.unwrapped
    if steps is None:
        steps = getattr(getattr(env, "spec", None), "max_episode_steps", None)
        if steps is None:
            raise ValueError("steps must be given for an env without max_episode_steps")
    steps = int(steps)
    if steps < 0:
        raise ValueError(f"steps={steps} must be >= 0")
    obs, info = env.reset(seed=seed, options=None if options is None else dict(options))
    policy.reset()

    n = steps + 1
    rec = {name: np.full(n, np.nan) for name in SAMPLE_FIELDS}
    extra = {name: np.full(n, np.nan) for name in (probes or {})}
    qpos = np.zeros((n, plant.physics.model.nq), dtype=np.float32) if record_qpos else None
    action = np.full(steps, np.nan, dtype=np.float32)
    reward = np.full(steps, np.nan)
    act_us = np.full(steps, np.nan, dtype=np.float32)
    # The fused reading is observation entry 2 ("x_fused") and 3 its validity, on the Sharp pair.
    sensed = plant.obs_mode == "sensor" and plant.sensor_obs_fields[2:4] == (
        "x_fused",
        "reading_valid",
    )

    def record(k: int, obs: np.ndarray, info: dict[str, Any]) -> None:
        rec["t"][k] = info["t"]
        rec["x"][k] = info["x"]
        rec["x_ref"][k] = info["x_ref"]
        rec["x_sensed"][k] = float(obs[2]) if sensed and obs[3] > 0.5 else np.nan
        rec["theta"][k] = info["theta"]
        rec["theta_cmd"][k] = info["theta_cmd"]
        if qpos is not None:
            qpos[k] = plant.physics.data.qpos
        for name, probe in (probes or {}).items():
            extra[name][k] = probe(plant)

    record(0, obs, info)
    result = Rollout(
        arrays={}, seed=seed, randomization=dict(info.get("randomization") or {})
    )
    wall = time.perf_counter()
    k = -1
    for k in range(steps):
        if before_act is not None:
            before_act(k, plant, info)
        start = time.perf_counter_ns()
        a = policy.act(obs, info)
        act_us[k] = (time.perf_counter_ns() - start) * 1e-3
        action[k] = float(np.asarray(a, dtype=np.float64).reshape(-1)[0])
        obs, r, terminated, truncated, info = env.step(a)
        reward[k] = float(r)
        record(k + 1, obs, info)
        if terminated or truncated:
            result.terminated, result.truncated = bool(terminated), bool(truncated)
            result.termination = info.get("termination")
            result.truncation = info.get("truncation") or ("truncated" if truncated else None)
            break
    result.wall_s = time.perf_counter() - wall
    used = k + 2  # samples recorded
    arrays = {name: values[:used] for name, values in rec.items()}
    if qpos is not None:
        arrays["qpos"] = qpos[:used]
    arrays["action"] = action[: used - 1]
    arrays["reward"] = reward[: used - 1]
    arrays["act_us"] = act_us[: used - 1]
    arrays.update({name: values[:used] for name, values in extra.items()})
    result.arrays = arrays
    result.randomization = {key: float(v) for key, v in result.randomization.items()}
    result.last_info = info
    return result
