"""The AVR's arithmetic and Arduino's number I/O, as the firmware port needs them.

avr-gcc's ``float`` and ``double`` are both IEEE binary32, so every ``float`` expression of the
listing (Côrte Real (2021), Appendix A; "line N" is a line of it) is evaluated with
:class:`numpy.float32` scalars, one rounding per C operation, in the C evaluation order (left
to right, ``int`` operands converted to ``float`` first). For ``+ − × ÷`` this is bit-exact with
the AVR (IEEE round-to-nearest). Known residual differences:

- ``sin`` (line 156) uses numpy's float32 ``sin`` (≤ ~1.5 ulp), ``pow`` (lines 9, 85, 485) is
  evaluated in float64 and rounded once (correctly rounded in practice); avr-libc's ``sin`` and
  ``pow`` are not correctly rounded and may differ by an ulp or two.
- Constants and command values are rounded decimal → float64 → float32; GCC and avr-libc's
  ``strtod`` round the decimal text to float32 directly. The two differ only for decimals
  within 2⁻²⁹ (relative) of a float32 rounding midpoint.
- ``K`` (line 9) is evaluated with the firmware's own float32 expression from the bench's
  ``g``, ``R``, ``W`` (:func:`ballbeam_env.params.bench_params`); whether GCC folds ``pow`` at
  compile time or avr-libc squares at run time, the square is correctly rounded, as here. It is
  checked against the float64 ``BenchParams.K`` at import (they agree to one float32 ulp:
  6.7025466 vs 6.702546).
"""

from __future__ import annotations

import math
import re

import numpy as np

from ballbeam_env.params import bench_params

__all__ = ["FIRMWARE_K", "print_float", "to_float"]

F32 = np.float32
ZERO = F32(0.0)
HALF = F32(0.5)
ONE = F32(1.0)
TWO = F32(2.0)
FOUR = F32(4.0)
THREE = F32(3.0)
TEN = F32(10.0)
HUNDRED = F32(100.0)
THOUSAND = F32(1e3)
MILLION = F32(1e6)

# Lines 3–16: the firmware's constants, float32.
E = F32(2.7182818285)  # line 4
PI = F32(3.1415926536)  # line 5
PI180 = PI / F32(180.0)  # line 16: pi180 = pi / 180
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


def pow32(base: np.float32, exponent: np.float32) -> np.float32:
    """avr-libc ``pow`` on floats: here evaluated in float64, rounded once to float32."""
    return F32(float(base) ** float(exponent))


def to_float(text: str) -> np.float32:
    """Arduino ``String.toFloat``: ``atof`` of the text (leading number, else 0.0), as float.

    Leading C white space is skipped; a sign, digits with an optional point and an optional
    exponent are read; avr-libc's ``strtod`` also reads ``inf``/``infinity``/``nan``.
    """
    match = _NUMBER.match(text)
    if match is None:
        return ZERO
    value = float(match.group(1))
    if math.isfinite(value) and abs(value) > float(np.finfo(np.float32).max):
        return F32(math.copysign(math.inf, value))  # strtod's overflow gives ±inf
    return F32(value)


_NUMBER = re.compile(
    r"[ \t\n\v\f\r]*([+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan))",
    re.IGNORECASE,
)


def print_float(value: np.float32 | float, digits: int) -> str:
    """Arduino ``Print::printFloat(number, digits)``, in float32 like the AVR."""
    number = F32(value)
    if np.isnan(number):
        return "nan"
    if np.isinf(number):
        return "inf"
    if number > F32(4294967040.0) or number < F32(-4294967040.0):
        return "ovf"
    sign = ""
    if number < ZERO:
        sign = "-"
        number = -number
    rounding = HALF
    for _ in range(digits):
        rounding = rounding / TEN
    number = number + rounding
    int_part = int(number)
    remainder = number - F32(int_part)
    text = [sign, str(int_part)]
    if digits > 0:
        text.append(".")
    for _ in range(digits):
        remainder = remainder * TEN
        digit = int(remainder)
        text.append(str(digit))
        remainder = remainder - F32(digit)
    return "".join(text)
