"""Nascimento (2021)'s designs on its own bench: linear models against the MuJoCo BB01.

For the paper's third pole set (−4.5 ± 1i, −6 ± 2i, §5.2) and its Q = diag(1, 0, 1, 0),
R = 0.002 LQR (§5.3 Table 3), a 0.05 m step from the middle of the beam:
:func:`plant_section` gives the plant numbers that part the bench from the paper's model;
:func:`staged_section` the overshoot and 2 % settling time, one row per departure added
(linear models, then the MuJoCo bench with each of its parts switched on in turn);
:func:`uncertainty_section` what the bench's uncertain numbers do; :func:`limits_section`
where the servo's limits bind; :func:`threshold_section` the returns on the registered
``BallBeamQuanser-v0``, the basis of its ``reward_threshold``. :func:`bench_step` runs one
step on the bench (through :func:`ballbeam_env.rollout.run_episode`).
``scripts/quanser_report.py`` prints the sections.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np

import ballbeam_env  # noqa: F401 - registers the ids
from ballbeam_env.params import bench_params
from ballbeam_env.rollout import run_episode
from ballbeam_env.srv02 import SRV02Params
from ballbeam_env.track_sensor import TrackSensorParams
from controllers import make_controller
from controllers.state_feedback import (
    NASCIMENTO_LQR,
    NASCIMENTO_PLACE,
    QuanserStateFeedback,
    StepRun,
    bench_linear_model,
    linear_model,
    linear_step,
    step_run_metrics,
)

__all__ = [
    "bench_step",
    "limits_section",
    "plant_section",
    "staged_section",
    "threshold_section",
    "uncertainty_section",
]


def bench_step(
    method: str,
    amplitude: float = 0.05,
    duration: float = 8.0,
    seed: int = 0,
    rolling_resistance: float | None = None,
    env_kwargs: dict[str, Any] | None = None,
    controller_kwargs: dict[str, Any] | None = None,
) -> StepRun:
    """Nascimento (2021)'s design on ``BallBeamQuanser-v0``: a step from the middle of the beam.

    The ball starts at rest in the middle, the reference is ``amplitude`` from t = 0.

    Parameters
    ----------
    method : {"place", "lqr"}
    amplitude : float
        m, the step (within the sensed travel, 0.18 m).
    duration : float
        s, the record.
    seed : int
        The episode's seed (the track's noise).
    rolling_resistance : float, optional
        Overrides the bench's c_rr (``BenchParams.rolling_resistance``, low trust).
    env_kwargs, controller_kwargs : dict, optional
        Passed to ``gymnasium.make`` and to the controller.
    """
    kwargs = {
        "reference": "constant",
        "reference_kwargs": {"value": amplitude},
        "reset_noise_scale": 0.0,
        **(env_kwargs or {}),
    }
    env = gymnasium.make("BallBeamQuanser-v0", **kwargs)
    plant = env.unwrapped
    ctrl = QuanserStateFeedback(env, method, **(controller_kwargs or {}))
    physics = plant.physics
    actuator = physics.model.actuator("servo").id
    limit = float(physics.model.actuator_forcerange[actuator, 1])
    low, high = ctrl.alpha_range

    def set_rolling_resistance(k: int, plant: Any, info: dict[str, Any]) -> None:
        if k == 0 and rolling_resistance is not None:
            plant.rolling_resistance = float(rolling_resistance)

    probes = {
        "horn_rate": lambda p: p.physics.horn_rate(),
        "actuator_force": lambda p: float(p.physics.data.actuator_force[actuator]),
        # The generator's state after the action that led to this sample.
        "clamped": lambda p: float(ctrl.generator[0] in (low, high)),
    }
    run = run_episode(
        env,
        ctrl,
        seed=seed,
        steps=int(round(duration / plant.dt)),
        probes=probes,
        before_act=set_rolling_resistance,
    )
    env.close()
    terminated = ""
    if run.terminated or run.truncated:
        info = run.last_info
        terminated = info.get("termination", info.get("truncation", "ended"))
    t, x = run["t"].copy(), run["x"]
    t[0] = 0.0  # the step's start (the reset's info["t"] is the clock after its first physics step)
    mp, ts = step_run_metrics(t, x, amplitude) if not terminated else (math.nan, math.inf)
    # Per step (the reset's sample left out).
    force, clamped = run["actuator_force"][1:], run["clamped"][1:]
    return StepRun(
        t=t,
        x=x,
        amplitude=amplitude,
        overshoot=mp,
        settling_time=ts,
        peak_beam_angle=max(0.0, float(np.max(np.abs(run["theta"][1:]), initial=0.0))),
        peak_servo_speed=max(0.0, float(np.max(np.abs(run["horn_rate"][1:]), initial=0.0))),
        voltage_saturated=int(np.sum(np.abs(force) >= 0.999 * limit)) / max(run.steps, 1),
        generator_clamped=int(np.sum(clamped)),
        terminated=terminated,
    )


METHODS = ("place", "lqr")
LAG_FREE = {"linkage": "exact", "servo_feedforward": True}
"""Controller options that take the linkage's geometry and the servo's lag out of the loop."""
STEP = 0.05
"""m: the step, from the middle of the beam."""


def _cell(run: StepRun | None) -> str:
    if run is None:
        return "—"
    if run.terminated:
        return f"lost ({run.terminated})"
    ts = "∞" if math.isinf(run.settling_time) else f"{run.settling_time:.2f} s"
    return f"{100 * run.overshoot:.1f} % / {ts}"


def plant_section() -> str:
    """The numbers behind the departures."""
    bench = bench_params("quanser")
    ball, beam, link = bench.ball, bench.beam, bench.linkage
    a_paper = float(linear_model("quanser")[0][1, 2])
    a, kappa = bench_linear_model(bench)
    four_bar = bench.four_bar
    srv = SRV02Params()
    track = TrackSensorParams()
    lines = [
        "## The plant against Nascimento (2021)'s model",
        "",
        "| quantity | Nascimento (2021) | bench (MuJoCo) | why |",
        "|---|---|---|---|",
        f"| rolling radius r | R = {1e3 * ball.radius:.2f} mm (flat track) | "
        f"{1e3 * ball.rolling_radius:.2f} mm | two rods {1e3 * beam.rail_spacing:.3f} mm apart "
        f"(axes), Ø {2e3 * beam.rail_radius:.2f} mm: contacts "
        f"{1e3 * ball.contact_spacing:.2f} mm apart, r = √(R² − (c/2)²) |",
        f"| a = r̈/α (paper's sign) | {a_paper:.4f} m/s²/rad | {a:.4f} m/s²/rad | "
        f"−g/(1 + 2R²/(5r²)): {100 * (a / a_paper - 1):+.1f} % |",
        f"| κ = r̈/α̈ | 0 | {kappa:+.4f} m/rad | ball centre {1e3 * bench.ball_rest_z:.1f} mm "
        "above the pivot axis, and its spin: zeros at "
        f"±{math.sqrt(-a / kappa):.1f} rad/s |",
        f"| α(θ) | (d/L) θ, d/L = {four_bar.first_order_gain:.5f} | four-bar, link "
        f"{1e3 * link.link_length:.0f} mm | see below |",
        f"| servo | α̈ = u exactly | SRV02 PD loop ω_n = {srv.loop_bandwidth:g} rad/s, "
        f"ζ = {srv.loop_damping_ratio:g}; ±{srv.voltage_limit:g} V: "
        f"{srv.no_load_speed:.1f} rad/s, {srv.stall_torque:.2f} N·m | lag "
        f"2ζ/ω_n = {1e3 * 2 * srv.loop_damping_ratio / srv.loop_bandwidth:.0f} ms |",
        f"| position reading | r exactly | 12-bit track, "
        f"{1e3 * track.code_step_v * beam.length / track.span_v:.3f} mm codes, "
        f"{1e3 * track.noise_v * beam.length / track.span_v:.3f} mm RMS noise | "
        "the observer's input |",
        "",
        "The linkage's α(θ) against Eq. 4.8 (θ the servo angle):",
        "",
        "| θ | α exact | (d/L) θ | Eq. 4.8 error |",
        "|---:|---:|---:|---:|",
    ]
    for deg in (-56.0, -35.0, -10.0, 10.0, 35.0, 56.0):
        exact = four_bar.beam_angle(math.radians(deg))
        linear = four_bar.first_order_gain * math.radians(deg)
        lines.append(
            f"| {deg:+.0f}° | {math.degrees(exact):+.3f}° | {math.degrees(linear):+.3f}° | "
            f"{100 * (linear / exact - 1):+.1f} % |"
        )
    return "\n".join(lines)


def _row(label: str, runs: Sequence[StepRun | None]) -> str:
    return f"| {label} | " + " | ".join(_cell(r) for r in runs) + " |"


def staged_section(seed: int) -> str:
    """One row per departure from Nascimento (2021)'s simulation, cumulative."""
    bench = bench_params("quanser")
    a, kappa = bench_linear_model(bench)
    rr = bench.rolling_resistance
    ideal = {"servo": "ideal", "sensor": "ideal"}

    def both(**kw: Any) -> list[StepRun | None]:
        out: list[StepRun | None] = []
        for m in METHODS:
            out.append(bench_step(m, STEP, seed=seed, **_merge(kw, {"obs_mode": "state"})))
            out.append(bench_step(m, STEP, seed=seed, **_merge(kw, {"obs_mode": "sensor"})))
        return out

    rows = [
        _row(
            "1. Nascimento (2021)'s linear model (a = −7.007, κ = 0)",
            [linear_step(m, observer=o) for m in METHODS for o in (False, True)],
        ),
        _row(
            f"2. + rolling radius on the rods (a = {a:.3f})",
            [linear_step(m, a=a, observer=o) for m in METHODS for o in (False, True)],
        ),
        _row(
            f"3. + α̈ pushes the ball (κ = {kappa:.4f} m/rad)",
            [linear_step(m, a=a, kappa=kappa, observer=o) for m in METHODS for o in (False, True)],
        ),
        _row(
            "4. MuJoCo: ideal servo and sensor, no rolling resistance",
            both(rolling_resistance=0.0, env_kwargs=ideal),
        ),
        _row(
            "4b. as 4, θ by the exact linkage inverse, the servo's lag fed forward",
            both(rolling_resistance=0.0, env_kwargs=ideal, controller_kwargs=LAG_FREE),
        ),
        _row(f"5. + rolling resistance c_rr = {rr:g}", both(env_kwargs=ideal)),
        _row(
            "6. + the SRV02 (PD loop, ±10 V, droop)",
            both(env_kwargs={"servo": "srv02", "sensor": "ideal"}),
        ),
    ]
    full = [None, bench_step("place", STEP, seed=seed), None, bench_step("lqr", STEP, seed=seed)]
    rows.append(_row("7. + the track (noise, 12-bit codes): the registered bench", full))
    exact = [
        None,
        bench_step("place", STEP, seed=seed, controller_kwargs={"linkage": "exact"}),
        None,
        bench_step("lqr", STEP, seed=seed, controller_kwargs={"linkage": "exact"}),
    ]
    rows.append(_row("8. as 7, θ from the exact linkage inverse instead of Eq. 4.8", exact))
    lead = [
        None,
        bench_step("place", STEP, seed=seed, controller_kwargs={"servo_feedforward": True}),
        None,
        bench_step("lqr", STEP, seed=seed, controller_kwargs={"servo_feedforward": True}),
    ]
    rows.append(_row("9. as 7, the SRV02 loop's lag fed forward (not Nascimento (2021))", lead))
    head = [
        f"## A {STEP} m step from the middle: overshoot / 2 % settling time",
        "",
        f"place = Nascimento (2021) §5.2 third pole set {list(NASCIMENTO_PLACE.poles)}; "
        f"lqr = §5.3 Table 3 Q = diag{NASCIMENTO_LQR.q_diag}, R = {NASCIMENTO_LQR.r}. "
        '"state": the true state fed back (Eq. 3.27; MuJoCo ``obs_mode="state"``); '
        '"observer": the paper\'s §5.1 observer on the position reading. '
        "Specs (§5.2–5.3): overshoot < 10 %, settling < 4 s."
        f" Bench runs: reset seed {seed}.",
        "",
        "| plant | place, state | place, observer | lqr, state | lqr, observer |",
        "|---|---|---|---|---|",
    ]
    return "\n".join(head + rows)


def _merge(kw: dict[str, Any], env: dict[str, Any]) -> dict[str, Any]:
    out = dict(kw)
    out["env_kwargs"] = {**kw.get("env_kwargs", {}), **env}
    return out


def uncertainty_section(seeds: int) -> str:
    """What the bench's low-trust numbers do to the registered bench's result."""
    lines = [
        "## The bench's uncertain numbers (registered bench, observer)",
        "",
        "| change | place | lqr |",
        "|---|---|---|",
    ]
    for s in range(seeds):
        lines.append(
            _row(f"track noise, episode seed {s}", [bench_step(m, STEP, seed=s) for m in METHODS])
        )
    for rr in (0.0, 0.0005, 0.001, 0.002, 0.003):
        lines.append(
            _row(
                f"rolling resistance c_rr = {rr:g}",
                [bench_step(m, STEP, rolling_resistance=rr) for m in METHODS],
            )
        )
    lab = SRV02Params(loop_bandwidth=21.7, loop_damping_ratio=0.69)
    lines.append(
        _row(
            "SRV02 loop at Quanser's lab spec (5 % overshoot, 0.2 s peak: ω_n 21.7, ζ 0.69)",
            [bench_step(m, STEP, env_kwargs={"servo_params": lab}) for m in METHODS],
        )
    )
    lines.append(
        _row(
            "the same, the loop's lag fed forward (``servo_feedforward=True``)",
            [
                bench_step(
                    m,
                    STEP,
                    env_kwargs={"servo_params": lab},
                    controller_kwargs={"servo_feedforward": True},
                )
                for m in METHODS
            ],
        )
    )
    for s in range(seeds):
        lines.append(
            _row(
                f"randomize=True, seed {s} (ball mass, c_rr, motor, track gain/offset)",
                [bench_step(m, STEP, seed=s, env_kwargs={"randomize": True}) for m in METHODS],
            )
        )
    return "\n".join(lines)


def limits_section() -> str:
    """Where the servo's limits bind: larger steps."""
    bench = bench_params("quanser")
    low, high = bench.tilt_range
    srv = SRV02Params()
    lines = [
        "## Larger steps: where the servo's limits bind (registered bench, observer)",
        "",
        f"Beam reach at the servo's ±{bench.linkage.servo_travel_deg:g}°: "
        f"{math.degrees(low):+.2f}° / {math.degrees(high):+.2f}°; no-load shaft speed "
        f"{srv.no_load_speed:.1f} rad/s.",
        "",
        "| design | step | Mp / ts | peak α | peak shaft speed | samples at ±10 V | "
        "samples at the travel |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    for m in METHODS:
        for step in (0.05, 0.10, 0.15, 0.17):
            r = bench_step(m, step)
            lines.append(
                f"| {m} | {step:.2f} m | {_cell(r)} | {math.degrees(r.peak_beam_angle):.2f}° | "
                f"{r.peak_servo_speed:.1f} rad/s | {100 * r.voltage_saturated:.1f} % | "
                f"{r.generator_clamped} |"
            )
    return "\n".join(lines)


def threshold_section(episodes: int) -> str:
    """Returns on the registered environment (its defaults: random steps, random start)."""
    env = gymnasium.make("BallBeamQuanser-v0")
    lines = [
        f"## Returns on the registered BallBeamQuanser-v0 ({episodes} episodes, seeds "
        f"0–{episodes - 1})",
        "",
        "| controller | mean | std | min | max | per step | episodes lost |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    means = {}
    for name in METHODS:
        ctrl = make_controller(name, env)
        returns, lost, steps = [], 0, 0
        for seed in range(episodes):
            run = run_episode(env, ctrl, seed=seed)
            steps += run.steps
            lost += run.terminated
            returns.append(sum(run["reward"].tolist(), 0.0))
        r = np.array(returns)
        means[name] = float(r.mean())
        lines.append(
            f"| {name} | {r.mean():.1f} | {r.std():.1f} | {r.min():.1f} | {r.max():.1f} | "
            f"{r.sum() / steps:.4f} | {lost} |"
        )
    env.close()
    threshold = 10 * math.floor(means["place"] / 10)
    lines += [
        "",
        f"reward_threshold (Nascimento (2021)'s accepted pole placement, mean rounded down to 10): "
        f"{threshold}; registered: {gymnasium.spec('BallBeamQuanser-v0').reward_threshold:g}",
    ]
    return "\n".join(lines)
