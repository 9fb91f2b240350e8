"""The benchmark's figures: each scenario's runs, what each flaw costs, the spread."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_apps.benchmark.scenarios import Scenario
from ballbeam_apps.files import atomic_write

__all__ = ["plot_flaws", "plot_scenario", "plot_spread"]

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def plot_scenario(
    path: Path, scenario: Scenario, recordings: dict[str, dict[str, Any]], theory: bool
) -> None:
    """The layout of Côrte Real (2021) Figs. 42-43: positions on top, tilt commands below.

    One seed per controller; with ``theory``, G_mf's response to the reference beside them.
    """
    import matplotlib

    from controllers.pd_design import theory_response

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 6.4), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2.2, 1))
    first = next(iter(recordings.values()))["arrays"]
    t, x_ref = first["t"], first["x_ref"]
    t_end = t[-1]
    changes = np.flatnonzero(np.diff(x_ref) != 0.0) + 1
    if scenario.kind == "steps" and changes.size and t[-1] - t[changes[-1]] < 0.5:
        # The record ends just after the next period has begun (t = duration): that last
        # step is not drawn, so the plot ends on the test's last hold.
        t_end = t[changes[-1] - 1]
    theory_x = theory_response(t, x_ref) if theory else None
    keep = t <= t_end
    top.plot(t[keep], x_ref[keep] * 1e3, color="black", lw=1.2, ls="--", label="reference")
    if theory_x is not None:
        top.plot(t[keep], theory_x[keep] * 1e3, color="0.55", lw=2.0, label="G_mf (Eq. 22)")
    for (label, rec), color in zip(recordings.items(), _COLORS, strict=False):
        arrays, meta = rec["arrays"], rec["meta"]
        name = label.upper() if len(label) <= 3 else label
        if meta.get("termination"):
            name += f" (ball lost at {arrays['t'][-1]:.1f} s)"
        shown = arrays["t"] <= t_end
        ts = arrays["t"][shown]
        top.plot(ts, arrays["x"][shown] * 1e3, color=color, lw=1.2, label=name)
        bottom.plot(ts, np.degrees(arrays["theta_cmd"][shown]), color=color, lw=0.9)
        if meta.get("tap_index") is not None:
            top.axvline(arrays["t"][meta["tap_index"]], color="0.3", lw=0.8, ls=":")
    top.set_ylabel("ball position x, mm")
    top.set_title(scenario.title)
    top.grid(alpha=0.3)
    top.legend(loc="upper right", fontsize=8, ncol=2)
    bottom.set_ylabel("tilt command θ_cmd, °")
    bottom.set_xlabel("time, s")
    bottom.grid(alpha=0.3)
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)


def plot_flaws(path: Path, flaw_costs: dict[str, dict[str, Any]]) -> None:
    """Bars: the share of each controller's nominal IAE that each flaw costs."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    labels = list(flaw_costs)
    variants = list(dict.fromkeys(v for c in flaw_costs.values() for v in c["variants"]))
    fig = Figure(figsize=(9, 0.45 * len(variants) + 1.6), layout="constrained")
    ax = fig.subplots()
    height = 0.8 / max(1, len(labels))
    y = np.arange(len(variants))
    for i, (label, color) in enumerate(zip(labels, _COLORS, strict=False)):
        values = [
            flaw_costs[label]["variants"].get(v, {}).get("cost_fraction", math.nan) * 100
            for v in variants
        ]
        ax.barh(y + i * height, values, height=height, color=color, label=label)
        for k, v in enumerate(variants):
            losses = flaw_costs[label]["variants"].get(v, {}).get("losses", 0)
            if losses:  # no IAE for a variant that lost the ball: say so where the bar is
                ax.text(
                    0,
                    y[k] + i * height,
                    f" {label}: ball lost ({losses})",
                    color=color,
                    va="center",
                    ha="left",
                    fontsize=7,
                )
    ax.set_yticks(y + height * (len(labels) - 1) / 2, variants)
    ax.invert_yaxis()
    ax.axvline(0, color="black", lw=0.8)
    ax.set_xlabel("share of the nominal IAE removed by switching the flaw off, %")
    ax.set_title("What each flaw of the bench costs (square test)")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=8)
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)


def plot_spread(path: Path, scenario: Scenario, per_label: dict[str, list[float]]) -> None:
    """Box plot of each controller's mean |e| over the episodes (randomised benches)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    labels = list(per_label)
    data = [per_label[k] or [math.nan] for k in labels]
    boxes = ax.boxplot(data, tick_labels=labels, showmeans=True)
    for i, values in enumerate(data, start=1):
        ax.plot(np.full(len(values), i), values, "o", color="0.3", ms=3, alpha=0.6)
    ax.legend(
        [boxes["medians"][0], boxes["means"][0], boxes["boxes"][0], ax.lines[-1]],
        ["median", "mean", "quartiles (box), 1.5 IQR (whiskers)", "one bench"],
        fontsize=8,
        loc="upper right",
    )
    ax.set_ylabel("mean |x − x_ref|, mm")
    ax.set_title(scenario.title)
    ax.grid(axis="y", alpha=0.3)
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)
