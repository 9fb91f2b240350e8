"""The benchmark's scores: per-episode metrics, G_mf's theory rows, aggregates, flaw costs.

Metrics come from :mod:`ballbeam_env.metrics` (step response, IAE, RMS, effort, sine fit);
``docs/benchmark.md`` defines every key. The theoretical response of G_mf is
:func:`controllers.pd_design.theory_response`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_apps.benchmark.cache import read_recording
from ballbeam_apps.benchmark.config import BenchmarkConfig
from ballbeam_apps.benchmark.episodes import Row
from ballbeam_apps.benchmark.scenarios import COMPOUND_VARIANTS, SCENARIOS, Scenario

__all__ = [
    "MIN_STEP_M",
    "RECOVERY_BAND_M",
    "STEP_TAIL",
    "aggregate",
    "episode_metrics",
    "flaw_costs",
    "score",
]

MIN_STEP_M = 0.05
"""m: reference steps smaller than this are not scored for overshoot and settling (a 2 % band
of a smaller step is below the sensors' resolution, ≈ 5 mm at mid-range)."""
STEP_TAIL = 0.2
"""Fraction of each hold averaged for the steady-state error and searched for the ripple."""
RECOVERY_BAND_M = 0.010
"""m: the disturbance test's ball has recovered once |x − x_ref| stays within this."""


def episode_metrics(
    arrays: dict[str, np.ndarray],
    scenario: Scenario,
    meta: dict[str, Any] | None = None,
    x: np.ndarray | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Score one recording: scalar metrics and the per-step metrics.

    Parameters
    ----------
    arrays : dict of np.ndarray
        A recording (:func:`~ballbeam_apps.benchmark.episodes.record_episode`): ``t``, ``x``,
        ``x_ref``, ``theta``, ``theta_cmd``, ``act_us`` (the last three optional).
    scenario : Scenario
        Says how to score (``kind``: steps, sine or disturbance).
    meta : dict, optional
        The recording's meta (loss, tap); default: not lost, no tap.
    x : np.ndarray, optional
        Score this position instead of ``arrays["x"]`` (the theoretical response).

    Returns
    -------
    (metrics, steps) : dict, list of dict
        See ``docs/benchmark.md`` for every key; SI units unless suffixed (``_mm``, ``_pct``,
        ``_us``, ``_deg``); non-finite values (a step that never settled) are ``inf``/``nan``.
    """
    from ballbeam_env import metrics as M

    meta = meta or {}
    t = np.asarray(arrays["t"], dtype=float)
    x = np.asarray(arrays["x"] if x is None else x, dtype=float)
    x_ref = np.asarray(arrays["x_ref"], dtype=float)
    e = x_ref - x
    nan = math.nan
    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    lost = bool(meta.get("termination"))
    out: dict[str, Any] = {
        "lost": int(lost),
        "lost_at_s": float(t[-1]) if lost else nan,
        "physics_warning": int(bool(meta.get("truncation"))),
        "duration_s": duration,
    }
    if t.size < 2:
        return out, []
    out["iae_m_s"] = M.iae(t, x, x_ref)
    out["mean_abs_error_mm"] = out["iae_m_s"] / duration * 1e3
    out["rms_error_mm"] = M.rms_error(t, x, x_ref) * 1e3
    if "theta_cmd" in arrays:
        out["effort_rad"] = M.control_effort(np.asarray(arrays["theta_cmd"], dtype=float))
        out["beam_travel_rad"] = M.control_effort(np.asarray(arrays["theta"], dtype=float))
    if "act_us" in arrays and np.size(arrays["act_us"]):
        act = np.asarray(arrays["act_us"], dtype=float)
        out["act_time_us"] = float(np.mean(act))
        out["act_time_p99_us"] = float(np.percentile(act, 99))
        out["act_time_max_us"] = float(np.max(act))
    steps: list[dict[str, Any]] = []

    if scenario.kind == "steps":
        for i, step in enumerate(M.reference_steps(t, x_ref, y_initial=x[0], min_step=MIN_STEP_M)):
            seg = slice(step.start, step.stop)
            if step.stop - step.start < 3:
                continue
            sm = M.step_metrics(
                t[seg], x[seg], step.y0, step.y_final, band=0.02, t0=step.t0, tail=STEP_TAIL
            )
            ts, tail_start = t[seg], t[step.start] + (1 - STEP_TAIL) * (t[step.stop - 1] - step.t0)
            ripple = M.oscillation_amplitude(x[seg][ts >= tail_start])
            # A hold cut short by the episode's end (or a loss) is scored but flagged.
            complete = step.stop < t.size or math.isclose(
                t[-1] - step.t0, _hold_length(scenario, step), rel_tol=0.05
            )
            steps.append(
                {
                    "step": i,
                    "t0_s": step.t0,
                    "from_mm": step.y0 * 1e3,
                    "to_mm": step.y_final * 1e3,
                    "overshoot_pct": sm.overshoot * 100.0,
                    "settling_time_s": sm.settling_time,
                    "rise_time_s": sm.rise_time,
                    "steady_state_error_mm": sm.steady_state_error * 1e3,
                    "oscillation_mm": ripple * 1e3,
                    "complete": int(bool(complete)),
                }
            )
        if steps:
            settled = [s["settling_time_s"] for s in steps if math.isfinite(s["settling_time_s"])]
            out["steps"] = len(steps)
            # A hold cut short by the record's end that has not settled yet is not counted as
            # unsettled: it had no full hold to do it in.
            out["unsettled_steps"] = sum(
                1 for s in steps if s["complete"] and not math.isfinite(s["settling_time_s"])
            )
            out["overshoot_pct"] = float(np.mean([s["overshoot_pct"] for s in steps]))
            out["overshoot_max_pct"] = float(np.max([s["overshoot_pct"] for s in steps]))
            # Mean over the steps that settled; the ones that did not are counted in
            # ``unsettled_steps`` (an ∞ would hide every settled step's time).
            out["settling_time_s"] = float(np.mean(settled)) if settled else math.nan
            out["rise_time_s"] = _mean_finite([s["rise_time_s"] for s in steps])
            out["steady_state_error_mm"] = float(
                np.mean([abs(s["steady_state_error_mm"]) for s in steps])
            )
            out["oscillation_mm"] = float(np.mean([s["oscillation_mm"] for s in steps]))
    elif scenario.kind == "sine":
        period = float(scenario.reference_kwargs["period"])
        # Skip the first period (the transient from rest), fit over whole periods after it.
        whole = math.floor((t[-1] - t[0] - period) / period + 1e-9)
        if whole >= 1:
            window = (t >= t[-1] - whole * period) & (t > t[0] + period - 1e-9)
            fit_ref = M.sine_fit(t[window], x_ref[window], period)
            fit_x = M.sine_fit(t[window], x[window], period)
            out["amplitude_ratio"] = fit_x.amplitude / fit_ref.amplitude
            lag = math.degrees(fit_ref.phase - fit_x.phase)
            out["phase_lag_deg"] = (lag + 180.0) % 360.0 - 180.0
            out["oscillation_mm"] = M.oscillation_amplitude(fit_x.residual) * 1e3
            last = t >= t[-1] - period
            out["steady_state_error_mm"] = M.rms_error(t[last], x[last], x_ref[last]) * 1e3
    elif scenario.kind == "disturbance":
        k = meta.get("tap_index")
        if k is not None and k + 2 < t.size:
            after = slice(k, None)
            ta, ea = t[after], np.abs(e[after])
            out["tap_velocity_m_s"] = meta.get("tap_velocity")
            out["peak_deviation_mm"] = float(ea.max()) * 1e3
            out["iae_after_tap_m_s"] = M.iae(ta, x[after], x_ref[after])
            out["recovery_time_s"] = _recovery_time(ta, ea)
            tail = t >= t[-1] - 0.25 * (t[-1] - t[k])
            out["steady_state_error_mm"] = float(np.mean(e[tail])) * 1e3
            out["oscillation_mm"] = M.oscillation_amplitude(x[tail]) * 1e3
    return out, steps


def _recovery_time(t: np.ndarray, deviation: np.ndarray) -> float:
    """s from ``t[0]`` to the first sample after which ``deviation`` stays in the band.

    0 if it never leaves the band, ∞ if it is still outside at the end.
    """
    outside = np.nonzero(deviation > RECOVERY_BAND_M)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == deviation.size - 1:
        return math.inf
    return float(t[outside[-1] + 1] - t[0])


def _hold_length(scenario: Scenario, step: Any) -> float:
    if scenario.reference == "square":
        return float(scenario.reference_kwargs["period"]) / 2.0
    return math.inf


def _mean_finite(values: Iterable[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


# Per-episode metrics aggregated in the tables (mean ± spread over the seeds).
_AGGREGATED = (
    "mean_abs_error_mm",
    "iae_m_s",
    "rms_error_mm",
    "overshoot_pct",
    "overshoot_max_pct",
    "settling_time_s",
    "rise_time_s",
    "steady_state_error_mm",
    "oscillation_mm",
    "amplitude_ratio",
    "phase_lag_deg",
    "peak_deviation_mm",
    "recovery_time_s",
    "iae_after_tap_m_s",
    "effort_rad",
    "beam_travel_rad",
    "act_time_us",
    "act_time_p99_us",
)


def aggregate(episode_rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, sample standard deviation, min and max over the episodes that kept the ball.

    Episodes that lost the ball (or stopped on a physics warning) are counted, not averaged:
    their shortened records would flatter every tracking metric. Compute times are averaged
    over all episodes.
    """
    kept = [r for r in episode_rows if not r["lost"] and not r["physics_warning"]]
    out: dict[str, Any] = {
        "episodes": len(episode_rows),
        "losses": sum(r["lost"] for r in episode_rows),
        "physics_warnings": sum(r["physics_warning"] for r in episode_rows),
        "steps": sum(r.get("steps", 0) for r in kept),
        "unsettled_steps": sum(r.get("unsettled_steps", 0) for r in kept),
    }
    for name in _AGGREGATED:
        pool = episode_rows if name.startswith("act_time") else kept
        values = [r[name] for r in pool if name in r and r[name] is not None]
        values = [v for v in values if not math.isnan(v)]
        if not values:
            continue
        arr = np.asarray(values, dtype=float)
        if np.all(np.isfinite(arr)):
            mean = float(arr.mean())
            # One value (e.g. a single episode had a settled step) has no spread: NaN, and
            # the table shows the value alone rather than "± 0".
            std = float(arr.std(ddof=1)) if arr.size > 1 else math.nan
        else:  # a settling time that never came: the mean is unbounded
            mean, std = math.inf, math.nan
        out[f"{name}"] = mean
        out[f"{name}_std"] = std
        out[f"{name}_min"] = float(arr.min())
        out[f"{name}_max"] = float(arr.max())
    return out


COSTLY_FRACTION = 0.01
"""A flaw is named the costliest only if it costs at least this fraction of the IAE (or balls)."""


def flaw_costs(summary: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per controller: each variant's IAE change against nominal, and the costliest flaw.

    The cost of a flaw is how much of the nominal IAE goes away when it alone is switched off,
    ``(IAE_nominal − IAE_without) / IAE_nominal`` (paired: the same seeds). A lost ball is the
    worst outcome: a flaw that, once removed, stops ball losses is charged for the losses
    first. ``costliest`` is None when no flaw saves a ball or :data:`COSTLY_FRACTION` of the
    IAE; ``max_cost_fraction`` is then the largest cost measured.
    """
    result: dict[str, dict[str, Any]] = {}
    flaws = [r for r in summary if r["scenario"] == "flaws"]
    for label in dict.fromkeys(r["controller"] for r in flaws):
        rows = {r["variant"]: r for r in flaws if r["controller"] == label}
        nominal = rows.get("nominal")
        if nominal is None:
            continue
        base = nominal.get("iae_m_s", math.nan)
        costs = {}
        for variant, row in rows.items():
            if variant == "nominal":
                continue
            iae = row.get("iae_m_s", math.nan)
            cost = (base - iae) / base if base and math.isfinite(base) else math.nan
            costs[variant] = {
                "iae_m_s": iae,
                "cost_fraction": cost,
                "losses": row["losses"],
                "losses_saved": nominal["losses"] - row["losses"],
            }
        singles = {v: c for v, c in costs.items() if v not in COMPOUND_VARIANTS}

        def rank(item: tuple[str, dict[str, Any]]) -> tuple[float, float]:
            cost = item[1]["cost_fraction"]
            return (item[1]["losses_saved"], cost if math.isfinite(cost) else -math.inf)

        worst = max(singles.items(), key=rank)[0] if singles else None
        top = math.nan if worst is None else singles[worst]["cost_fraction"]
        if worst is not None and singles[worst]["losses_saved"] <= 0:
            if not (math.isfinite(top) and top >= COSTLY_FRACTION):
                worst = None  # no flaw costs enough to name one
        result[label] = {
            "nominal_iae_m_s": base,
            "variants": costs,
            "costliest": worst,
            "max_cost_fraction": top,
        }
    return result


def score(config: BenchmarkConfig, rows: list[Row], cache_dir: Path) -> dict[str, Any]:
    """Score every recording and aggregate the rows (and the theory rows)."""
    from controllers.pd_design import theory_response

    scored: dict[tuple[str, str], tuple[dict, list]] = {}
    episode_rows: list[dict[str, Any]] = []
    step_rows: list[dict[str, Any]] = []
    summary: list[dict[str, Any]] = []
    theory: list[dict[str, Any]] = []
    for row in rows:
        scenario = SCENARIOS[row.scenario]
        per_episode = []
        for key in row.keys:
            recording = read_recording(cache_dir, key)
            if (row.scenario, key) not in scored:
                scored[(row.scenario, key)] = episode_metrics(
                    recording["arrays"], scenario, recording["meta"]
                )
            metrics, steps = scored[(row.scenario, key)]
            ident = {
                "scenario": row.scenario,
                "variant": row.variant,
                "controller": row.label,
                "seed": recording["meta"]["seed"],
            }
            per_episode.append(metrics)
            episode_rows.append(
                {
                    **ident,
                    **metrics,
                    "termination": recording["meta"].get("termination"),
                    "wall_s": recording["meta"].get("wall_s"),
                    "key": key,
                }
            )
            step_rows += [{**ident, **s} for s in steps]
        summary.append(
            {
                "scenario": row.scenario,
                "variant": row.variant,
                "controller": row.label,
                **aggregate(per_episode),
            }
        )
    # The theoretical response of G_mf to each scenario's references (the first controller's
    # recordings carry them; every controller sees the same reference for a seed).
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        if not scenario.theory:
            continue
        first = next(r for r in rows if r.scenario == name)
        per_episode = []
        for key in first.keys:
            arrays = read_recording(cache_dir, key)["arrays"]
            theory_x = theory_response(arrays["t"], arrays["x_ref"])
            clean = {k: v for k, v in arrays.items() if k in ("t", "x_ref")}
            metrics, _ = episode_metrics({**clean, "x": theory_x}, scenario)
            per_episode.append(metrics)
        theory.append(
            {
                "scenario": name,
                "variant": "",
                "controller": "G_mf theory",
                "theory": True,
                **aggregate(per_episode),
            }
        )
    costs = flaw_costs(summary)
    return {
        "summary": summary,
        "theory": theory,
        "flaw_costs": costs,
        "episodes": episode_rows,
        "steps": step_rows,
    }
