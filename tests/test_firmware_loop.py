"""``FirmwareLoop`` against the firmware listing of Côrte Real (2021) and its equations.

Expected values are written here from the listing and the thesis (Eqs. 25, 27–29), by hand, in
their own indexing — never by calling the implementation under test. Windows of ADC codes are
built from the calibration table ``VOLT_LEVEL_CODE``. "Line N" is a line of the listing.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_env.params import bench_params
from ballbeam_env.sensors import RANGE_LEVEL_MM, VOLT_LEVEL_CODE
from controllers import make_controller
from controllers.firmware import (
    FIRMWARE_K,
    FirmwareLoop,
    FirmwareParams,
    FirmwareReport,
    PDPredictor,
    ReferenceGenerator,
    servo_out_ticks,
)

F32 = np.float32
LEFT, RIGHT = 0, 1
T = 0.02
OFFSET_TICKS = 1860 * 2  # line 103


# --- the firmware's sensor arithmetic, written out here (lines 126–133, 201–248) ------------
def fw_range(code: int, sensor: int) -> float:
    """Lines 203–211 in float32: range of a mode value, mm."""
    volt = VOLT_LEVEL_CODE[sensor]
    if code >= volt[-1]:
        return 65.0
    if code < volt[0]:
        return 320.0
    for j in range(len(volt) - 1):
        if volt[j] <= code < volt[j + 1]:
            inv_j = F32(1) / F32(RANGE_LEVEL_MM[j])
            inv_j1 = F32(1) / F32(RANGE_LEVEL_MM[j + 1])
            step = (inv_j1 - inv_j) / F32(volt[j + 1] - volt[j])
            return float(F32(1) / (F32(code - volt[j]) * step + inv_j))
    raise AssertionError("unreachable with a monotonic table")


def fw_xt(range_left: float, range_right: float) -> float:
    """Lines 237–248 (float64 here): weighted if both > 200 mm, else the nearer sensor; m."""
    if range_left > 200 and range_right > 200:
        total = 2 * 320 - range_left - range_right
        w_left, w_right = (320 - range_left) / total, (320 - range_right) / total
        return ((range_left - 290) * w_left - (range_right - 290) * w_right) / 1e3
    if range_left < range_right:
        return (range_left - 290) / 1e3
    return (290 - range_right) / 1e3


def window(code: int) -> list[int]:
    return [code] * 36


# A still ball left of centre: left sensor at 170 mm (level 5), right beyond 200 mm.
CODE_L_170 = VOLT_LEVEL_CODE[LEFT][5]
CODE_R_290 = VOLT_LEVEL_CODE[RIGHT][1]
BLIND_LEFT = VOLT_LEVEL_CODE[LEFT][-1]  # ≥ the last level: minRange, 65 mm (line 204)


def engage(loop: FirmwareLoop, left: int = CODE_L_170, right: int = CODE_R_290) -> None:
    """Power-on to control: validCount −1 → 50 takes 51 valid cycles (lines 50, 224–230)."""
    for _ in range(51):
        r = loop.step(window(left), window(right))
    assert r.control


# --- constants and defaults -----------------------------------------------------------------
def test_firmware_k_is_the_float32_formula_of_line_9() -> None:
    bench = bench_params("ufpa")
    g, r, w = F32(9.8), F32(15e-3), F32(11e-3)  # lines 6–8
    r2, w2 = r * r, w * w  # pow(R, 2): the correctly rounded square
    k = g * (F32(20) * r2 - F32(5) * w2) / (F32(28) * r2 - F32(5) * w2)
    assert FIRMWARE_K == k
    assert abs(float(FIRMWARE_K) - bench.K) <= 2 * float(np.spacing(k))
    assert round(float(FIRMWARE_K), 2) == 6.70  # Côrte Real (2021) Eq. 11


def test_params_defaults_are_the_listing_values() -> None:
    p = FirmwareParams()
    assert (p.wave, p.reference_period, p.peak_mm, p.xr_mm) == (2, 20.0, 150.0, 150.0)
    assert (p.n, p.d, p.ke, p.Kp, p.Kd, p.fd) == (5, 4, 0.028, 0.45, 0.45, 0.12)
    assert (p.u_max_deg, p.backlash_max_deg, p.backlash_band_mm) == (15.0, 1.7, 30.0)
    assert (p.torque_ratio_deg_per_m, p.servo_offset_us, p.valid_limit) == (4.0, 1860, 50)
    assert p.sample_period == 0.02
    # Line 85: kd = e^(−T/(Kd·fd)) in float32.
    assert FirmwareLoop().kd == pytest.approx(math.exp(-T / (0.45 * 0.12)), rel=1e-6)


# --- validity and handover ------------------------------------------------------------------
def test_power_on_needs_51_valid_cycles_and_drops_the_first_reading() -> None:
    loop = FirmwareLoop()
    x0 = fw_xt(fw_range(CODE_L_170, LEFT), fw_range(CODE_R_290, RIGHT))
    reports = [loop.step(window(CODE_L_170), window(CODE_R_290)) for _ in range(51)]
    # validCount starts at −1 (line 50): the first valid cycle leaves it at 0, and line 236
    # computes a position only if validCount > 0.
    assert reports[0].valid_count == 0 and reports[0].xt_mm == 0.0
    assert reports[1].valid_count == 1
    assert reports[1].xt_mm == pytest.approx(x0 * 1e3, rel=1e-6)
    assert [r.control for r in reports[:50]] == [False] * 50
    assert reports[49].valid_count == 49
    assert reports[50].control and reports[50].valid_count == 50
    # Control off: u = 0, compensators 0, OCR1A = servoOffset (lines 285, 297–304).
    assert all(r.ocr1a == OFFSET_TICKS and r.theta_deg == 0.0 for r in reports[:50])
    assert reports[50].ocr1a != OFFSET_TICKS


def test_moving_average_includes_the_zeros_of_invalid_cycles() -> None:
    loop = FirmwareLoop()  # n = 5
    x0 = fw_xt(fw_range(CODE_L_170, LEFT), fw_range(CODE_R_290, RIGHT)) * 1e3
    ys = [loop.step(window(CODE_L_170), window(CODE_R_290)).y_mm for _ in range(7)]
    # xt = 0, x0, x0, ...: y = mean of the 5 newest, zeros included (lines 235, 252–254).
    expected = [0.0, x0 / 5, 2 * x0 / 5, 3 * x0 / 5, 4 * x0 / 5, x0, x0]
    assert ys == pytest.approx(expected, rel=1e-6)
    # Without control the estimator passes y through (line 263).
    r = loop.step(window(CODE_L_170), window(CODE_R_290))
    assert r.x_mm == r.y_mm and r.xp_mm == r.y_mm  # d = 4 predictor on u = 0, x constant


def test_n_command_acts_at_once_on_the_stored_readings() -> None:
    loop = FirmwareLoop()
    a = fw_xt(fw_range(CODE_L_170, LEFT), fw_range(CODE_R_290, RIGHT)) * 1e3
    for _ in range(3):
        loop.step(window(CODE_L_170), window(CODE_R_290))  # xt: 0, a, a
    loop.command("n 12")  # the 12-slot history shifted all along (line 235)
    r = loop.step(window(CODE_L_170), window(CODE_R_290))
    assert r.y_mm == pytest.approx(3 * a / 12, rel=1e-6)  # 3 readings, 9 zero slots
    loop.command("n 2")
    r = loop.step(window(CODE_L_170), window(CODE_R_290))
    assert r.y_mm == pytest.approx(a, rel=1e-6)


@pytest.mark.parametrize(
    ("left", "right", "what"),
    [
        (BLIND_LEFT, CODE_R_290, "blind zone left (minRange)"),
        (CODE_L_170, VOLT_LEVEL_CODE[RIGHT][-1] + 5, "blind zone right"),
        (VOLT_LEVEL_CODE[LEFT][5], VOLT_LEVEL_CODE[RIGHT][6], "conflict: 170 and 140 mm"),
        # Level 4 maps to exactly 200.0 in float32, and the test is range <= setRange.
        (VOLT_LEVEL_CODE[LEFT][4], VOLT_LEVEL_CODE[RIGHT][4], "conflict at 200 mm both"),
        (VOLT_LEVEL_CODE[LEFT][0] - 1, VOLT_LEVEL_CODE[RIGHT][0] - 1, "both below the table"),
        # Level 0 maps to exactly 320.0: the same as "beyond range" for the test at line 219.
        (VOLT_LEVEL_CODE[LEFT][0], VOLT_LEVEL_CODE[RIGHT][0], "both at maxRange"),
    ],
)
def test_bad_readings_drop_control(left: int, right: int, what: str) -> None:
    loop = FirmwareLoop()
    engage(loop)
    r = loop.step(window(left), window(right))
    assert not r.control, what
    assert r.valid_count == 0 and r.xt_mm == 0.0  # lines 221, 235
    assert r.ocr1a == OFFSET_TICKS and r.backlash_deg == 0.0 and r.torque_deg == 0.0


def test_one_sensor_at_max_range_is_valid_and_the_other_is_used() -> None:
    loop = FirmwareLoop()
    engage(loop)
    code_left = VOLT_LEVEL_CODE[LEFT][7]  # 110 mm: ball near the left end
    r = loop.step(window(code_left), window(VOLT_LEVEL_CODE[RIGHT][0] - 1))  # right: 320
    assert r.control and r.range_right_mm == 320.0
    assert r.xt_mm == pytest.approx((fw_range(code_left, LEFT) - 290), rel=1e-6)


def test_control_returns_after_50_valid_cycles_with_the_reference_restarted() -> None:
    loop = FirmwareLoop(wave=4)  # sawtooth, 20 s: tf visible in xr
    engage(loop)
    for _ in range(300):
        loop.step(window(CODE_L_170), window(CODE_R_290))
    loop.step(window(BLIND_LEFT), window(CODE_R_290))  # drop-out: validCount = 0
    reports = [loop.step(window(CODE_L_170), window(CODE_R_290)) for _ in range(51)]
    assert [r.control for r in reports[:49]] == [False] * 49
    assert [r.valid_count for r in reports[:50]] == list(range(1, 51))
    assert reports[49].control and reports[49].reported  # the 50th valid cycle
    # The engaging cycle computed xr before tr = 0 (lines 150, 229): the old phase, 351
    # cycles after the first engagement; the next cycle starts the period again.
    assert reports[49].tf == pytest.approx(351 * 20e3 / 20e6, rel=1e-6)
    assert reports[50].tf == pytest.approx(20e3 / 20e6, rel=1e-6)
    assert reports[50].xr_mm == pytest.approx((2 * 0.001 - 1) * 150, rel=1e-5)  # line 171


def test_weighted_fusion_when_both_read_beyond_200_mm() -> None:
    loop = FirmwareLoop()
    engage(loop)
    code_left, code_right = VOLT_LEVEL_CODE[LEFT][2] + 3, VOLT_LEVEL_CODE[RIGHT][3] - 2
    range_left, range_right = fw_range(code_left, LEFT), fw_range(code_right, RIGHT)
    assert range_left > 200 and range_right > 200
    r = loop.step(window(code_left), window(code_right))
    assert r.control
    assert r.range_left_mm == pytest.approx(range_left, rel=1e-6)
    assert r.range_right_mm == pytest.approx(range_right, rel=1e-6)
    # Lines 239–242: w_i = (320 − r_i)/(640 − r_0 − r_1); xt = Σ ±(r_i − 290) w_i.
    weighted = fw_xt(range_left, range_right)
    nearest = (range_left - 290) / 1e3 if range_left < range_right else (290 - range_right) / 1e3
    assert abs(weighted - nearest) > 1e-3  # the two rules are told apart here
    assert r.xt_mm == pytest.approx(weighted * 1e3, rel=1e-5)


@pytest.mark.parametrize(
    ("code_left", "code_right", "expected_mm"),
    [
        (VOLT_LEVEL_CODE[LEFT][6], VOLT_LEVEL_CODE[RIGHT][1], 140 - 290),  # left nearer
        (VOLT_LEVEL_CODE[LEFT][1], VOLT_LEVEL_CODE[RIGHT][7], 290 - 110),  # right nearer
        # Exactly 200 mm is not "beyond 200": nearest rule, not the weighted one (line 238).
        (VOLT_LEVEL_CODE[LEFT][4], VOLT_LEVEL_CODE[RIGHT][2], 200 - 290),
    ],
)
def test_nearest_sensor_rule_otherwise(code_left: int, code_right: int, expected_mm: int) -> None:
    loop = FirmwareLoop()
    engage(loop)
    r = loop.step(window(code_left), window(code_right))
    assert r.control
    assert r.xt_mm == pytest.approx(expected_mm, abs=1e-3)


# --- mode filter as the loop sees it (lines 186–199) ----------------------------------------
def test_mode_filter_takes_the_majority_despite_spikes() -> None:
    loop = FirmwareLoop()
    code = VOLT_LEVEL_CODE[LEFT][6]
    spiky = [code] * 36
    for j in range(0, 36, 9):  # a spike every 9 samples (§4.3.1.1), plus a second kind
        spiky[j] = 250
        spiky[j + 4] = 3
    r = loop.step(spiky, window(CODE_R_290))
    assert r.code_left == code
    assert r.range_left_mm == pytest.approx(140.0, abs=1e-3)


def test_mode_filter_tie_goes_to_the_value_seen_first() -> None:
    # count > modeCount (line 195): among equal counts the earliest sample's value stays.
    a, b = VOLT_LEVEL_CODE[LEFT][6], VOLT_LEVEL_CODE[LEFT][8]
    first_a = [a, b] * 18
    first_b = [b] + [a] * 18 + [b] * 17
    loop = FirmwareLoop()
    assert loop.step(first_a, window(CODE_R_290)).code_left == a
    r = loop.step(first_b, window(CODE_R_290))
    assert r.code_left == b
    assert r.range_left_mm == pytest.approx(100.0, abs=1e-3)


# --- estimator, predictor, PD against the paper's equations ---------------------------------
def paper_model(
    xts: list[float],
    controls: list[bool],
    xr: float,
    *,
    n: int,
    d: int,
    ke: float,
    kp: float,
    kd_gain: float,
    fd: float,
) -> list[dict[str, float]]:
    """Eqs. 26–29 and 25 in float64 with the paper's indices (u_{k−d} …), per cycle k.

    The firmware's Eq. 29 chain stops at n = d − 1 (u_k is not known yet), and the derivative
    filter acts on the chain's last two points: x_{k|k+d−1} − x_{k|k+d−2}.
    """
    k_gain = bench_params("ufpa").K
    c = k_gain * T**2 / 4
    p = math.exp(-T / (fd * kd_gain))  # Eq. 25's pole, e^(−T/(N K_D)), N = fd
    u_max = math.radians(15)
    hist_xt: list[float] = []
    x: list[float] = []  # x_k, combined position (Eq. 28)
    u: list[float] = []  # u_k, saturated control, rad

    def u_at(j: int) -> float:
        return u[j] if j >= 0 else 0.0

    def x_at(j: int) -> float:
        return x[j] if j >= 0 else 0.0

    ud_prev = 0.0
    out = []
    for k, (xt, control) in enumerate(zip(xts, controls, strict=True)):
        hist_xt.append(xt)
        window_xt = [hist_xt[j] if j >= 0 else 0.0 for j in range(k - n + 1, k + 1)]
        y = sum(window_xt) / n  # Eq. 26 with n terms
        if control:
            x_hat = c * (u_at(k - d) + 2 * u_at(k - d - 1) + u_at(k - d - 2))
            x_hat += 2 * x_at(k - 1) - x_at(k - 2)  # Eq. 27
            x.append(x_hat + ke * (y - x_hat))  # Eq. 28
        else:
            x.append(y)
        chain = {0: x[k], -1: x_at(k - 1)}  # x_{k|k}, x_{k|k−1}
        for m in range(1, d):  # Eq. 29
            chain[m] = (
                c * (u_at(k + m - d) + 2 * u_at(k + m - d - 1) + u_at(k + m - d - 2))
                + 2 * chain[m - 1]
                - chain[m - 2]
            )
        xp, xp_prev = chain[d - 1], chain[d - 2]
        if control:
            ud = (xp - xp_prev) / fd + p * ud_prev  # Eq. 25, pole-zero mapped
            uk = min(max(kp * (xr - xp) - ud, -u_max), u_max)
        else:
            ud, uk = ud_prev, 0.0  # derivative state kept while off
        ud_prev = ud
        u.append(uk)
        theta = math.degrees(uk)
        backlash = min(max(-xp * 1.7 / 0.030, -1.7), 1.7) if control else 0.0
        torque = -xp * 4.0 if control else 0.0
        out.append(
            {"y": y, "x": x[k], "xp": xp, "theta": theta, "ticks": 20 * (theta + backlash + torque)}
        )
    return out


@pytest.mark.parametrize(
    ("n", "d", "ke"), [(5, 4, 0.028), (3, 1, 0.5), (2, 2, 0.2), (12, 7, 1.0), (1, 12, 0.1)]
)
def test_estimator_predictor_pd_follow_eqs_25_to_29(n: int, d: int, ke: float) -> None:
    rng = np.random.default_rng(6)
    xr_mm = 225.0
    loop = FirmwareLoop(wave=0, xr=xr_mm, n=n, d=d, ke=ke, Kp=0.8, Kd=0.6)
    codes: list[tuple[int, int]] = [(CODE_L_170, CODE_R_290)] * 51
    controls = [False] * 50 + [True]
    # Ball between 100 and 230 mm from the left sensor (right sensor beyond 200 mm: the left
    # one is used), jumping enough to saturate the PD now and then.
    moving = [(int(c), CODE_R_290) for c in rng.integers(61, 117, size=25)]
    codes += moving
    controls += [True] * 25
    codes += [(BLIND_LEFT, CODE_R_290)]  # a drop-out ...
    controls += [False]
    codes += moving[:10] + [(CODE_L_170, CODE_R_290)] * 40  # ... and 50 valid cycles back
    controls += [False] * 49 + [True]
    codes += moving[10:]
    controls += [True] * 15
    xts = []
    for k, (cl, cr) in enumerate(codes):
        valid = k > 0 and cl != BLIND_LEFT  # validCount > 0 (line 236): not the first cycle
        xts.append(fw_xt(fw_range(cl, LEFT), fw_range(cr, RIGHT)) if valid else 0.0)
    expected = paper_model(
        xts, controls, xr_mm / 1e3, n=n, d=d, ke=ke, kp=0.8, kd_gain=0.6, fd=0.12
    )
    saturated = 0
    for k, ((cl, cr), want) in enumerate(zip(codes, expected, strict=True)):
        r = loop.step(window(cl), window(cr))
        assert r.control == controls[k], k
        assert r.xt_mm == pytest.approx(xts[k] * 1e3, rel=1e-5, abs=1e-4), k
        assert r.y_mm == pytest.approx(want["y"] * 1e3, rel=1e-5, abs=1e-4), k
        assert r.x_mm == pytest.approx(want["x"] * 1e3, rel=1e-4, abs=1e-3), k
        assert r.xp_mm == pytest.approx(want["xp"] * 1e3, rel=1e-4, abs=1e-3), k
        assert r.theta_deg == pytest.approx(want["theta"], abs=2e-3), k
        ticks = want["ticks"]
        if abs(ticks - round(ticks)) > 1e-2:  # away from a truncation step
            assert r.ocr1a == int(ticks) + OFFSET_TICKS, k
        saturated += math.isclose(abs(r.theta_deg), 15.0, rel_tol=1e-6)
    assert 0 < saturated < sum(controls)  # both regimes were exercised


def test_derivative_state_is_kept_while_control_is_off() -> None:
    loop = FirmwareLoop()
    engage(loop)
    loop.step(window(VOLT_LEVEL_CODE[LEFT][8]), window(CODE_R_290))  # a jump: ud ≠ 0
    ud_before = loop.core.ud[0]
    assert ud_before != 0
    loop.step(window(BLIND_LEFT), window(CODE_R_290))
    for _ in range(10):
        loop.step(window(CODE_L_170), window(CODE_R_290))
    assert loop.core.ud == [ud_before, ud_before]  # shifted every cycle, never cleared


def test_saturation_keeps_the_arduino_macros_nan_goes_to_plus_u_max() -> None:
    core = PDPredictor()
    core.xp[0] = F32("nan")  # (a)<(b)?(a):(b) with a = NaN gives b
    assert core.control_law(0.0, True) == pytest.approx(15.0, rel=1e-6)


# --- pulse ----------------------------------------------------------------------------------
def test_pulse_truncates_toward_zero() -> None:
    # 0.0775° × 20 ticks/° = 1.55 ticks → 1; −1.55 → −1, not −2 (C float → int, line 303).
    assert servo_out_ticks(0.0775, 0.0, 0.0) == 1
    assert servo_out_ticks(-0.0775, 0.0, 0.0) == -1
    assert servo_out_ticks(0.05, 0.02, 0.0075) == 1  # summed before the conversion
    assert servo_out_ticks(-7.49, -0.5, 0.0) == -159  # −159.8


def test_ocr1a_is_servo_out_plus_offset_in_ticks() -> None:
    loop = FirmwareLoop()
    engage(loop)
    r = loop.step(window(CODE_L_170), window(CODE_R_290))
    total = r.theta_deg + r.backlash_deg + r.torque_deg
    assert r.servo_out == int(20 * total) and r.ocr1a == r.servo_out + OFFSET_TICKS
    # Compensators at xp ≈ −120 mm: backlash saturated at +1.7°, torque −4 °/m × xp.
    assert r.backlash_deg == pytest.approx(1.7, rel=1e-6)
    assert r.torque_deg == pytest.approx(-r.xp_mm / 1e3 * 4.0, rel=1e-5)


# --- reference generator (lines 148–173) ----------------------------------------------------
@pytest.mark.parametrize(
    ("wave", "cycles", "tf", "xr_mm"),
    [
        (1, 10, 0.2, 150 * math.sin(2 * math.pi * 0.2)),
        (1, 30, 0.6, 150 * math.sin(2 * math.pi * 0.6)),
        (2, 24, 0.48, 150.0),
        (2, 25, 0.5, -150.0),  # tf < 0.5 is the high half
        (3, 10, 0.2, (4 * 0.2 - 1) * 150),
        (3, 30, 0.6, (3 - 4 * 0.6) * 150),
        (4, 10, 0.2, (2 * 0.2 - 1) * 150),
        (4, 50, 0.0, -150.0),  # tr reached Tr and wrapped to 0 (lines 151–152)
        (0, 30, 0.6, 150.0),  # constant: xr keeps its initial value
    ],
)
def test_reference_waves(wave: int, cycles: int, tf: float, xr_mm: float) -> None:
    loop = FirmwareLoop(wave=wave, period=1)  # Tr = 1e6 µs: tf advances 0.02 a cycle
    for _ in range(cycles):
        r = loop.step_ranges(170.0, 290.0)
    assert r.tf == pytest.approx(tf, abs=1e-6)
    assert r.xr_mm == pytest.approx(xr_mm, abs=1e-3)


def test_period_command_keeps_the_phase() -> None:
    loop = FirmwareLoop()  # 20 s
    for _ in range(250):
        loop.step_ranges(140.0, 290.0)
    # Engaged at cycle 51, which set tr = 0: 199 cycles since, tr = 3.98e6 µs, tf = 0.199.
    assert loop.reference.tr == 199 * 20_000
    loop.command("period 10")
    # Lines 569–571 in float32: phase = tr/Tr; Tr = 10·1e6; tr = phase·Tr, truncated.
    phase = F32(3_980_000) / F32(20_000_000)
    assert loop.reference.Tr == 10_000_000
    assert loop.reference.tr == int(phase * F32(10_000_000))
    r = loop.step_ranges(140.0, 290.0)
    assert r.tf == pytest.approx(0.199 + 0.002, rel=1e-5)  # 20 ms of 10 s, same phase
    assert r.xr_mm == 150.0  # still the first half of the square
    # Tr = (unsigned long)(4.14f × 1e6f), line 570: 4.14f is 4.13999987, so 4139999 µs.
    tr_before = loop.reference.tr
    loop.command("period 4.14")
    tr_period = 4_139_999
    assert loop.reference.Tr == tr_period
    assert loop.reference.tr == int(F32(tr_before) / F32(10_000_000) * F32(tr_period))


def test_tr_increment_is_a_float32_sum() -> None:
    # Line 150: an odd tr above 2**24 µs is rounded to even by the float addition.
    gen = ReferenceGenerator(FirmwareParams(reference_period=30))
    gen.tr = 2**24 + 1
    gen.advance()
    assert gen.tr == 2**24 + 20_000


# --- the command interpreter (lines 320–588) ------------------------------------------------
def test_kd_command_does_not_recompute_kd_until_fd() -> None:
    plain, tuned = FirmwareLoop(), FirmwareLoop()
    kd_default = plain.kd
    echo = tuned.command("Kd 5")
    assert echo == "Kd.....: 5.00"
    assert tuned.params.Kd == 5.0 and tuned.kd == kd_default  # line 473: no kd = ...
    engage(plain)
    engage(tuned)
    for code in (80, 95, 70, 100, 85):
        a = plain.step(window(code), window(CODE_R_290))
        b = tuned.step(window(code), window(CODE_R_290))
        assert a == b  # Kd alone changed nothing
    tuned.command("fd 0.12")  # line 485 recomputes kd from the current Kd
    assert tuned.kd == pytest.approx(math.exp(-T / (5 * 0.12)), rel=1e-6)
    a = plain.step(window(90), window(CODE_R_290))
    b = tuned.step(window(90), window(CODE_R_290))
    assert a.theta_deg != b.theta_deg
    # Compiled in (a keyword argument), Kd does set kd (line 85).
    assert FirmwareLoop(Kd=5).kd == pytest.approx(math.exp(-T / (5 * 0.12)), rel=1e-6)


def test_command_parsing_follows_string_to_float() -> None:
    loop = FirmwareLoop()
    loop.command("Kp 0.5abc")  # leading number
    assert loop.params.Kp == float(F32(0.5))
    loop.command("Kp  5e-1")  # text after the first space, leading blanks skipped
    assert loop.params.Kp == 0.5
    loop.command("bM")  # no parameter: 0.0, which bM accepts
    assert loop.params.backlash_max_deg == 0.0
    loop.command("n 5.9")  # byte n = commandValue: truncation (line 429)
    assert loop.params.n == 5
    loop.command("ke 2.8")  # percent, ke = commandValue / 1e2 (line 453)
    assert loop.params.ke == float(F32(2.8) / F32(100))
    loop.command("offset 1500.9\r\n")  # (unsigned int)commandValue * 2 (line 418)
    assert loop.params.servo_offset_us == 1500
    assert loop.step_ranges(140.0, 290.0).ocr1a == 3000  # control off: the offset alone


def test_xr_command_sets_a_fixed_reference() -> None:
    loop = FirmwareLoop()
    assert loop.command("xr -100") == "xr.....: -100mm"
    assert loop.params.wave == 0
    for _ in range(60):
        r = loop.step_ranges(140.0, 290.0)
        assert r.xr_mm == pytest.approx(-100.0, abs=1e-4)
    assert "xr.....: -100mm" in loop.command("status")
    assert "wave" not in loop.command("status")  # line 397


def test_echo_only_while_report_or_control_is_off() -> None:
    loop = FirmwareLoop()
    assert loop.command("peak 175") == "peak....: 175mm"
    engage(loop)  # engaging turns report on (line 228)
    assert loop.step_ranges(140.0, 290.0).reported
    assert loop.command("peak 100") == ""  # report && control: silent (line 560)
    assert loop.params.peak_mm == 100.0
    loop.command("report")  # toggles (line 413)
    r = loop.step_ranges(140.0, 290.0)
    assert r.control and not r.reported
    assert loop.command("Kp 1") == "Kp.....: 1.00"
    loop.step_ranges(65.0, 290.0)  # drop-out
    for _ in range(50):
        r = loop.step_ranges(140.0, 290.0)
    assert r.reported  # re-engaging forced report on again


def test_serial_line_uses_arduino_print_float_rounding() -> None:
    r = FirmwareReport(
        control=True, ocr1a=3720, theta_deg=-1.25, xr_mm=150.0, xt_mm=0.125, y_mm=-12.345,
        x_mm=0.05, xp_mm=-0.04, servo_out=0, backlash_deg=0.0, torque_deg=0.0, valid_count=50,
        range_left_mm=290.0, range_right_mm=290.0, code_left=42, code_right=36, tf=0.0,
        reported=True,
    )  # fmt: skip
    # printFloat adds 0.5·10^−digits in float32, then peels digits by truncation:
    # 0.125 + 0.005f = 0.12999999523f, so "0.12"; 12.345f + 0.005f = 12.3500004f, "12.35";
    # 1.25 + 0.05f = 1.29999995f, "1.2"; the sign is printed first, so −0.04 is "-0.0".
    assert r.serial_line() == "150 0.12 -12.35 0.1 -0.0 225 -225 -1.2 "


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"offset": 799}, "offset"),
        ({"offset": 2301}, "offset"),
        ({"n": 0}, "n"),
        ({"n": 13}, "n"),
        ({"n": 2.5}, "n"),
        ({"d": 0}, "d"),
        ({"d": 13}, "d"),
        ({"ke": 0.0}, "ke"),
        ({"ke": 2.8}, "ke"),  # percent by mistake: the fraction is 0 < ke ≤ 1
        ({"Kp": 0.09}, "Kp"),
        ({"Kp": 10.5}, "Kp"),
        ({"Kd": 0.05}, "Kd"),
        ({"Kd": 31}, "Kd"),
        ({"fd": 0}, "fd"),
        ({"fd": 2}, "fd"),
        ({"bM": -0.1}, "bM"),
        ({"bM": 3.1}, "bM"),
        ({"bB": 0}, "bB"),
        ({"bB": 226}, "bB"),
        ({"tR": -1}, "tR"),
        ({"tR": 21}, "tR"),
        ({"xr": 230}, "xr"),
        ({"xr": -226}, "xr"),
        ({"wave": 5}, "wave"),
        ({"wave": -1}, "wave"),
        ({"peak": 0}, "peak"),
        ({"peak": 201}, "peak"),
        ({"period": 0.5}, "period"),
        ({"period": 31}, "period"),
        ({"Kp": float("nan")}, "Kp"),
        ({"Kp": True}, "Kp"),
    ],
)
def test_bad_tunables_raise_naming_them(kwargs: dict[str, float], name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name} \(FirmwareParams\.\w+\)"):
        FirmwareLoop(**kwargs)


@pytest.mark.parametrize(
    ("line", "name"),
    [
        ("offset 700", "offset"),
        ("n 13", "n"),
        ("n 0.5", "n"),  # the firmware accepts it and stores n = 0 (then divides by 0)
        ("d 0.9", "d"),
        ("d -1", "d"),
        ("ke 0", "ke"),
        ("ke 101", "ke"),
        ("Kp", "Kp"),  # no parameter: 0.0
        ("Kp abc", "Kp"),
        ("Kd 31", "Kd"),
        ("fd 2", "fd"),
        ("bM 4", "bM"),
        ("bB 0", "bB"),
        ("tR 25", "tR"),
        ("xr 300", "xr"),
        ("wave 7", "wave"),
        ("peak 250", "peak"),
        ("period 0", "period"),
        ("period nan", "period"),
    ],
)
def test_bad_commands_raise_naming_the_tunable_and_change_nothing(line: str, name: str) -> None:
    loop = FirmwareLoop()
    before = loop.params
    with pytest.raises(ValueError, match=rf"{name} = .*allowed"):
        loop.command(line)
    assert loop.params == before


def test_unknown_command_names_and_types_are_refused() -> None:
    loop = FirmwareLoop()
    with pytest.raises(ValueError, match="unknown command 'kp'"):
        loop.command("kp 0.5")  # case-sensitive (line 349)
    with pytest.raises(ValueError, match="125"):
        loop.command("Kp " + "0" * 130)
    with pytest.raises(TypeError, match="unknown tunable 'gain'"):
        FirmwareLoop(gain=1.0)


def test_engage_and_external_reference_for_an_environment_controller() -> None:
    loop = FirmwareLoop()
    loop.engage()
    r = loop.step(window(CODE_L_170), window(CODE_R_290), x_ref=0.05)
    assert r.control and r.valid_count == 50
    assert r.xt_mm == pytest.approx(fw_xt(fw_range(CODE_L_170, LEFT), 290.0) * 1e3, rel=1e-6)
    assert r.xr_mm == pytest.approx(50.0, rel=1e-6)
    # The same stages, fed the position directly (what "pd" does on the sensor observation).
    core = PDPredictor()
    core.step(r.xt_mm / 1e3, 0.05, True)
    assert float(core.theta_deg) == r.theta_deg and core.ocr1a == r.ocr1a


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("valid_limit", 0),
        ("valid_limit", 1.0),
        ("u_max_deg", 0.0),
        ("u_max_deg", 21.0),
        ("sample_period", 0.0),
        ("sample_period", "0.02"),
    ],
)
def test_bad_compiled_in_values_raise_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"^{field}"):
        FirmwareParams(**{field: value})  # type: ignore[arg-type]


# --- the environment's "pd" controller and the former module name -------------------------
def test_former_module_name_exports_the_same_objects() -> None:
    import controllers.firmware as firmware
    import controllers.pd_predictor as facade
    from controllers.base import CONTROLLERS

    for name in facade.__all__:
        assert getattr(facade, name) is getattr(firmware, name), name
    assert CONTROLLERS["pd"](gymnasium.make("BallBeam-v0")).loop.params.Kp == 0.45


def test_pd_design_curve_is_g_mf_from_the_start() -> None:
    # G_mf = K Kp/(s² + K Kd s + K Kp): a reference held from x0 to r gives
    # x0 + (r − x0)(1 − e^{−ζωn t}(cos ωd t + ζ/√(1 − ζ²) sin ωd t)) at the end of each frame.
    env = gymnasium.make("BallBeam-v0")
    ctrl = make_controller("pd", env, Kp=0.5, Kd=0.4)
    x0, r, n = -0.1, 0.15, 400
    K = env.unwrapped.physics.params.K
    wn = math.sqrt(K * 0.5)
    zeta = K * 0.4 / (2 * wn)
    wd = wn * math.sqrt(1 - zeta**2)
    t = (np.arange(n) + 1) * env.unwrapped.dt
    decay = np.exp(-zeta * wn * t)
    step = 1 - decay * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    got = ctrl.linear_response(np.full(n, r), x0)
    np.testing.assert_allclose(got, x0 + (r - x0) * step, rtol=0, atol=1e-12)
    assert ctrl.linear_response([], x0).shape == (0,)
