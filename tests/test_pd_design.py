"""The design steps of Côrte Real (2021) §4.2: specs → (ξ, ωn) bounds → (Kp, Kd) → G_mf, Eq. 25,
and G_mf's linear theory (its response to a sampled reference, its frequency response)."""

from __future__ import annotations

import math
from collections.abc import Callable

import control
import numpy as np
import pytest

from ballbeam_env.metrics import step_metrics
from ballbeam_env.params import bench_params
from controllers.pd_design import (
    FIRMWARE_DESIGN,
    FIRMWARE_SPEC,
    closed_loop_tf,
    damping_bound,
    derivative_filter_pole,
    derivative_filter_tf,
    g_mf,
    natural_frequency_bound,
    pd_gains,
    sampled_response,
    theory_frequency,
    theory_response,
)


def test_bound_on_damping_is_where_the_overshoot_equals_the_spec() -> None:
    for mp in (0.01, 0.05, 0.2):
        z = damping_bound(mp)
        # The overshoot of an underdamped second order, exp(−ξπ/√(1−ξ²)), equals M_p there.
        assert math.exp(-z * math.pi / math.sqrt(1.0 - z**2)) == pytest.approx(mp, rel=1e-12)


def test_bound_on_frequency_is_where_the_envelope_reaches_the_band() -> None:
    z, ts, band = 0.6, 2.5, 0.05
    wn = natural_frequency_bound(z, ts, band)
    assert math.exp(-z * wn * ts) == pytest.approx(band, rel=1e-12)


def test_chosen_design_satisfies_its_specs_bounds() -> None:
    # §4.2.4: ξ = 0.87 and ωn = 1.74 rad/s from M_p < 1 % and t_s(2 %) < 3 s (§4.2.1).
    zeta_min = damping_bound(FIRMWARE_SPEC.overshoot)
    assert FIRMWARE_DESIGN.zeta > zeta_min
    wn_min = natural_frequency_bound(
        FIRMWARE_DESIGN.zeta, FIRMWARE_SPEC.settling_time, FIRMWARE_SPEC.band
    )
    assert FIRMWARE_DESIGN.wn > wn_min


def test_chosen_gains_are_045() -> None:
    kp, kd = pd_gains(FIRMWARE_DESIGN.zeta, FIRMWARE_DESIGN.wn)
    assert kp == pytest.approx(0.45, abs=0.005)
    assert kd == pytest.approx(0.45, abs=0.005)
    # Eqs. 18–19 with the thesis' rounded K = 6.7 give the same.
    kp67, kd67 = pd_gains(0.87, 1.74, K=6.7)
    assert (kp67, kd67) == pytest.approx((1.74**2 / 6.7, 2 * 0.87 * 1.74 / 6.7))
    assert kp67 == pytest.approx(0.45, abs=0.005)


def test_default_K_is_the_bench_parameter() -> None:
    k = bench_params("ufpa").K
    assert k == pytest.approx(6.70, abs=0.005)  # Côrte Real (2021) §3.1.4
    assert pd_gains(0.5, 2.0) == pytest.approx(pd_gains(0.5, 2.0, K=k))
    assert pd_gains(0.5, 2.0) != pytest.approx(pd_gains(0.5, 2.0, K=2 * k))


def test_closed_loop_is_about_3_over_s2_3s_3() -> None:
    g = closed_loop_tf(FIRMWARE_DESIGN.Kp, FIRMWARE_DESIGN.Kd)
    num = np.squeeze(g.num[0][0])
    den = np.squeeze(g.den[0][0])
    num, den = num / den[0], den / den[0]
    np.testing.assert_allclose(den, [1.0, 3.0, 3.0], rtol=0.01)
    np.testing.assert_allclose(num, [3.0], rtol=0.01)
    # Unit DC gain, as a servo of position should have.
    assert control.dcgain(g) == pytest.approx(1.0)


def test_closed_loop_from_a_block_diagram() -> None:
    # Fig. 31 built from blocks: X = G_p (Kp (X_r − X) − Kd s X), G_p = K/s².
    k, kp, kd = 6.7, 0.45, 0.45
    s = control.tf("s")
    gp = k / s**2
    inner = control.feedback(gp, kd * s)  # velocity feedback
    expected = control.minreal(control.feedback(kp * inner, 1), verbose=False)
    got = closed_loop_tf(kp, kd, K=k)
    w = np.logspace(-2, 2, 50)
    np.testing.assert_allclose(got(1j * w), expected(1j * w), rtol=1e-9)


def test_chosen_closed_loop_meets_specs() -> None:
    g = closed_loop_tf(FIRMWARE_DESIGN.Kp, FIRMWARE_DESIGN.Kd)
    t = np.linspace(0.0, 10.0, 100_001)
    resp = control.step_response(g, T=t)
    y = np.squeeze(resp.outputs)
    m = step_metrics(t, y, 0.0, 1.0, band=FIRMWARE_SPEC.band)
    assert m.settling_time < FIRMWARE_SPEC.settling_time
    assert m.overshoot < FIRMWARE_SPEC.overshoot


def test_derivative_filter_pole_is_the_mapped_continuous_pole() -> None:
    T, kd, fd = 0.020, FIRMWARE_DESIGN.Kd, FIRMWARE_DESIGN.fd
    # Eq. 24: K_D s / (N K_D s + 1); its pole mapped by z = e^{sT} (§4.1.3).
    cont = control.tf([kd, 0.0], [fd * kd, 1.0])
    (s_pole,) = control.poles(cont)
    assert derivative_filter_pole(T, kd, fd) == pytest.approx(np.exp(s_pole.real * T), rel=1e-12)
    assert 0.0 < derivative_filter_pole(T, kd, fd) < 1.0


def test_derivative_filter_tf_is_the_firmware_recursion() -> None:
    T, kd, fd = 0.020, 0.45, 0.12
    p = derivative_filter_pole(T, kd, fd)
    x = np.sin(np.linspace(0.0, 6.0, 300)) + 0.1 * np.arange(300) * T
    # Firmware line 280: ud[0] = (xp[0] - xp[1]) / fd + kd * ud[1].
    ud = np.zeros_like(x)
    for k in range(1, x.size):
        ud[k] = (x[k] - x[k - 1]) / fd + p * ud[k - 1]
    g = derivative_filter_tf(T, kd, fd)
    assert g.dt == pytest.approx(T)
    resp = control.forced_response(g, T=np.arange(x.size) * T, U=x - x[0])
    np.testing.assert_allclose(np.squeeze(resp.outputs), ud, atol=1e-9)


def _g_mf_step(t: np.ndarray, a: float) -> np.ndarray:
    """Unit step response of a/(s² + a s + a) (underdamped for a < 4), in closed form."""
    wn = math.sqrt(a)
    zeta = a / (2 * wn)
    wd = wn * math.sqrt(1 - zeta**2)
    decay = np.exp(-zeta * wn * t)
    return 1 - decay * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))


def test_theory_response_to_a_step_is_g_mf_in_closed_form() -> None:
    # Kp = Kd, so G_mf = a/(s² + a s + a), a = K Kp ≈ 3 (Eq. 22: 3/(s² + 3s + 3)).
    a = bench_params("ufpa").K * FIRMWARE_DESIGN.Kp
    dt = 0.02
    t = np.arange(501) * dt
    x = theory_response(t, np.full(t.size, 0.175))
    # The zero-order hold is exact for a held reference: the closed form at every sample.
    np.testing.assert_allclose(x, 0.175 * _g_mf_step(t, a), rtol=0, atol=1e-12)
    for instant in (0.5, 1.0, 2.0, 4.0):
        k = round(instant / dt)
        assert x[k] == pytest.approx(0.175 * _g_mf_step(np.array(instant), 3.0), abs=5e-4)
    assert x[0] == 0.0  # from rest: the ball starts in the middle


def test_theory_response_holds_each_reference_sample_until_the_next() -> None:
    # A reference that steps at sample 30 gives the step response 30 samples late; a square
    # wave gives the sum of its steps' responses (G_mf is linear, time-invariant).
    dt = 0.02
    t = np.arange(400) * dt
    step = theory_response(t, np.ones(t.size))
    late = theory_response(t, np.where(np.arange(t.size) >= 30, 1.0, 0.0))
    np.testing.assert_allclose(late[30:], step[:-30], atol=1e-12)
    np.testing.assert_array_equal(late[:31], 0.0)
    square = np.where(np.arange(t.size) < 200, 0.1, -0.1)
    expected = 0.1 * step - 0.2 * np.concatenate([np.zeros(200), step[:200]])
    np.testing.assert_allclose(theory_response(t, square), expected, atol=1e-12)


def test_theory_response_edge_cases() -> None:
    np.testing.assert_array_equal(theory_response(np.array([0.0]), np.array([0.3])), [0.0])
    with pytest.raises(ValueError, match="x_ref"):
        theory_response(np.arange(10) * 0.02, np.ones(9))
    with pytest.raises(ValueError, match="u has shape"):
        sampled_response(g_mf(), np.ones(1), 0.02)
    with pytest.raises(ValueError, match="dt"):
        sampled_response(g_mf(), np.ones(5), 0.0)


def test_theory_frequency_is_g_mf_on_the_imaginary_axis() -> None:
    a = bench_params("ufpa").K * FIRMWARE_DESIGN.Kp
    for period in (2.0, 20.0):
        w = 2 * math.pi / period
        value = a / complex(a - w**2, a * w)
        gain, lag = theory_frequency(period)
        assert gain == pytest.approx(abs(value), rel=1e-12)
        assert lag == pytest.approx(-math.degrees(math.atan2(value.imag, value.real)), rel=1e-12)
    # Slow references pass (unit DC gain, little lag); fast ones are attenuated.
    assert theory_frequency(1000.0)[0] == pytest.approx(1.0, abs=1e-4)
    assert theory_frequency(1.0)[0] < 0.1


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: damping_bound(0.0), "overshoot"),
        (lambda: damping_bound(1.0), "overshoot"),
        (lambda: natural_frequency_bound(1.2, 3.0), "zeta"),
        (lambda: natural_frequency_bound(0.87, -3.0), "settling_time"),
        (lambda: natural_frequency_bound(0.87, 3.0, band=2.0), "band"),
        (lambda: pd_gains(-0.1, 1.0), "zeta"),
        (lambda: pd_gains(0.87, 0.0), "wn"),
        (lambda: pd_gains(0.87, 1.74, K=-6.7), "K"),
        (lambda: closed_loop_tf(0.0, 0.45), "Kp"),
        (lambda: closed_loop_tf(0.45, -0.1), "Kd"),
        (lambda: derivative_filter_pole(0.0, 0.45, 0.12), "T"),
        (lambda: derivative_filter_pole(0.02, 0.45, math.nan), "fd"),
        (lambda: theory_frequency(0.0), "period"),
    ],
)
def test_bad_input_names_the_argument(call: Callable[[], object], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        call()
