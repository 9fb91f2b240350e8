"""The firmware's compiled-in values and the serial interpreter's tunables, with their ranges.

Line numbers are those of the firmware listing in Côrte Real (2021), Appendix A.

Units
-----
Keyword arguments of :class:`~controllers.firmware.FirmwareLoop` are the interpreter's tunables
in the interpreter's units (``offset`` µs, ``bB``/``peak``/``xr`` mm, ``bM`` °, ``tR`` °/m,
``period`` s), except ``ke``, which is the estimator gain as a fraction, 0 < ke ≤ 1, as Eq. 28
and the firmware's variable (line 68) have it; only the ``ke`` command line speaks percent
(line 453). A percent value passed by mistake (> 1) is refused. :class:`FirmwareParams` fields
carry unit suffixes.

Ranges chosen where the listing is cut (the interpreter's ``tR``, ``xr``, ``wave`` cases,
between lines 516 and 556): ``tR`` 0–20 °/m (five times the measured 4 °/m droop, Côrte Real
(2021) §2.3.1.2.4; at the end of the sensed travel that is 4.5°, well inside the ±15°
saturation); ``xr`` −225–225 mm (the sensed travel, §4.2.1; the help text, line 371, calls it a
*fixed* reference, and the status, line 397, shows ``xr`` only when ``wave == 0``, so the ``xr``
command also sets ``wave = 0``); ``wave`` 0–4 truncated like ``n`` and ``d`` (line 20 lists 0
as the constant reference; ``wave 0`` holds ``xr`` where it is).
"""

from __future__ import annotations

import dataclasses
import operator
from dataclasses import dataclass

from ballbeam_env.checks import positive_int, real
from controllers.firmware.avr import D_MAX, N_MAX

__all__ = ["COMMAND_RANGES", "FirmwareParams", "PD_TUNABLES", "TUNABLES", "Tunable"]


@dataclass(frozen=True)
class Tunable:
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
TUNABLES: dict[str, Tunable] = {
    t.name: t
    for t in (
        #        name      field                     lo    hi    lo_open hi_open unit  integer
        Tunable("offset", "servo_offset_us",        800,  2300, False, False, "µs",  True,
                 "line 417"),
        Tunable("n",      "n",                      0,    N_MAX, True, False, "",    True,
                 "line 428"),
        Tunable("d",      "d",                      0,    D_MAX, True, False, "",    True,
                 "line 440"),
        # The interpreter's range is 0 < ke ≤ 100 (%), line 452; the Python unit is the fraction.
        Tunable("ke",     "ke",                     0,    1,    True,  False, "(a fraction; the "
                 "ke command takes %)", False, "line 452 in %"),
        Tunable("Kp",     "Kp",                     0.1,  10,   False, False, "",    False,
                 "line 463"),
        Tunable("Kd",     "Kd",                     0.1,  30,   False, False, "",    False,
                 "line 472"),
        Tunable("fd",     "fd",                     0,    2,    True,  True,  "",    False,
                 "line 483"),
        Tunable("bM",     "backlash_max_deg",       0,    3,    False, False, "°",   False,
                 "line 496"),
        Tunable("bB",     "backlash_band_mm",       0,    225,  True,  False, "mm",  False,
                 "line 508"),
        Tunable("tR",     "torque_ratio_deg_per_m", 0,    20,   False, False, "°/m", False,
                 f"{_CUT} the 4 °/m droop, §2.3.1.2.4"),
        Tunable("xr",     "xr_mm",                  -225, 225,  False, False, "mm",  False,
                 f"{_CUT} the sensed travel, §4.2.1"),
        Tunable("wave",   "wave",                   0,    4,    False, False, "",    True,
                 f"{_CUT} line 20"),
        Tunable("peak",   "peak_mm",                0,    200,  True,  False, "mm",  False,
                 "line 557"),
        Tunable("period", "reference_period",       1,    30,   False, False, "s",   False,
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
    number: float | int = real(label, value)
    if field == "valid_limit":
        # With 0 the counter never exceeds 0 after a drop-out, and line 236 then never
        # computes a position: xt stays 0 for ever.
        return positive_int(field, value)
    if tunable is not None and tunable.integer:
        try:
            number = operator.index(value)  # type: ignore[arg-type]
        except TypeError:
            raise ValueError(
                f"{label} must be an integer, got {value!r}; allowed: {tunable.range_text()}"
            ) from None
    if tunable is not None:
        if not tunable.contains(number):
            raise ValueError(
                f"{label} = {value!r} is out of range; allowed: {tunable.range_text()} "
                f"({tunable.source})"
            )
    elif field == "u_max_deg" and not 0.0 < number <= 20.0:
        raise ValueError(f"u_max_deg = {value!r} is out of range; allowed: 0 < u_max_deg ≤ 20°")
    elif field == "sample_period" and not 0.0 < number <= 1.0:
        raise ValueError(f"sample_period = {value!r} is out of range; allowed: 0 < T ≤ 1 s")
    return number


@dataclass(frozen=True)
class FirmwareParams:
    """The firmware's compiled-in values (line numbers of the listing).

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
    Kp: float = 0.45  # noqa: N815 - the listing's symbol
    """Line 82: proportional gain, rad/m."""
    Kd: float = 0.45  # noqa: N815 - the listing's symbol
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


# The command line's own range where it differs from the keyword argument's: ke in percent.
COMMAND_RANGES: dict[str, Tunable] = {
    "ke": dataclasses.replace(TUNABLES["ke"], hi=100, unit="%", source="line 452"),
}
