"""The firmware from the position reading to the pulse (Côrte Real (2021), Appendix A).

Everything after the position reading ``xt[0]``: moving average, estimator, predictor, PD,
saturation, compensators, pulse (lines 250–304). It takes a position reading, a reference and
the ``control`` flag, so a controller that gets its position from the environment (and follows
the environment's ``x_ref``) calls :meth:`PDPredictor.step` directly and skips the sensor
stages. "Quirk N" is item N of :mod:`controllers.firmware`'s list of firmware quirks.
"""

from __future__ import annotations

import numpy as np

from controllers.firmware.avr import (
    D_MAX,
    F32,
    FIRMWARE_K,
    FOUR,
    N_MAX,
    PI180,
    SERVO_DEGREE_RATIO,
    SERVO_TIME_RATIO,
    THOUSAND,
    TWO,
    ZERO,
    E,
    pow32,
)
from controllers.firmware.params import FirmwareParams

__all__ = ["PDPredictor", "servo_out_ticks"]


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
        ``Kd`` command does not recompute it (quirk 6).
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
        self._backlash_band = F32(params.backlash_band_mm) / THOUSAND  # line 509
        self._torque_ratio = F32(params.torque_ratio_deg_per_m)
        self._servo_offset = params.servo_offset_us * SERVO_TIME_RATIO  # lines 103, 418
        self._kt24 = FIRMWARE_K * (t * t) / FOUR  # line 15: K * pow(T,2) / 4
        if recompute_kd:
            self.kd = pow32(E, -t / (F32(params.Kd) * self._fd))  # lines 85, 485

    def reset(self) -> None:
        """Power-on state: C globals are zero-initialised."""
        self.xt = [ZERO] * N_MAX
        self.x = [ZERO] * 3
        self.xp = [ZERO] * 3
        self.u = [ZERO] * (D_MAX + 2)
        self.ud = [ZERO] * 2
        self.y = self.xe = self.up = ZERO
        self.theta_deg = self.backlash_deg = self.torque_deg = ZERO
        self.servo_out = 0
        self.ocr1a = self._servo_offset  # line 140

    # --- stages, in the firmware's order ------------------------------------------------------
    def moving_average(self, xt_m: float) -> np.float32:
        """Lines 235 and 250–254: push ``xt[0]`` (m), return ``y`` over the ``n`` newest."""
        xt = self.xt
        xt.pop()  # line 235: xt[i] = xt[i-1], i = N-1 … 1
        xt.insert(0, F32(xt_m))
        total = ZERO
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
            xe = self._kt24 * (u[d - 1] + TWO * u[d] + u[d + 1]) + TWO * x[1] - x[2]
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
            xp[0] = kt24 * (u[d - i - 1] + TWO * u[d - i] + u[d - i + 1]) + TWO * xp[1] - xp[2]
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
            u[0] = ZERO  # line 285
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
            self.backlash_deg = ZERO
            self.torque_deg = ZERO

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
