"""MuJoCo's process-global control callback, shared with every other MuJoCo user in the process.

MuJoCo has one slot per callback kind (``mjcb_control``, ``mjcb_passive``, ...) for the whole
process, and the bench lives beside other MuJoCo code: an evaluation env next to a training env,
Gymnasium's own MuJoCo envs, a user's models and callbacks. The rules of sharing:

* The servo lives in MuJoCo's structs, not here: its parameters in the model (the custom
  numeric ``ballbeam_servo``), its state in the ``MjData`` (``userdata``;
  :mod:`ballbeam_env.servo_kernel` gives both layouts). So every copy of a bench's data
  (``copy.copy``, pickle, ``mj_copyData``, the threads of ``mujoco.rollout``) carries a working
  servo, and there is no registry and no limit on the number of benches.
* The installed callback is a dispatcher (native code, a numba ``cfunc``; ``mj_step`` never
  re-enters Python). It recognises a bench's data by its model (``nuserdata`` equal to the
  servo's state size and the servo's magic number first in ``numeric_data``, read at struct
  offsets found when the dispatcher is built, see :func:`_offsets`) and steps its servo; the
  data of a bench without a servo (none attached, or closed) it leaves alone. For any other
  data it calls the callback that was in the slot before it: a native one (a ctypes
  function pointer) from native code; a Python one through a Python-level dispatcher (native
  code cannot call a Python callable), used only while such a callback is chained. It costs
  MuJoCo's call into Python at every physics step of every model: a bench's step went from
  8.0 to 11.7 µs (best of 30 runs of 1000 physics steps, slewing), about 37 µs per env step.
* While any servo is alive the dispatcher stays in the slot; when the last one is closed, the
  callback that was there before it is put back.
* If user code replaces or clears the callback while servos are alive, the next ``env.step``
  notices (:func:`check_installed`), puts the dispatcher back chaining to the user's new
  callback, and warns once with a :class:`RuntimeWarning`.

:func:`callbacks_suspended` uninstalls every callback for a block: the figure of raw physics in
``ballbeam perf`` uses it, and so does every model compile (a *Python* callback installed while a
model compiles makes the compile fail; the native one would not, but user code may install
Python ones).
"""

from __future__ import annotations

import contextlib
import ctypes
import struct
import threading
import warnings
from collections.abc import Callable, Iterator

import mujoco
import numpy as np
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic

from ballbeam_env import servo_kernel as k

__all__ = [
    "attach",
    "callbacks_suspended",
    "check_installed",
    "control_handlers",
    "detach",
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

_CHAIN = np.zeros(1, dtype=np.int64)
"""Address of the native callback the dispatcher calls for other data (0: none)."""


class _Slot:
    """What ballbeam did to ``mjcb_control``: the servos alive, what it installed, what was
    there before it."""

    live = 0
    installed: object | None = None
    previous: object | None = None
    warned = False


_slot = _Slot()
_reentry = threading.local()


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


@intrinsic
def _call_native(typingctx, address, model, data):  # noqa: ANN001, ANN202
    """Call the C function ``void f(const mjModel*, mjData*)`` at ``address``."""
    sig = types.void(types.int64, types.voidptr, types.voidptr)

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        byte_pointer = ir.IntType(8).as_pointer()
        function = ir.FunctionType(ir.VoidType(), [byte_pointer, byte_pointer])
        target = builder.inttoptr(args[0], function.as_pointer())
        builder.call(target, [args[1], args[2]])
        return context.get_dummy_value()

    return sig, codegen


# --- where the fields are ---------------------------------------------------------------------
_SCRATCH = """<mujoco>
  <size nuserdata="{nuserdata}"/>
  <custom><numeric name="n" size="{nnumeric}"/></custom>
  <worldbody><body><joint name="j"/><geom size="0.1"/></body></worldbody>
  <actuator><motor joint="j"/></actuator>
</mujoco>"""


def _scan(addresses: tuple[int, int], patterns: tuple[bytes, bytes], run: bool) -> int:
    """Offset of the 8-byte word that holds ``patterns[i]`` in the struct at ``addresses[i]``
    for both i. With ``run``, the last of consecutive matching words: a pointer field, where
    the size-0 arrays allocated just before it (fields just before it in the struct) share its
    address."""
    # Small chunks, so the scan reads at most 1 kB past the field (the structs go on for
    # several kB of array pointers; mjData.time is ~160 kB in, in MuJoCo 3–4).
    chunk = 1024
    for start in range(0, 1 << 22, chunk):
        # A little more than the chunk, to follow a run of matching words across its end.
        found = [ctypes.string_at(a + start, chunk + 8 * 64) for a in addresses]
        hits = [
            all(f[o : o + 8] == p for f, p in zip(found, patterns, strict=True))
            for o in range(0, chunk + 8 * 64, 8)
        ]
        for i in range(chunk // 8):
            if hits[i]:
                while run and i + 1 < len(hits) and hits[i + 1]:
                    i += 1
                return start + 8 * i
    raise RuntimeError("cannot locate the fields the servo's callback reads in this MuJoCo build")


def _offsets() -> dict[str, int]:
    """Byte offsets, in the installed MuJoCo's structs, of mjData's ``time``, ``userdata`` and
    ``ctrl`` and mjModel's ``nuserdata``, ``nnumericdata`` and ``numeric_data``: found in two
    scratch models with different sizes and two sentinel times (no assumption on the
    layout; ``nuserdata`` and ``nnumericdata`` are ``mjtSize``, 8 bytes, in MuJoCo 3–4)."""
    sizes = ((12345, 777), (23456, 888))
    with callbacks_suspended():
        models = [
            mujoco.MjModel.from_xml_string(_SCRATCH.format(nuserdata=u, nnumeric=n))
            for u, n in sizes
        ]
    datas = [mujoco.MjData(m) for m in models]
    model_at = (models[0]._address, models[1]._address)
    data_at = (datas[0]._address, datas[1]._address)

    def words(values: list[int], fmt: str = "q") -> tuple[bytes, bytes]:
        return struct.pack(fmt, values[0]), struct.pack(fmt, values[1])

    for d, t in zip(datas, (1234.5678901234, -9876.54321), strict=True):
        d.time = t
    return {
        "time": _scan(data_at, words([1234.5678901234, -9876.54321], "d"), run=False),
        "userdata": _scan(data_at, words([d.userdata.ctypes.data for d in datas]), run=True),
        "ctrl": _scan(data_at, words([d.ctrl.ctypes.data for d in datas]), run=True),
        "nuserdata": _scan(model_at, words([u for u, _ in sizes]), run=False),
        "nnumericdata": _scan(model_at, words([n for _, n in sizes]), run=False),
        "numeric_data": _scan(
            model_at, words([m.numeric_data.ctypes.data for m in models]), run=True
        ),
    }


# --- the dispatcher -----------------------------------------------------------------------------
def _build() -> tuple[Callable[[int, int], int], object]:
    """Compile the native ``mjcb_control`` (about 1 s, once per process)."""
    where = _offsets()
    time_at, userdata_at, ctrl_at = where["time"], where["userdata"], where["ctrl"]
    nuserdata_at, nnumeric_at = where["nuserdata"], where["nnumericdata"]
    numeric_at = where["numeric_data"]
    n_state, n_params, magic, bench = k.N_STATE, k.N_PARAMS, k.SERVO_MAGIC, k.BENCH_MAGIC
    chain_at = _CHAIN.ctypes.data
    step = k.step

    @njit
    def handle(model: int, data: int) -> bool:
        # A bench's data: its model has the servo's state size and the servo is on.
        if _as_i64_pointer(model + nuserdata_at)[0] != n_state:
            return False
        if _as_i64_pointer(model + nnumeric_at)[0] < n_params:
            return False
        p = carray(_as_f64_pointer(_as_i64_pointer(model + numeric_at)[0]), (n_params,))
        if p[k.MAGIC] != magic:
            return p[k.MAGIC] == bench  # a bench without a servo: nobody's business
        s = carray(_as_f64_pointer(_as_i64_pointer(data + userdata_at)[0]), (n_state,))
        if step(p, s, _as_f64_pointer(data + time_at)[0]):
            ctrl = _as_f64_pointer(_as_i64_pointer(data + ctrl_at)[0])
            ctrl[int(p[k.ACTUATOR])] = s[k.CTRL]
        return True

    @cfunc(types.void(types.voidptr, types.voidptr))
    def dispatch(model, data):  # noqa: ANN001, ANN202 (a C signature)
        if not handle(_address_of(model), _address_of(data)):
            previous = _as_i64_pointer(chain_at)[0]
            if previous != 0:
                _call_native(previous, model, data)

    @cfunc(types.int64(types.int64, types.int64))
    def handled(model, data):  # noqa: ANN001, ANN202
        return 1 if handle(model, data) else 0

    return handled.ctypes, dispatch.ctypes  # type: ignore[attr-defined]


_compiled: tuple[Callable[[int, int], int], object] | None = None


def _python_dispatch(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """The dispatcher while a Python callback is chained: the compiled servo step for a bench's
    data, the user's callback for any other (not again if that callback calls this one)."""
    assert _compiled is not None
    if _compiled[0](model._address, data._address):
        return
    previous = _slot.previous
    if previous is None or getattr(_reentry, "active", False):
        return
    _reentry.active = True
    try:
        previous(model, data)  # type: ignore[operator]
    finally:
        _reentry.active = False


def _is_native(callback: object) -> bool:
    return isinstance(callback, ctypes._CFuncPtr)  # noqa: SLF001 (ctypes' function pointers)


def _install_over(previous: object | None) -> None:
    """Put the dispatcher in the slot, chaining to ``previous``."""
    assert _compiled is not None
    _slot.previous = previous
    if previous is None or _is_native(previous):
        _CHAIN[0] = 0 if previous is None else ctypes.cast(previous, ctypes.c_void_p).value or 0
        _slot.installed = _compiled[1]
    else:
        _CHAIN[0] = 0
        _slot.installed = _python_dispatch
    mujoco.set_mjcb_control(_slot.installed)


def attach() -> None:
    """A servo comes alive: install the dispatcher (chaining to the callback in the slot)."""
    global _compiled
    with _lock:
        if _compiled is None:
            _compiled = _build()
        _slot.live += 1
        if mujoco.get_mjcb_control() is not _slot.installed or _slot.installed is None:
            _install_over(mujoco.get_mjcb_control())


def detach() -> None:
    """A servo is closed: when it was the last, put the previous callback back in the slot."""
    with _lock:
        if _slot.live <= 0:
            return
        _slot.live -= 1
        if _slot.live:
            return
        if mujoco.get_mjcb_control() is _slot.installed:
            mujoco.set_mjcb_control(_slot.previous)
        _slot.installed = _slot.previous = None
        _CHAIN[0] = 0


def check_installed() -> None:
    """Cheap, for every env step: if user code replaced or cleared the callback while servos
    are alive, put the dispatcher back, chaining to the user's callback, and warn once."""
    if _slot.live and mujoco.get_mjcb_control() is not _slot.installed:
        _reclaim()


def _reclaim() -> None:
    with _lock:
        current = mujoco.get_mjcb_control()
        if not _slot.live or current is _slot.installed:
            return
        _install_over(current)
        if _slot.warned:
            return
        _slot.warned = True
    chained = "no other callback" if current is None else repr(current)
    warnings.warn(
        "MuJoCo's control callback was replaced or cleared (mujoco.set_mjcb_control) while "
        "ballbeam servos were alive, which switched their servos off: ballbeam put its "
        f"dispatcher back, chaining to {chained} for every other model's data. Install your "
        "callback before making envs, or leave the slot to ballbeam while they live "
        "(docs/env.md, 'Sharing the process with other MuJoCo code').",
        RuntimeWarning,
        stacklevel=3,
    )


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


def control_handlers() -> int:
    """Number of servos alive (made and not closed; for tests and diagnostics)."""
    return _slot.live
