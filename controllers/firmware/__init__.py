"""The UFPA bench's Arduino firmware, ported: its 20 ms loop, serial interpreter and PD.

A port of the firmware listing of Côrte Real (2021), Appendix A; "line N" in this package is
always a line of that listing. Modules:

- :mod:`~controllers.firmware.avr`: float32 arithmetic as the AVR does it, Arduino's number
  parsing and printing, the listing's constants (``FIRMWARE_K``).
- :mod:`~controllers.firmware.params`: :class:`FirmwareParams` (the compiled-in values) and
  :data:`TUNABLES` (the interpreter's tunables and their ranges).
- :mod:`~controllers.firmware.reference`: :class:`ReferenceGenerator` (lines 18–27, 148–173).
- :mod:`~controllers.firmware.predictor`: :class:`PDPredictor`, everything after the position
  reading ``xt[0]`` (lines 250–304).
- :mod:`~controllers.firmware.loop`: :class:`FirmwareLoop`, the stages tied together with the
  validity counter, and :class:`FirmwareReport`, one cycle's values.
- :mod:`~controllers.firmware.interpreter`: the serial command interpreter (lines 320–588),
  :meth:`FirmwareLoop.command`.
- :mod:`~controllers.firmware.pd`: :class:`PDController`, the registered ``"pd"`` controller.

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
   (line 276), so ``u[j]`` is ``u_{k-1-j}`` there: this is exactly the thesis'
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
"""

from controllers.firmware.avr import FIRMWARE_K
from controllers.firmware.loop import FirmwareLoop, FirmwareReport
from controllers.firmware.params import PD_TUNABLES, TUNABLES, FirmwareParams
from controllers.firmware.pd import PDController
from controllers.firmware.predictor import PDPredictor, servo_out_ticks
from controllers.firmware.reference import ReferenceGenerator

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
