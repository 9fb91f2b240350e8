"""MuJoCo's ``mj_step`` called from compiled code: a frame's physics without a trip through
Python between the work before it and the work after it.

The library is the one MuJoCo's bindings loaded (the same handle, so the same globals: the
control callback installed by :mod:`ballbeam_env.callbacks` is the one it calls). Compiled
code gets ``mj_step``'s address, the ``mjModel``'s and the ``mjData``'s as integers and calls
through them (:func:`physics`), all three arguments: nothing of this process is baked into
the compiled code, so it is cached on disk like the rest (pass :data:`MJ_STEP` at each call;
a compiled function that read it as a global would freeze this process's address into its
cache). It steps as ``mujoco.mj_step(m, d, nstep=n)`` does, bit for bit, with one
difference: it runs outside the bindings' error handling, so a MuJoCo *error* (not a warning:
an invalid model option, say; none is known to happen with the bench's models) ends the
process instead of raising ``mujoco.FatalError``.
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["MJ_STEP", "physics", "pointer"]


def _mujoco_library() -> ctypes.CDLL | None:
    """The MuJoCo library the bindings loaded, or None where it cannot be found."""
    folder = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")))
    names += sorted(glob.glob(os.path.join(folder, "libmujoco*.dylib")))
    names += sorted(glob.glob(os.path.join(folder, "mujoco.dll")))
    for name in names:
        try:
            return ctypes.CDLL(name)
        except OSError:  # pragma: no cover - another platform's file
            continue
    return None  # pragma: no cover


_LIBRARY = _mujoco_library()
MJ_STEP: int = (
    int(ctypes.cast(_LIBRARY.mj_step, ctypes.c_void_p).value or 0) if _LIBRARY is not None else 0
)
"""The address of ``mj_step`` (0 where the library cannot be found: callers step from Python)."""


@intrinsic
def pointer(typingctx: object, address: types.Type) -> tuple:
    """An address (an integer) as a ``void *``, for ``numba.carray``."""
    if not isinstance(address, types.Integer):
        return None

    def codegen(context: object, builder: object, signature: object, args: tuple) -> object:
        return builder.inttoptr(args[0], cgutils.voidptr_t)  # type: ignore[attr-defined]

    return types.voidptr(address), codegen


@intrinsic
def _call_step(
    typingctx: object, function: types.Type, model: types.Type, data: types.Type
) -> tuple:
    """``function(model, data)``: a call of ``void f(const mjModel*, mjData*)`` by addresses."""
    if not all(isinstance(a, types.Integer) for a in (function, model, data)):
        return None

    def codegen(context: object, builder: object, signature: object, args: tuple) -> object:
        voidptr = cgutils.voidptr_t
        kind = ir.FunctionType(ir.VoidType(), [voidptr, voidptr])
        target = builder.inttoptr(args[0], kind.as_pointer())  # type: ignore[attr-defined]
        m = builder.inttoptr(args[1], voidptr)  # type: ignore[attr-defined]
        d = builder.inttoptr(args[2], voidptr)  # type: ignore[attr-defined]
        builder.call(target, [m, d])  # type: ignore[attr-defined]
        return context.get_dummy_value()  # type: ignore[attr-defined]

    return types.void(function, model, data), codegen


@njit(cache=True, nogil=True)
def physics(step: np.int64, model: np.int64, data: np.int64, nstep: np.int64) -> None:
    """``mj_step`` (at address ``step``) ``nstep`` times on the ``mjModel`` and ``mjData`` at
    addresses ``model`` and ``data``."""
    for _ in range(nstep):
        _call_step(step, model, data)
