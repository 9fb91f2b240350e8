"""The benchmark's tables: Markdown, CSV, strict JSON, and the summary printed at the end."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_apps.benchmark.scenarios import SCENARIOS
from controllers.pd_design import theory_frequency

__all__ = ["csv_text", "fmt", "json_safe", "markdown", "summary_text"]


def fmt(value: Any, digits: int = 1, scale: float = 1.0) -> str:
    if value is None:
        return "—"
    value = float(value)
    if math.isnan(value):
        return "—"
    if math.isinf(value):
        return "∞"
    return f"{value * scale:.{digits}f}"


def _pm(row: dict[str, Any], name: str, digits: int = 1) -> str:
    if name not in row:
        return "—"
    mean, std = row[name], row.get(f"{name}_std", math.nan)
    if math.isfinite(mean) and math.isfinite(std):
        return f"{fmt(mean, digits)} ± {fmt(std, digits)}"
    return fmt(mean, digits)


_COLUMNS = {
    "steps": [
        ("lost", None, 0),
        ("mean abs e, mm", "mean_abs_error_mm", 1),
        ("IAE, m·s", "iae_m_s", 2),
        ("RMS, mm", "rms_error_mm", 1),
        ("overshoot, %", "overshoot_pct", 1),
        ("settling 2 %, s", "settling_time_s", 2),
        ("unsettled", None, 0),
        ("e_ss, mm", "steady_state_error_mm", 1),
        ("ripple, mm", "oscillation_mm", 1),
        ("effort, rad", "effort_rad", 2),
        ("act, µs", "act_time_us", 0),
    ],
    "sine": [
        ("lost", None, 0),
        ("mean abs e, mm", "mean_abs_error_mm", 1),
        ("IAE, m·s", "iae_m_s", 2),
        ("RMS, mm", "rms_error_mm", 1),
        ("gain", "amplitude_ratio", 3),
        ("lag, °", "phase_lag_deg", 1),
        ("RMS last period, mm", "steady_state_error_mm", 1),
        ("ripple, mm", "oscillation_mm", 1),
        ("effort, rad", "effort_rad", 2),
        ("act, µs", "act_time_us", 0),
    ],
    "disturbance": [
        ("lost", None, 0),
        ("peak dev., mm", "peak_deviation_mm", 1),
        ("recovery ±10 mm, s", "recovery_time_s", 2),
        ("IAE after tap, m·s", "iae_after_tap_m_s", 3),
        ("e_ss, mm", "steady_state_error_mm", 1),
        ("ripple, mm", "oscillation_mm", 1),
        ("effort, rad", "effort_rad", 2),
        ("act, µs", "act_time_us", 0),
    ],
}


def _cell(row: dict[str, Any], title: str, key: str | None, digits: int) -> str:
    if title == "lost":
        if row.get("theory"):
            return "—"
        return f"{row['losses']}/{row['episodes']}"
    if title == "unsettled":
        if not row.get("steps"):
            return "—"
        return f"{row['unsettled_steps']}/{row['steps']}"
    if key == "act_time_us" and row.get("theory"):
        return "—"
    return _pm(row, key, digits)


def markdown(
    summary: list[dict[str, Any]],
    theory: list[dict[str, Any]],
    flaw_costs: dict[str, dict[str, Any]],
    meta: dict[str, Any],
) -> str:
    lines = [
        "# Benchmark results",
        "",
        f"`{meta['command']}` — {meta['finished']}, wall time of this run {meta['wall_s']:.0f} s "
        f"({meta['episodes_run']} episodes simulated, {meta['episodes_cached']} from the cache); "
        f"{_simulation_time(meta)}."
        " Mean ± sample standard deviation over the seeds; episodes that lost the ball are "
        "counted in *lost* and left out of the other columns. Definitions: "
        "`docs/benchmark.md`.",
        "",
    ]
    for name in dict.fromkeys(r["scenario"] for r in summary):
        scenario = SCENARIOS[name]
        rows = [r for r in summary if r["scenario"] == name]
        lines += [f"## {name}: {scenario.title}", ""]
        if scenario.variants:
            lines += _flaw_table(rows, flaw_costs)
            continue
        columns = _COLUMNS[scenario.kind]
        lines.append("| controller | " + " | ".join(c[0] for c in columns) + " |")
        lines.append("|---|" + "---:|" * len(columns))
        for row in rows + [r for r in theory if r["scenario"] == name]:
            label = "G_mf theory" if row.get("theory") else f"**{row['controller']}**"
            cells = [_cell(row, *c) for c in columns]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
        if scenario.kind == "sine":
            gain, lag = theory_frequency(float(scenario.reference_kwargs["period"]))
            lines += [f"G_mf at this frequency: gain {gain:.3f}, lag {lag:.1f}°.", ""]
        if scenario.plot:
            lines += [f"![{name}](plots/{name}.png)", ""]
    return "\n".join(lines).rstrip() + "\n"


def _flaw_table(rows: list[dict[str, Any]], flaw_costs: dict[str, dict[str, Any]]) -> list[str]:
    labels = list(dict.fromkeys(r["controller"] for r in rows))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    by = {(r["variant"], r["controller"]): r for r in rows}
    lines = [
        "IAE (m·s) with the flaw switched off, and the share of the nominal IAE it removes "
        "(positive: the flaw hurts). Lost: episodes that lost the ball.",
        "",
        "| variant | " + " | ".join(f"{lab} IAE | {lab} Δ | {lab} lost" for lab in labels) + " |",
        "|---|" + "---:|---:|---:|" * len(labels),
    ]
    for variant in variants:
        cells = []
        for label in labels:
            row = by.get((variant, label))
            if row is None:
                cells += ["—", "—", "—"]
                continue
            cost = flaw_costs.get(label, {}).get("variants", {}).get(variant)
            delta = "" if cost is None else fmt(cost["cost_fraction"] * 100, 0)
            if delta not in ("", "—"):
                delta += " %"
            cells += [
                _pm(row, "iae_m_s", 2),
                delta or "—",
                f"{row['losses']}/{row['episodes']}",
            ]
        lines.append(f"| {variant} | " + " | ".join(cells) + " |")
    lines.append("")
    for label in labels:
        if label in flaw_costs:
            lines.append(f"- **{label}**: {flaw_verdict(flaw_costs[label])}.")
    lines += ["", "![flaws](plots/flaws.png)", ""]
    return lines


def _simulation_time(meta: dict[str, Any]) -> str:
    seconds = meta.get("episodes_wall_s")
    if seconds is None:
        return "simulation time unknown"
    return f"the episodes' simulation took {seconds:.0f} s of worker time"


def flaw_verdict(costs: dict[str, Any]) -> str:
    """One controller's flaw ranking in words (``scoring.flaw_costs``' entry)."""
    worst = costs.get("costliest")
    if worst is None:
        top = costs.get("max_cost_fraction", math.nan)
        bound = max(1, math.ceil(top * 100)) if math.isfinite(top) else 1
        return f"no flaw costs more than {bound} % of its IAE or saves a ball when switched off"
    cost = costs["variants"][worst]
    text = f"the costliest flaw is {worst.removeprefix('no_')} "
    text += f"({fmt(cost['cost_fraction'] * 100, 0)} % of its IAE"
    saved = cost["losses_saved"]
    if saved > 0:
        text += f"; switching it off saves {saved} lost ball{'s' if saved > 1 else ''}"
    return text + ")"


def csv_text(rows: list[dict[str, Any]]) -> str:
    columns = list(dict.fromkeys(key for row in rows for key in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(v) for k, v in row.items()})
    return buffer.getvalue()


def _csv_value(value: Any) -> Any:
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:.6g}"
    if isinstance(value, (dict, list)):
        return json.dumps(value, sort_keys=True)
    return value


def json_safe(obj: Any) -> Any:
    """Strict JSON: non-finite floats become None (a step that never settled: ``null``)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return json_safe(obj.item())
    return obj


def summary_text(results: dict[str, Any], out: Path) -> str:
    """The short summary printed at the end of a run."""
    lines = []
    for row in results["summary"]:
        if row["scenario"] == "flaws" and row["variant"] != "nominal":
            continue
        name = row["scenario"] + (f"/{row['variant']}" if row["variant"] else "")
        parts = [f"lost {row['losses']}/{row['episodes']}"]
        if "mean_abs_error_mm" in row:
            parts.append(f"mean|e| {fmt(row['mean_abs_error_mm'])} mm")
        if "settling_time_s" in row:
            parts.append(f"settling {fmt(row['settling_time_s'], 2)} s")
        if "overshoot_pct" in row:
            parts.append(f"overshoot {fmt(row['overshoot_pct'])} %")
        if "recovery_time_s" in row:
            parts.append(f"recovery {fmt(row['recovery_time_s'], 2)} s")
        if "act_time_us" in row:
            parts.append(f"act {fmt(row['act_time_us'], 0)} µs")
        lines.append(f"  {name:<22} {row['controller']:<10} " + ", ".join(parts))
    for label, costs in results["flaw_costs"].items():
        lines.append(f"  {label}: {flaw_verdict(costs)}")
    meta = results["meta"]
    if meta.get("episodes_resimulated"):
        lines.append(f"  {meta['episodes_resimulated']} damaged cached episode(s) simulated again")
    lines.append(
        f"  wall time {meta['wall_s']:.1f} s ({meta['episodes_run']} episodes simulated, "
        f"{meta['episodes_cached']} cached; {_simulation_time(meta)}); "
        f"table {out / 'benchmark.md'}, "
        f"plots {out / 'plots'}, "
        + (f"videos {out / 'videos'}" if results["videos"] else "no videos")
    )
    return "ballbeam bench:\n" + "\n".join(lines)
