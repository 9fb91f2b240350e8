"""``BallBeamVectorEnv``: N benches in one process, a Gymnasium 1.x ``VectorEnv``.

``gymnasium.make_vec("BallBeam-v0", num_envs=N, vectorization_mode="vector_entry_point",
**env_kwargs)`` (and ``BallBeamQuanser-v0``) builds it. Each bench is a
:class:`~ballbeam_env.env.BallBeamEnv` of its own (its own model, so that domain randomisation
is per bench, and its own data, which carries its servo's state), stepped with the single env's
own compiled frame, so a vector step is bit-identical to N single envs given the same seeds and
actions. Worker threads (``workers``, default: all cores) each step a share of the benches: on
the UFPA bench with the Sharp pair in one compiled call without the GIL for the whole share
(:class:`~ballbeam_env.vector.batch.FrameBatch`: each bench's work before the physics, the
physics, the work after it), otherwise bench by bench (MuJoCo releases the GIL inside
``mj_step``).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ballbeam_env.callbacks import check_installed
from ballbeam_env.checks import positive_int
from ballbeam_env.env import BallBeamEnv
from ballbeam_env.vector.batch import FrameBatch
from ballbeam_env.vector.info import batch_infos
from ballbeam_env.vector.workers import Workers

__all__ = ["AUTORESET_MODES", "BallBeamVectorEnv"]

AUTORESET_MODES = tuple(AutoresetMode)
"""All three of Gymnasium's: NEXT_STEP (the default), SAME_STEP (what SB3 expects), DISABLED."""


class BallBeamVectorEnv(VectorEnv):
    """``num_envs`` benches stepped together, full flaws, every observation mode.

    Parameters
    ----------
    num_envs : int
        Number of benches.
    workers : int, optional
        Threads that step the benches (default: the cores this process may use; 1: all in the
        calling thread, one core). At most ``num_envs`` are used.
    max_episode_steps : int, optional
        Truncate an episode after this many steps, as ``gymnasium.make``'s ``TimeLimit``
        (``make_vec`` passes the registration's: 1500, the BB01 15000). None: no limit.
    autoreset_mode : gymnasium.vector.AutoresetMode or its value, default NEXT_STEP
        ``NEXT_STEP``: the step after an episode's end resets that bench (reward 0, not done).
        ``SAME_STEP``: the bench is reset within the step that ended its episode; the last
        observation and info are in ``info["final_obs"]`` / ``info["final_info"]``.
        ``DISABLED``: reset ended benches yourself (``reset(options={"reset_mask": mask})``).
    batch_info : bool, default True
        False: ``reset`` and ``step`` return an empty info (skip its batching); each bench's
        own info is in :attr:`bench_infos` either way.
    **env_kwargs
        Arguments of :class:`~ballbeam_env.env.BallBeamEnv` (``obs_mode``, ``randomize``,
        ``preset``, ...): each bench gets its own deep copy (a reference object, too).

    Attributes
    ----------
    envs : list of BallBeamEnv
        The benches (for ``inject_sensor_fault`` and other per-bench calls: :meth:`call`).
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        workers: int | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        batch_info: bool = True,
        **env_kwargs: Any,
    ) -> None:
        self.num_envs = positive_int("num_envs", num_envs, "(benches)")
        if max_episode_steps is not None:
            max_episode_steps = positive_int("max_episode_steps", max_episode_steps, "(steps)")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in AutoresetMode)
            raise ValueError(
                f"autoreset_mode={autoreset_mode!r}; allowed: a gymnasium.vector.AutoresetMode "
                f"or one of {allowed}"
            ) from None
        self.batch_info = bool(batch_info)
        self.envs = [BallBeamEnv(**copy.deepcopy(env_kwargs)) for _ in range(self.num_envs)]
        first = self.envs[0]
        self.max_episode_steps = max_episode_steps
        self.render_mode = first.render_mode
        self.metadata = {
            **type(self).metadata,
            "render_fps": first.metadata["render_fps"],
            "autoreset_mode": self.autoreset_mode,
        }
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.workers = Workers(self.num_envs, workers)
        n = self.num_envs
        self._obs = np.zeros(
            (n, *self.single_observation_space.shape), self.single_observation_space.dtype
        )
        # The frames batched per share (one compiled call before and one after the physics)
        # where every bench has the compiled frame with the Sharp pair; else bench by bench.
        self._batch = FrameBatch(self.envs, self._obs) if FrameBatch.applies(self.envs) else None
        self._elapsed = [0] * n
        self._autoreset = np.zeros(n, dtype=bool)
        self._results: list[Any] = [None] * n
        self._rewards = np.zeros(n)
        self._term = np.zeros(n, dtype=bool)
        self._trunc = np.zeros(n, dtype=bool)
        self.bench_infos: list[dict[str, Any] | None] = [None] * n
        """Each bench's own info of the last step or reset (None: not reset), as the single
        env gives it; with SAME_STEP, an ended bench's reset info with ``final_obs`` and
        ``final_info``."""

    # --- reset --------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the benches (those of ``options["reset_mask"]``, else all).

        ``seed``: None (fresh entropy for each), an int (bench i gets ``seed + i``, as
        Gymnasium's vector envs) or a list of one seed (or None) per bench.
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed: a list of {n} seeds (one per bench), got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            indices = list(range(n))
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({n},) with a True"
                )
            indices = [int(i) for i in np.flatnonzero(mask)]
        check_installed()
        opts = options or None
        results = self._results

        def job(i: int) -> None:
            results[i] = self.envs[i].reset(seed=seeds[i], options=opts)

        self.workers.run(job, indices)
        infos: list[dict[str, Any] | None] = [None] * n
        for i in indices:
            self._obs[i], infos[i] = results[i]
            self._elapsed[i] = 0
            self._autoreset[i] = False
            results[i] = None
        self.bench_infos = infos
        return self._obs.copy(), batch_infos(infos, n) if self.batch_info else {}

    # --- step ---------------------------------------------------------------------------------
    def _checked_actions(self, actions: object) -> np.ndarray:
        a = np.asarray(actions)
        if a.dtype.kind not in "iuf":
            raise ValueError(f"actions ({a.dtype}) must be real numbers in [-1, 1]")
        a = a.astype(np.float64, copy=False)
        if a.shape not in ((self.num_envs, 1), (self.num_envs,)):
            raise ValueError(
                f"actions have shape {a.shape}; expected ({self.num_envs}, 1) or "
                f"({self.num_envs},): one action per bench"
            )
        a = a.reshape(-1)
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"actions[{i}]={a[i]!r} must be finite (a fraction of full scale)")
        return a

    def step(
        self, actions: object
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One 20 ms frame of every bench (the BB01: one 2 ms sample)."""
        values = self._checked_actions(actions)
        check_installed()
        envs = self.envs
        mode = self.autoreset_mode
        if mode is AutoresetMode.DISABLED and self._autoreset.any():
            i = int(np.flatnonzero(self._autoreset)[0])
            raise ValueError(
                f"bench {i}'s episode has ended: with autoreset_mode=DISABLED reset it "
                "(reset(options={'reset_mask': mask})) before the next step"
            )
        resetting = self._autoreset.tolist() if mode is AutoresetMode.NEXT_STEP else None
        actions = values.tolist()
        obs, rewards, terminated, truncated = self._obs, self._rewards, self._term, self._trunc
        infos: list[dict[str, Any] | None] = [None] * self.num_envs
        elapsed, limit = self._elapsed, self.max_episode_steps
        same_step = mode is AutoresetMode.SAME_STEP
        step = mujoco.mj_step

        def finish(i: int, result: tuple) -> None:
            # The time limit (as TimeLimit) and, with SAME_STEP, the reset; results go straight
            # into the batch arrays (own rows only).
            o, reward, term, trunc, info = result
            elapsed[i] += 1
            if limit is not None and elapsed[i] >= limit:
                trunc = True  # as TimeLimit
            rewards[i], terminated[i], truncated[i] = reward, term, trunc
            if same_step and (term or trunc):
                final = {"final_obs": o.copy(), "final_info": info}
                o, info = envs[i].reset()
                elapsed[i] = 0
                info = {**final, **info}
            obs[i], infos[i] = o, info

        def reset_bench(i: int) -> None:
            obs[i], infos[i] = envs[i].reset()
            elapsed[i] = 0
            rewards[i], terminated[i], truncated[i] = 0.0, False, False

        # Each bench's whole step in its worker: the frame, then finish.
        def job(i: int) -> None:
            env = envs[i]
            if resetting is not None and resetting[i]:
                reset_bench(i)
                return
            value = env._begin_frame(env._clip(actions[i]))  # noqa: SLF001
            step(env.model, env.data, nstep=env.frame_skip)
            finish(i, env._end_frame(value))  # noqa: SLF001

        # A share's frames batched: one compiled call before and one after its physics.
        def share_job(share: Sequence[int]) -> None:
            stepping = []
            for i in share:
                if resetting is not None and resetting[i]:
                    reset_bench(i)
                else:
                    actions[i] = envs[i]._clip(actions[i])  # noqa: SLF001
                    stepping.append(i)
            if not stepping:
                return
            benches = np.array(stepping, dtype=np.int64)
            for i, result in zip(stepping, batch.step(benches, actions), strict=True):
                finish(i, result)

        batch = self._batch
        if batch is not None:
            self.workers.run_shares(share_job)
        else:
            self.workers.run(job)
        self.bench_infos = infos
        done = terminated | truncated
        self._autoreset = np.zeros_like(done) if same_step else done  # SAME_STEP: reset already
        return (
            obs.copy(),
            rewards.copy(),
            terminated.copy(),
            truncated.copy(),
            batch_infos(infos, self.num_envs) if self.batch_info else {},
        )

    # --- the benches --------------------------------------------------------------------------
    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call the method ``name`` of every bench (or read the attribute); one result each."""
        out = []
        for env in self.envs:
            attr = getattr(env, name)
            out.append(attr(*args, **kwargs) if callable(attr) else attr)
        return tuple(out)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every bench."""
        return tuple(getattr(env, name) for env in self.envs)

    def render(self) -> tuple[np.ndarray | None, ...]:
        """Each bench's frame (``render_mode="rgb_array"``)."""
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        self.workers.close()
        for env in self.envs:
            env.close()
