"""The fit's regression: bench parameters from a log's statistics, with calibrated widths.

Simulation-based: benches are drawn from the prior (:data:`~.simulate.FIT_PARAMETERS`), a
60 s square-wave log simulated on each (:func:`~.simulate.simulate_log`), and each parameter
regressed on the logs' statistics (:func:`~.features.features`). The sensors' periods are
measured directly (their statistic *is* the estimate); every other parameter is a ridge
regression on the standardised statistics (and their squares, where cross-validation
prefers them). Each parameter's stated uncertainty is a
split-conformal half-width: the 95 % quantile of its cross-validated absolute error over the
training draws, so that under the prior it covers the true value on 95 % of benches. A
parameter whose half-width exceeds a quarter of its prior range is marked not identifiable.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from importlib import resources

import numpy as np

from ballbeam_apps.fitting.features import FEATURE_NAMES
from ballbeam_apps.fitting.simulate import FIT_PARAMETERS

__all__ = ["FitModel", "default_model", "train_model"]

COVERAGE = 0.95
_LAMBDAS = (0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
_DIRECT = {"sensors.period_left_s": "period_s_left", "sensors.period_right_s": "period_s_right"}


@dataclass
class FitModel:
    """A trained fit (JSON-able: :meth:`to_json`, :meth:`from_json`)."""

    parameters: list[str]
    features: list[str]
    mean: list[float]
    scale: list[float]
    coef: list[list[float]]
    """Per parameter: intercept then one weight per design column (empty for a direct one)."""
    quadratic: list[bool]
    """Per parameter: the design holds the squares of the statistics too."""
    half_width: list[float]
    """Per parameter: the stated uncertainty (same unit)."""
    cv_abs_error: list[dict[str, float]]
    """Per parameter: median, 90 % and 95 % quantiles of the cross-validated absolute error."""
    n_train: int
    firmware: dict[str, float]
    """The firmware settings the training logs were made with."""
    seconds: float

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """(values, uncertainties, notes) for one log's statistics ``x``."""
        values, widths, notes = [], [], []
        z = _standardise(x[None, :], np.array(self.mean), np.array(self.scale))[0]
        for i, name in enumerate(self.parameters):
            prior = FIT_PARAMETERS[i]
            if name in _DIRECT:
                v = x[self.features.index(_DIRECT[name])]
                if not np.isfinite(v):
                    notes.append(f"{name}: too few changes of that sensor's reading in the log")
                    values.append(0.5 * (prior.low + prior.high))
                    widths.append(0.5 * prior.span)
                    continue
                values.append(float(v))
            else:
                w = np.array(self.coef[i])
                d = _design(z[None, :], self.quadratic[i])[0]
                values.append(float(np.clip(w[0] + d @ w[1:], prior.low, prior.high)))
            widths.append(self.half_width[i])
        return np.array(values), np.array(widths), notes

    def identifiable(self) -> list[bool]:
        """Per parameter: is the stated uncertainty at most a quarter of the prior range?"""
        return [w <= 0.25 * p.span for w, p in zip(self.half_width, FIT_PARAMETERS, strict=True)]

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> FitModel:
        return cls(**json.loads(text))


def _standardise(x: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
    z = (x - mean) / scale
    return np.where(np.isfinite(z), z, 0.0)  # a missing statistic: the training mean


def _design(z: np.ndarray, quadratic: bool) -> np.ndarray:
    return np.c_[z, z**2] if quadratic else z


def _ridge(z: np.ndarray, y: np.ndarray, lam: float) -> np.ndarray:
    a = np.c_[np.ones(len(z)), z]
    reg = lam * np.eye(a.shape[1])
    reg[0, 0] = 0.0
    return np.linalg.solve(a.T @ a + reg, a.T @ y)


def train_model(
    x: np.ndarray,
    theta: np.ndarray,
    *,
    firmware: dict[str, float],
    seconds: float = 60.0,
    folds: int = 5,
) -> FitModel:
    """Train on statistics ``x`` (n × features) and true parameters ``theta`` (n × params)."""
    n = len(x)
    mean = np.nanmean(x, axis=0)
    scale = np.nanstd(x, axis=0)
    scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    mean = np.where(np.isfinite(mean), mean, 0.0)
    z = _standardise(x, mean, scale)
    folds = max(2, min(folds, n))
    fold = np.arange(n) % folds
    coef, widths, summaries, quad = [], [], [], []
    for i, prior in enumerate(FIT_PARAMETERS):
        y = theta[:, i]
        if prior.name in _DIRECT:
            est = x[:, FEATURE_NAMES.index(_DIRECT[prior.name])]
            err = np.abs(est - y)[np.isfinite(est)]
            coef.append([])
            quad.append(False)
        else:
            best = None
            for quadratic in (False, True):
                d = _design(z, quadratic)
                for lam in _LAMBDAS:
                    cv = np.empty(n)
                    for k in range(folds):
                        w = _ridge(d[fold != k], y[fold != k], lam)
                        cv[fold == k] = np.clip(w[0] + d[fold == k] @ w[1:], prior.low, prior.high)
                    e = np.abs(cv - y)
                    if best is None or np.quantile(e, COVERAGE) < np.quantile(best[2], COVERAGE):
                        best = (quadratic, lam, e)
            assert best is not None
            err = best[2]
            coef.append(_ridge(_design(z, best[0]), y, best[1]).tolist())
            quad.append(best[0])
        level = min(1.0, COVERAGE * (1 + 1 / max(len(err), 1)))
        widths.append(float(np.quantile(err, level)) if len(err) else 0.5 * prior.span)
        summaries.append(
            {q: float(np.quantile(err, v)) for q, v in (("q50", 0.5), ("q90", 0.9), ("q95", 0.95))}
        )
    return FitModel(
        parameters=[p.name for p in FIT_PARAMETERS],
        features=list(FEATURE_NAMES),
        mean=mean.tolist(),
        scale=scale.tolist(),
        coef=coef,
        quadratic=quad,
        half_width=widths,
        cv_abs_error=summaries,
        n_train=n,
        firmware=dict(firmware),
        seconds=seconds,
    )


def default_model() -> FitModel:
    """The shipped model: trained on the firmware's defaults, 60 s square-wave logs
    (``scripts/fit_train.py`` makes it)."""
    text = resources.files("ballbeam_apps.fitting").joinpath("model_default.json").read_text()
    return FitModel.from_json(text)
