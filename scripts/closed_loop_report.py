"""Closed-loop report: seed 1's square test on ``BallBeam-v0`` for ``pd``, ``place`` and ``lqr``.

Seed 1 §5.2: square reference, period 20 s, amplitude 175 mm (the environment's ``"square"``
reference with those keyword arguments), here for 60 s (three periods, five set-point changes
of 350 mm), on the full bench (GS-5515MG servo, Sharp sensors, ``obs_mode="sensor"``, no
randomisation). Every controller runs with the seeds' tuning and, for ``place`` and ``lqr``,
with the retuning for the simulated bench (``tuning="bench"``); ``lqr`` also with the reference
model that it tracks (``tuning="fast"``).

For each run it prints (Markdown):

- IAE over the run, m·s (:func:`ballbeam_env.metrics.iae`), beside the *design's* IAE: the
  same test on the controller's own linear design (``linear_response``: seed 1's G_mf for
  ``pd``, the sampled design model with a perfect estimate for ``place``/``lqr``);
- mean |x − x_ref|, mm, and the largest |x|, mm (the sensed travel ends at 225 mm);
- per set-point change (:func:`ballbeam_env.metrics.step_metrics`, from the change to the
  next one): the settling time in the 2 % band (7 mm, seed 1 §4.2.1's criterion) and in the
  5 % band (17.5 mm, the wide end of seed 2 §5.2's "2 % to 5 %"), and the overshoot, as
  the mean and the worst over the five changes, then every step in a second table;
- how often the ball was lost (the episode ended early and was restarted, at most
  ``--max-restarts`` times).

Usage (from the repository root)::

    python scripts/closed_loop_report.py [--seed 0] [--duration 60] [--out FILE]
        [--ablation] [--estimators] [--settling]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_env.metrics import iae, step_metrics
from ballbeam_env.sensors import SensorParams
from controllers import make_controller

SQUARE_TEST: dict[str, Any] = {
    "reference": "square",
    "reference_kwargs": {"amplitude": 0.175, "period": 20.0},
}
"""Seed 1 §5.2's square test (Fig. 42): period 20 s, amplitude 175 mm."""

RUNS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("pd", {}),
    ("place", {"tuning": "seed"}),
    ("place", {"tuning": "bench"}),
    ("lqr", {"tuning": "seed"}),
    ("lqr", {"tuning": "bench"}),
    ("lqr", {"tuning": "fast"}),
)
"""(controller, keyword arguments) of every row: the seeds' tunings, the bench retuning and the
reference-model design (``tuning="fast"``)."""

ABLATION_RUNS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("place", {"tuning": "seed"}),
    ("place", {"tuning": "seed", "estimator": "kalman"}),
    ("lqr", {"tuning": "seed"}),
    ("lqr", {"tuning": "bench"}),
    ("lqr", {"tuning": "bench", "estimator": "observer"}),
)
"""``--ablation`` rows: which choice (estimator, weights) makes the difference."""

ABLATION_BENCHES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("full bench", {}),
    ("ideal servo", {"servo": "ideal"}),
    ("ideal sensors", {"sensor": "ideal"}),
    ("both ideal", {"servo": "ideal", "sensor": "ideal"}),
    ("ideal servo, true state", {"servo": "ideal", "obs_mode": "state"}),
)
"""``--ablation`` columns: the bench with one flaw family removed at a time."""


@dataclass
class StepScore:
    """One set-point change of the square test."""

    t0: float
    """s: the time of the change."""
    settling_2: float
    """s after the change: settled within 2 % of the step (inf: not before the next change)."""
    settling_5: float
    """s after the change: settled within 5 % of the step."""
    overshoot: float
    """Fraction of the step."""


@dataclass
class SquareRun:
    """One controller's square test."""

    name: str
    t: np.ndarray
    """s, time at the end of each frame, shape (n,)."""
    x: np.ndarray
    """m, ball position at the end of each frame, shape (n,)."""
    x_ref: np.ndarray
    """m, reference the frame's action was computed for, shape (n,)."""
    theta_cmd: np.ndarray
    """rad, commanded beam angle, shape (n,)."""
    x_design: np.ndarray | None = None
    """m, the controller's linear design on the same reference from the same start, (n,)."""
    losses: int = 0
    """Episodes that ended before the test did (ball off the beam or the sensed travel)."""
    terminations: list[str] = field(default_factory=list)

    @property
    def mean_abs_error(self) -> float:
        """m."""
        return float(np.mean(np.abs(self.x - self.x_ref)))

    @property
    def iae(self) -> float:
        """m·s."""
        return iae(self.t, self.x, self.x_ref)

    @property
    def design_iae(self) -> float:
        """m·s: the IAE of the linear design's response (nan without one)."""
        if self.x_design is None:
            return math.nan
        return iae(self.t, self.x_design, self.x_ref)

    def design_run(self) -> SquareRun | None:
        """The linear design's response as a run of its own (None without one)."""
        if self.x_design is None:
            return None
        return SquareRun(self.name + " (design)", self.t, self.x_design, self.x_ref, self.theta_cmd)

    def late_hold_error(self, after: float = 5.0) -> float:
        """m: the largest |x − x_ref| from ``after`` s into each hold to its end.

        Holds shorter than ``after`` (the run's last frame opens a new one) are skipped.
        """
        changes = (np.nonzero(np.diff(self.x_ref))[0] + 1).tolist()
        bounds = [0, *changes, self.t.size]
        dt = float(np.median(np.diff(self.t)))
        skip = int(round(after / dt))
        worst = 0.0
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            if b - a > skip:
                worst = max(
                    worst, float(np.max(np.abs(self.x[a + skip : b] - self.x_ref[a + skip : b])))
                )
        return worst

    @property
    def max_abs_x(self) -> float:
        """m."""
        return float(np.max(np.abs(self.x)))

    def steps(self) -> list[StepScore]:
        """One :class:`StepScore` per set-point change, in order.

        Each step is scored from its change to the next one (from the sample before the
        change, so that t0 is the change); settling is ``inf`` if the ball is still outside
        the band when the next change comes.
        """
        changes = np.nonzero(np.diff(self.x_ref) != 0.0)[0] + 1
        bounds = [*changes.tolist(), self.t.size]
        out = []
        for k0, k1 in zip(bounds[:-1], bounds[1:], strict=True):
            if k1 - k0 < 2:
                continue
            sl = slice(k0 - 1, k1)
            args = (self.t[sl], self.x[sl])
            kw = {
                "y0": float(self.x_ref[k0 - 1]),
                "y_final": float(self.x_ref[k0]),
                "t0": float(self.t[k0 - 1]),
            }
            m2 = step_metrics(*args, band=0.02, **kw)
            m5 = step_metrics(*args, band=0.05, **kw)
            out.append(StepScore(kw["t0"], m2.settling_time, m5.settling_time, m2.overshoot))
        return out


def run_square(
    name: str,
    duration: float = 60.0,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    max_restarts: int = 5,
    **controller_kwargs: Any,
) -> SquareRun:
    """Run one controller through the square test on ``BallBeam-v0``.

    Parameters
    ----------
    name : str
        Controller for :func:`controllers.make_controller`.
    duration : float
        s of the test (60 s: three periods).
    seed : int
        ``env.reset(seed=...)`` of the first episode (the ball's start and the sensors'
        phases); a restart after a loss uses ``seed + restarts``.
    env_kwargs : dict, optional
        Extra keyword arguments of ``gymnasium.make`` (default: the full bench).
    max_restarts : int
        How many lost balls to restart from before giving up.
    **controller_kwargs
        Passed to the controller (``tuning=...``).

    Returns
    -------
    SquareRun
        The record; a restart resumes the reference where it was (the environment's clock
        restarts, so the reference is shifted to keep the test's timeline). ``x_design`` is
        the controller's ``linear_response`` to the recorded reference from the first
        episode's start (None if the controller has none).
    """
    kwargs = {**SQUARE_TEST, **(env_kwargs or {})}
    env = gymnasium.make("BallBeam-v0", **kwargs)
    dt_env = env.unwrapped.dt
    n_total = int(round(duration / dt_env))
    env = gymnasium.make("BallBeam-v0", max_episode_steps=n_total, **kwargs)
    ctrl = make_controller(name, env, **controller_kwargs)
    first_ctrl = ctrl
    t, x, xr, th = [], [], [], []
    x_start = math.nan
    losses, reasons = 0, []
    while len(t) < n_total:
        offset = len(t) * dt_env
        if offset:
            # Keep the test's timeline after a restart: the square wave continues.
            base = kwargs["reference_kwargs"]
            period, amp = base["period"], base["amplitude"]
            env = gymnasium.make(
                "BallBeam-v0",
                max_episode_steps=n_total - len(t),
                **{
                    **kwargs,
                    "reference": _shifted_square(amp, period, offset),
                    "reference_kwargs": None,
                },
            )
            ctrl = make_controller(name, env, **controller_kwargs)
        obs, info = env.reset(seed=seed + losses)
        if not offset:
            x_start = float(info["x"])
        ctrl.reset()
        while len(t) < n_total:
            action = ctrl.act(obs, info)
            x_ref = float(info["x_ref"])
            obs, _, terminated, truncated, info = env.step(action)
            t.append(offset + float(info["t"]) - dt_env)
            x.append(float(info["x"]))
            xr.append(x_ref)
            th.append(float(info["theta_cmd"]))
            if terminated or (truncated and len(t) < n_total):
                losses += 1
                reasons.append(str(info.get("termination", info.get("truncation"))))
                break
        if losses > max_restarts:
            break
    x_ref_arr = np.asarray(xr)
    linear = getattr(first_ctrl, "linear_response", None)
    return SquareRun(
        name=name,
        t=np.asarray(t),
        x=np.asarray(x),
        x_ref=x_ref_arr,
        theta_cmd=np.asarray(th),
        x_design=None if linear is None else linear(x_ref_arr, x_start),
        losses=losses,
        terminations=reasons,
    )


def _shifted_square(amplitude: float, period: float, offset: float) -> Any:
    def ref(t: float) -> float:
        phase = ((t + offset) % period) / period
        return amplitude if phase < 0.5 else -amplitude

    return ref


def _fmt_time(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v:.2f}"


def _mean_max(values: Sequence[float], fmt: str, scale: float = 1.0) -> str:
    v = np.asarray(values, dtype=float) * scale
    if v.size == 0:
        return "—"
    if not np.all(np.isfinite(v)):
        return f"— ({int(np.sum(~np.isfinite(v)))} of {v.size} unsettled)"
    return f"{v.mean():{fmt}} ({v.max():{fmt}})"


def markdown_tables(runs: Sequence[tuple[str, SquareRun]]) -> str:
    """The summary table (one row per run) and the per-step table, Markdown."""
    head = (
        "| controller | IAE (m·s) | mean \\|e\\| (mm) | "
        "settling 2 % (s), mean (worst) | settling 5 % (s), mean (worst) | "
        "overshoot (%), mean (worst) | max \\|e\\| after 5 s of a hold (mm) | "
        "max \\|x\\| (mm) | ball losses | design: IAE (m·s), 2 % settling (s), overshoot (%) |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|\n"
    )
    rows = []
    for label, r in runs:
        steps = r.steps()
        design = r.design_run()
        if design is None:
            design_text = "—"
        else:
            d_steps = design.steps()
            design_text = (
                f"{r.design_iae:.3f}, {np.mean([s.settling_2 for s in d_steps]):.2f}, "
                f"{100 * np.mean([s.overshoot for s in d_steps]):.1f}"
            )
        rows.append(
            f"| {label} | {r.iae:.3f} | {1e3 * r.mean_abs_error:.1f} | "
            f"{_mean_max([s.settling_2 for s in steps], '.2f')} | "
            f"{_mean_max([s.settling_5 for s in steps], '.2f')} | "
            f"{_mean_max([s.overshoot for s in steps], '.1f', 100.0)} | "
            f"{1e3 * r.late_hold_error():.1f} | {1e3 * r.max_abs_x:.0f} | {r.losses} | "
            f"{design_text} |"
        )
    per_step_head = (
        "| controller | 2 % settling per step (s) | 5 % settling per step (s) | "
        "overshoot per step (%) |\n|---|---|---|---|\n"
    )
    per_step = []
    for label, r in runs:
        steps = r.steps()
        per_step.append(
            f"| {label} | {', '.join(_fmt_time(s.settling_2) for s in steps)} | "
            f"{', '.join(_fmt_time(s.settling_5) for s in steps)} | "
            f"{', '.join(f'{100 * s.overshoot:.1f}' for s in steps)} |"
        )
    n_steps = max(len(r.steps()) for _, r in runs)
    note = (
        f"\n{n_steps} set-point changes of 350 mm each; '—': not within the band before the "
        "next change.\n"
    )
    return head + "\n".join(rows) + "\n\n" + per_step_head + "\n".join(per_step) + "\n" + note


def _label(name: str, kw: dict[str, Any]) -> str:
    extra = ", ".join(f"{k}={v}" for k, v in kw.items() if k != "tuning")
    return f"{name} ({kw.get('tuning', 'seed')}{', ' + extra if extra else ''})"


def ablation_table(seed: int = 0, duration: float = 60.0) -> str:
    """Mean overshoot (%), mean |e| (mm) and losses of :data:`ABLATION_RUNS` per bench variant.

    The design's own overshoot (its linear response, same reference) is given beside each row.
    """
    head = "| controller | design overshoot (%) | " + " | ".join(
        label for label, _ in ABLATION_BENCHES
    )
    head += " |\n|---|---:|" + "---:|" * len(ABLATION_BENCHES) + "\n"
    rows = []
    for name, kw in ABLATION_RUNS:
        cells, design = [], math.nan
        for _, env_kw in ABLATION_BENCHES:
            r = run_square(name, duration=duration, seed=seed, env_kwargs=env_kw, **kw)
            steps = r.steps()
            mp = 100 * np.mean([s.overshoot for s in steps]) if steps else math.nan
            lost = f", {r.losses} lost" if r.losses else ""
            cells.append(f"{mp:.1f} / {1e3 * r.mean_abs_error:.1f}{lost}")
            if not env_kw:
                d = r.design_run()
                if d is not None:
                    design = 100 * np.mean([s.overshoot for s in d.steps()])
        rows.append(f"| {_label(name, kw)} | {design:.1f} | " + " | ".join(cells) + " |")
    note = (
        "\nCells: mean overshoot over the five 350 mm changes (%) / mean |e| (mm), and balls "
        "lost (restarted) if any.\n"
    )
    return head + "\n".join(rows) + "\n" + note


SETTLING_RUNS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("lqr", {"tuning": "bench"}),
    ("lqr", {"tuning": "fast"}),
)
"""``--settling`` rows: the 2 % settling time against what the controller is told."""

SETTLING_BENCHES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("full bench", {}),
    (
        "Sharp pair updating every 20 ms",
        {"sensor_params": SensorParams(period_left_s=0.02, period_right_s=0.02)},
    ),
    ("ideal sensors", {"sensor": "ideal"}),
    ("true state", {"obs_mode": "state"}),
    ("ideal servo", {"servo": "ideal"}),
    ("ideal servo, true state", {"servo": "ideal", "obs_mode": "state"}),
)
"""``--settling`` columns: the full bench; its Sharp pair updating once per 20 ms frame instead of
every 39.4 / 37.5 ms (in step with the control loop: a reading is never held over a frame
boundary); its sensing or its servo made ideal."""


SETTLING_TARGET_S = 1.5
"""s: issue 7's target for the 2 % settling of the square test's 350 mm changes."""


def settling_table(seeds: Sequence[int] = (0, 1, 2), duration: float = 60.0) -> str:
    """Worst and best 2 % settling time of the square test's changes, per bench variant.

    Over ``seeds`` (reset seeds: other starts and sensor phases), all five changes each.
    ``sensor="ideal"`` reads the true position one frame late (no latency, noise or codes);
    ``obs_mode="state"`` hands the controller the true state now.
    """
    head = "| controller | " + " | ".join(label for label, _ in SETTLING_BENCHES)
    head += " |\n|---|" + "---:|" * len(SETTLING_BENCHES) + "\n"
    rows = []
    for name, kw in SETTLING_RUNS:
        cells = []
        for _, env_kw in SETTLING_BENCHES:
            ts, mp = [], []
            for seed in seeds:
                r = run_square(name, duration=duration, seed=seed, env_kwargs=env_kw, **kw)
                steps = [st for st in r.steps() if st.t0 + 5.0 <= r.t[-1]]
                ts += [st.settling_2 for st in steps]
                mp += [st.overshoot for st in steps]
            within = sum(t <= SETTLING_TARGET_S for t in ts)
            cells.append(
                f"{min(ts):.2f}–{max(ts):.2f} / {100 * max(mp):.1f} / {within} of {len(ts)}"
            )
        rows.append(f"| {_label(name, kw)} | " + " | ".join(cells) + " |")
    note = (
        "\nCells: 2 % settling time of the 350 mm changes, best–worst (s) / worst overshoot (%) / "
        f"changes settled within {SETTLING_TARGET_S:g} s, over reset seeds "
        f"{', '.join(map(str, seeds))}.\n"
    )
    return head + "\n".join(rows) + "\n" + note


def held_beam_errors(
    sensor: str, tuning: str, tilt_deg: float = 1.0, start_frame: int = 25, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Estimation errors of ``place``'s estimator on a beam held at ``tilt_deg``.

    The ideal servo holds the angle (on the GS-5515MG a held command does not hold the beam:
    the gear play changes flank as the ball crosses the middle); the ball starts at rest at
    −180 mm and the estimator from ``start_frame``, with the ball already rolling.

    Returns
    -------
    ex, ev : ndarray, shape (n,)
        m and m/s: x̂ − x and ξ̂ − ẋ at each frame after the start, until the ball leaves.
    """
    env = gymnasium.make(
        "BallBeam-v0", servo="ideal", sensor=sensor, reference="constant", reset_noise_scale=0.0
    )
    plant = env.unwrapped
    ctrl = make_controller("place", env, tuning=tuning)
    env.reset(seed=seed)
    plant.physics.place_ball(-0.18)
    theta = math.radians(tilt_deg)
    action = np.array([theta / plant.command_limit], dtype=np.float32)
    ex, ev = [], []
    for k in range(300):
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            break
        if k >= start_frame:
            w = ctrl.observe(obs, theta)
            ex.append(w[0] - info["x"])
            ev.append(w[1] - plant.physics.ball_velocity())
    return np.asarray(ex), np.asarray(ev)


def estimator_table(seed: int = 0) -> str:
    """RMS estimation error over the last second on a held beam, per estimator and sensor."""
    head = (
        "| estimator | sensors | start error ξ (mm/s) | RMS x̂ − x, last 1 s (mm) | "
        "RMS ξ̂ − ẋ, last 1 s (mm/s) |\n|---|---|---:|---:|---:|\n"
    )
    rows = []
    for tuning, label in (("seed", "observer (seed 2 §5.1)"), ("bench", "Kalman (bench)")):
        for sensor in ("ideal", "sharp"):
            ex, ev = held_beam_errors(sensor, tuning, seed=seed)
            rx = 1e3 * np.sqrt(np.mean(ex[-50:] ** 2))
            rv = 1e3 * np.sqrt(np.mean(ev[-50:] ** 2))
            rows.append(f"| {label} | {sensor} | {1e3 * abs(ev[0]):.0f} | {rx:.1f} | {rv:.1f} |")
    note = "\nBeam held at 1° by the ideal servo, ball from −180 mm, estimator started at 0.5 s.\n"
    return head + "\n".join(rows) + "\n" + note


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="env.reset seed (default 0)")
    parser.add_argument("--duration", type=float, default=60.0, help="s (default 60)")
    parser.add_argument("--out", type=Path, default=None, help="also write the tables here")
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="also run place/lqr variants with the servo or sensor flaws removed",
    )
    parser.add_argument(
        "--estimators",
        action="store_true",
        help="also measure the estimators on a held beam",
    )
    parser.add_argument(
        "--settling",
        action="store_true",
        help="also measure the 2 %% settling time with the sensing or the servo made ideal",
    )
    parser.add_argument(
        "--settling-seeds",
        type=int,
        default=3,
        help="--settling: reset seeds 0 … N−1 (default 3)",
    )
    args = parser.parse_args(argv)
    runs = []
    for name, kw in RUNS:
        runs.append(
            (_label(name, kw), run_square(name, duration=args.duration, seed=args.seed, **kw))
        )
    text = markdown_tables(runs)
    if args.ablation:
        text += "\n" + ablation_table(seed=args.seed, duration=args.duration)
    if args.estimators:
        text += "\n" + estimator_table(seed=args.seed)
    if args.settling:
        if args.settling_seeds < 1:
            parser.error(f"--settling-seeds {args.settling_seeds}: allowed an integer >= 1")
        seeds = tuple(range(args.settling_seeds))
        text += "\n" + settling_table(seeds=seeds, duration=args.duration)
    command = "python scripts/closed_loop_report.py " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    text = f"<!-- {command.strip()} -->\n" + text
    if args.out is not None:
        write_atomic(args.out, text)
    print(text)


if __name__ == "__main__":
    main()
