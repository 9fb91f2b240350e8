"""The classical controllers on ``BallBeam-v0``: Côrte Real (2021)'s square test, the designs.

- Closed loop: Côrte Real (2021) §5.2's square test (period 20 s, amplitude 175 mm) on the full
  bench for 60 s: ``pd``, ``place`` and ``lqr`` (the sources' tunings, and the bench retuning)
  keep the ball on
  the beam and track it about as well as their own linear design promises.
- The gains and eigenvalues the bench controllers use are what the design functions give
  (python-control), and in the limit of a fast servo and fine sampling the LQR's mapping of
  Nascimento (2021)'s weights gives Nascimento (2021)'s own eigenvalues.
- The estimators converge on a held beam.
- Bad input raises ``ValueError`` naming the parameter.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import control
import gymnasium
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_apps.reports.closed_loop import held_beam_errors, run_square
from controllers import make_controller
from controllers.state_feedback import (
    NASCIMENTO_DESIGNS,
    NASCIMENTO_OBSERVER_POLES,
    TUNINGS,
    BenchStateFeedback,
    bench_model,
    design_model,
    dlqr_gain,
    linear_model,
    lqr_gain,
    observer_gain,
    observer_model,
    place_gain,
    servo_time_constant,
)

AMPLITUDE, PERIOD = 0.175, 20.0  # Côrte Real (2021) §5.2, Fig. 42
SQUARE = {"reference": "square", "reference_kwargs": {"amplitude": AMPLITUDE, "period": PERIOD}}
DURATION = 60.0
STEP = 2.0 * AMPLITUDE  # every set-point change of the square wave, m

PAPER_PLACE_POLES = (-4.5 + 1j, -4.5 - 1j, -6 + 2j, -6 - 2j)  # Nascimento (2021) §5.2, third set
PAPER_Q, PAPER_R = (1.0, 0.0, 1.0, 0.0), 0.002  # Nascimento (2021) Table 3, first row

CASES = [
    ("pd", {}),
    ("place", {}),
    ("lqr", {}),
    ("place", {"tuning": "bench"}),
    ("lqr", {"tuning": "bench"}),
    ("lqr", {"tuning": "fast"}),
]
_RUNS: dict[tuple[str, str, int, str], dict[str, Any]] = {}
_PLANT = gymnasium.make("BallBeam-v0").unwrapped  # the full bench: frame and sensed travel


def _square_run(
    name: str, kwargs: dict[str, Any], seed: int = 0, env_kwargs: dict[str, Any] | None = None
) -> dict[str, Any]:
    """One 60 s square test, on the full bench unless ``env_kwargs`` say otherwise, stopped at a
    lost ball (cached: several tests read the same run)."""
    env_kwargs = env_kwargs or {}
    key = (name, repr(sorted(kwargs.items())), seed, repr(sorted(env_kwargs.items())))
    if key in _RUNS:
        return _RUNS[key]
    r = run_square(
        name, duration=DURATION, seed=seed, env_kwargs=env_kwargs, max_restarts=0, **kwargs
    )
    run = {
        "t": r.t,
        "x": r.x,
        "x_ref": r.x_ref,
        "x_design": r.x_design,
        "ended": r.terminations[0] if r.losses else None,
        "n": int(round(DURATION / _PLANT.dt)),
        "travel": _PLANT.physics.params.sensed_travel,
    }
    _RUNS[key] = run
    return run


def _ids(case: tuple[str, dict[str, Any]]) -> str:
    name, kw = case
    return f"{name}-{kw.get('tuning', 'paper')}"


# --------------------------------------------------------------------------------------------
# Côrte Real (2021)'s square test
# --------------------------------------------------------------------------------------------


def _holds(x_ref: np.ndarray, min_frames: int = 50) -> list[slice]:
    """The frames of each hold of the square wave (at least ``min_frames`` long).

    The 60 s run ends one frame into a seventh hold (the reference at t = 60 s), dropped here.
    """
    changes = (np.nonzero(np.diff(x_ref))[0] + 1).tolist()
    bounds = [0, *changes, x_ref.size]
    return [
        slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b - a >= min_frames
    ]


def test_square_test_is_corte_reals() -> None:
    """The environment's ``"square"`` with these kwargs is Fig. 42's: ±175 mm, 20 s."""
    run = _square_run("pd", {})
    dt = float(np.median(np.diff(run["t"])))
    holds = _holds(run["x_ref"])
    assert len(holds) == 6  # 60 s: six holds, five changes of 350 mm
    for k, hold in enumerate(holds):
        values = run["x_ref"][hold]
        assert np.all(values == (AMPLITUDE if k % 2 == 0 else -AMPLITUDE))
        if 0 < k < len(holds) - 1:
            # 10 s; the switch may fall a frame early or late (the clock is a float sum of
            # 2 ms physics steps and the wave switches exactly on the frame boundary).
            assert (hold.stop - hold.start) * dt == pytest.approx(PERIOD / 2, abs=1.01 * dt)


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_square_keeps_the_ball_on_the_beam(case: tuple[str, dict[str, Any]]) -> None:
    """60 s of Côrte Real (2021)'s square test on the full bench: the episode never ends early."""
    run = _square_run(*case)
    assert run["ended"] is None, f"episode ended: {run['ended']}"
    assert run["x"].size == run["n"]
    assert np.max(np.abs(run["x"])) < run["travel"]


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_square_tracks_like_its_design(case: tuple[str, dict[str, Any]]) -> None:
    """Mean |e| within 1.5× the controller's own linear design on the same test.

    The design (``linear_response``: Côrte Real (2021)'s G_mf for ``pd``, the sampled design model
    with a
    perfect estimate for ``place``/``lqr``) has no sensor delay, quantisation, gear play or
    dead band; on the simulated bench these cost 1–34 % more error (IAE 1.02–1.34 × the
    design's over seeds 0–2, ``scripts/closed_loop_report.py``), so 1.5× leaves room without
    letting a controller that merely survives pass. The design itself is well below the step:
    its mean |e| over a 10 s hold is about its step IAE / 10 s, 0.07–0.10 of the 350 mm step.
    """
    run = _square_run(*case)
    e = np.abs(run["x"] - run["x_ref"])
    e_design = np.abs(run["x_design"] - run["x_ref"])
    assert np.mean(e_design) < 0.15 * STEP
    assert np.mean(e) <= 1.5 * np.mean(e_design)


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_square_settles_on_every_hold(case: tuple[str, dict[str, Any]]) -> None:
    """In the second half of each 10 s hold the ball stays within 5 % of the step (17.5 mm).

    5 % is the wide end of Nascimento (2021)'s settling band ("2 % to 5 %", §5.2). Every design
    settles
    into it within 3.5 s of a change (measured: pd 3.2–3.7 s, the others 1.4–3.6 s); what is
    left after 5 s is the limit cycle that dead band, gear play and 2.7 mm sensor codes
    allow (measured ≤ 12.3 mm for pd, ≤ 7 mm for the others).
    """
    run = _square_run(*case)
    e = np.abs(run["x"] - run["x_ref"])
    dt = float(np.median(np.diff(run["t"])))
    for k, hold in enumerate(_holds(run["x_ref"])):
        late = slice(hold.start + int(round(5.0 / dt)), hold.stop)
        assert np.max(e[late]) <= 0.05 * STEP, f"hold {k}: max |e| = {np.max(e[late]):.4f} m"


# --------------------------------------------------------------------------------------------
# The gains are the design functions'
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def env() -> gymnasium.Env:
    return gymnasium.make("BallBeam-v0", **SQUARE)


def test_paper_tuning_is_nascimentos() -> None:
    """Defaults: Nascimento (2021) §5.2's third pole set, Table 3's first row, §5.1's observer
    poles."""
    paper = TUNINGS["paper"]
    assert np.allclose(np.sort_complex(paper.poles), np.sort_complex(PAPER_PLACE_POLES))
    assert paper.q_diag == PAPER_Q and paper.r == PAPER_R
    assert paper.observer_poles == (-8.0, -8.0, -10.0, -10.0) == NASCIMENTO_OBSERVER_POLES
    assert paper.estimator == "observer"
    bench = TUNINGS["bench"]  # the retuning: Table 2's first row and a Kalman filter
    assert bench.q_diag == (1.0, 0.0, 0.0, 0.0) and bench.r == 0.002
    assert bench.estimator == "kalman"


def test_model_comes_from_the_plant(env: gymnasium.Env) -> None:
    """K, T, the servo's speed and lag, the clamps: read from the environment."""
    plant = env.unwrapped
    m = bench_model(env)
    assert m.K == plant.physics.params.K
    assert m.T == plant.dt
    assert m.rate_max == plant.servo.params.speed
    beam_inertia = float(plant.physics.model.body("beam").inertia.max())
    assert (m.tau, m.accel_max) == servo_time_constant(plant.servo.params, beam_inertia)
    assert m.delay == 3  # one frame sampling-to-pulse, 37 ms of sensor latency
    # A slower servo changes the model and the gains.
    slow = plant.servo.params.replace(speed_deg_per_s=0.5 * plant.servo.params.speed_deg_per_s)
    env_slow = gymnasium.make("BallBeam-v0", servo_params=slow, **SQUARE)
    m_slow = bench_model(env_slow)
    assert m_slow.rate_max == pytest.approx(0.5 * m.rate_max)
    assert m_slow.tau == pytest.approx(0.5 * m.tau)  # τ = ω_max / a_max
    k_fast = make_controller("place", env).K
    k_slow = make_controller("place", env_slow).K
    assert not np.allclose(k_fast, k_slow)
    # The reading's age follows the sensors and the observation.
    assert bench_model(gymnasium.make("BallBeam-v0", sensor="ideal")).delay == 1
    assert bench_model(gymnasium.make("BallBeam-v0", obs_mode="state")).delay == 0


def test_place_gain_is_control_place(env: gymnasium.Env) -> None:
    ctrl = make_controller("place", env)
    assert isinstance(ctrl, BenchStateFeedback)
    m = bench_model(env)
    Phi, Gamma = design_model(m)  # noqa: N806
    assert np.array_equal(ctrl.Phi, Phi) and np.array_equal(ctrl.Gamma, Gamma)
    requested = np.append(np.exp(np.asarray(PAPER_PLACE_POLES) * m.T), math.exp(-m.T / m.tau))
    assert np.allclose(np.sort_complex(ctrl.requested_poles), np.sort_complex(requested))
    assert np.allclose(ctrl.K, place_gain(Phi, Gamma, requested), rtol=1e-12, atol=0.0)
    K_ref = np.asarray(control.place(Phi, Gamma, requested))  # noqa: N806
    assert np.allclose(ctrl.K, K_ref, rtol=1e-8)
    assert np.allclose(np.poly(ctrl.closed_loop_eigenvalues), np.poly(requested), atol=1e-9)


@pytest.mark.parametrize("tuning", ["paper", "bench"])
def test_lqr_gain_is_control_dlqr(env: gymnasium.Env, tuning: str) -> None:
    ctrl = make_controller("lqr", env, tuning=tuning)
    t = TUNINGS[tuning]
    q = t.q_diag
    Q = np.diag([q[0], q[1], q[2], 0.0, q[3]])  # (x, ξ, θ_s, θ_c, ω_c)  # noqa: N806
    K, eig = dlqr_gain(ctrl.Phi, ctrl.Gamma, Q, t.r)  # noqa: N806
    assert np.array_equal(ctrl.Q, Q) and ctrl.R == t.r
    assert np.allclose(ctrl.K, K, rtol=1e-12, atol=0.0)
    K_ref, _, _ = control.dlqr(ctrl.Phi, ctrl.Gamma, Q, np.array([[t.r]]))  # noqa: N806
    assert np.allclose(ctrl.K, K_ref, rtol=1e-9)
    assert np.allclose(np.sort_complex(ctrl.closed_loop_eigenvalues), np.sort_complex(eig))
    assert np.all(np.abs(eig) < 1.0)


@pytest.mark.parametrize(
    "design", [d for d in NASCIMENTO_DESIGNS if d.method == "lqr"], ids=lambda d: d.key
)
def test_lqr_weights_map_onto_nascimentos_chain(env: gymnasium.Env, design: Any) -> None:
    """With a fast servo, fine sampling and no κ or droop, the bench's LQR is Nascimento (2021)'s.

    Nascimento (2021)'s (r, ṙ, α, α̇) weights sit on (x, ξ, θ_s, ω_c): as τ, T → 0 the design
    model
    becomes Nascimento (2021)'s chain of integrators plus one fast servo mode, and the four slow
    closed-loop poles (ln z / T) must be the continuous LQR's on the bench's K.
    """
    T = 1e-3  # noqa: N806
    m = dataclasses.replace(bench_model(env), T=T, tau=T / 5, kappa=0.0, droop=0.0)
    Phi, Gamma = design_model(m)  # noqa: N806
    q = design.q_diag
    _, eig = dlqr_gain(Phi, Gamma, np.diag([q[0], q[1], q[2], 0.0, q[3]]), design.r)
    s = np.log(eig.astype(complex)) / T
    slow = np.sort_complex(s[np.argsort(np.abs(s))[:4]])
    A, B, _, _ = linear_model("ufpa")  # noqa: N806
    _, eig_c = lqr_gain(A, B, np.diag(q), design.r)
    assert np.allclose(slow, np.sort_complex(eig_c), rtol=5e-3, atol=1e-3)


@pytest.mark.parametrize("obs_mode", ["sensor", "state"])
def test_observer_gain_places_nascimentos_poles(obs_mode: str) -> None:
    env = gymnasium.make("BallBeam-v0", obs_mode=obs_mode)
    ctrl = make_controller("place", env)
    m = ctrl.model
    Phi_a, _, C_a = observer_model(m)  # noqa: N806
    n_delay = Phi_a.shape[0] - 4
    z_obs = np.concatenate([np.exp(np.asarray(NASCIMENTO_OBSERVER_POLES) * m.T), np.zeros(n_delay)])
    assert np.allclose(ctrl.requested_observer_poles, z_obs)
    C_err = C_a @ Phi_a if m.delay == 0 else C_a  # current vs prediction form  # noqa: N806
    assert np.allclose(ctrl.L, observer_gain(Phi_a, C_err, z_obs), rtol=1e-12, atol=0.0)
    # The repeated poles are placed (Ackermann): compare characteristic polynomials, which
    # are well conditioned where repeated roots are not.
    assert np.allclose(np.poly(ctrl.observer_eigenvalues), np.poly(z_obs), atol=1e-9)


def test_kalman_gain_is_control_dlqe(env: gymnasium.Env) -> None:
    ctrl = make_controller("place", env, tuning="bench")
    assert ctrl.estimator == "kalman"
    s_y, s_v, s_th, s_d = ctrl.kalman_sigma
    n = ctrl.Phi_a.shape[0]
    G = np.zeros((n, 3))  # noqa: N806
    G[1, 0] = G[2, 1] = G[3, 2] = 1.0
    L, _, E = control.dlqe(  # noqa: N806
        ctrl.Phi_a, G, ctrl.C_a, np.diag([s_v**2, s_th**2, s_d**2]), np.array([[s_y**2]])
    )
    assert np.allclose(ctrl.L, L, rtol=1e-12, atol=0.0)
    assert np.allclose(np.poly(ctrl.observer_eigenvalues), np.poly(E), atol=1e-9)
    assert np.all(np.abs(E) < 1.0)


# --------------------------------------------------------------------------------------------
# The estimators converge on a held beam
# --------------------------------------------------------------------------------------------


def _held_beam(sensor: str, tuning: str, tilt_deg: float, start_frame: int, seed: int = 0):
    """Hold the beam at ``tilt_deg`` with the ball from −180 mm; estimate from ``start_frame``
    (:func:`~ballbeam_apps.reports.closed_loop.held_beam_errors`: the ideal servo holds the
    angle, the estimator starts with the ball already rolling, i.e. with a velocity error)."""
    run = held_beam_errors(sensor, tuning, tilt_deg, start_frame, seed=seed, frames=200)
    return run.x_error, run.v_error, run.offset


@pytest.mark.parametrize("tuning", ["paper", "bench"])
def test_estimator_converges_on_exact_readings(tuning: str) -> None:
    """Exact readings (``sensor="ideal"``): the error dies out as the error map says.

    Nascimento (2021)'s observer (−8, −8, −10, −10 /s) or the Kalman filter starts 0.12 m/s wrong
    (the
    ball rolls at 2°); 1 s later (50 frames) the velocity error is below 5 % of that and the
    position error below 1 mm; what is left is model error (the ball's rolling resistance,
    the centripetal term), which the offset δ̂ takes, within 0.15°.
    """
    ex, ev, delta = _held_beam("ideal", tuning, 2.0, start_frame=30)
    assert ex.size > 60  # the ball is still on the beam 1.2 s later
    assert abs(ev[0]) > 0.1
    late = slice(50, 60)
    assert np.max(np.abs(ev[late])) < 0.05 * abs(ev[0])
    assert np.max(np.abs(ex[late])) < 1e-3
    assert np.max(np.abs(delta[late])) < math.radians(0.15)


@pytest.mark.parametrize("seed", [0, 1])
def test_observer_converges_on_the_sharp_sensors(seed: int) -> None:
    """Sharp readings (38 ms sample-and-hold, 57 ms old, 2.7 mm codes), the paper's observer.

    Beam held at 1° (the ball crosses the centre, where the sensors hand over): over the last
    second the position estimate is within 5 mm RMS (two codes) and the velocity within
    30 mm/s RMS (measured 3 mm and 12–14 mm/s), from a start 0.04 m/s wrong.
    """
    ex, ev, _ = _held_beam("sharp", "paper", 1.0, start_frame=25, seed=seed)
    assert ex.size > 100
    assert abs(ev[0]) > 0.03
    last = slice(-50, None)
    assert np.sqrt(np.mean(ex[last] ** 2)) < 5e-3
    assert np.sqrt(np.mean(ev[last] ** 2)) < 0.03


# --------------------------------------------------------------------------------------------
# The reference model (tuning="fast")
# --------------------------------------------------------------------------------------------


def test_fast_tuning_is_the_bench_estimator_with_a_reference_model(env: gymnasium.Env) -> None:
    """``fast``: the bench's Kalman filter and R, a heavier Q, and a reference model whose gain
    places Φ − Γ K_ref at e^{pT} for the requested poles and the servo's own e^{−T/τ}."""
    fast, bench = TUNINGS["fast"], TUNINGS["bench"]
    assert fast.estimator == bench.estimator == "kalman" and fast.r == bench.r
    assert fast.reference_poles is not None and bench.reference_poles is None
    ctrl = make_controller("lqr", env, tuning="fast")
    m = bench_model(env)
    requested = np.append(np.exp(np.asarray(fast.reference_poles) * m.T), math.exp(-m.T / m.tau))
    assert np.allclose(ctrl.K_ref, place_gain(ctrl.Phi, ctrl.Gamma, requested), rtol=1e-12)
    eig = np.linalg.eigvals(ctrl.Phi - ctrl.Gamma @ ctrl.K_ref)
    assert np.allclose(np.poly(eig), np.poly(requested), atol=1e-9)
    assert ctrl.reference_angle == pytest.approx(math.radians(fast.reference_angle_deg))
    # The feedback tracking the model is still the LQR of the tuning's weights.
    Q = np.diag([*fast.q_diag[:3], 0.0, fast.q_diag[3]])  # noqa: N806
    assert np.allclose(ctrl.K, dlqr_gain(ctrl.Phi, ctrl.Gamma, Q, fast.r)[0], rtol=1e-9)
    # The registered names of the retunings: the same controllers, keyword arguments still apply.
    named = make_controller("lqr_fast", env)
    assert (named.method, named.tuning) == ("lqr", "fast") and np.array_equal(named.K, ctrl.K)
    assert make_controller("lqr_bench", env).tuning == "bench"
    assert make_controller("lqr_fast", env, tuning="bench").K_ref is None
    # No reference model: no K_ref, and reference_poles alone adds one to any tuning.
    assert make_controller("lqr", env, tuning="bench").K_ref is None
    assert make_controller("place", env, reference_poles=[-9, -10, -11, -12]).K_ref is not None


def test_reference_model_transfers_in_about_a_second(env: gymnasium.Env) -> None:
    """The model's own 350 mm step (what perfect tracking gives, ``linear_response``).

    Under its ±12° clamp the ball accelerates at most K sin 12° (1.39 m/s² on this bench), so
    even without braking it needs √(2 · 0.98 · 0.35 m / 1.39 m/s²) = 0.70 s to cover 98 % of
    the step; the model settles (2 %) within 1.1 s (measured 0.97 s) with its overshoot inside
    the 2 % band (the clamp's wind-up: 1.7 %), where the feedback's own design (the bench LQR
    without the model) takes 2.8 s.
    """
    from ballbeam_env.metrics import step_metrics

    n = 250
    r = np.full(n, AMPLITUDE)
    t = np.r_[0.0, 0.02 * np.arange(1, n + 1)]
    fast = make_controller("lqr", env, tuning="fast").linear_response(r, -AMPLITUDE)
    slow = make_controller("lqr", env, tuning="bench").linear_response(r, -AMPLITUDE)
    m_fast = step_metrics(t, np.r_[-AMPLITUDE, fast], y0=-AMPLITUDE, y_final=AMPLITUDE)
    m_slow = step_metrics(t, np.r_[-AMPLITUDE, slow], y0=-AMPLITUDE, y_final=AMPLITUDE)
    K = bench_model(env).K  # noqa: N806
    no_braking = math.sqrt(2.0 * 0.98 * STEP / (K * math.sin(math.radians(12.0))))
    assert no_braking < m_fast.settling_time <= 1.1
    assert m_fast.overshoot < 0.02
    assert m_slow.settling_time > 2.0 * m_fast.settling_time


def _change_metrics(run: dict[str, Any], band: float) -> list[Any]:
    """``step_metrics`` of each 350 mm change of a square run, over the 5 s after it (the
    change at 60 s, one frame before the end, is left out)."""
    from ballbeam_env.metrics import step_metrics

    t, x, x_ref = run["t"], run["x"], run["x_ref"]
    changes = [k for k in np.nonzero(np.diff(x_ref))[0] if k + 250 <= x.size]
    assert len(changes) == 5
    out = []
    for k in changes:
        seg = slice(k, k + 250)
        y0, y1 = float(x_ref[k]), float(x_ref[k + 1])
        out.append(step_metrics(t[seg], x[seg], y0=y0, y_final=y1, band=band, t0=float(t[k])))
    return out


def test_fast_tuning_transfers_faster_on_the_bench() -> None:
    """On the full bench the model is tracked: every 350 mm change of the square test enters
    the 5 % band within 1.5 s (measured 1.02–1.35 s over seeds 0–2; the bench tuning:
    1.34–1.54 s),
    and the mean |e| is below the bench tuning's."""
    fast, bench = _square_run("lqr", {"tuning": "fast"}), _square_run("lqr", {"tuning": "bench"})
    for m in _change_metrics(fast, band=0.05):
        assert m.settling_time <= 1.5, m
    e_fast = np.mean(np.abs(fast["x"] - fast["x_ref"]))
    e_bench = np.mean(np.abs(bench["x"] - bench["x_ref"]))
    assert e_fast < e_bench


def test_fast_tuning_settles_within_the_band_when_handed_the_true_state() -> None:
    """With every servo flaw on but the true state observed (``obs_mode="state"``), the fast
    tuning settles every 350 mm change within 2 % in 1.35 s with under 1 % overshoot (measured
    1.25–1.30 s, 0.4 %): the design and the servo allow it; the full bench's Sharp readings
    cost the rest (docs/controllers.md, ``closed_loop_report.py --settling``)."""
    run = _square_run("lqr_fast", {}, env_kwargs={"obs_mode": "state"})
    assert run["ended"] is None, f"episode ended: {run['ended']}"
    for m in _change_metrics(run, band=0.02):
        assert m.settling_time <= 1.35 and m.overshoot < 0.01, m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_tuning_settles_the_square_test_on_the_full_bench(seed: int) -> None:
    """On the full bench every 350 mm change settles within 2 % in 1.6 s with under 2.5 %
    overshoot (measured over reset seeds 0-2: 1.25-1.49 s, at most 1.9 %; over seeds 0-9, 48 of
    50 changes within 1.5 s, worst 1.69 s). Before the dead-band threshold and the reading
    clocks (docs/controllers.md): 1.30-2.74 s, up to 4.8 %."""
    run = _square_run("lqr_fast", {}, seed=seed)
    assert run["ended"] is None, f"episode ended: {run['ended']}"
    for m in _change_metrics(run, band=0.02):
        assert m.settling_time <= 1.6 and m.overshoot < 0.025, m


@pytest.mark.parametrize(("fraction", "pushed"), [(0.5, False), (0.1, True)])
def test_deadband_push_fraction_sets_the_smallest_correction_sent_past_the_band(
    env: gymnasium.Env, fraction: float, pushed: bool
) -> None:
    """A correction of 1 µs (a quarter of the 4 µs half band) is pushed past the band, to the
    held pulse + 4.5 µs, only when it exceeds the fraction of the half band; otherwise it is
    sent as it is and the servo ignores it."""
    ctrl = make_controller("lqr_fast", env, deadband_push_fraction=fraction)
    servo = env.unwrapped.servo.params
    held_us = servo.level_pulse_us
    theta = math.radians(1.0 / servo.us_per_deg)  # +1 µs
    sent = ctrl._deadband_compensate(theta)
    expected_us = held_us + 0.5 * servo.deadband_us + servo.tick_us if pushed else held_us + 1.0
    assert ctrl._pulse_us(sent) == pytest.approx(expected_us, abs=1e-6)


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "kwargs", "named"),
    [
        ("place", {"tuning": "quick"}, "tuning"),
        ("lqr", {"tuning": None}, "tuning"),
        ("place", {"estimator": "ukf"}, "estimator"),
        ("place", {"foo": 1}, "foo"),
        ("lqr", {"gain": 2.0}, "gain"),
        ("place", {"poles": [-1, -2, -3]}, "poles"),
        ("place", {"poles": [-1, -2, 3, -4]}, "poles"),
        ("place", {"poles": "fast"}, "poles"),
        ("place", {"poles": [-1 + 1j, -1 + 1j, -2, -3]}, "poles"),
        ("place", {"Q": [1, 0, 1, 0]}, "Q"),
        ("lqr", {"poles": PAPER_PLACE_POLES}, "poles"),
        ("lqr", {"Q": [1, 0, 1]}, "Q"),
        ("lqr", {"Q": [1, -1, 0, 0]}, "Q"),
        ("lqr", {"Q": [0, 0, 0, 0]}, "Q"),
        ("lqr", {"R": 0.0}, "R"),
        ("lqr", {"R": "big"}, "R"),
        ("place", {"observer_poles": [-8, -8, -10]}, "observer_poles"),
        ("place", {"observer_poles": [-8, -8, -10, 10]}, "observer_poles"),
        ("place", {"estimator": "kalman", "observer_poles": [-8] * 4}, "observer_poles"),
        ("place", {"kalman_sigma": [1e-3] * 4}, "kalman_sigma"),
        ("place", {"tuning": "bench", "kalman_sigma": [1e-3, 0.1, 0.0, 1e-3]}, "kalman_sigma"),
        ("lqr", {"reference_angle_deg": 10.0}, "reference_angle_deg"),
        ("lqr", {"tuning": "fast", "reference_angle_deg": 16.0}, "reference_angle_deg"),
        ("lqr", {"tuning": "fast", "reference_angle_deg": 0.0}, "reference_angle_deg"),
        ("lqr", {"reference_poles": [-10, -11, -12]}, "reference_poles"),
        ("lqr", {"deadband_push_fraction": 0.0}, "deadband_push_fraction"),
        ("lqr", {"deadband_push_fraction": 1.5}, "deadband_push_fraction"),
        ("place", {"deadband_push_fraction": "small"}, "deadband_push_fraction"),
        ("place", {"reference_poles": [-10, 11, -12, -13]}, "reference_poles"),
        ("pd", {"foo": 1.0}, "foo"),
        ("pd", {"wave": 1}, "wave"),
        ("pd", {"Kp": 50.0}, "Kp"),
        ("pd", {"d": 0}, "d"),
        ("ppd", {}, "controller"),
    ],
)
def test_bad_input_names_the_parameter(
    env: gymnasium.Env, name: str, kwargs: dict[str, Any], named: str
) -> None:
    with pytest.raises(ValueError, match=named):
        make_controller(name, env, **kwargs)


@pytest.mark.parametrize("name", ["pd", "place", "lqr"])
def test_unmodelled_bench_is_refused(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A bench the controller has no model of is refused by name, not half-driven."""
    env = gymnasium.make("BallBeam-v0")
    physics = env.unwrapped.physics
    other = dataclasses.replace(physics.params, name="elsewhere", servo_model="other")
    monkeypatch.setattr(physics, "params", other)
    with pytest.raises(ValueError, match="preset='elsewhere'"):
        make_controller(name, env)


def test_observe_refuses_a_bad_angle(env: gymnasium.Env) -> None:
    ctrl = make_controller("lqr", env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="theta_cmd"):
        ctrl.observe(obs, math.nan)
