"""The fit checked on hidden benches: coverage, accuracy, and the response reproduced.

Benches drawn from the prior (seeds apart from the training's), a 60 s log simulated on each,
fitted; then per parameter: how often the true value lies within the stated uncertainty, the
median error. For some draws the square-response metrics of the log are compared with those of
the fitted bench, against the hidden bench's own seed-to-seed spread.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ballbeam_apps.fitting.features import square_metrics
from ballbeam_apps.fitting.fit import fit_log
from ballbeam_apps.fitting.log import parse_log
from ballbeam_apps.fitting.simulate import (
    FIT_PARAMETERS,
    bench_from_vector,
    draw_vector,
    simulate_log,
)

__all__ = ["CoverageDraw", "hidden_draw", "metrics_check"]


@dataclass
class CoverageDraw:
    """One hidden bench and its fit."""

    truth: np.ndarray
    values: np.ndarray
    uncertainties: np.ndarray
    fit_s: float
    log_text: str

    @property
    def within(self) -> np.ndarray:
        return np.abs(self.values - self.truth) <= self.uncertainties


def hidden_draw(seed: int, i: int, seconds: float = 60.0) -> CoverageDraw:
    """Draw bench ``i`` of ``seed`` (kept from the fitter), simulate its log, fit it."""
    truth = draw_vector(np.random.default_rng([seed, i]))
    lines = simulate_log(bench_from_vector(truth), seed * 100003 + i, seconds)
    text = "".join(line + "\r\n" for line in lines)
    start = time.perf_counter()
    result = fit_log(text, f"hidden-{seed}-{i}")
    return CoverageDraw(
        truth, result.values, result.uncertainties, time.perf_counter() - start, text
    )


def metrics_check(draw: CoverageDraw, seeds: int, seed0: int = 500) -> dict[str, dict[str, float]]:
    """The log's square metrics, the fitted bench's (mean over ``seeds`` runs) and the hidden
    bench's seed-to-seed spread (σ over ``seeds`` other runs); per metric, whether
    |fitted − log| ≤ 2σ."""
    log_m = square_metrics(parse_log(draw.log_text))
    hidden = [_metrics(bench_from_vector(draw.truth), seed0 + s) for s in range(seeds)]
    fitted = [_metrics(bench_from_vector(draw.values), seed0 + 1000 + s) for s in range(seeds)]
    out = {}
    for name, value in log_m.items():
        sigma = float(np.nanstd([h[name] for h in hidden], ddof=1))
        fit_mean = float(np.nanmean([f[name] for f in fitted]))
        out[name] = {
            "log": value,
            "fitted": fit_mean,
            "hidden_sigma": sigma,
            "within_2sigma": bool(abs(fit_mean - value) <= 2 * sigma),
        }
    return out


def _metrics(bench, seed: int) -> dict[str, float]:
    lines = simulate_log(bench, seed)
    return square_metrics(parse_log("\n".join(lines)))


def summary(draws: list[CoverageDraw]) -> list[dict[str, float | str | bool]]:
    """Per parameter: coverage, median |error|, stated uncertainty, quarter range."""
    within = np.array([d.within for d in draws])
    err = np.array([np.abs(d.values - d.truth) for d in draws])
    width = np.array([d.uncertainties for d in draws])
    rows = []
    for j, p in enumerate(FIT_PARAMETERS):
        rows.append(
            {
                "parameter": p.name,
                "coverage": float(within[:, j].mean()),
                "median_abs_error": float(np.median(err[:, j])),
                "p90_abs_error": float(np.quantile(err[:, j], 0.9)),
                "stated_uncertainty": float(np.median(width[:, j])),
                "quarter_range": 0.25 * p.span,
                "identifiable": bool(np.median(width[:, j]) <= 0.25 * p.span),
            }
        )
    return rows
