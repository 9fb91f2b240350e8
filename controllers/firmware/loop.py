"""The firmware's 20 ms loop: sensor stages, validity counter, reference and core, tied together.

:class:`FirmwareLoop` runs the firmware's ``loop()`` (lines 146–318 of the listing in Côrte
Real (2021), Appendix A) one 20 ms cycle per :meth:`FirmwareLoop.step`, in the firmware's order
of operations. The sensor blocks (mode filter, calibration mapping, validity test,
handover/fusion) are :mod:`ballbeam_env.sensors`', one implementation for the project; the loop
keeps the validity counter (lines 47–50, 214–231) and the report flag. Its serial command
interpreter (lines 320–588) is :class:`~controllers.firmware.interpreter.SerialInterpreter`.
"Quirk N" is item N of :mod:`controllers.firmware`'s list of firmware quirks.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ballbeam_env.sensors import (
    calibrated_range_lut,
    fuse_position,
    mode_filter,
    readings_valid,
)
from controllers.firmware.avr import F32, THOUSAND, ZERO, print_float
from controllers.firmware.interpreter import SerialInterpreter
from controllers.firmware.params import FirmwareParams
from controllers.firmware.predictor import PDPredictor
from controllers.firmware.reference import ReferenceGenerator

__all__ = ["FirmwareLoop", "FirmwareReport"]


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
            f"{print_float(self.xr_mm, 0)} {print_float(self.xt_mm, 2)} "
            f"{print_float(self.y_mm, 2)} {print_float(self.x_mm, 1)} "
            f"{print_float(self.xp_mm, 1)} 225 -225 {print_float(self.theta_deg, 1)} "
        )


class FirmwareLoop(SerialInterpreter):
    """The bench's 20 ms loop (Côrte Real (2021), Appendix A) with its command interpreter.

    Parameters
    ----------
    params
        The compiled-in values; default :class:`FirmwareParams` (the listing's).
    range_lut
        The calibration compiled in (``voltLevel``, lines 39–41) as the mapping it gives:
        ``range_lut[i, code]``, mm, shape (2, 256) (:func:`~ballbeam_env.sensors.build_range_lut`'s
        layout). Default the UFPA bench's table; a recalibrated bench's is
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
            range_lut = calibrated_range_lut()  # the UFPA units: bit-for-bit the listing's table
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
        self.range_mm = [ZERO, ZERO]  # line 45
        self.reset_serial()  # lines 112–113: commandError = false, commandBuffer empty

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
            xt = ZERO
        if x_ref is not None:
            xr = F32(x_ref)
        core = self.core
        core.step(xt, xr, self.control)
        return FirmwareReport(
            control=self.control,
            ocr1a=core.ocr1a,
            theta_deg=float(core.theta_deg),
            xr_mm=float(xr * THOUSAND),
            xt_mm=float(xt * THOUSAND),
            y_mm=float(core.y * THOUSAND),
            x_mm=float(core.x[0] * THOUSAND),
            xp_mm=float(core.xp[0] * THOUSAND),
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
