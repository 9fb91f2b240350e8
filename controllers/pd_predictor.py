"""Seed 1's classical controller: a port of the bench's Arduino 20 ms loop (seed 1 Appendix A).

``FirmwareLoop`` runs the firmware's ``loop()`` (listing lines 146–318) one 20 ms cycle per
:meth:`FirmwareLoop.step`, in the firmware's order of operations, and its serial command
interpreter (lines 320–588) through :meth:`FirmwareLoop.command`. "Line N" below is always a
line of the seed's listing (``/work/shared/seeds/000_e7afd20c2a7bb4ab.txt``, Appendix A).

Structure, so that the environment's ``"pd"`` controller can share the code:

- :class:`ReferenceGenerator`: lines 18–27 and 148–173 (``tr``, ``Tr``, ``tf``, ``xr``).
- the sensor blocks (mode filter, calibration mapping, validity test, handover/fusion) are
  imported from :mod:`ballbeam_env.sensors`, one implementation for the project;
- :class:`FirmwareLoop` keeps the validity counter (lines 47–50, 214–231) and the report flag
  and ties the stages together;
- :class:`PDPredictor`: everything after the position reading ``xt[0]`` — moving average,
  estimator, predictor, PD, saturation, compensators, pulse (lines 250–304). It takes a
  position reading, a reference and the ``control`` flag, so a controller that gets its
  position from the environment (and follows the environment's ``x_ref``) calls
  :meth:`PDPredictor.step` directly and skips the sensor stages.

For the environment's ``"pd"`` controller: with ``obs_mode="adc"``, one :class:`FirmwareLoop`,
:meth:`FirmwareLoop.engage` at ``reset()`` (control from the first step; an invalid reading
still drops it for ``validLimit`` cycles), then ``step(windows[0], windows[1],
x_ref=info["x_ref"])``; with a position observation, one :class:`PDPredictor` and
``step(x, info["x_ref"], True)`` (or :meth:`FirmwareLoop.step_ranges` for distance
observations). Either way the output is ``OCR1A`` in 0.5 µs ticks: the pulse is ``ocr1a / 2``
µs, i.e. ``servo_out / 20`` degrees from the level beam's ``servoOffset``.

Where the code keeps the firmware's variable names (``tr``, ``Tr``, ``tf``, ``xr``, ``xt``,
``y``, ``xe``, ``x``, ``xp``, ``u``, ``ud``, ``up``, ``kd``, ``servoOut`` as ``servo_out``) the
arrays are indexed as in the listing: index 0 is the newest value.

Float32 fidelity
----------------
avr-gcc's ``float`` and ``double`` are both IEEE binary32, so every ``float`` expression of the
listing is evaluated here with :class:`numpy.float32` scalars, one rounding per C operation, in
the C evaluation order (left to right, ``int`` operands converted to ``float`` first). For
``+ − × ÷`` this is bit-exact with the AVR (IEEE round-to-nearest). Known residual differences:

- ``sin`` (line 156) uses numpy's float32 ``sin`` (≤ ~1.5 ulp), ``pow`` (lines 9, 85, 485) is
  evaluated in float64 and rounded once (correctly rounded in practice); avr-libc's ``sin`` and
  ``pow`` are not correctly rounded and may differ by an ulp or two.
- Constants and command values are rounded decimal → float64 → float32; GCC and avr-libc's
  ``strtod`` round the decimal text to float32 directly. The two differ only for decimals
  within 2⁻²⁹ (relative) of a float32 rounding midpoint.
- ``K`` (line 9) is evaluated with the firmware's own float32 expression from the bench's
  ``g``, ``R``, ``W`` (:func:`ballbeam_env.params.bench_params`), whether GCC folds ``pow`` at
  compile time or avr-libc squares at run time the square is correctly rounded, as here. It is
  checked against the float64 ``BenchParams.K`` at import (they agree to one float32 ulp:
  6.7025466 vs 6.702546).

Firmware quirks kept (each has a test)
--------------------------------------
1. ``validCount`` starts at −1 (line 50): at power-on control engages after 51 valid cycles,
   after a drop-out after 50; and the first valid cycle after power-on still gives
   ``xt[0] = 0`` because the position is computed only ``if (validCount > 0)`` (line 236).
2. Control engages (line 226) with ``tr = 0`` (line 229) *after* this cycle's reference was
   computed (line 150): the engaging cycle uses the old reference, the next one ``tf = T/Tr``.
   Engaging also forces ``report = true`` (line 228), whatever the ``report`` command set.
3. The moving average (lines 250–254) sums the ``n`` newest ``xt`` including the zeros written
   on invalid cycles (line 235); the 12-slot history shifts every cycle whatever ``n`` is, so
   changing ``n`` takes effect at once on the stored readings.
4. The estimator (line 259) reads ``u[d-1] + 2u[d] + u[d+1]`` *before* ``u`` is shifted
   (line 276), so ``u[j]`` is ``u_{k-1-j}`` there: this is exactly the paper's
   ``u_{k-d} + 2u_{k-d-1} + u_{k-d-2}`` (Eq. 27). The predictor (lines 268–272) iterates
   ``i = 1 … d−1`` — one step fewer than Eq. 29's ``n = 1 … d`` (Eq. 29 would need ``u_k``,
   not computed yet) — so ``xp[0]`` is ``x_{k|k+d−1}`` and the derivative uses the last two
   points of that chain (for ``d = 1`` they are ``x[0]``, ``x[1]``).
5. PD without the error derivative (lines 278–283): ``ud[1] = ud[0]`` every cycle, ``ud[0]``
   updated only under control, so the derivative state is kept (not cleared) while control is
   off and resumes from its stale value. ``Kd`` enters *only* through ``kd`` (line 85).
6. The ``Kd`` command (line 471) sets ``Kd`` without recomputing ``kd``: it has no effect on the
   loop until an ``fd`` command (line 485) recomputes ``kd`` from the current ``Kd``. (Keyword
   arguments of :class:`FirmwareLoop` are the compiled-in values, so ``kd`` follows them.)
7. Saturation uses Arduino's ``min``/``max`` macros (``(a)<(b)?(a):(b)``): a NaN control signal
   saturates to ``+uMax``.
8. The compensators are zero while control is off (lines 297–298); ``theta`` is then 0 and
   ``OCR1A = servoOffset``.
9. ``servoOut = (theta + backlash + torque) * 20`` is a float → ``int`` conversion, which
   truncates toward zero (line 303): 1.55 ticks → 1, −1.55 → −1.
10. ``tr += T*1e6`` (line 150) adds a float to an ``unsigned long``: the sum is formed in
    float32 and truncated back, so an odd ``tr`` above 2²⁴ µs (possible after a ``period``
    command) is rounded to even. The wrap (line 151) subtracts ``Tr`` once.
11. The ``period`` command keeps the phase (lines 569–571), in float32, truncating ``Tr`` and
    ``tr`` to whole µs.
12. ``n`` and ``d`` commands truncate the value (``byte n = commandValue``, lines 429, 441):
    ``n 5.9`` gives 5. The firmware's range test accepts ``0 < v < 1`` and then stores 0, which
    divides by zero (``n``, line 254) or reads ``u[-1]`` (``d``, line 259); this port refuses it.
    ``offset`` truncates too (``(unsigned int)commandValue * 2``, line 418).
13. ``String.toFloat`` semantics: the parameter is the text after the first space, read as its
    leading number, else 0.0 (so ``bM`` alone sets ``bM = 0``).

Deviations, all deliberate: the port raises :class:`ValueError` where the firmware prints
"Comando inválido!" (and also for an unknown command, which the firmware silently ignores —
no ``case`` matches at line 352 — and for a line over 125 characters, which the firmware
executes truncated *and* flags); :meth:`FirmwareLoop.command` takes one line without the
serial terminator (the firmware ends a command on ``'\\r'`` only: line 326's
``!(c == '\\r') || (c == '\\n')`` appends a CRLF's ``'\\n'`` to the next command, which then
is not recognised); the interpreter runs after the frame's overflow (line 322's ``while`` has
an empty body), which only shifts the next window in time and is not modelled.

Units
-----
Keyword arguments of :class:`FirmwareLoop` are the interpreter's tunables in the interpreter's
units (``offset`` µs, ``bB``/``peak``/``xr`` mm, ``bM`` °, ``tR`` °/m, ``period`` s), except
``ke``, which is the estimator gain as a fraction, 0 < ke ≤ 1, as Eq. 28 and the firmware's
variable (line 68) have it; only the ``ke`` command line speaks percent (line 453). A percent
value passed by mistake (> 1) is refused. :class:`FirmwareParams` fields carry unit suffixes.

Ranges chosen where the listing is cut (the interpreter's ``tR``, ``xr``, ``wave`` cases,
between lines 516 and 556): ``tR`` 0–20 °/m (five times the measured 4 °/m droop, seed 1
§2.3.1.2.4; at the end of the sensed travel that is 4.5°, well inside the ±15° saturation);
``xr`` −225–225 mm (the sensed travel, §4.2.1; the help text, line 371, calls it a *fixed*
reference, and the status, line 397, shows ``xr`` only when ``wave == 0``, so the ``xr``
command also sets ``wave = 0``); ``wave`` 0–4 truncated like ``n`` and ``d`` (line 20 lists 0
as the constant reference; ``wave 0`` holds ``xr`` where it is).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import operator
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ballbeam_env.params import bench_params
from ballbeam_env.sensors import (
    calibrated_range_lut,
    fuse_position,
    mode_filter,
    readings_valid,
)
from controllers.base import Controller, register_controller

__all__ = [
    "FIRMWARE_K",
    "FirmwareLoop",
    "FirmwareParams",
    "FirmwareReport",
    "PDController",
    "PDPredictor",
    "PD_TUNABLES",
    "ReferenceGenerator",
    "TUNABLES",
    "servo_out_ticks",
]

F32 = np.float32
_ZERO = F32(0.0)
_HALF = F32(0.5)
_ONE = F32(1.0)
_TWO = F32(2.0)
_FOUR = F32(4.0)
_THREE = F32(3.0)
_TEN = F32(10.0)
_HUNDRED = F32(100.0)
_THOUSAND = F32(1e3)
_MILLION = F32(1e6)

# Lines 3–16: the firmware's constants, float32.
_E = F32(2.7182818285)  # line 4
_PI = F32(3.1415926536)  # line 5
PI180 = _PI / F32(180.0)  # line 16: pi180 = pi / 180
N_MAX = 12  # line 54: N, slots of the moving-average history
D_MAX = 12  # line 63: D, longest delay; u has D + 2 slots (line 81)
SERVO_TIME_RATIO = 2  # line 100: Timer1 ticks per µs
SERVO_DEGREE_RATIO = F32(20.0)  # line 101: ticks per degree (int 20 promoted to float)
COMMAND_BUFFER_SIZE = 125  # line 324


def _firmware_k() -> np.float32:
    """K of line 9, in float32, from the bench's own g, R, W (never retyped).

    ``pow(v, 2)`` is the correctly rounded square, i.e. one float32 multiplication.
    """
    bench = bench_params("ufpa")
    g = F32(bench.gravity)  # line 6
    r = F32(bench.ball.radius)  # line 7
    w = F32(bench.ball.contact_spacing)  # line 8
    r2, w2 = r * r, w * w
    k = g * (F32(20.0) * r2 - F32(5.0) * w2) / (F32(28.0) * r2 - F32(5.0) * w2)
    # The float32 chain and the float64 formula must agree to float32 precision; anything
    # more means the expression above no longer is the bench's formula.
    if abs(float(k) - bench.K) > 2.0 * float(np.spacing(k)):
        raise RuntimeError(f"firmware K = {k!r} disagrees with BenchParams.K = {bench.K!r}")
    return k


FIRMWARE_K: np.float32 = _firmware_k()
"""K, m/s²/rad, as the AVR computes it (line 9): 6.7025466 in float32."""


def _pow32(base: np.float32, exponent: np.float32) -> np.float32:
    """avr-libc ``pow`` on floats: here evaluated in float64, rounded once to float32."""
    return F32(float(base) ** float(exponent))


def _to_float(text: str) -> np.float32:
    """Arduino ``String.toFloat``: ``atof`` of the text (leading number, else 0.0), as float.

    Leading C white space is skipped; a sign, digits with an optional point and an optional
    exponent are read; avr-libc's ``strtod`` also reads ``inf``/``infinity``/``nan``.
    """
    match = _NUMBER.match(text)
    if match is None:
        return _ZERO
    value = float(match.group(1))
    if math.isfinite(value) and abs(value) > float(np.finfo(np.float32).max):
        return F32(math.copysign(math.inf, value))  # strtod's overflow gives ±inf
    return F32(value)


_NUMBER = re.compile(
    r"[ \t\n\v\f\r]*([+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan))",
    re.IGNORECASE,
)


def _print_float(value: np.float32 | float, digits: int) -> str:
    """Arduino ``Print::printFloat(number, digits)``, in float32 like the AVR."""
    number = F32(value)
    if np.isnan(number):
        return "nan"
    if np.isinf(number):
        return "inf"
    if number > F32(4294967040.0) or number < F32(-4294967040.0):
        return "ovf"
    sign = ""
    if number < _ZERO:
        sign = "-"
        number = -number
    rounding = _HALF
    for _ in range(digits):
        rounding = rounding / _TEN
    number = number + rounding
    int_part = int(number)
    remainder = number - F32(int_part)
    text = [sign, str(int_part)]
    if digits > 0:
        text.append(".")
    for _ in range(digits):
        remainder = remainder * _TEN
        digit = int(remainder)
        text.append(str(digit))
        remainder = remainder - F32(digit)
    return "".join(text)


# --------------------------------------------------------------------------------------------
# Parameters and their validation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Tunable:
    """One tunable of the interpreter: its field, its allowed range and where it comes from."""

    name: str
    field: str
    lo: float
    hi: float
    lo_open: bool
    hi_open: bool
    unit: str
    integer: bool
    source: str

    def range_text(self) -> str:
        lo_op = "<" if self.lo_open else "≤"
        hi_op = "<" if self.hi_open else "≤"
        kind = "an integer, " if self.integer else ""
        unit = f" {self.unit}" if self.unit else ""
        return f"{kind}{_num(self.lo)} {lo_op} {self.name} {hi_op} {_num(self.hi)}{unit}"

    def contains(self, value: float) -> bool:
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below  # NaN fails both, as in the firmware's tests


def _num(v: float) -> str:
    return f"{v:g}"


_CUT = "listing cut between lines 516 and 556; chosen from"
# fmt: off
TUNABLES: dict[str, _Tunable] = {
    t.name: t
    for t in (
        #        name      field                     lo    hi    lo_open hi_open unit  integer
        _Tunable("offset", "servo_offset_us",        800,  2300, False, False, "µs",  True,
                 "line 417"),
        _Tunable("n",      "n",                      0,    N_MAX, True, False, "",    True,
                 "line 428"),
        _Tunable("d",      "d",                      0,    D_MAX, True, False, "",    True,
                 "line 440"),
        # The interpreter's range is 0 < ke ≤ 100 (%), line 452; the Python unit is the fraction.
        _Tunable("ke",     "ke",                     0,    1,    True,  False, "(a fraction; the "
                 "ke command takes %)", False, "line 452 in %"),
        _Tunable("Kp",     "Kp",                     0.1,  10,   False, False, "",    False,
                 "line 463"),
        _Tunable("Kd",     "Kd",                     0.1,  30,   False, False, "",    False,
                 "line 472"),
        _Tunable("fd",     "fd",                     0,    2,    True,  True,  "",    False,
                 "line 483"),
        _Tunable("bM",     "backlash_max_deg",       0,    3,    False, False, "°",   False,
                 "line 496"),
        _Tunable("bB",     "backlash_band_mm",       0,    225,  True,  False, "mm",  False,
                 "line 508"),
        _Tunable("tR",     "torque_ratio_deg_per_m", 0,    20,   False, False, "°/m", False,
                 f"{_CUT} the 4 °/m droop, §2.3.1.2.4"),
        _Tunable("xr",     "xr_mm",                  -225, 225,  False, False, "mm",  False,
                 f"{_CUT} the sensed travel, §4.2.1"),
        _Tunable("wave",   "wave",                   0,    4,    False, False, "",    True,
                 f"{_CUT} line 20"),
        _Tunable("peak",   "peak_mm",                0,    200,  True,  False, "mm",  False,
                 "line 557"),
        _Tunable("period", "reference_period",       1,    30,   False, False, "s",   False,
                 "line 568"),
    )
}
# fmt: on
"""The interpreter's tunables (lines 333–335), by command name."""

_BY_FIELD = {t.field: t for t in TUNABLES.values()}

PD_TUNABLES: tuple[str, ...] = ("n", "d", "ke", "Kp", "Kd", "fd", "bM", "bB", "tR")
"""The tunables :class:`PDController` takes: the controller's, not the reference's or the servo
offset's (it follows the environment's ``x_ref`` and the plant's level pulse)."""


def _check_field(field: str, value: object) -> float | int:
    """Validate one :class:`FirmwareParams` field, return it normalised (int or float)."""
    tunable = _BY_FIELD.get(field)
    label = field if tunable is None else f"{tunable.name} (FirmwareParams.{field})"
    integer = tunable.integer if tunable is not None else field == "valid_limit"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{label} must be a real number, got {value!r}")
    if integer:
        try:
            number: float | int = operator.index(value)  # type: ignore[arg-type]
        except TypeError:
            raise ValueError(
                f"{label} must be an integer, got {value!r}"
                + (f"; allowed: {tunable.range_text()}" if tunable is not None else "")
            ) from None
    else:
        number = float(value)
    if tunable is not None:
        if not tunable.contains(number):
            raise ValueError(
                f"{label} = {value!r} is out of range; allowed: {tunable.range_text()} "
                f"({tunable.source})"
            )
    elif field == "valid_limit" and number < 1:
        # With 0 the counter never exceeds 0 after a drop-out, and line 236 then never
        # computes a position: xt stays 0 for ever.
        raise ValueError(f"valid_limit = {value!r} is out of range; allowed: an integer ≥ 1")
    elif field == "u_max_deg" and not 0.0 < number <= 20.0:
        raise ValueError(f"u_max_deg = {value!r} is out of range; allowed: 0 < u_max_deg ≤ 20°")
    elif field == "sample_period" and not 0.0 < number <= 1.0:
        raise ValueError(f"sample_period = {value!r} is out of range; allowed: 0 < T ≤ 1 s")
    return number


@dataclass(frozen=True)
class FirmwareParams:
    """The firmware's compiled-in values (line numbers of seed 1's Appendix A listing).

    Every field is validated on construction; the interpreter's tunables to the interpreter's
    ranges (:data:`TUNABLES`), raising :class:`ValueError` naming the tunable.
    """

    wave: int = 2
    """Line 20: reference shape, 0 constant, 1 sine, 2 square, 3 triangle, 4 sawtooth."""
    reference_period: float = 20.0
    """Line 22: Tr = 20e6 µs, the reference period in s (``period`` command, 1–30 s)."""
    peak_mm: float = 150.0
    """Line 27: peak = 150e-3 m, the reference amplitude (``peak``)."""
    xr_mm: float = 150.0
    """Line 26: xr = 150e-3 m, the initial (and, with ``wave = 0``, fixed) reference."""
    n: int = 5
    """Line 55: readings in the moving average (N = 12 slots, line 54)."""
    d: int = 4
    """Line 64: delay cycles of the estimator and predictor (D = 12 at most, line 63)."""
    ke: float = 0.028
    """Line 68: ke = 2.8e-2, estimator gain as a fraction (Eq. 28); the ``ke`` command: %."""
    Kp: float = 0.45  # noqa: N815 - the seed's symbol
    """Line 82: proportional gain, rad/m."""
    Kd: float = 0.45  # noqa: N815 - the seed's symbol
    """Line 83: derivative gain, rad·s/m; enters only through kd (line 85)."""
    fd: float = 0.12
    """Line 84: derivative filter constant (N of Eqs. 24–25)."""
    u_max_deg: float = 15.0
    """Line 77: saturation of the control signal, uMax = 15 · pi180."""
    backlash_max_deg: float = 1.7
    """Line 92: backlashMax, the backlash compensation's plateau (``bM``)."""
    backlash_band_mm: float = 30.0
    """Line 93: backlashBand = 30e-3 m, where the compensation ramps (``bB``)."""
    torque_ratio_deg_per_m: float = 4.0
    """Line 95: torqueRatio, the load-droop compensation (``tR``)."""
    servo_offset_us: int = 1860
    """Line 103: servoOffset = 1860 µs × 2 ticks/µs, the level beam's pulse (``offset``)."""
    valid_limit: int = 50
    """Line 49: validLimit, valid cycles before control engages."""
    sample_period: float = 20e-3
    """Line 10: T, s."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_field(f.name, getattr(self, f.name)))

    def with_tunables(self, **tunables: float) -> FirmwareParams:
        """Return a copy with interpreter tunables set by their command names (``Kp=0.5``).

        Raises
        ------
        TypeError
            For a name that is not one of :data:`TUNABLES`.
        ValueError
            For a value out of the tunable's range.
        """
        changes = {}
        for name, value in tunables.items():
            if name not in TUNABLES:
                raise TypeError(
                    f"unknown tunable {name!r}; the interpreter's tunables are {list(TUNABLES)}"
                )
            changes[TUNABLES[name].field] = value
        return dataclasses.replace(self, **changes) if changes else self


# --------------------------------------------------------------------------------------------
# Stages
# --------------------------------------------------------------------------------------------


def _reference_period_us(period_s: float) -> int:
    """``Tr = commandValue * 1e6`` (line 570): float32 product truncated to unsigned long."""
    return int(F32(period_s) * _MILLION)


class ReferenceGenerator:
    """The reference generator, lines 18–27 and 148–173 (firmware names ``tr``, ``Tr``, ``tf``).

    Parameters
    ----------
    params
        Wave, period, peak and initial ``xr`` are taken from it.
    """

    __slots__ = ("wave", "peak", "xr", "tr", "Tr", "tf", "_step")

    def __init__(self, params: FirmwareParams) -> None:
        self.tr = 0  # line 23: unsigned long, µs
        self.tf = _ZERO  # line 25
        self.Tr = _reference_period_us(params.reference_period)  # line 22
        self.xr = F32(params.xr_mm) / _THOUSAND  # line 26
        self.configure(params)

    def configure(self, params: FirmwareParams) -> None:
        """Load wave, peak and the cycle's time step; leaves ``tr``, ``Tr`` and ``xr`` alone."""
        self.wave = params.wave
        self.peak = F32(params.peak_mm) / _THOUSAND  # line 558: peak = commandValue / 1e3
        self._step = F32(params.sample_period) * _MILLION  # line 150: T*1e6, float

    def advance(self) -> np.float32:
        """One cycle, lines 150–173; returns ``xr`` in m."""
        # Line 150: unsigned long += float is formed in float32 and truncated back.
        tr = int(F32(self.tr) + self._step)
        if tr >= self.Tr:  # lines 151–152: one subtraction, unsigned
            tr -= self.Tr
        self.tr = tr
        tf = F32(tr) / F32(self.Tr)  # line 153
        self.tf = tf
        wave = self.wave
        if wave == 1:  # line 156
            self.xr = np.sin(_TWO * _PI * tf) * self.peak
        elif wave == 2:  # lines 159–162
            self.xr = self.peak if tf < _HALF else -self.peak
        elif wave == 3:  # lines 165–168
            if tf < _HALF:
                self.xr = (_FOUR * tf - _ONE) * self.peak
            else:
                self.xr = (_THREE - _FOUR * tf) * self.peak
        elif wave == 4:  # line 171
            self.xr = (_TWO * tf - _ONE) * self.peak
        # wave 0 (no case): xr keeps its value.
        return self.xr

    def restart(self) -> None:
        """Line 229: ``tr = 0`` when control engages."""
        self.tr = 0

    def set_period(self, period_s: float) -> None:
        """The ``period`` command, lines 569–571: new ``Tr``, same phase (float32)."""
        phase = F32(self.tr) / F32(self.Tr)
        self.Tr = _reference_period_us(period_s)
        self.tr = int(phase * F32(self.Tr))


def servo_out_ticks(theta_deg: float, backlash_deg: float, torque_deg: float) -> int:
    """Line 303: ``servoOut = (theta + backlash + torque) * 20``, float → int, toward zero."""
    total = (F32(theta_deg) + F32(backlash_deg)) + F32(torque_deg)
    return int(total * SERVO_DEGREE_RATIO)


class PDPredictor:
    """The firmware from the position reading to the pulse, lines 250–304.

    Moving average → estimator (Eqs. 27–28) → predictor (Eq. 29, ``d − 1`` iterations) → PD
    without the error derivative with the pole-zero-mapped derivative filter (Eq. 25) →
    saturation ±uMax → backlash and torque compensators → Timer1 pulse. State arrays keep the
    firmware's names and indexing (index 0 newest): ``xt`` (12), ``x`` (3), ``xp`` (3),
    ``u`` (D + 2 = 14), ``ud`` (2); values are :class:`numpy.float32`.

    :meth:`step` runs the stages in the firmware's order; the stage methods are public so a
    caller can see what each does, but must be called in that order, once per cycle.

    Parameters
    ----------
    params
        The firmware's values; ``kd`` is computed from its ``Kd`` and ``fd`` (line 85).
    """

    __slots__ = (
        "xt", "x", "xp", "u", "ud", "y", "xe", "up", "theta_deg", "backlash_deg",
        "torque_deg", "servo_out", "ocr1a", "kd",
        "_n", "_n32", "_d", "_ke", "_kp", "_fd", "_u_max", "_backlash_max",
        "_backlash_band", "_torque_ratio", "_servo_offset", "_kt24",
    )  # fmt: skip

    def __init__(self, params: FirmwareParams | None = None) -> None:
        params = FirmwareParams() if params is None else params
        self.configure(params, recompute_kd=True)
        self.reset()

    def configure(self, params: FirmwareParams, *, recompute_kd: bool = False) -> None:
        """Load the tunables (float32) without touching the state.

        ``kd`` is recomputed only if asked (line 85 at start-up, line 485 on ``fd``); the
        ``Kd`` command does not recompute it (quirk 6 of the module docstring).
        """
        t = F32(params.sample_period)
        self._n = params.n
        self._n32 = F32(params.n)  # line 254: float / byte
        self._d = params.d
        self._ke = F32(params.ke)
        self._kp = F32(params.Kp)
        self._fd = F32(params.fd)
        self._u_max = F32(params.u_max_deg) * PI180  # line 77
        self._backlash_max = F32(params.backlash_max_deg)
        self._backlash_band = F32(params.backlash_band_mm) / _THOUSAND  # line 509
        self._torque_ratio = F32(params.torque_ratio_deg_per_m)
        self._servo_offset = params.servo_offset_us * SERVO_TIME_RATIO  # lines 103, 418
        self._kt24 = FIRMWARE_K * (t * t) / _FOUR  # line 15: K * pow(T,2) / 4
        if recompute_kd:
            self.kd = _pow32(_E, -t / (F32(params.Kd) * self._fd))  # lines 85, 485

    def reset(self) -> None:
        """Power-on state: C globals are zero-initialised."""
        self.xt = [_ZERO] * N_MAX
        self.x = [_ZERO] * 3
        self.xp = [_ZERO] * 3
        self.u = [_ZERO] * (D_MAX + 2)
        self.ud = [_ZERO] * 2
        self.y = self.xe = self.up = _ZERO
        self.theta_deg = self.backlash_deg = self.torque_deg = _ZERO
        self.servo_out = 0
        self.ocr1a = self._servo_offset  # line 140

    # --- stages, in the firmware's order ------------------------------------------------------
    def moving_average(self, xt_m: float) -> np.float32:
        """Lines 235 and 250–254: push ``xt[0]`` (m), return ``y`` over the ``n`` newest."""
        xt = self.xt
        xt.pop()  # line 235: xt[i] = xt[i-1], i = N-1 … 1
        xt.insert(0, F32(xt_m))
        total = _ZERO
        for i in range(self._n - 1, -1, -1):  # line 253: summed oldest first
            total = total + xt[i]
        self.y = total / self._n32
        return self.y

    def estimate(self, control: bool) -> np.float32:
        """Lines 256–264: Eqs. 27–28 under control, else ``x[0] = y``."""
        x, u, d = self.x, self.u, self._d
        x[2] = x[1]
        x[1] = x[0]
        if control:
            # u is not shifted yet (line 276): u[d-1] is u_{k-d} of Eq. 27.
            xe = self._kt24 * (u[d - 1] + _TWO * u[d] + u[d + 1]) + _TWO * x[1] - x[2]
            self.xe = xe
            x[0] = xe + self._ke * (self.y - xe)
        else:
            x[0] = self.y
        return x[0]

    def predict(self) -> np.float32:
        """Lines 266–272: Eq. 29 from ``x[0]``, ``x[1]``, iterated ``d − 1`` times."""
        x, xp, u, d, kt24 = self.x, self.xp, self.u, self._d, self._kt24
        xp[1] = x[1]
        xp[0] = x[0]
        for i in range(1, d):
            xp[2] = xp[1]
            xp[1] = xp[0]
            xp[0] = kt24 * (u[d - i - 1] + _TWO * u[d - i] + u[d - i + 1]) + _TWO * xp[1] - xp[2]
        return xp[0]

    def control_law(self, xr_m: np.float32 | float, control: bool) -> np.float32:
        """Lines 274–287: shift ``u``, ``ud``; PD on ``xp``; saturate; ``theta`` in degrees."""
        u, ud, xp = self.u, self.ud, self.xp
        u.pop()  # line 276: u[i] = u[i-1], i = D+1 … 1
        u.insert(0, u[0])
        ud[1] = ud[0]  # line 277: every cycle, so ud is kept while control is off
        if control:
            self.up = (F32(xr_m) - xp[0]) * self._kp  # line 279
            ud[0] = (xp[0] - xp[1]) / self._fd + self.kd * ud[1]  # line 280
            u0 = self.up - ud[0]  # line 281
            # Line 282: Arduino's macros, min(a,b) = (a)<(b)?(a):(b), max(a,b) = (a)>(b)?(a):(b).
            u0 = u0 if u0 < self._u_max else self._u_max
            u0 = u0 if u0 > -self._u_max else -self._u_max
            u[0] = u0
        else:
            u[0] = _ZERO  # line 285
        self.theta_deg = u[0] / PI180  # line 287
        return self.theta_deg

    def compensate(self, control: bool) -> None:
        """Lines 289–299: backlash ramp ±bM over ±bB and torque −tR·xp, zero without control."""
        if control:
            xp0 = self.xp[0]
            backlash = -xp0 * self._backlash_max / self._backlash_band  # line 292
            bmax = self._backlash_max
            backlash = backlash if backlash < bmax else bmax  # line 293, macros as above
            backlash = backlash if backlash > -bmax else -bmax
            self.backlash_deg = backlash
            self.torque_deg = -xp0 * self._torque_ratio  # line 294
        else:
            self.backlash_deg = _ZERO
            self.torque_deg = _ZERO

    def pulse(self) -> int:
        """Lines 301–304: ``OCR1A = servoOut + servoOffset`` in Timer1 ticks (0.5 µs)."""
        self.servo_out = servo_out_ticks(self.theta_deg, self.backlash_deg, self.torque_deg)
        self.ocr1a = self.servo_out + self._servo_offset
        return self.ocr1a

    def step(self, xt_m: float, xr_m: float, control: bool) -> int:
        """One cycle from the position reading ``xt[0]`` (m) and the reference ``xr`` (m).

        Parameters
        ----------
        xt_m
            This cycle's position reading, m, + toward the right sensor (0 on an invalid
            cycle, as the firmware writes, line 235).
        xr_m
            The reference position, m.
        control
            Whether the controller is engaged (line 76).

        Returns
        -------
        int
            ``OCR1A``, Timer1 ticks of 0.5 µs; the other outputs are attributes.
        """
        self.moving_average(xt_m)
        self.estimate(control)
        self.predict()
        self.control_law(xr_m, control)
        self.compensate(control)
        return self.pulse()


# --------------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------------


class FirmwareReport(NamedTuple):
    """One cycle of :class:`FirmwareLoop`: the report line's values and more.

    Floats are the float32 values the firmware holds (``*_mm`` as the report line's ``*1e3``,
    lines 309–316) converted to Python floats.
    """

    control: bool
    """Whether the controller was engaged this cycle (line 76)."""
    ocr1a: int
    """The pulse written to OCR1A, Timer1 ticks of 0.5 µs (line 304); it drives the next frame."""
    theta_deg: float
    """The saturated control signal as a beam angle, ° (line 287)."""
    xr_mm: float
    """The reference used this cycle (line 309)."""
    xt_mm: float
    """The position reading ``xt[0]`` (line 310); 0 on a cycle without a valid reading."""
    y_mm: float
    """The moving average (line 311)."""
    x_mm: float
    """The estimator's combined position ``x[0]`` (line 312)."""
    xp_mm: float
    """The predicted position ``xp[0]`` (line 313)."""
    servo_out: int
    """servoOut, ticks (line 303)."""
    backlash_deg: float
    """Backlash compensation, ° (line 292)."""
    torque_deg: float
    """Torque compensation, ° (line 294)."""
    valid_count: int
    """validCount after this cycle's validity test (line 50)."""
    range_left_mm: float
    """range[0], the left sensor's mapped distance (line 45)."""
    range_right_mm: float
    """range[1]."""
    code_left: int
    """The left window's mode, ADC code (line 197); −1 if the cycle started from ranges."""
    code_right: int
    """The right window's mode; −1 if the cycle started from ranges."""
    tf: float
    """The reference's time fraction (line 153)."""
    reported: bool
    """Whether the bench prints this cycle's report line (``report && control``, line 308)."""

    def serial_line(self) -> str:
        """The report line as printed (lines 309–317), without the CR LF of ``println``."""
        return (
            f"{_print_float(self.xr_mm, 0)} {_print_float(self.xt_mm, 2)} "
            f"{_print_float(self.y_mm, 2)} {_print_float(self.x_mm, 1)} "
            f"{_print_float(self.xp_mm, 1)} 225 -225 {_print_float(self.theta_deg, 1)} "
        )


_HELP = """
Descrição dos comandos

status: exibe os valores definidos para os parâmetros
report: liga ou desliga o relatório do processo
offset: define a largura de pulso para barra na horizontal (µs)
n: define o número de elementos ativos no filtro de média móvel
d: define o número de ciclos de atraso do sistema
ke: define o ganho do filtro estimador
Kp: define o ganho proporcional
Kd: define o ganho derivativo
fd: define a constante do filtro derivativo
bM: define a compensação máxima de folga nas engrenagens (°)
bB: define a banda de compensação de folga nas engrenagens (mm)
tR: define a taxa de compensação de torque (°/m)
xr: define uma posição de referência fixa para esfera (mm)
wave: define um formato de onda para o sinal de referência, sendo:
    1 - Senoidal
    2 - Quadrada
    3 - Triangular
    4 - Dente de serra
peak: define a amplitude de pico do sinal de referência (mm)
period: define o período do sinal de referência (s)
"""  # lines 356–379

_WAVE_NAMES = {1: " - senoidal", 2: " - quadrada", 3: " - triangular", 4: " - dente de serra"}


class FirmwareLoop:
    """The bench's 20 ms loop (seed 1 Appendix A) with its command interpreter.

    Parameters
    ----------
    params
        The compiled-in values; default :class:`FirmwareParams` (the listing's).
    range_lut
        The calibration compiled in (``voltLevel``, lines 39–41) as the mapping it gives:
        ``range_lut[i, code]``, mm, shape (2, 256) (:func:`~ballbeam_env.sensors.build_range_lut`'s
        layout). Default seed 1's table; a recalibrated bench's is
        :func:`~ballbeam_env.sensors.calibrated_range_lut` of its units (the environment's
        ``sensors.range_lut``). Kept by :meth:`reset` (it is the flashed firmware). The
        attribute of the same name may be replaced between cycles.
    **tunables
        Interpreter tunables by command name, overriding ``params`` as compiled-in values
        (``kd`` follows ``Kd`` and ``fd``): ``offset`` µs, ``n``, ``d``, ``ke`` (fraction),
        ``Kp``, ``Kd``, ``fd``, ``bM`` °, ``bB`` mm, ``tR`` °/m, ``xr`` mm, ``wave``, ``peak``
        mm, ``period`` s. See :data:`TUNABLES` for the ranges.

    Raises
    ------
    TypeError
        For an unknown tunable name.
    ValueError
        For a tunable out of its range; the message names it and its range.

    Examples
    --------
    >>> loop = FirmwareLoop()                        # square, 150 mm, 20 s
    >>> r = loop.step(adc_left, adc_right)           # doctest: +SKIP
    >>> loop.command("Kp 0.5")                       # doctest: +SKIP
    """

    def __init__(
        self,
        params: FirmwareParams | None = None,
        *,
        range_lut: np.ndarray | None = None,
        **tunables: float,
    ) -> None:
        base = FirmwareParams() if params is None else params
        self._compiled = base.with_tunables(**tunables)
        if range_lut is None:
            range_lut = calibrated_range_lut()  # seed 1's units: bit-for-bit its table
        elif np.shape(range_lut) != (2, 256):
            raise ValueError(
                f"range_lut has shape {np.shape(range_lut)}; allowed: (2, 256), one row of "
                "distances (mm) per sensor, one per ADCH code"
            )
        self.range_lut: np.ndarray = np.asarray(range_lut, dtype=np.float32)
        self.reset()

    def reset(self) -> None:
        """Power-on state with the compiled-in values (commands are lost, as on a reset)."""
        self._params = self._compiled
        self.reference = ReferenceGenerator(self._params)
        self.core = PDPredictor(self._params)
        self.valid_count = -1  # line 50
        self.control = False  # line 76
        self.report = False  # line 108
        self.range_mm = [_ZERO, _ZERO]  # line 45

    @property
    def params(self) -> FirmwareParams:
        """The current values, as set at construction and by :meth:`command`."""
        return self._params

    @property
    def kd(self) -> float:
        """The derivative constant in use (line 85); stale after a ``Kd`` command (quirk 6)."""
        return float(self.core.kd)

    def engage(self) -> None:
        """Engage control now, as lines 226–229 do after ``validLimit`` valid cycles.

        For a controller that must act from the first step (on the bench a person holds the
        ball until control engages): sets ``validCount = validLimit``, ``control``,
        ``report`` and restarts the reference. An invalid reading still drops control out.
        """
        self.valid_count = self._params.valid_limit
        self.control = True
        self.report = True
        self.reference.restart()

    def step(
        self,
        adc_left: Sequence[int] | np.ndarray,
        adc_right: Sequence[int] | np.ndarray,
        x_ref: float | None = None,
    ) -> FirmwareReport:
        """One 20 ms cycle from the two 36-sample ADC windows (lines 148–317).

        Parameters
        ----------
        adc_left, adc_right
            The cycle's windows, 36 ADC codes (0–255) each (lines 177–183).
        x_ref
            If given, the reference position in m used instead of the generator's (the
            generator still advances, so its phase stays the firmware's).

        Returns
        -------
        FirmwareReport
        """
        xr = self.reference.advance()  # lines 148–173, before anything else
        codes = (mode_filter(adc_left), mode_filter(adc_right))  # lines 186–199
        lut = self.range_lut
        for i in (0, 1):  # lines 201–212
            self.range_mm[i] = F32(lut[i, codes[i]])
        return self._finish(xr, x_ref, codes[0], codes[1])

    def reading(
        self, adc_left: Sequence[int] | np.ndarray, adc_right: Sequence[int] | np.ndarray
    ) -> float:
        """The position reading ``xt`` (m) the loop would take from these windows, 0 if invalid.

        Mode filter, mapping, validity and handover (lines 186–248) without touching the
        loop's state: for a caller that needs the reading itself (e.g. to pre-fill filters).
        """
        left = float(self.range_lut[0, mode_filter(adc_left)])
        right = float(self.range_lut[1, mode_filter(adc_right)])
        return fuse_position(left, right) if readings_valid(left, right) else 0.0

    def step_ranges(
        self, range_left_mm: float, range_right_mm: float, x_ref: float | None = None
    ) -> FirmwareReport:
        """One cycle from the two mapped distances, mm (from line 214 on).

        For observations that already hold the sensors' distances; otherwise as :meth:`step`.
        """
        xr = self.reference.advance()
        self.range_mm[0] = F32(range_left_mm)
        self.range_mm[1] = F32(range_right_mm)
        return self._finish(xr, x_ref, -1, -1)

    def _finish(
        self, xr: np.float32, x_ref: float | None, code_left: int, code_right: int
    ) -> FirmwareReport:
        range_left, range_right = self.range_mm
        # Lines 214–231: validity; validCount = 0 on a bad reading, engage at validLimit.
        if not readings_valid(float(range_left), float(range_right)):
            self.control = False
            self.valid_count = 0
        else:
            limit = self._params.valid_limit
            if self.valid_count < limit:
                self.valid_count += 1
            if self.valid_count == limit and not self.control:
                self.control = True
                self.report = True  # line 228
                self.reference.restart()  # line 229: after this cycle's xr (quirk 2)
        # Lines 233–248: xt[0] = 0 unless validCount > 0, then handover/fusion.
        if self.valid_count > 0:
            xt = F32(fuse_position(float(range_left), float(range_right)))
        else:
            xt = _ZERO
        if x_ref is not None:
            xr = F32(x_ref)
        core = self.core
        core.step(xt, xr, self.control)
        return FirmwareReport(
            control=self.control,
            ocr1a=core.ocr1a,
            theta_deg=float(core.theta_deg),
            xr_mm=float(xr * _THOUSAND),
            xt_mm=float(xt * _THOUSAND),
            y_mm=float(core.y * _THOUSAND),
            x_mm=float(core.x[0] * _THOUSAND),
            xp_mm=float(core.xp[0] * _THOUSAND),
            servo_out=core.servo_out,
            backlash_deg=float(core.backlash_deg),
            torque_deg=float(core.torque_deg),
            valid_count=self.valid_count,
            range_left_mm=float(range_left),
            range_right_mm=float(range_right),
            code_left=int(code_left),
            code_right=int(code_right),
            tf=float(self.reference.tf),
            reported=self.report and self.control,
        )

    # --- the command interpreter, lines 320–588 -------------------------------------------------
    def command(self, line: str) -> str:
        """Run one interpreter command line, e.g. ``"Kp 0.5"``, between two cycles.

        Parsed as lines 339–351: the command is the text before the first space (exact,
        case-sensitive), the parameter the rest, read with ``String.toFloat`` (its leading
        number, else 0.0). A trailing ``"\\r\\n"``, ``"\\r"`` or ``"\\n"`` is dropped.

        Returns
        -------
        str
            What the firmware prints in reply (the echo of the new value is printed only if
            ``!report || !control``, e.g. line 419); ``""`` if nothing.

        Raises
        ------
        ValueError
            Where the firmware would answer "Comando inválido!" (a value out of range, or a
            line over 125 characters), and for an unknown command (which the firmware ignores
            silently); the message names the tunable and its allowed range. Nothing changes.
        """
        if line.endswith("\r\n"):
            line = line[:-2]
        elif line.endswith(("\r", "\n")):
            line = line[:-1]
        if len(line) > COMMAND_BUFFER_SIZE:
            raise ValueError(
                f"command line of {len(line)} characters; the firmware's buffer holds "
                f"{COMMAND_BUFFER_SIZE} (line 324) and answers 'Comando inválido!'"
            )
        space = line.find(" ")  # line 339
        name, parameter = (line, "") if space == -1 else (line[:space], line[space + 1 :])
        value = _to_float(parameter)  # line 351
        if name == "help":  # lines 354–380
            self.report = False
            return _HELP
        if name == "status":  # lines 382–410
            self.report = False
            return self._status()
        if name == "report":  # lines 412–414
            self.report = not self.report
            return ""
        if name not in TUNABLES:
            raise ValueError(
                f"unknown command {name!r} in {line!r} (the firmware ignores it: no case "
                f"matches, line 352); commands: help, status, report, {', '.join(TUNABLES)}"
            )
        self._set_tunable(TUNABLES[name], value, line)
        return self._status_line(name) if (not self.report or not self.control) else ""

    def _set_tunable(self, tunable: _Tunable, value: np.float32, line: str) -> None:
        name = tunable.name
        v = float(value)
        allowed = _COMMAND_RANGES.get(name, tunable)
        if not allowed.contains(v):
            raise ValueError(
                f"{line!r}: {name} = {v:g} is out of range; allowed: {allowed.range_text()} "
                f"({tunable.source}); the firmware answers '{line} - Comando inválido!'"
            )
        new: float | int
        if name in ("n", "d", "wave", "offset"):
            new = int(v)  # byte/int assignment or (unsigned int) cast: truncation
            if new == 0 and name in ("n", "d"):
                raise ValueError(
                    f"{line!r}: {name} = {v:g} truncates to 0; the firmware accepts it and then "
                    + ("divides by n = 0 (line 254)" if name == "n" else "reads u[-1] (line 259)")
                    + f"; allowed here: an integer part ≥ 1, {tunable.range_text()}"
                )
        elif name == "ke":
            new = float(value / _HUNDRED)  # line 453: ke = commandValue / 1e2
        else:
            new = v
        changes: dict[str, float | int] = {tunable.field: new}
        if name == "xr":
            changes["wave"] = 0  # a fixed reference (help, line 371; status, line 397)
        params = dataclasses.replace(self._params, **changes)
        self._params = params
        if name in ("wave", "peak"):
            self.reference.configure(params)
        elif name == "xr":
            self.reference.configure(params)
            self.reference.xr = F32(params.xr_mm) / _THOUSAND
        elif name == "period":
            self.reference.set_period(params.reference_period)  # lines 569–571
        else:
            # Only fd recomputes kd (line 485); Kd does not (line 473, quirk 6).
            self.core.configure(params, recompute_kd=name == "fd")

    def _status_line(self, name: str) -> str:
        """The echo of one tunable, as the status prints it (lines 387–407)."""
        p, core, ref = self._params, self.core, self.reference
        if name == "offset":
            return f"offset..: {core._servo_offset // 2}µs"  # int(servoOffset/2)
        if name == "n":
            return f"n.....: {p.n} elementos"
        if name == "d":
            return f"d.....: {p.d} ciclos"
        if name == "ke":
            return f"ke.....: {_print_float(core._ke * _HUNDRED, 1)}%"
        if name in ("Kp", "Kd", "fd"):
            return f"{name}.....: {_print_float(getattr(p, name), 2)}"
        if name == "bM":
            return f"bM.....: {_print_float(core._backlash_max, 1)}°"
        if name == "bB":
            return f"bB.....: {_print_float(core._backlash_band * _THOUSAND, 0)}mm"
        if name == "tR":
            return f"tR.....: {_print_float(core._torque_ratio, 2)}°/m"
        if name == "xr":
            return f"xr.....: {_print_float(ref.xr * _THOUSAND, 0)}mm"
        if name == "wave":
            return f"wave....: {ref.wave}{_WAVE_NAMES.get(ref.wave, '')}"
        if name == "peak":
            return f"peak....: {_print_float(ref.peak * _THOUSAND, 0)}mm"
        return f"period..: {_print_float(F32(ref.Tr) / _MILLION, 0)}s"  # period

    def _status(self) -> str:
        """Lines 384–409."""
        names = ["offset", "n", "d", "ke", "Kp", "Kd", "fd", "bM", "bB", "tR"]
        names += ["xr"] if self.reference.wave == 0 else ["wave", "peak", "period"]
        return "\nStatus\n\n" + "\n".join(self._status_line(n) for n in names) + "\n"


# The command line's own range where it differs from the keyword argument's: ke in percent.
_COMMAND_RANGES: dict[str, _Tunable] = {
    "ke": dataclasses.replace(TUNABLES["ke"], hi=100, unit="%", source="line 452"),
}


# --------------------------------------------------------------------------------------------
# The "pd" controller on BallBeam-v0
# --------------------------------------------------------------------------------------------


class PDController(Controller):
    """Seed 1's PD + estimator + predictor driving ``BallBeam-v0``.

    The firmware's algorithm, following the environment's ``x_ref`` (``info["x_ref"]``)
    instead of its own reference generator, and engaged from the first step: on the bench a
    person holds the ball until the 50-cycle validity wait ends; here the wait is one cycle
    (``valid_limit = 1``), so an invalid reading drops control for that cycle only, as the
    firmware's validity logic would, and it returns at the next valid one.

    - ``obs_mode="adc"``: the whole firmware loop (:class:`FirmwareLoop`) on the raw windows,
      with the calibration table of the environment's sensor pair (``sensors.range_lut``: a
      randomised bench is recalibrated unless ``Randomization.recalibrate_sensors`` is off).
    - ``obs_mode="sensor"``: the environment already ran the mode filter, the mapping, the
      validity logic and the handover with the same code (:mod:`ballbeam_env.sensors`), so the
      controller starts at the position reading (``x_fused``, ``reading_valid``) with
      :class:`PDPredictor`.
    - ``obs_mode="state"``: :class:`PDPredictor` on the true position (no sensor stages).

    The pulse maps back to the action: θ_cmd = servoOut / (20 ticks/°), a = θ_cmd / 20°.
    The firmware's servo offset and K are the plant's (``env.unwrapped``'s servo and bench).

    Parameters
    ----------
    env : gymnasium.Env
        A ``BallBeam-v0`` on seed 1's bench (``preset="ufpa"``: the GS-5515MG's pulse path).
    **tunables
        Interpreter tunables (``Kp``, ``Kd``, ``fd``, ``ke``, ``d``, ``n``, ``bM``, ``bB``,
        ``tR``, :data:`PD_TUNABLES`): the seed's values by default, validated to the
        interpreter's ranges. The reference's (``xr``, ``wave``, ``peak``, ``period``) and the
        servo's ``offset`` are not taken: the controller follows the environment's ``x_ref``
        and the plant's level pulse.

    Raises
    ------
    ValueError
        For another preset, a tunable it does not take (the message lists those it takes), or
        a value out of the interpreter's range.
    """

    name = "pd"

    PREROLL_CYCLES = 50
    """The bench's validity wait (firmware ``validLimit``): a person holds the ball still while
    the firmware runs 50 cycles with control off, which fills the moving average, the estimator
    and the predictor with the held position. The controller replays that on its first
    observation before it acts, so it engages from the first step without a start-up kick from
    empty filters."""

    def __init__(self, env: Any, **tunables: float) -> None:
        plant = env.unwrapped
        preset = plant.physics.params.name
        if plant.physics.params.servo_model != "gs5515mg":
            raise ValueError(
                f"preset={preset!r}: the pd controller drives the GS-5515MG's pulse path of "
                "seed 1's bench; allowed values: ['ufpa']"
            )
        unknown = sorted(set(tunables) - set(PD_TUNABLES))
        if unknown:
            raise ValueError(
                f"pd controller: tunable(s) {unknown} not accepted; allowed: {list(PD_TUNABLES)}"
            )
        servo = plant.servo.params
        self.obs_mode = plant.obs_mode
        params = FirmwareParams(
            servo_offset_us=int(round(servo.level_pulse_us)), valid_limit=1
        ).with_tunables(**tunables)
        self._ticks_per_deg = servo.us_per_deg / servo.tick_us
        self._command_limit = plant.command_limit
        self._plant_K = float(plant.physics.params.K)
        self._dt = float(plant.dt)
        # The firmware is calibrated for the bench's units: the sensor pair's table of this
        # episode (seed 1's, or the recalibrated one of a randomised bench), read at each act.
        self._sensors = plant.sensors if self.obs_mode == "adc" else None
        self.loop = FirmwareLoop(params)
        self.reset()

    def linear_response(self, x_ref: Sequence[float], x0: float = 0.0) -> np.ndarray:
        """The seed's theoretical response: G_mf driven by the reference (seed 1 Eq. 22).

        G_mf(s) = K Kp / (s² + K Kd s + K Kp) (:func:`controllers.pd_design.closed_loop_tf`,
        the controller's Kp, Kd and the plant's K), the reference held over each frame
        (zero-order hold at T), from the ball at rest at ``x0``: the curve seed 1 plots beside
        its measurements (Figs. 42–43).

        Parameters
        ----------
        x_ref : sequence of float, shape (n,)
            m: the reference of each frame, as ``info["x_ref"]`` hands it to :meth:`act`.
        x0 : float
            m: the ball's start.

        Returns
        -------
        ndarray, shape (n,)
            m: the ball's position at the end of each frame.
        """
        import control

        from controllers.pd_design import closed_loop_tf

        r = np.asarray(x_ref, dtype=float)
        p = self.loop.params
        g = control.c2d(control.tf2ss(closed_loop_tf(p.Kp, p.Kd, self._plant_K)), self._dt)
        a, b, c = np.asarray(g.A), np.asarray(g.B), np.asarray(g.C)
        z = np.zeros(a.shape[0])
        out = np.empty(r.size)
        for k, rk in enumerate(r):
            z = a @ z + b[:, 0] * (rk - x0)
            out[k] = x0 + float(c[0] @ z)
        return out

    def reset(self) -> None:
        self.loop.reset()
        self._engaged = False

    def _reading(self, obs: np.ndarray) -> tuple[float, bool]:
        """The position reading xt (m, 0 when invalid) and its validity from an observation."""
        if self.obs_mode == "adc":  # only for the pre-roll: the loop judges validity itself
            return self.loop.reading(obs[0], obs[1]), True
        if self.obs_mode == "sensor":
            valid = bool(obs[3] > 0.5)
            return (float(obs[2]) if valid else 0.0), valid
        return float(obs[0]), True

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        x_ref = float(info["x_ref"])
        core = self.loop.core
        if self._sensors is not None:
            self.loop.range_lut = self._sensors.range_lut
        if not self._engaged:
            xt, _ = self._reading(obs)
            for _ in range(self.PREROLL_CYCLES):
                core.step(xt, x_ref, False)
            self.loop.engage()
            self._engaged = True
        if self.obs_mode == "adc":
            servo_out = self.loop.step(obs[0], obs[1], x_ref=x_ref).servo_out
        else:
            xt, valid = self._reading(obs)
            core.step(xt, x_ref, valid)
            servo_out = core.servo_out
        theta_cmd = math.radians(servo_out / self._ticks_per_deg)
        return np.array([theta_cmd / self._command_limit], dtype=np.float32)


@register_controller("pd")
def _make_pd(env: Any, **tunables: float) -> PDController:
    return PDController(env, **tunables)
