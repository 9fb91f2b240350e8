"""The closed-loop report's tables: Côrte Real (2021)'s square test for every controller.

:func:`markdown_tables` scores :data:`RUNS` (the sources' tunings, the bench retunings and the
reference-model design) beside each controller's own linear design; :func:`ablation_table`
removes one flaw family of the bench at a time; :func:`settling_table` measures the 2 %
settling time against what the controller is told; :func:`estimator_table` the estimators on a
held beam. ``scripts/closed_loop_report.py`` prints them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ballbeam_apps.reports.closed_loop import SquareRun, held_beam_errors, run_square
from ballbeam_env.sensors import SensorParams

__all__ = [
    "ABLATION_BENCHES",
    "ABLATION_RUNS",
    "RUNS",
    "SETTLING_BENCHES",
    "SETTLING_RUNS",
    "SETTLING_TARGET_S",
    "ablation_table",
    "estimator_table",
    "run_label",
    "markdown_tables",
    "settling_table",
]

RUNS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("pd", {}),
    ("place", {"tuning": "paper"}),
    ("place", {"tuning": "bench"}),
    ("lqr", {"tuning": "paper"}),
    ("lqr", {"tuning": "bench"}),
    ("lqr", {"tuning": "fast"}),
)
"""(controller, keyword arguments) of every row: the sources' tunings, the bench retuning and the
reference-model design (``tuning="fast"``)."""

ABLATION_RUNS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("place", {"tuning": "paper"}),
    ("place", {"tuning": "paper", "estimator": "kalman"}),
    ("lqr", {"tuning": "paper"}),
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


def run_label(name: str, kw: dict[str, Any]) -> str:
    extra = ", ".join(f"{k}={v}" for k, v in kw.items() if k != "tuning")
    return f"{name} ({kw.get('tuning', 'paper')}{', ' + extra if extra else ''})"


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
        rows.append(f"| {run_label(name, kw)} | {design:.1f} | " + " | ".join(cells) + " |")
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
"""s: the target for the 2 % settling of the square test's 350 mm changes."""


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
        rows.append(f"| {run_label(name, kw)} | " + " | ".join(cells) + " |")
    note = (
        "\nCells: 2 % settling time of the 350 mm changes, best–worst (s) / worst overshoot (%) / "
        f"changes settled within {SETTLING_TARGET_S:g} s, over reset seeds "
        f"{', '.join(map(str, seeds))}.\n"
    )
    return head + "\n".join(rows) + "\n" + note


def estimator_table(seed: int = 0) -> str:
    """RMS estimation error over the last second on a held beam, per estimator and sensor."""
    head = (
        "| estimator | sensors | start error ξ (mm/s) | RMS x̂ − x, last 1 s (mm) | "
        "RMS ξ̂ − ẋ, last 1 s (mm/s) |\n|---|---|---:|---:|---:|\n"
    )
    rows = []
    for tuning, name in (
        ("paper", "observer (Nascimento (2021) §5.1)"),
        ("bench", "Kalman (bench)"),
    ):
        for sensor in ("ideal", "sharp"):
            run = held_beam_errors(sensor, tuning, seed=seed)
            ex, ev = run.x_error, run.v_error
            rx = 1e3 * np.sqrt(np.mean(ex[-50:] ** 2))
            rv = 1e3 * np.sqrt(np.mean(ev[-50:] ** 2))
            rows.append(f"| {name} | {sensor} | {1e3 * abs(ev[0]):.0f} | {rx:.1f} | {rv:.1f} |")
    note = "\nBeam held at 1° by the ideal servo, ball from −180 mm, estimator started at 0.5 s.\n"
    return head + "\n".join(rows) + "\n" + note
