"""The vector env's frames compiled per share of benches: one call for all the benches of a
worker thread, instead of Python for each bench.

Each bench's arrays stay where they are (its ``MjData``, its servo's state in ``userdata``, its
Sharp pair's history, held outputs and random draws): the address table of
:mod:`ballbeam_env.frame_table` (a row per bench, filled by ``ballbeam_env.vector.batch``) gives
the kernels views of them, and each bench runs the single env's own compiled frame
(:func:`ballbeam_env.frame_kernel.step_frame`, or its two halves around the physics): the
results are the single env's, bit for bit. All release the GIL (``nogil``): the threads'
kernels run in parallel, their physics too.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ballbeam_env import frame_kernel as fk
from ballbeam_env import native_step

__all__ = ["end_frames", "physics", "step_frames"]


@njit(cache=True, nogil=True)
def step_frames(
    benches: np.ndarray,
    ptr: np.ndarray,
    dims: np.ndarray,
    geo: np.ndarray,
    command: np.ndarray,
    weights: np.ndarray,
    windows: np.ndarray,
    obs: np.ndarray,
    out: np.ndarray,
    step: int,
    models: np.ndarray,
    datas: np.ndarray,
    nstep: int,
    mode: int,
    now: np.ndarray,
    theta_cmd: np.ndarray,
    rolling_resistance: np.ndarray,
    n_hist: np.ndarray,
    last_t: np.ndarray,
    x_ref: np.ndarray,
    value: np.ndarray,
    last_action: np.ndarray,
) -> None:
    """``frame_kernel.step_frame`` for each bench i of ``benches``: row i of each array, its
    ``mjModel`` and ``mjData`` at ``models[i]`` and ``datas[i]``, ``mj_step`` at ``step``;
    ``out[i]`` gets its values (``frame_kernel.OUT_FIELDS``: a bench whose windows need the
    pair's own code stops before its physics, ``stepped`` 0)."""
    for j in range(benches.shape[0]):
        i = benches[j]
        fk.step_frame(
            ptr[i],
            dims[i],
            geo[i],
            command[i],
            weights[i],
            windows[i],
            obs[i],
            out[i],
            (step, models[i], datas[i], nstep),
            mode,
            now[i],
            theta_cmd[i],
            rolling_resistance[i],
            n_hist[i],
            last_t[i],
            x_ref[i],
            value[i],
            last_action[i],
        )


@njit(cache=True, nogil=True)
def end_frames(
    benches: np.ndarray,
    ptr: np.ndarray,
    dims: np.ndarray,
    geo: np.ndarray,
    windows: np.ndarray,
    weights: np.ndarray,
    obs: np.ndarray,
    mode: int,
    x_ref: np.ndarray,
    value: np.ndarray,
    last_action: np.ndarray,
    out: np.ndarray,
) -> None:
    """``frame_kernel.end_into`` for each bench i of ``benches`` (after its physics): the
    observation into ``obs[i]`` (``mode``; none for ``adc``), its values into ``out[i]`` from
    ``frame_kernel.OUT_END``."""
    for j in range(benches.shape[0]):
        i = benches[j]
        fk.end_into(
            ptr[i],
            dims[i],
            geo[i],
            windows[i],
            weights[i],
            obs[i],
            mode,
            x_ref[i],
            value[i],
            last_action[i],
            out[i],
        )


@njit(cache=True, nogil=True)
def _physics(
    step: int, benches: np.ndarray, models: np.ndarray, datas: np.ndarray, nstep: int
) -> None:
    # mj_step's address is an argument, not a global: a global would be frozen into the code
    # cached on disk, and the library loads elsewhere in another process.
    for j in range(benches.shape[0]):
        i = benches[j]
        native_step.physics(step, models[i], datas[i], nstep)


def _physics_here(benches: np.ndarray, models: np.ndarray, datas: np.ndarray, nstep: int) -> None:
    _physics(native_step.MJ_STEP, benches, models, datas, nstep)


physics: object = _physics_here if native_step.MJ_STEP else None
"""``physics(benches, models, datas, nstep)``: ``mj_step`` ``nstep`` times for each bench i
of ``benches`` (``models[i]``, ``datas[i]``: the addresses of its ``mjModel`` and
``mjData``), all without the GIL; as ``mujoco.mj_step(m, d, nstep=nstep)`` does, bench by
bench. None where the library cannot be found."""
