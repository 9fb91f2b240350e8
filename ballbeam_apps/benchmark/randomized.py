"""Evaluations on many randomised benches: a summary that fits thousands of episodes.

For every controller on a randomised scenario (``robust``; ``--randomized N`` sets its size):
the loss rate with its exact (Clopper-Pearson) confidence interval, the quantiles of the
episodes' mean |e| and their histogram (``plots/<scenario>_errors.png``), and the worst benches
with the parameters their seed drew (``info["randomization"]``), which :func:`replay`
simulates again.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_apps.benchmark.cache import read_recording
from ballbeam_apps.benchmark.config import BenchmarkConfig
from ballbeam_apps.benchmark.episodes import Row, plan_episodes, record_episode
from ballbeam_apps.benchmark.scenarios import SCENARIOS
from ballbeam_apps.files import atomic_write

__all__ = [
    "CONFIDENCE",
    "ERROR_METRIC",
    "QUANTILES",
    "WORST",
    "loss_interval",
    "plot_error_histogram",
    "plot_error_histograms",
    "randomized_markdown",
    "randomized_summary",
    "randomized_text",
    "replay",
]

CONFIDENCE = 0.95
"""Confidence level of the loss rate's interval."""
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95, 0.99)
"""Quantiles of the error distribution reported (with the mean and the maximum)."""
ERROR_METRIC = "mean_abs_error_mm"
"""The per-episode error summarised: IAE / duration, mm (over the episodes that kept the ball)."""
WORST = 10
"""Worst benches kept per controller (the Markdown shows the first five)."""


def loss_interval(losses: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Clopper-Pearson (exact binomial) interval of a loss rate ``losses / n``.

    Exact rather than Wilson's because the interesting case is 0 losses in many benches: its
    upper bound ``1 - (α/2)^(1/n)`` (3.7e-4 for 0 of 10 000 at 95 %) never undercovers.
    """
    from scipy.stats import beta

    if not (0 <= losses <= n and n > 0):
        raise ValueError(f"losses={losses}, n={n}: need 0 <= losses <= n and n >= 1")
    alpha = 1.0 - confidence
    low = 0.0 if losses == 0 else float(beta.ppf(alpha / 2, losses, n - losses + 1))
    high = 1.0 if losses == n else float(beta.ppf(1 - alpha / 2, losses + 1, n - losses))
    return low, high


def _rank(episode: dict[str, Any]) -> tuple[float, float, float]:
    """Worst first: a lost ball (the earliest loss first), then the largest error."""
    error = episode.get(ERROR_METRIC, math.nan)
    error = -error if math.isfinite(error) else math.inf
    lost_at = episode.get("lost_at_s", math.nan)
    return (0.0 if episode["lost"] else 1.0, lost_at if episode["lost"] else 0.0, error)


def randomized_summary(
    results: dict[str, Any], rows: list[Row], cache_dir: Path
) -> list[dict[str, Any]]:
    """One entry per controller on each randomised scenario of the run (see the module doc).

    The worst benches' drawn parameters are read from their recordings' meta.
    """
    entries: list[dict[str, Any]] = []
    for row in rows:
        scenario = SCENARIOS[row.scenario]
        if not scenario.randomize or scenario.variants:
            continue
        episodes = [
            e
            for e in results["episodes"]
            if e["scenario"] == row.scenario and e["controller"] == row.label
        ]
        n, losses = len(episodes), sum(e["lost"] for e in episodes)
        kept = [
            e[ERROR_METRIC]
            for e in episodes
            if not e["lost"] and not e["physics_warning"] and ERROR_METRIC in e
        ]
        low, high = loss_interval(losses, n)
        entry: dict[str, Any] = {
            "scenario": row.scenario,
            "controller": row.label,
            "benches": n,
            "losses": losses,
            "loss_rate": losses / n,
            "loss_ci_low": low,
            "loss_ci_high": high,
            "confidence": CONFIDENCE,
            "interval": "Clopper-Pearson",
            "physics_warnings": sum(e["physics_warning"] for e in episodes),
            "error_metric": ERROR_METRIC,
            "error_episodes": len(kept),
            "error_mean_mm": float(np.mean(kept)) if kept else math.nan,
            "error_max_mm": float(np.max(kept)) if kept else math.nan,
            "error_quantiles_mm": {
                f"p{100 * q:g}": float(np.quantile(kept, q)) if kept else math.nan
                for q in QUANTILES
            },
        }
        worst = []
        for e in sorted(episodes, key=_rank)[:WORST]:
            meta = read_recording(cache_dir, e["key"])["meta"]
            worst.append(
                {
                    "seed": e["seed"],
                    "key": e["key"],
                    "lost": e["lost"],
                    "lost_at_s": e.get("lost_at_s", math.nan),
                    ERROR_METRIC: e.get(ERROR_METRIC, math.nan),
                    "duration_s": meta["duration"],
                    "randomization": meta.get("randomization") or {},
                }
            )
        entry["worst"] = worst
        entry["controller_spec"] = meta["controller"] if worst else row.label
        entry["env_config"] = meta["env_config"] if worst else {}
        entries.append(entry)
    return entries


def replay(
    controller: str,
    seed: int,
    scenario: str = "robust",
    duration: float | None = None,
    bench: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Simulate bench ``seed`` of randomised ``scenario`` again, as the benchmark did.

    The episode is planned exactly as ``ballbeam bench`` plans it (same environment, seed and
    ``--duration`` cap; give the run's ``duration``, and for a run with ``--bench`` its table,
    ``env_config["bench"]`` in ``benchmark.json``) and recorded by
    :func:`~.episodes.record_episode`: the same recording, arrays and ``meta``.
    """
    config = BenchmarkConfig(
        controllers=(controller,),
        scenarios=(scenario,),
        episodes={scenario: seed + 1},
        duration=duration,
        bench=bench,
    )
    episodes, rows = plan_episodes(config)
    return record_episode(episodes[rows[0].keys[seed]])


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _rate(entry: dict[str, Any]) -> str:
    return (
        f"{entry['losses']}/{entry['benches']} = {100 * entry['loss_rate']:.3g} % "
        f"[{100 * entry['loss_ci_low']:.3g}, {100 * entry['loss_ci_high']:.3g}] %"
    )


def randomized_markdown(entries: list[dict[str, Any]], shown: int = 5) -> str:
    """The Markdown section of the randomised evaluations ("" when there are none)."""
    if not entries:
        return ""
    names = ", ".join(f"p{100 * q:g}" for q in QUANTILES)
    lines = []
    for name in dict.fromkeys(e["scenario"] for e in entries):
        rows = [e for e in entries if e["scenario"] == name]
        level = f"{100 * rows[0]['confidence']:g} %"
        lines += [
            "",
            f"## {name}: {rows[0]['benches']} randomised benches, the distribution",
            "",
            f"Loss rate with its {level} Clopper-Pearson (exact binomial) interval; the "
            f"quantiles of each episode's mean |e| over the benches that kept the ball.",
            "",
            f"| controller | lost, rate [{level} CI] | mean abs e {names}, max, mm |",
            "|---|---|---|",
        ]
        for e in rows:
            q = " / ".join(f"{v:.1f}" for v in e["error_quantiles_mm"].values())
            lines.append(f"| **{e['controller']}** | {_rate(e)} | {q} / {e['error_max_mm']:.1f} |")
        lines += ["", f"![{name} errors](plots/{name}_errors.png)", ""]
        for e in rows:
            lines += [
                f"Worst benches of **{e['controller']}** (lost first, then the largest mean "
                "|e|) and what their seed drew:",
                "",
                "| seed | lost at, s | mean abs e, mm | drawn parameters |",
                "|---:|---:|---:|---|",
            ]
            for w in e["worst"][:shown]:
                lost = f"{w['lost_at_s']:.2f}" if w["lost"] else "—"
                drawn = ", ".join(f"{k}={_value(v)}" for k, v in w["randomization"].items())
                lines.append(f"| {w['seed']} | {lost} | {w[ERROR_METRIC]:.1f} | {drawn} |")
            if e["worst"]:
                w = e["worst"][0]
                lines += [
                    "",
                    'Replay one (the same recording): `python -c "from '
                    "ballbeam_apps.benchmark.randomized import replay; "
                    f"r = replay({e['controller_spec']!r}, {w['seed']}, {name!r}, "
                    f"{w['duration_s']!r}); print(r['meta']['termination'])\"`; or "
                    f"`gymnasium.make('BallBeam-v0', **env_config).reset(seed={w['seed']})` "
                    "with the `env_config` of this row in `benchmark.json` draws the same bench.",
                    "",
                ]
    return "\n".join(lines).rstrip() + "\n"


def randomized_text(entries: list[dict[str, Any]]) -> str:
    """The randomised evaluations' lines of the summary printed at the end of a run."""
    lines = []
    for e in entries:
        q = e["error_quantiles_mm"]
        worst = e["worst"][0]["seed"] if e["worst"] else None
        lines.append(
            f"  {e['scenario']} {e['controller']}: lost {_rate(e)} ({100 * e['confidence']:g} % "
            f"{e['interval']}); mean|e| median {q['p50']:.1f} mm, p99 {q['p99']:.1f} mm, "
            f"max {e['error_max_mm']:.1f} mm; worst bench: seed {worst}"
        )
    return "\n".join(lines)


def plot_error_histograms(
    folder: Path, entries: list[dict[str, Any]], episodes: list[dict[str, Any]]
) -> list[str]:
    """``<scenario>_errors.png`` in ``folder`` for each randomised scenario; their paths."""
    paths = []
    for name in dict.fromkeys(e["scenario"] for e in entries):
        path = folder / f"{name}_errors.png"
        plot_error_histogram(path, [e for e in entries if e["scenario"] == name], episodes)
        paths.append(str(path))
    return paths


def plot_error_histogram(
    path: Path, entries: list[dict[str, Any]], episodes: list[dict[str, Any]]
) -> None:
    """Histogram of each controller's per-episode mean |e| on one randomised scenario."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    scenario = SCENARIOS[entries[0]["scenario"]]
    values = {
        e["controller"]: np.asarray(
            [
                r[ERROR_METRIC]
                for r in episodes
                if r["scenario"] == scenario.name
                and r["controller"] == e["controller"]
                and not r["lost"]
                and not r["physics_warning"]
                and ERROR_METRIC in r
            ],
            dtype=float,
        )
        for e in entries
    }
    pooled = np.concatenate([v for v in values.values() if v.size] or [np.zeros(1)])
    edges = np.histogram_bin_edges(pooled, bins=min(60, max(10, int(np.sqrt(pooled.size)))))
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    for i, e in enumerate(entries):
        color = f"C{i}"
        label = f"{e['controller']}: {e['benches']} benches, lost {_rate(e)}"
        ax.hist(
            values[e["controller"]], bins=edges, histtype="step", lw=1.5, color=color, label=label
        )
        median = e["error_quantiles_mm"]["p50"]
        if math.isfinite(median):
            ax.axvline(median, color=color, ls="--", lw=1, label=f"{e['controller']} median")
    ax.set_xlabel("mean |x − x_ref| of an episode, mm")
    ax.set_ylabel("benches")
    ax.set_title(f"{scenario.title} ({entries[0]['benches']} benches)")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)
