"""The address table of a bench's frame: where each array the compiled frame reads or writes
lives, so that a compiled call gets a bench from two small integer rows instead of some twenty
arrays (numba unboxes every array argument at every call, about 0.1 µs each).

A row of addresses (:data:`PTR_FIELDS`) and a row of sizes (:data:`DIM_FIELDS`) per bench:
:func:`fill_data` for the arrays that live as long as its model and data (its ``MjData``'s
``qpos`` … ``ctrl``, the servo's state in ``userdata`` and parameters in the model, the body
masses, the warning counts), :func:`fill_pair` for the Sharp pair's arrays of an episode (a
reset or a grown history gives new ones: the caller renews the row). In compiled code
:func:`servo_views` and :func:`pair_views` give ``frame_kernel.begin_frame``'s ``servo`` and
``pair`` back as views of the same memory. The single env (``ballbeam_env.env_frame``) keeps one
row, the vector env (``ballbeam_env.vector.batch``) one per bench.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import carray, njit

from ballbeam_env.native_step import pointer

__all__ = [
    "DIM_FIELDS",
    "PTR_FIELDS",
    "fill_data",
    "fill_pair",
    "lut_view",
    "mass_view",
    "pair_views",
    "servo_views",
    "warnings_view",
]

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


@njit(cache=True, inline="always")
def servo_views(p: np.ndarray, d: np.ndarray, g: np.ndarray) -> tuple:
    """``frame_kernel.begin_frame``'s ``servo``: views of a row ``p`` of addresses and ``d`` of
    sizes, and the geometry ``g``."""
    return (
        carray(pointer(p[QPOS]), (d[NQ],), np.float64),
        carray(pointer(p[QVEL]), (d[NV],), np.float64),
        carray(pointer(p[XFRC]), (d[NBODY], 6), np.float64),
        carray(pointer(p[EQ_ACTIVE]), (d[NEQ],), np.bool_),
        carray(pointer(p[CTRL]), (d[NU],), np.float64),
        carray(pointer(p[SERVO_STATE]), (d[N_SERVO_STATE],), np.float64),
        carray(pointer(p[SERVO_PARAMS]), (d[N_SERVO_PARAMS],), np.float64),
        g,
    )


@njit(cache=True, inline="always")
def pair_views(p: np.ndarray, d: np.ndarray) -> tuple:
    """``frame_kernel.begin_frame``'s ``pair``: views of a row of addresses and sizes."""
    n_draws, n_held = d[N_DRAWS], d[N_HELD]
    return (
        carray(pointer(p[RUNS]), (d[N_RUNS], 4), np.float64),
        carray(pointer(p[SENSOR_PARAMS]), (d[N_SENSOR_PARAMS],), np.float64),
        carray(pointer(p[KNOTS]), (2, 2, d[N_KNOTS]), np.float64),
        carray(pointer(p[HIST_T]), (d[N_HIST],), np.float64),
        carray(pointer(p[HIST_X]), (d[N_HIST],), np.float64),
        carray(pointer(p[HELD]), (2, 2, n_held), np.int64),
        carray(pointer(p[DRAW_BASE]), (2,), np.int64),
        carray(pointer(p[NORMALS]), (2, n_draws), np.float64),
        carray(pointer(p[HEIGHTS]), (2, n_draws, d[N_SPIKES]), np.int64),
    )


@njit(cache=True, inline="always")
def mass_view(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The model's body masses."""
    return carray(pointer(p[BODY_MASS]), (d[NBODY],), np.float64)


@njit(cache=True, inline="always")
def warnings_view(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The data's warning counts (``MjData.warning[:].number``, a strided column)."""
    stride = d[WARNING_STRIDE]
    return carray(pointer(p[WARNINGS]), (d[N_WARNINGS], stride), np.int32)[:, 0]


@njit(cache=True, inline="always")
def lut_view(p: np.ndarray) -> np.ndarray:
    """The firmware's calibration table of the pair, float32 (2, 256)."""
    return carray(pointer(p[RANGE_LUT]), (2, 256), np.float32)


def _address(a: np.ndarray) -> int:
    return int(a.__array_interface__["data"][0])


def fill_data(
    p: np.ndarray, d: np.ndarray, servo: tuple, body_mass: np.ndarray, warnings: Any
) -> None:
    """Row ``p`` (addresses) and ``d`` (sizes) for the arrays that live as long as the bench's
    model and data: ``servo`` as ``frame_kernel.begin_frame`` takes it (``qpos``, ``qvel``,
    ``xfrc_applied``, ``eq_active``, ``ctrl``, the servo's state and parameters, geometry),
    the model's ``body_mass`` and the data's warning counts."""
    qpos, qvel, xfrc, eq_active, ctrl, state, params, _ = servo
    arrays = {
        "qpos": qpos,
        "qvel": qvel,
        "xfrc_applied": xfrc,
        "eq_active": eq_active,
        "ctrl": ctrl,
        "servo_state": state,
        "servo_params": params,
        "body_mass": body_mass,
        "warnings": warnings,
    }
    for name, a in arrays.items():
        if name != "warnings" and not a.flags.c_contiguous:
            raise ValueError(f"{name} is not contiguous")
        p[PTR_FIELDS.index(name)] = _address(a)
    if body_mass.size != xfrc.shape[0]:
        raise ValueError("body_mass and xfrc_applied disagree")
    d[NQ], d[NV], d[NBODY] = qpos.size, qvel.size, xfrc.shape[0]
    d[NEQ], d[NU] = eq_active.size, ctrl.size
    d[N_SERVO_STATE], d[N_SERVO_PARAMS] = state.size, params.size
    d[N_WARNINGS] = warnings.size
    d[WARNING_STRIDE] = warnings.strides[0] // warnings.itemsize


def fill_pair(p: np.ndarray, d: np.ndarray, pair: Any) -> None:
    """Row ``p`` and ``d`` for the Sharp pair's arrays of this episode (a reset renews them)."""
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
            raise ValueError(f"the pair's {name} is not contiguous")
        p[PTR_FIELDS.index(name)] = _address(a)
    d[N_RUNS] = pair._runs.shape[0]  # noqa: SLF001
    d[N_SENSOR_PARAMS] = pair._kernel_params.size  # noqa: SLF001
    d[N_KNOTS] = pair._knots.shape[2]  # noqa: SLF001
    d[N_HIST] = pair._hist_t.size  # noqa: SLF001
    d[N_HELD] = pair._held.shape[2]  # noqa: SLF001
    d[N_DRAWS] = pair._draw_normals.shape[1]  # noqa: SLF001
    d[N_SPIKES] = pair._draw_heights.shape[2]  # noqa: SLF001
