"""The vector env's batched frames: for a share of benches, one compiled call before the
physics and one after it (:mod:`ballbeam_env.vector.batch_kernel`), the physics a loop of
``mj_step`` in between, then each bench's result as the single env builds it.

It applies where every bench has the single env's compiled frame with the Sharp pair (the UFPA
bench, ``sensor="sharp"``); the vector env steps other benches one by one. Each bench keeps its
own arrays; :class:`FrameBatch` holds a table of their addresses, renewed whenever a bench's
pair has new ones (a reset, a grown history), so a bench reset from outside stays valid.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from ballbeam_env.frame_kernel import OBS_ADC
from ballbeam_env.vector import batch_kernel as bk

__all__ = ["FrameBatch"]


def _address(a: np.ndarray) -> int:
    return int(a.__array_interface__["data"][0])


class FrameBatch:
    """The compiled frames of ``envs`` (see :meth:`applies`); ``obs`` the batch's observations."""

    def __init__(self, envs: list[Any], obs: np.ndarray) -> None:
        n = len(envs)
        self.envs = envs
        self.pairs = [env.sensors for env in envs]
        self.frames = [env._compiled for env in envs]  # noqa: SLF001
        self.models = [env.model for env in envs]
        self.datas = [env.data for env in envs]
        self.model_addresses = np.array([m._address for m in self.models], np.int64)  # noqa: SLF001
        self.data_addresses = np.array([d._address for d in self.datas], np.int64)  # noqa: SLF001
        self.frame_skip = envs[0].frame_skip
        self.mode = self.frames[0]._mode  # noqa: SLF001
        self.obs = obs
        self._obs_f32 = obs if self.mode != OBS_ADC else np.zeros((n, 1), np.float32)
        self.ptr = np.zeros((n, len(bk.PTR_FIELDS)), np.int64)
        self.dims = np.zeros((n, len(bk.DIM_FIELDS)), np.int64)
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
        self.x = np.zeros(n)
        self.pending = np.zeros((n, 3), np.int64)
        self.x_ref = np.zeros(n)
        self.last_action = np.zeros(n)
        self.out = np.zeros((n, bk.N_OUT))
        self._pair_of: list[tuple[Any, Any]] = [(None, None)] * n
        self._command_of: list[Any] = [None] * n
        self._weights_of: list[Any] = [None] * n
        for i in range(n):
            self._data_addresses(i)

    @staticmethod
    def applies(envs: list[Any]) -> bool:
        """Every bench has the compiled frame and the Sharp pair."""
        return all(
            env._compiled is not None and env.sensor_kind != "ideal"  # noqa: SLF001
            for env in envs
        )

    # --- the address table --------------------------------------------------------------------
    def _data_addresses(self, i: int) -> None:
        """The arrays of bench i that live as long as its model and data."""
        frame, env = self.frames[i], self.envs[i]
        qpos, qvel, xfrc, eq_active, ctrl, state, params, _ = frame._servo  # noqa: SLF001
        warnings = frame._warnings  # noqa: SLF001
        arrays = {
            "qpos": qpos,
            "qvel": qvel,
            "xfrc_applied": xfrc,
            "eq_active": eq_active,
            "ctrl": ctrl,
            "servo_state": state,
            "servo_params": params,
            "body_mass": frame._body_mass,  # noqa: SLF001
            "warnings": warnings,
        }
        for name, a in arrays.items():
            if name != "warnings" and not a.flags.c_contiguous:
                raise ValueError(f"bench {i}: {name} is not contiguous")
            self.ptr[i, bk.PTR_FIELDS.index(name)] = _address(a)
        d = self.dims[i]
        d[bk.NQ], d[bk.NV], d[bk.NBODY] = qpos.size, qvel.size, xfrc.shape[0]
        d[bk.NEQ], d[bk.NU] = eq_active.size, ctrl.size
        d[bk.N_SERVO_STATE], d[bk.N_SERVO_PARAMS] = state.size, params.size
        d[bk.N_WARNINGS] = warnings.size
        d[bk.WARNING_STRIDE] = warnings.strides[0] // warnings.itemsize
        if env.model.body_mass.size != xfrc.shape[0]:
            raise ValueError(f"bench {i}: body_mass and xfrc_applied disagree")

    def _pair_addresses(self, i: int) -> None:
        """The arrays of bench i's pair for this episode (a reset renews them)."""
        pair = self.pairs[i]
        arrays = {
            "runs": pair._runs,  # noqa: SLF001
            "sensor_params": pair._kernel_params,  # noqa: SLF001
            "knots": pair._knots,  # noqa: SLF001
            "hist_t": pair._hist_t,  # noqa: SLF001
            "hist_x": pair._hist_x,  # noqa: SLF001
            "held": pair._held,  # noqa: SLF001
            "draw_base": pair._draw_base,  # noqa: SLF001
            "normals": pair._draw_normals,  # noqa: SLF001
            "heights": pair._draw_heights,  # noqa: SLF001
            "range_lut": pair.range_lut,
        }
        for name, a in arrays.items():
            if not a.flags.c_contiguous:
                raise ValueError(f"bench {i}: the pair's {name} is not contiguous")
            self.ptr[i, bk.PTR_FIELDS.index(name)] = _address(a)
        d = self.dims[i]
        d[bk.N_RUNS] = pair._runs.shape[0]  # noqa: SLF001
        d[bk.N_SENSOR_PARAMS] = pair._kernel_params.size  # noqa: SLF001
        d[bk.N_KNOTS] = pair._knots.shape[2]  # noqa: SLF001
        d[bk.N_HIST] = pair._hist_t.size  # noqa: SLF001
        d[bk.N_HELD] = pair._held.shape[2]  # noqa: SLF001
        d[bk.N_DRAWS] = pair._draw_normals.shape[1]  # noqa: SLF001
        d[bk.N_SPIKES] = pair._draw_heights.shape[2]  # noqa: SLF001
        self._pair_of[i] = (pair._held, pair._hist_t)  # noqa: SLF001

    # --- one frame ----------------------------------------------------------------------------
    def begin(self, benches: np.ndarray, values: list[float]) -> None:
        """Before the physics, for ``benches`` (indices) with their checked actions ``values``
        (one per bench of the batch): the single env's ``_begin_frame``."""
        envs, pairs, frames, datas = self.envs, self.pairs, self.frames, self.datas
        idx = benches.tolist()
        for i in idx:  # new arrays since the last frame (a reset): their addresses
            pair, (held, hist_t) = pairs[i], self._pair_of[i]
            if pair._held is not held or pair._hist_t is not hist_t:  # noqa: SLF001
                self._pair_addresses(i)
            params = envs[i].servo.params
            if params is not self._command_of[i]:  # randomisation draws new servo parameters
                self.command[i] = frames[i].servo_command()
                self._command_of[i] = params
        times = [datas[i].time for i in idx]
        self.now[benches] = times
        self.rolling[benches] = [envs[i].rolling_resistance for i in idx]
        self.n_hist[benches] = [pairs[i]._n_hist for i in idx]  # noqa: SLF001
        self.last_t[benches] = [pairs[i]._last_t for i in idx]  # noqa: SLF001
        self.theta_cmd[benches] = [values[i] * envs[i].command_limit for i in idx]
        bk.begin_frames(
            benches,
            self.ptr,
            self.dims,
            self.geo,
            self.now,
            self.theta_cmd,
            self.command,
            self.rolling,
            self.windows,
            self.n_hist,
            self.last_t,
            self.x,
            self.pending,
        )
        windows = self.windows
        codes = self.pending[benches].tolist()
        lengths = self.n_hist[benches].tolist()
        for i, t, (code, sensor, k), n in zip(idx, times, codes, lengths, strict=True):
            pair = pairs[i]
            if code == 1:  # not the common case: _adc_windows_into's own path
                pair._adc_windows_into(t, float(self.x[i]), windows[i])  # noqa: SLF001
                continue
            pair._n_hist, pair._last_t = n, t  # noqa: SLF001
            if code == 2:  # a sensor's next block of random draws, then the rest of the windows
                pair._draws(sensor, k)  # noqa: SLF001
                pair._fill(windows[i].reshape(-1), t, pair._runs)  # noqa: SLF001

    def physics(self, benches: np.ndarray) -> None:
        """The frame's ``mj_step`` of each bench, in one compiled loop without the GIL (the
        library's own ``mj_step``, as ``mujoco.mj_step(m, d, nstep=frame_skip)`` calls it); a
        loop of ``mujoco.mj_step`` where the library cannot be found."""
        if bk.physics is not None:
            bk.physics(benches, self.model_addresses, self.data_addresses, self.frame_skip)
            return
        step, models, datas, skip = mujoco.mj_step, self.models, self.datas, self.frame_skip
        for i in benches.tolist():  # pragma: no cover - MuJoCo's library not found
            step(models[i], datas[i], nstep=skip)

    def end(
        self, benches: np.ndarray, values: list[float]
    ) -> list[tuple[np.ndarray, float, bool, bool, dict[str, Any]]]:
        """After the physics: each bench's ``(obs, reward, terminated, truncated, info)`` as
        the single env's ``_end_frame`` (``obs`` the batch's row)."""
        envs, frames = self.envs, self.frames
        idx = benches.tolist()
        times = [float(self.datas[i].time) for i in idx]
        refs = [envs[i].reference(t) for i, t in zip(idx, times, strict=True)]
        for i, r in zip(idx, refs, strict=True):
            env = envs[i]
            env._x_ref = r  # noqa: SLF001
            if env.reward_weights is not self._weights_of[i]:
                self.weights[i] = frames[i].reward_vector()
                self._weights_of[i] = env.reward_weights
        self.x_ref[benches] = refs
        self.last_action[benches] = [envs[i]._last_action for i in idx]  # noqa: SLF001
        value = np.array(values)
        bk.end_frames(
            benches,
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
        if self.mode == OBS_ADC:
            self.obs[benches] = self.windows[benches]
        rows = self.out[benches].tolist()
        obs = self.obs
        return [
            envs[i]._compiled_result(obs[i], t, r, values[i], row)  # noqa: SLF001
            for i, t, r, row in zip(idx, times, refs, rows, strict=True)
        ]
