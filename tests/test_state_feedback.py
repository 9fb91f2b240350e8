"""Nascimento (2021)'s state-space design reproduced: model, gains (§5.1–5.2), LQR, loops.

Tolerances on the paper's numbers come from the digits it prints: the gains of §5.1–5.2 agree
to half a unit of their last printed digit (they are rounded); the eigenvalues of Tables 2–4
to one unit, because the paper mixes rounding and truncation there (Table 2: −1.429 printed
−1.42; Table 4: −1.017 printed −1.01) and prints one value off by 0.009 (Table 3, R = 1.002:
1.491 printed 1.50).
"""

from __future__ import annotations

import math
import re

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_are
from scipy.optimize import linear_sum_assignment
from scipy.signal import lti, step

from ballbeam_env.metrics import step_metrics
from ballbeam_env.params import bench_params
from controllers.state_feedback import (
    NASCIMENTO_DESIGNS,
    NASCIMENTO_OBSERVER_POLES,
    NASCIMENTO_PRINTED_OBSERVER_GAIN,
    QUANSER_BB01,
    NascimentoDesign,
    NascimentoRow,
    closed_loop,
    design_gain,
    linear_model,
    lqr_gain,
    nascimento_response_table,
    observer_error_settling,
    observer_gain,
    paper_reference_gain,
    place_gain,
    reference_gain,
    simulate_step,
)

PLACE = [d for d in NASCIMENTO_DESIGNS if d.method == "place"]
LQR = [d for d in NASCIMENTO_DESIGNS if d.method == "lqr"]


def printed_tolerance(text: str, units: float = 0.5) -> float:
    """`units` units of the last digit printed in ``text`` ("-0.892" → 0.0005 for 0.5)."""
    mantissa = text.strip().lstrip("+-")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return units * 10.0**-decimals


def printed_complex(text: str) -> tuple[complex, float, float]:
    """A printed eigenvalue ("-1.35+3.27j", "-22.34") and one unit of each part's last digit."""
    m = re.fullmatch(r"([+-]?\d+(?:\.\d+)?)(?:([+-]\d+(?:\.\d+)?)j)?", text.strip())
    assert m is not None, text
    re_text, im_text = m.group(1), m.group(2) or "0"
    value = complex(float(re_text), float(im_text))
    return value, printed_tolerance(re_text, 1.0), printed_tolerance(im_text, 1.0)


def match_eigenvalues(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices pairing a with b so that the total distance is least."""
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    return linear_sum_assignment(cost)


# --- model ----------------------------------------------------------------------------------


def test_quanser_model_is_the_script_model() -> None:
    A, B, C, D = linear_model("quanser")
    # Appendix A: m = 0.064, R = 0.0127, g = 9.81, J = (2/5) m R², K = −m g/(J/R² + m).
    m, r, g = 0.064, 0.0127, 9.81
    j = 0.4 * m * r**2
    a = -m * g / (j / r**2 + m)
    expected = np.array([[0, 1, 0, 0], [0, 0, a, 0], [0, 0, 0, 1], [0, 0, 0, 0]], dtype=float)
    np.testing.assert_allclose(A, expected, rtol=1e-12)
    np.testing.assert_array_equal(B, [[0], [0], [0], [1]])
    np.testing.assert_array_equal(C, [[1, 0, 0, 0]])
    np.testing.assert_array_equal(D, [[0]])
    assert A[1, 2] == pytest.approx(-7.0, abs=0.01)  # Eq. 4.14 prints −7
    assert QUANSER_BB01.inertia == pytest.approx(4.13e-6, rel=1e-3)


def test_quanser_table1_values_are_kept_and_differ() -> None:
    assert QUANSER_BB01.beam_length == 0.4255  # script
    assert QUANSER_BB01.table1_beam_length == 0.4225  # Table 1
    assert QUANSER_BB01.table1_inertia != pytest.approx(QUANSER_BB01.inertia, rel=0.1)


def test_controllability_matrix_is_the_printed_one() -> None:
    A, B, C, _ = linear_model("quanser")
    # §4.1 prints C_M = [B AB A²B A³B] with the −7 entries.
    printed = np.array([[0, 0, 0, -7], [0, 0, -7, 0], [0, 1, 0, 0], [1, 0, 0, 0]], dtype=float)
    np.testing.assert_allclose(control.ctrb(A, B), printed, atol=0.01)
    assert np.linalg.matrix_rank(control.obsv(A, C)) == 4


def test_ufpa_model_uses_the_bench_K_with_the_project_sign() -> None:
    A, B, C, D = linear_model("ufpa")
    k = bench_params("ufpa").K
    assert A[1, 2] == k
    assert A[1, 2] == pytest.approx(6.70, abs=0.005)
    A_q, B_q, C_q, _ = linear_model("quanser")
    mask = np.ones_like(A, dtype=bool)
    mask[1, 2] = False
    np.testing.assert_array_equal(A[mask], A_q[mask])
    np.testing.assert_array_equal(B, B_q)
    np.testing.assert_array_equal(C, C_q)


def test_unknown_preset_is_refused_with_the_allowed_values() -> None:
    with pytest.raises(ValueError, match=r"preset.*'quanser'.*'ufpa'"):
        linear_model("bb02")


# --- pole placement and observer (§5.1, §5.2) ----------------------------------------------


@pytest.mark.parametrize("design", PLACE, ids=lambda d: d.key)
def test_pole_set_gains_match_section_5_2(design: NascimentoDesign) -> None:
    A, B, _, _ = linear_model("quanser")
    K = place_gain(A, B, design.poles)
    assert K.shape == (1, 4)
    for got, printed in zip(K[0], design.printed_gain, strict=True):
        assert got == pytest.approx(float(printed), abs=printed_tolerance(printed))


@pytest.mark.parametrize("design", PLACE, ids=lambda d: d.key)
def test_pole_set_places_the_requested_eigenvalues(design: NascimentoDesign) -> None:
    A, B, _, _ = linear_model("quanser")
    K = place_gain(A, B, design.poles)
    acl = A - B @ K
    np.testing.assert_allclose(np.poly(acl), np.real(np.poly(design.poles)), rtol=1e-9)
    eig = np.linalg.eigvals(acl)
    rows, cols = match_eigenvalues(eig, np.array(design.poles))
    np.testing.assert_allclose(eig[rows], np.array(design.poles)[cols], atol=1e-6)


def test_observer_gain_matches_section_5_1_with_repeated_poles() -> None:
    A, _, C, _ = linear_model("quanser")
    Ke = observer_gain(A, C, NASCIMENTO_OBSERVER_POLES)
    assert Ke.shape == (4, 1)
    for got, printed in zip(Ke[:, 0], NASCIMENTO_PRINTED_OBSERVER_GAIN, strict=True):
        assert got == pytest.approx(float(printed), abs=printed_tolerance(printed))
    # (s + 8)²(s + 10)²: the characteristic polynomial, which a repeated root leaves
    # well conditioned (the eigenvalues themselves are not).
    expected = np.polymul(np.polymul([1, 8], [1, 8]), np.polymul([1, 10], [1, 10]))
    np.testing.assert_allclose(np.poly(A - Ke @ C), expected, rtol=1e-9)


def test_repeated_controller_poles_work_for_a_single_input() -> None:
    A, B, _, _ = linear_model("ufpa")
    K = place_gain(A, B, [-3, -3, -3, -3])
    np.testing.assert_allclose(np.poly(A - B @ K), np.poly([-3, -3, -3, -3]), rtol=1e-9)


def test_repeated_poles_beyond_rank_b_are_refused_for_multi_input() -> None:
    A = np.diag([1.0, 2.0, 3.0])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    K = place_gain(A, B, [-1, -1, -2])  # twice = rank(B): Tits–Yang handles it
    np.testing.assert_allclose(np.poly(A - B @ K), np.poly([-1, -1, -2]), rtol=1e-8)
    with pytest.raises(ValueError, match="rank"):
        place_gain(A, B, [-1, -1, -1])


@given(
    re1=st.floats(0.2, 8.0),
    im1=st.floats(0.0, 5.0),
    re2=st.floats(0.2, 8.0),
    im2=st.floats(0.0, 5.0),
)
@settings(max_examples=30, deadline=None)
def test_placement_holds_for_any_stable_pole_set(
    re1: float, im1: float, re2: float, im2: float
) -> None:
    poles = [complex(-re1, im1), complex(-re1, -im1), complex(-re2, im2), complex(-re2, -im2)]
    for preset in ("quanser", "ufpa"):
        A, B, C, _ = linear_model(preset)
        K = place_gain(A, B, poles)
        # 1e-6: near-repeated poles (hypothesis finds them) make ill-conditioned eigenvalues,
        # computed to ~sqrt(eps) relative; the polynomial's coefficients err ~1e-7 then.
        np.testing.assert_allclose(np.poly(A - B @ K), np.real(np.poly(poles)), rtol=1e-6)
        Ke = observer_gain(A, C, poles)
        np.testing.assert_allclose(np.poly(A - Ke @ C), np.real(np.poly(poles)), rtol=1e-6)


def test_observer_error_converges_within_a_second() -> None:
    # §5.1, Fig. 11: "converges quickly to zero, in a little under 1 s".
    A, _, C, _ = linear_model("quanser")
    Ke = observer_gain(A, C, NASCIMENTO_OBSERVER_POLES)
    assert observer_error_settling(A, C, Ke, [0.05, 0.0, 0.0, 0.0]) < 1.0


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((np.zeros((4, 3)), np.ones((4, 1)), [-1, -2, -3, -4]), "A"),
        ((np.eye(4), np.ones((3, 1)), [-1, -2, -3, -4]), "B"),
        ((None, None, [-1, -2, -3]), "poles"),
        ((None, None, [-1 + 1j, -1 + 1j, -2, -3]), "conjugate"),
        ((None, np.array([[0.0], [0.0], [1.0], [0.0]]), [-1, -2, -3, -4]), "controllable"),
    ],
)
def test_place_gain_bad_input(args: tuple, name: str) -> None:
    A, B, _, _ = linear_model("quanser")
    a, b, p = args
    with pytest.raises(ValueError, match=name):
        place_gain(A if a is None else a, B if b is None else b, p)


def test_observer_gain_bad_input() -> None:
    A, _, C, _ = linear_model("quanser")
    with pytest.raises(ValueError, match="C must"):
        observer_gain(A, np.ones((1, 3)), NASCIMENTO_OBSERVER_POLES)
    with pytest.raises(ValueError, match="observable"):
        observer_gain(A, np.array([[0.0, 0.0, 1.0, 0.0]]), NASCIMENTO_OBSERVER_POLES)


# --- LQR (§5.3, Tables 2–4) ----------------------------------------------------------------


@pytest.mark.parametrize("design", LQR, ids=lambda d: d.key)
def test_lqr_eigenvalues_match_tables_2_to_4(design: NascimentoDesign) -> None:
    A, B, _, _ = linear_model("quanser")
    K, eig = lqr_gain(A, B, np.diag(design.q_diag), design.r)
    printed = [printed_complex(s) for s in design.printed_eigenvalues]
    values = np.array([z for z, _, _ in printed])
    rows, cols = match_eigenvalues(eig, values)
    for i, j in zip(rows, cols, strict=True):
        _, tol_re, tol_im = printed[j]
        assert abs(eig[i].real - values[j].real) <= tol_re + 1e-12, (eig, values)
        assert abs(eig[i].imag - values[j].imag) <= tol_im + 1e-12, (eig, values)
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(np.linalg.eigvals(A - B @ K)))


@pytest.mark.parametrize("design", LQR, ids=lambda d: d.key)
def test_lqr_gain_solves_the_riccati_equation(design: NascimentoDesign) -> None:
    A, B, _, _ = linear_model("quanser")
    Q = np.diag(design.q_diag)
    K, _ = lqr_gain(A, B, Q, design.r)
    # Eqs. 3.54, 3.56 solved independently by SciPy.
    P = solve_continuous_are(A, B, Q, np.array([[design.r]]))
    np.testing.assert_allclose(K, B.T @ P / design.r, rtol=1e-6, atol=1e-9)


def test_lqr_bad_input() -> None:
    A, B, _, _ = linear_model("quanser")
    with pytest.raises(ValueError, match="Q must have shape"):
        lqr_gain(A, B, np.eye(3), 1.0)
    with pytest.raises(ValueError, match="Q must be symmetric"):
        lqr_gain(A, B, np.triu(np.ones((4, 4))), 1.0)
    with pytest.raises(ValueError, match="Q must be positive semi-definite"):
        lqr_gain(A, B, -np.eye(4), 1.0)
    with pytest.raises(ValueError, match="R must be positive definite"):
        lqr_gain(A, B, np.eye(4), 0.0)
    with pytest.raises(ValueError, match="R must have shape"):
        lqr_gain(A, B, np.eye(4), np.eye(2))
    with pytest.raises(ValueError, match="stabilisable"):
        lqr_gain(A, np.array([[0.0], [0.0], [1.0], [0.0]]), np.eye(4), 1.0)
    with pytest.raises(ValueError, match="detectable"):
        lqr_gain(A, B, np.diag([0.0, 0.0, 0.0, 1.0]), 1.0)


# --- reference feed and closed loops --------------------------------------------------------


@pytest.mark.parametrize("design", NASCIMENTO_DESIGNS, ids=lambda d: d.key)
@pytest.mark.parametrize("preset", ["quanser", "ufpa"])
def test_eq_3_26_feed_gives_unit_dc_gain(design: NascimentoDesign, preset: str) -> None:
    A, B, C, _ = linear_model(preset)
    K = design_gain(design, A, B)
    n1 = paper_reference_gain(K)
    assert n1 == pytest.approx(reference_gain(A, B, C, K), rel=1e-9)
    sys = closed_loop(A, B, C, K, n1)
    assert control.dcgain(sys)[0] == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("design", PLACE, ids=lambda d: d.key)
def test_printed_input_vector_of_eqs_5_1_5_3_5_5(design: NascimentoDesign) -> None:
    A, B, _, _ = linear_model("quanser")
    K = place_gain(A, B, design.poles)
    bk1 = (B * paper_reference_gain(K))[:, 0]
    printed = design.printed_gain[0]  # Eq. 5.x prints B K₁ = [0, 0, 0, K₁]
    np.testing.assert_allclose(bk1[:3], 0.0)
    assert bk1[3] == pytest.approx(float(printed), abs=printed_tolerance(printed))


@pytest.mark.parametrize("design", PLACE, ids=lambda d: d.key)
def test_observer_loop_has_separated_poles_and_the_same_step(design: NascimentoDesign) -> None:
    A, B, C, _ = linear_model("quanser")
    K = place_gain(A, B, design.poles)
    Ke = observer_gain(A, C, NASCIMENTO_OBSERVER_POLES)
    n1 = paper_reference_gain(K)
    with_obs = closed_loop(A, B, C, K, n1, Ke=Ke)
    # Eq. 3.39: the poles of the loop are those of A − BK and of A − Ke C.
    expected = np.polymul(np.real(np.poly(design.poles)), np.poly(NASCIMENTO_OBSERVER_POLES))
    np.testing.assert_allclose(np.poly(with_obs.A), expected, rtol=1e-7)
    # From rest the estimation error is never excited: the same response.
    a = simulate_step(closed_loop(A, B, C, K, n1), t_end=10.0, dt=0.01)
    b = simulate_step(with_obs, t_end=10.0, dt=0.01)
    np.testing.assert_allclose(b.y, a.y, atol=1e-9)
    np.testing.assert_allclose(b.u, a.u, atol=1e-7)


def test_closed_loop_on_a_mismatched_plant() -> None:
    """``plant=(Ap, Bp)``: the plant's rows use Ap, Bp, the observer keeps the model; the
    model itself as the plant is the default loop, and the true-state loop's poles are those
    of Ap − Bp K."""
    A, B, C, _ = linear_model("quanser")
    K = design_gain(PLACE[-1], A, B)
    Ke = observer_gain(A, C, NASCIMENTO_OBSERVER_POLES)
    n1 = paper_reference_gain(K)
    Ap = A.copy()
    Ap[1, 2] = -6.4
    Bp = np.array([[0.0], [0.03], [0.0], [1.0]])
    for gain in (None, Ke):
        same = closed_loop(A, B, C, K, n1, gain, plant=(A, B))
        default = closed_loop(A, B, C, K, n1, gain)
        for m in ("A", "B", "C", "D"):
            np.testing.assert_array_equal(getattr(same, m), getattr(default, m))
    true_state = closed_loop(A, B, C, K, n1, plant=(Ap, Bp))
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(true_state.A)),
        np.sort_complex(np.linalg.eigvals(Ap - Bp @ K.reshape(1, -1))),
        rtol=1e-12,
    )
    observed = closed_loop(A, B, C, K, n1, Ke, plant=(Ap, Bp))
    np.testing.assert_array_equal(observed.A[:4, :4], Ap)
    np.testing.assert_array_equal(observed.A[:4, 4:], -Bp @ K.reshape(1, -1))
    np.testing.assert_array_equal(observed.A[4:, 4:], A - B @ K.reshape(1, -1) - Ke @ C)
    np.testing.assert_array_equal(observed.B[4:], B * n1)
    # A mismatch leaves the estimate's error excited: the loop differs from the true-state one.
    a = simulate_step(true_state, t_end=5.0, dt=0.01)
    b = simulate_step(observed, t_end=5.0, dt=0.01)
    assert np.max(np.abs(b.y - a.y)) > 1e-4
    with pytest.raises(ValueError, match="closed_loop's plant"):
        closed_loop(A, B, C, K, n1, plant=(Ap[:3, :3], Bp))


@pytest.mark.parametrize("design", NASCIMENTO_DESIGNS, ids=lambda d: d.key)
def test_simulation_matches_an_independent_transfer_function(design: NascimentoDesign) -> None:
    # With Eq. 3.26's feed the loop is p(0)/p(s), p the closed-loop characteristic polynomial:
    # r'''' + K₄r''' + K₃r'' + aK₂ṙ + aK₁r = aK₁r_ref. SciPy's lsim of that polynomial is a
    # route that shares nothing with the code under test but the gains.
    A, B, C, _ = linear_model("quanser")
    K = design_gain(design, A, B)
    a = A[1, 2]
    k1, k2, k3, k4 = K[0]
    den = [1.0, k4, k3, a * k2, a * k1]
    t = np.arange(0.0, 12.0, 1e-3)
    _, y_ref = step(lti([a * k1], den), T=t)
    sim = simulate_step(closed_loop(A, B, C, K, paper_reference_gain(K)), t_end=13.0, t_step=1.0)
    np.testing.assert_allclose(sim.y[sim.t >= 1.0][: t.size], y_ref, atol=1e-6)


@pytest.fixture(scope="module")
def table() -> list[NascimentoRow]:
    """The response table with the paper's defaults (step at 1 s), computed once."""
    return nascimento_response_table()


def test_butterworth_overshoot_of_the_q1_rows(table: list[NascimentoRow]) -> None:
    # For r'''' = a u with Q = diag(1, 0, 0, 0) the LQR poles are a 4th-order Butterworth
    # pattern (Table 2's ±22.5°/±67.5° pairs), so all three rows overshoot the same ≈ 10.8 %.
    t = np.linspace(0.0, 20.0, 200_001)
    _, y = step(lti([1.0], np.real(np.poly(np.exp(1j * np.pi * (2 * np.arange(4) + 5) / 8)))), T=t)
    butterworth_mp = y.max() - 1.0
    rows = {r.key: r for r in table}
    for key in ("lqr-Q1-R0.002", "lqr-Q1-R1.002", "lqr-Q1-R1.502"):
        assert rows[key].overshoot == pytest.approx(butterworth_mp, abs=1e-4)


def test_response_table_is_complete_and_shifts_with_the_step_time(
    table: list[NascimentoRow],
) -> None:
    rows = table
    assert len(rows) == len(NASCIMENTO_DESIGNS) + len(PLACE)  # pole sets twice: with the observer
    assert {r.key for r in rows if not r.observer} == {d.key for d in NASCIMENTO_DESIGNS}
    rows0 = nascimento_response_table(t_step=0.0, t_end=19.0, with_observer=False)
    for r0 in rows0:
        r1 = next(r for r in rows if r.key == r0.key)
        assert r1.settling_time_2 == pytest.approx(r0.settling_time_2, abs=1e-6)
        assert r1.settling_on_axis == pytest.approx(r0.settling_time_2 + 1.0, abs=1e-6)
        assert r1.overshoot == pytest.approx(r0.overshoot, abs=1e-9)
        assert r1.settling_time_5 <= r1.settling_time_2
        assert math.isfinite(r1.settling_time_2)


def test_first_pole_set_reproduces_the_papers_reading(table: list[NascimentoRow]) -> None:
    # §5.2, Fig. 14: overshoot "around 28 %", settling "around 9 s" on a plot stepped at 1 s.
    row = next(r for r in table if r.key == "place-1")
    assert row.overshoot == pytest.approx(0.28, abs=0.01)
    assert row.settling_on_axis == pytest.approx(9.0, abs=0.25)


def test_step_metrics_of_a_table_row_from_the_simulation(table: list[NascimentoRow]) -> None:
    A, B, C, _ = linear_model("quanser")
    design = PLACE[0]
    K = place_gain(A, B, design.poles)
    sim = simulate_step(closed_loop(A, B, C, K, paper_reference_gain(K)), amplitude=0.2)
    m = step_metrics(sim.t, sim.y, 0.0, 0.2, t0=sim.t_step)
    row = next(r for r in table if r.key == design.key)
    assert m.overshoot == pytest.approx(row.overshoot, abs=1e-9)  # amplitude-free
    assert m.settling_time == pytest.approx(row.settling_time_2, abs=1e-9)
