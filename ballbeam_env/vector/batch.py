"""The vector env's batched frames: for a share of benches, one compiled call for the frames
(:func:`ballbeam_env.vector.batch_kernel.step_frames`: the work before the physics, the physics,
the work after it), then each bench's result as the single env builds it.

It applies where every bench has the single env's compiled frame with the Sharp pair (the UFPA
bench, ``sensor="sharp"``) and MuJoCo's library was found; the vector env steps other benches
one by one. Each bench keeps its own arrays; :class:`FrameBatch` holds a table of their
addresses (:mod:`ballbeam_env.frame_table`), renewed whenever a bench's pair has new ones (a
reset, a grown history), so a bench reset from outside stays valid.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from ballbeam_env import frame_kernel as fk
from ballbeam_env import frame_table as ft
from ballbeam_env.env_frame import begun, complete_windows
from ballbeam_env.native_step import MJ_STEP
from ballbeam_env.vector import batch_kernel as bk

__all__ = ["FrameBatch"]


class FrameBatch:
    """The compiled frames of ``envs`` (see :meth:`applies`); ``obs`` the batch's observations."""

    def __init__(self, envs: list[Any], obs: np.ndarray) -> None:
        n = len(envs)
        self.envs = envs
        self.pairs = [env.sensors for env in envs]
        self.frames = [env._compiled for env in envs]  # noqa: SLF001
        self.models = [env.model for env in envs]
        self.datas = [env.data for env in envs]
        self.options = [model.opt for model in self.models]
        # Each bench's timestep, read again for a bench whose frame ended at another time.
        self.timestep = np.array([option.timestep for option in self.options])
        self.model_addresses = np.array([m._address for m in self.models], np.int64)  # noqa: SLF001
        self.data_addresses = np.array([d._address for d in self.datas], np.int64)  # noqa: SLF001
        self.frame_skip = envs[0].frame_skip
        self.mode = self.frames[0]._mode  # noqa: SLF001
        self.obs = obs
        self._obs_f32 = obs if self.mode != fk.OBS_ADC else np.zeros((n, 1), np.float32)
        self.ptr = np.zeros((n, len(ft.PTR_FIELDS)), np.int64)
        self.dims = np.zeros((n, len(ft.DIM_FIELDS)), np.int64)
        self.geo = np.stack([frame._geo for frame in self.frames])  # noqa: SLF001
        # Each env's own window buffer becomes a row of the batch's (the single env's code reads
        # and writes it as before).
        self.windows = np.zeros((n, *envs[0]._windows.shape), np.uint8)  # noqa: SLF001
        for i, env in enumerate(envs):
            env._windows = self.windows[i]  # noqa: SLF001
        self.command = np.zeros((n, 5))
        self.weights = np.zeros((n, 7))
        self.now = np.zeros(n)
        self.theta_cmd = np.zeros(n)
        self.rolling = np.zeros(n)
        self.n_hist = np.zeros(n, np.int64)
        self.last_t = np.zeros(n)
        self.x_ref = np.zeros(n)
        self.last_action = np.zeros(n)
        self.out = np.zeros((n, fk.N_OUT))
        self._pair_of: list[tuple[Any, Any]] = [(None, None)] * n
        self._command_of: list[Any] = [None] * n
        self._weights_of: list[Any] = [None] * n
        for i, frame in enumerate(self.frames):
            # The arrays that live as long as the bench's model and data.
            ft.fill_data(
                self.ptr[i],
                self.dims[i],
                frame._servo,  # noqa: SLF001
                frame._body_mass,  # noqa: SLF001
                frame._warnings,  # noqa: SLF001
            )

    @staticmethod
    def applies(envs: list[Any]) -> bool:
        """Every bench has the compiled frame and the Sharp pair, and MuJoCo's library (for
        ``mj_step`` from compiled code) was found."""
        return MJ_STEP != 0 and all(
            env._compiled is not None and env.sensor_kind != "ideal"  # noqa: SLF001
            for env in envs
        )

    def step(
        self, benches: np.ndarray, values: list[float]
    ) -> list[tuple[np.ndarray, float, bool, bool, dict[str, Any]]]:
        """One frame of ``benches`` (indices) with their checked actions ``values`` (one per
        bench of the batch): each bench's ``(obs, reward, terminated, truncated, info)`` as the
        single env's ``step`` (``obs`` the batch's row)."""
        envs, pairs, frames, datas = self.envs, self.pairs, self.frames, self.datas
        idx = benches.tolist()
        for i in idx:  # new arrays since the last frame (a reset): their addresses
            pair, (held, hist_t) = pairs[i], self._pair_of[i]
            if pair._held is not held or pair._hist_t is not hist_t:  # noqa: SLF001
                ft.fill_pair(self.ptr[i], self.dims[i], pair)
                self._pair_of[i] = (pair._held, pair._hist_t)  # noqa: SLF001
            env = envs[i]
            if env.frame_skip != self.frame_skip:
                raise ValueError(
                    f"bench {i}: frame_skip={env.frame_skip}, but the vector env steps its "
                    f"benches with the frame_skip={self.frame_skip} they were made with"
                )
            if env.servo.params is not self._command_of[i]:  # randomisation: new parameters
                self.command[i] = frames[i].servo_command()
                self._command_of[i] = env.servo.params
            if env.reward_weights is not self._weights_of[i]:
                self.weights[i] = frames[i].reward_vector()
                self._weights_of[i] = env.reward_weights
        now = [datas[i].time for i in idx]
        self.now[benches] = now
        # The reference at the frame's end, before the physics: each bench's time plus its
        # frame_skip timesteps, added one by one as mj_step adds them (CompiledFrame.step).
        end = self.now[benches]
        timesteps = self.timestep[benches]
        for _ in range(self.frame_skip):
            end += timesteps
        times = end.tolist()
        refs = [envs[i].reference(t) for i, t in zip(idx, times, strict=True)]
        self.x_ref[benches] = refs
        self.rolling[benches] = [envs[i].rolling_resistance for i in idx]
        self.n_hist[benches] = [pairs[i]._n_hist for i in idx]  # noqa: SLF001
        self.last_t[benches] = [pairs[i]._last_t for i in idx]  # noqa: SLF001
        self.theta_cmd[benches] = [values[i] * envs[i].command_limit for i in idx]
        self.last_action[benches] = [envs[i]._last_action for i in idx]  # noqa: SLF001
        value = np.zeros(len(values))
        value[benches] = [values[i] for i in idx]
        bk.step_frames(
            benches,
            self.ptr,
            self.dims,
            self.geo,
            self.command,
            self.weights,
            self.windows,
            self._obs_f32,
            self.out,
            MJ_STEP,
            self.model_addresses,
            self.data_addresses,
            self.frame_skip,
            self.mode,
            self.now,
            self.theta_cmd,
            self.rolling,
            self.n_hist,
            self.last_t,
            self.x_ref,
            value,
            self.last_action,
        )
        rows = self.out[benches].tolist()
        redo = []  # benches whose frame stopped before its physics, or whose data was reset
        for j, (i, t, row) in enumerate(zip(idx, now, rows, strict=True)):
            if row[fk.OUT_STEPPED]:  # the common case: the history's new length recorded
                pairs[i]._n_hist, pairs[i]._last_t = int(row[fk.OUT_N_HIST]), t  # noqa: SLF001
                if datas[i].time != times[j]:  # a warning reset the data, or a new timestep
                    redo.append(j)
                continue
            # The windows need the pair's own code; then the physics (the end: below).
            complete_windows(pairs[i], t, *begun(row), self.windows[i])
            mujoco.mj_step(self.models[i], datas[i], nstep=self.frame_skip)
            redo.append(j)
        for j in redo:
            i = idx[j]
            if datas[i].time != times[j]:  # the data's own time, the reference then
                self.timestep[i] = self.options[i].timestep
                times[j] = float(datas[i].time)
                refs[j] = envs[i].reference(times[j])
                self.x_ref[i] = refs[j]
        if redo:
            again = benches[np.array(redo, np.int64)]
            bk.end_frames(
                again,
                self.ptr,
                self.dims,
                self.geo,
                self.windows,
                self.weights,
                self._obs_f32,
                self.mode,
                self.x_ref,
                value,
                self.last_action,
                self.out,
            )
            for j in redo:
                rows[j] = self.out[idx[j]].tolist()
        if self.mode == fk.OBS_ADC:
            self.obs[benches] = self.windows[benches]
        obs, end_ = self.obs, fk.OUT_END
        return [
            self._result(i, obs[i], t, r, values[i], row[end_:])
            for i, t, r, row in zip(idx, times, refs, rows, strict=True)
        ]

    def _result(
        self, i: int, obs: np.ndarray, t: float, x_ref: float, value: float, values: list
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        env = self.envs[i]
        env._x_ref = x_ref  # noqa: SLF001 - as the single env's step sets it
        return env._compiled_result(obs, t, x_ref, value, values)  # noqa: SLF001
