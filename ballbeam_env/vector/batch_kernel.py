"""The vector env's frames compiled per share of benches: one call before the physics and one
after it for all the benches of a worker thread, instead of Python for each bench.

Each bench's arrays stay where they are (its ``MjData``, its servo's state in ``userdata``, its
Sharp pair's history, held outputs and random draws): a table of their addresses and sizes
(:data:`PTR_FIELDS`, :data:`DIM_FIELDS`, filled by ``ballbeam_env.vector.batch``) gives the
kernels views of them, and each bench runs :func:`ballbeam_env.frame_kernel.begin_frame` and
:func:`~ballbeam_env.frame_kernel.end_frame`, the single env's own compiled frame: the results
are the single env's, bit for bit. Both release the GIL (``nogil``): the threads' kernels run
in parallel, as their physics does.
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from ballbeam_env import frame_kernel as fk
from ballbeam_env import native_step
from ballbeam_env.native_step import pointer as _pointer

__all__ = ["DIM_FIELDS", "N_OUT", "PTR_FIELDS", "begin_frames", "end_frames", "physics"]

PTR_FIELDS = (
    "qpos",
    "qvel",
    "xfrc_applied",
    "eq_active",
    "ctrl",
    "servo_state",
    "servo_params",
    "body_mass",
    "warnings",
    "runs",
    "sensor_params",
    "knots",
    "hist_t",
    "hist_x",
    "held",
    "draw_base",
    "normals",
    "heights",
    "range_lut",
)
"""The columns of the address table: each bench's arrays the frame reads or writes."""
(
    QPOS,
    QVEL,
    XFRC,
    EQ_ACTIVE,
    CTRL,
    SERVO_STATE,
    SERVO_PARAMS,
    BODY_MASS,
    WARNINGS,
    RUNS,
    SENSOR_PARAMS,
    KNOTS,
    HIST_T,
    HIST_X,
    HELD,
    DRAW_BASE,
    NORMALS,
    HEIGHTS,
    RANGE_LUT,
) = range(len(PTR_FIELDS))
DIM_FIELDS = (
    "nq",
    "nv",
    "nbody",
    "neq",
    "nu",
    "n_servo_state",
    "n_servo_params",
    "n_warnings",
    "warning_stride",
    "n_runs",
    "n_sensor_params",
    "n_knots",
    "n_hist",
    "n_held",
    "n_draws",
    "n_spikes",
)
"""The columns of the size table (``warning_stride``: int32 elements between warning counts)."""
(
    NQ,
    NV,
    NBODY,
    NEQ,
    NU,
    N_SERVO_STATE,
    N_SERVO_PARAMS,
    N_WARNINGS,
    WARNING_STRIDE,
    N_RUNS,
    N_SENSOR_PARAMS,
    N_KNOTS,
    N_HIST,
    N_HELD,
    N_DRAWS,
    N_SPIKES,
) = range(len(DIM_FIELDS))
N_OUT = 13
"""Values per bench of :func:`end_frames`: ``frame_kernel.end_frame``'s, as floats."""


@njit(cache=True, inline="always")
def _servo(ptr: np.ndarray, dims: np.ndarray, geo: np.ndarray, i: int) -> tuple:
    p, d = ptr[i], dims[i]
    return (
        carray(_pointer(p[QPOS]), (d[NQ],), np.float64),
        carray(_pointer(p[QVEL]), (d[NV],), np.float64),
        carray(_pointer(p[XFRC]), (d[NBODY], 6), np.float64),
        carray(_pointer(p[EQ_ACTIVE]), (d[NEQ],), np.bool_),
        carray(_pointer(p[CTRL]), (d[NU],), np.float64),
        carray(_pointer(p[SERVO_STATE]), (d[N_SERVO_STATE],), np.float64),
        carray(_pointer(p[SERVO_PARAMS]), (d[N_SERVO_PARAMS],), np.float64),
        geo[i],
    )


@njit(cache=True, inline="always")
def _pair(ptr: np.ndarray, dims: np.ndarray, i: int) -> tuple:
    p, d = ptr[i], dims[i]
    n_draws, n_held = d[N_DRAWS], d[N_HELD]
    return (
        carray(_pointer(p[RUNS]), (d[N_RUNS], 4), np.float64),
        carray(_pointer(p[SENSOR_PARAMS]), (d[N_SENSOR_PARAMS],), np.float64),
        carray(_pointer(p[KNOTS]), (2, 2, d[N_KNOTS]), np.float64),
        carray(_pointer(p[HIST_T]), (d[N_HIST],), np.float64),
        carray(_pointer(p[HIST_X]), (d[N_HIST],), np.float64),
        carray(_pointer(p[HELD]), (2, 2, n_held), np.int64),
        carray(_pointer(p[DRAW_BASE]), (2,), np.int64),
        carray(_pointer(p[NORMALS]), (2, n_draws), np.float64),
        carray(_pointer(p[HEIGHTS]), (2, n_draws, d[N_SPIKES]), np.int64),
    )


@njit(cache=True, nogil=True)
def begin_frames(
    benches: np.ndarray,
    ptr: np.ndarray,
    dims: np.ndarray,
    geo: np.ndarray,
    now: np.ndarray,
    theta_cmd: np.ndarray,
    command: np.ndarray,
    rolling_resistance: np.ndarray,
    windows: np.ndarray,
    n_hist: np.ndarray,
    last_t: np.ndarray,
    x: np.ndarray,
    pending: np.ndarray,
) -> None:
    """``frame_kernel.begin_frame`` for each bench i of ``benches``: the servo commanded, the
    rolling resistance set, the pair's windows sampled into ``windows[i]``.

    Writes the ball's x into ``x[i]``, the history's new length into ``n_hist[i]`` and
    ``pending[i] = (code, sensor, k)``: code 0 done, 1 the position not recorded (the caller
    records it and fills the windows), 2 update k of ``sensor`` needs its random draws (the
    caller draws them and fills the rest).
    """
    for j in range(benches.shape[0]):
        i = benches[j]
        d = dims[i]
        mass = carray(_pointer(ptr[i, BODY_MASS]), (d[NBODY],), np.float64)
        xi, n, sensor, k = fk.begin_frame(
            _servo(ptr, dims, geo, i),
            now[i],
            theta_cmd[i],
            command[i],
            mass,
            rolling_resistance[i],
            windows[i],
            _pair(ptr, dims, i),
            n_hist[i],
            last_t[i],
        )
        x[i] = xi
        if n < 0:
            pending[i, 0] = 1
        else:
            n_hist[i] = n
            pending[i, 0] = 2 if sensor >= 0 else 0
        pending[i, 1], pending[i, 2] = sensor, k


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
    """``frame_kernel.end_frame`` for each bench i of ``benches``: the observation into
    ``obs[i]`` (``mode``; none for ``adc``), its values into ``out[i]`` (:data:`N_OUT`)."""
    for j in range(benches.shape[0]):
        i = benches[j]
        p, d = ptr[i], dims[i]
        stride = d[WARNING_STRIDE]
        warnings = carray(_pointer(p[WARNINGS]), (d[N_WARNINGS], stride), np.int32)[:, 0]
        lut = carray(_pointer(p[RANGE_LUT]), (2, 256), np.float32)
        r = fk.end_frame(
            carray(_pointer(p[QPOS]), (d[NQ],), np.float64),
            carray(_pointer(p[QVEL]), (d[NV],), np.float64),
            warnings,
            geo[i],
            windows[i],
            lut,
            math.nan,
            weights[i],
            obs[i],
            mode,
            x_ref[i],
            value[i],
            last_action[i],
        )
        row = out[i]
        row[0], row[1], row[2], row[3], row[4], row[5], row[6] = (
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            r[5],
            r[6],
        )
        row[7], row[8], row[9], row[10], row[11], row[12] = r[7], r[8], r[9], r[10], r[11], r[12]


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
