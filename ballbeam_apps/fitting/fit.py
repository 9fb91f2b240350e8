"""Fit a bench file to a saved firmware log (``ballbeam fit LOG``)."""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ballbeam_apps.fitting.features import features
from ballbeam_apps.fitting.log import (
    CYCLE_S,
    ParsedLog,
    default_settings,
    firmware_params,
    parse_log,
)
from ballbeam_apps.fitting.model import FitModel, default_model, train_model
from ballbeam_apps.fitting.simulate import FIT_PARAMETERS, bench_from_vector
from ballbeam_apps.fitting.training_logs import load_training_logs, make_training_logs
from ballbeam_env.bench_file import BenchFile

__all__ = ["FitResult", "fit_log", "log_settings"]


@dataclass
class FitResult:
    """A fit: the bench file, the values and widths, and what the log was like."""

    bench: BenchFile
    values: np.ndarray
    uncertainties: np.ndarray
    identifiable: list[bool]
    log: ParsedLog
    notes: list[str] = field(default_factory=list)


def log_settings(log: ParsedLog) -> dict[str, float]:
    """The settings of the log's longest segment (the defaults when it has none)."""
    if not log.segments:
        return {}
    return max(log.segments, key=lambda s: s.cycles).settings


def _changed_settings(log: ParsedLog, model: FitModel) -> dict[str, float]:
    """The longest segment's settings that differ from the model's training settings."""
    trained = {**default_settings(), **model.firmware}
    return {
        k: v
        for k, v in log_settings(log).items()
        if k not in trained or not math.isclose(trained[k], v, abs_tol=1e-6)
    }


def train_for(settings: dict[str, float], n: int, seed: int = 1) -> FitModel:
    """A model trained on ``n`` logs simulated with these firmware settings (slow: a few
    seconds of CPU per log)."""
    firmware = firmware_params(settings)
    with tempfile.TemporaryDirectory(prefix="ballbeam-fit-") as folder:
        make_training_logs(Path(folder), n, seed, firmware=firmware)
        texts, theta = load_training_logs(Path(folder))
    x = np.array([features(parse_log(t)) for t in texts])
    return train_model(x, theta, firmware=dict(settings))


def fit_log(
    text: str, source: str, model: FitModel | None = None, train: int | None = None
) -> FitResult:
    """Fit the bench that made the log ``text`` (named ``source`` in the bench file).

    ``model``: default the shipped one (the firmware's defaults); ``train``: simulate this
    many logs with the log's own settings and train on them instead.
    """
    log = parse_log(text)
    notes = list(log.notes)
    if not log.segments:
        raise ValueError(f"{source}: no report lines (of eight numbers) in the log")
    model = model or default_model()
    changed = _changed_settings(log, model)
    if changed and train:
        notes.append(f"training on {train} logs simulated with the log's settings {changed}")
        model = train_for(log_settings(log), train)
    elif changed:
        notes.append(
            f"the log's settings {changed} differ from those the model was trained with "
            "(the firmware's defaults): the stated uncertainties do not apply; "
            "--train N trains on simulated logs with the log's settings"
        )
    seconds = log.report_cycles * CYCLE_S
    if seconds < 0.9 * model.seconds:
        notes.append(
            f"{seconds:.0f} s of report lines; the model's uncertainties are for "
            f"{model.seconds:.0f} s logs"
        )
    values, widths, predict_notes = model.predict(features(log))
    notes += predict_notes
    identifiable = [  # a period this log could not measure is stated prior-wide
        ok and w <= 0.25 * p.span
        for ok, w, p in zip(model.identifiable(), widths, FIT_PARAMETERS, strict=True)
    ]
    extra = []
    for i, prior in enumerate(FIT_PARAMETERS):
        entry = {
            "identifiable": bool(identifiable[i]),
            "prior": [prior.low, prior.high],
            "unit": prior.unit,
        }
        if prior.name.startswith("sensors.period_"):
            entry["latency_s"] = float(values[i])
            entry["note"] = "the model's latency is one update period: fitted with it"
        extra.append(entry)
    bench = bench_from_vector(values, widths, source, extra)
    return FitResult(bench, values, widths, identifiable, log, notes)
