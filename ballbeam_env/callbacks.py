"""MuJoCo's process-global control callback, shared safely between several models in one process.

MuJoCo has one slot per callback kind (``mjcb_control``, ``mjcb_passive``, ...) for the whole
process, and several simulations may live in one process (an evaluation env beside a training
env, a ``SyncVectorEnv``). So the installed control callback is a dispatcher: each call finds
the servo registered for the stepped ``MjData`` (by the address of its C struct) and runs that
servo's step; data without a servo is left untouched.

The dispatcher is native code (a numba ``cfunc``): the bindings install a ctypes function
pointer into ``mjcb_control`` directly, so ``mj_step`` never re-enters Python. Each registered
``MjData`` owns one row of a fixed-size registry: its addresses (the struct, its ``time``
field, the servo actuator's ``ctrl`` entry) and the servo's state
(:mod:`ballbeam_env.servo_kernel` gives the layout). The registry's arrays never move, so the
callback holds their addresses as constants.

:func:`callbacks_suspended` uninstalls every callback for a block: the figure of raw physics in
``ballbeam perf`` uses it, and so does every model compile (a *Python* callback installed while a
model compiles makes the compile fail; the native one would not, but user code may install
Python ones).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import struct
import threading
from collections.abc import Iterator

import mujoco
import numpy as np
from numba import cfunc, types
from numba.extending import intrinsic

from ballbeam_env import servo_kernel

__all__ = [
    "CAPACITY",
    "callbacks_suspended",
    "register_control",
    "unregister_control",
    "control_handlers",
]

_KINDS = (
    "control",
    "passive",
    "act_bias",
    "act_dyn",
    "act_gain",
    "contactfilter",
    "sensor",
    "time",
)
_lock = threading.RLock()

CAPACITY = 1024
"""Simulations with a servo that can live in one process at once (a row each, 240 B)."""

# Registry. _ADDRESSES[i] = (MjData struct, its time field, the ctrl entry), 0 = free row;
# _STATE[i] = that servo's state row. _USED[0] = rows in use from the top (the scan's end).
_DATA, _TIME, _CTRL = 0, 1, 2
_ADDRESSES = np.zeros((CAPACITY, 3), dtype=np.int64)
_STATE = np.zeros((CAPACITY, servo_kernel.N_FIELDS), dtype=np.float64)
_USED = np.zeros(1, dtype=np.int64)
_rows: dict[int, int] = {}  # MjData address -> row


# --- raw memory from numba ------------------------------------------------------------------
def _pointer_from_address(element: types.Type) -> object:
    """A numba intrinsic: an int64 address as a pointer to ``element``s."""

    @intrinsic
    def cast(typingctx, address):  # noqa: ANN001, ANN202 (numba's intrinsic protocol)
        pointer = types.CPointer(element)
        sig = pointer(types.int64)

        def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
            return builder.inttoptr(args[0], context.get_value_type(pointer))

        return sig, codegen

    return cast


_as_f64_pointer = _pointer_from_address(types.float64)
_as_i64_pointer = _pointer_from_address(types.int64)


@intrinsic
def _address_of(typingctx, pointer):  # noqa: ANN001, ANN202
    sig = types.int64(types.voidptr)

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        return builder.ptrtoint(args[0], context.get_value_type(types.int64))

    return sig, codegen


def _build_dispatcher() -> object:
    """Compile the native ``mjcb_control`` (about 0.6 s, once per process)."""
    from numba import carray

    addresses_at = _ADDRESSES.ctypes.data
    state_at = _STATE.ctypes.data
    used_at = _USED.ctypes.data
    n_fields = servo_kernel.N_FIELDS
    control = servo_kernel.control
    ctrl_field = servo_kernel.CTRL

    @cfunc(types.void(types.voidptr, types.voidptr))
    def dispatch(model, data):  # noqa: ANN001, ANN202 (a C signature)
        key = _address_of(data)
        used = _as_i64_pointer(used_at)[0]
        addresses = carray(_as_i64_pointer(addresses_at), (CAPACITY, 3))
        for i in range(used):
            if addresses[i, 0] == key:
                row = carray(_as_f64_pointer(state_at + i * n_fields * 8), (n_fields,))
                now = _as_f64_pointer(addresses[i, 1])[0]
                if control(row, now):
                    ctrl = _as_f64_pointer(addresses[i, 2])
                    ctrl[0] = row[ctrl_field]
                return

    return dispatch


_dispatcher: object | None = None


def _time_offset() -> int:
    """Byte offset of ``time`` in the C struct mjData (of the installed MuJoCo): found by
    writing two sentinel times into a scratch MjData and finding the word that follows both."""
    with callbacks_suspended():
        model = mujoco.MjModel.from_xml_string("<mujoco/>")
    data = mujoco.MjData(model)
    sentinels = (1234.5678901234, -9876.54321)
    patterns = [struct.pack("d", s) for s in sentinels]
    # Small chunks, so the scan reads at most 1 kB past the field (the struct goes on for
    # several kB of array pointers after it).
    chunk = 1024
    for start in range(0, 1 << 22, chunk):  # the field is ~160 kB in, in MuJoCo 3–4
        found = []
        for value in sentinels:
            data.time = value
            found.append(ctypes.string_at(data._address + start, chunk))
        for offset in range(0, chunk, 8):
            if all(f[offset : offset + 8] == p for f, p in zip(found, patterns, strict=True)):
                return start + offset
    raise RuntimeError("cannot locate mjData.time in this MuJoCo build")


_TIME_OFFSET: int | None = None


@contextlib.contextmanager
def callbacks_suspended() -> Iterator[None]:
    """Uninstall every MuJoCo callback for the duration of the block, then restore them.

    Use it around model compilation (``MjModel.from_xml_path``, ``MjSpec.compile``).
    """
    with _lock:
        saved = {kind: getattr(mujoco, f"get_mjcb_{kind}")() for kind in _KINDS}
        for kind, callback in saved.items():
            if callback is not None:
                getattr(mujoco, f"set_mjcb_{kind}")(None)
        try:
            yield
        finally:
            for kind, callback in saved.items():
                if callback is not None:
                    getattr(mujoco, f"set_mjcb_{kind}")(callback)


def register_control(data: mujoco.MjData, actuator: int) -> np.ndarray:
    """Give ``data`` a servo row and install the native dispatcher.

    Parameters
    ----------
    data : mujoco.MjData
        Must stay alive until :func:`unregister_control` (its struct address is the key).
    actuator : int
        Index of the actuator whose ``ctrl`` the servo writes.

    Returns
    -------
    numpy.ndarray, shape (servo_kernel.N_FIELDS,)
        A view of the row, zeroed; the caller fills in parameters and state.

    Raises
    ------
    RuntimeError
        When CAPACITY simulations with a servo are alive at once.
    """
    global _dispatcher, _TIME_OFFSET
    if not 0 <= actuator < data.ctrl.size:
        raise ValueError(f"actuator={actuator} must be in 0..{data.ctrl.size - 1}")
    with _lock:
        if _dispatcher is None:
            _TIME_OFFSET = _time_offset()
            _dispatcher = _build_dispatcher()
        key = data._address
        row = _rows.get(key)
        if row is None:
            free = np.flatnonzero(_ADDRESSES[:, _DATA] == 0)
            if free.size == 0:
                raise RuntimeError(
                    f"more than CAPACITY={CAPACITY} simulations with a servo alive at once; "
                    "close some (env.close(), servo.close())"
                )
            row = int(free[0])
            _rows[key] = row
        _STATE[row] = 0.0
        _STATE[row, servo_kernel.NEXT_EVENT] = math.inf  # inert until the caller's reset
        # Time and ctrl first, the key last: the dispatcher matches complete rows only.
        _ADDRESSES[row, _TIME] = key + _TIME_OFFSET
        _ADDRESSES[row, _CTRL] = data.ctrl.ctypes.data + 8 * actuator
        _ADDRESSES[row, _DATA] = key
        _USED[0] = max(int(_USED[0]), row + 1)
        ctypes_callback = _dispatcher.ctypes  # type: ignore[attr-defined]
        if mujoco.get_mjcb_control() is not ctypes_callback:
            mujoco.set_mjcb_control(ctypes_callback)
        return _STATE[row]


def unregister_control(data: mujoco.MjData) -> None:
    """Free the row of ``data``; uninstall the dispatcher when none is left.

    Until this runs, ``data`` must stay alive: a freed struct's address could be reused by a
    new MjData, which would inherit the stale row (the servo's finaliser holds the data).
    """
    with _lock:
        row = _rows.pop(data._address, None)
        if row is not None:
            _ADDRESSES[row] = 0
            used = int(_USED[0])
            while used and _ADDRESSES[used - 1, _DATA] == 0:
                used -= 1
            _USED[0] = used
        if not _rows and _dispatcher is not None:
            if mujoco.get_mjcb_control() is _dispatcher.ctypes:  # type: ignore[attr-defined]
                mujoco.set_mjcb_control(None)


def control_handlers() -> int:
    """Number of ``MjData`` with a registered servo (for tests and diagnostics)."""
    return len(_rows)
