"""Simulated training logs for the fit: benches drawn from the prior, one 60 s log each."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ballbeam_apps.files import atomic_write
from ballbeam_apps.fitting.simulate import (
    FIT_PARAMETERS,
    bench_from_vector,
    draw_vector,
    simulate_log,
)
from controllers.firmware import FirmwareParams

__all__ = ["load_training_logs", "make_training_logs"]


def make_training_logs(
    folder: Path,
    n: int,
    seed: int,
    seconds: float = 60.0,
    firmware: FirmwareParams | None = None,
) -> None:
    """Simulate ``n`` logs into ``folder`` (``draw_<i>.txt`` + ``draws.json``); resumable.

    Draw ``i`` uses the bench ``draw_vector(default_rng([seed, i]))`` and reset seed
    ``seed * 100003 + i``, so a run can stop and resume and extend ``n``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    index_path = folder / "draws.json"
    index = json.loads(index_path.read_text()) if index_path.exists() else {}
    names = [p.name for p in FIT_PARAMETERS]
    for i in range(n):
        key = f"draw_{i:04d}"
        if key in index and (folder / f"{key}.txt").exists():
            continue
        values = draw_vector(np.random.default_rng([seed, i]))
        lines = simulate_log(bench_from_vector(values), seed * 100003 + i, seconds, firmware)
        with atomic_write(folder / f"{key}.txt", newline="") as fh:
            fh.write("".join(line + "\r\n" for line in lines))
        index[key] = dict(zip(names, map(float, values), strict=True))
        with atomic_write(index_path) as fh:
            json.dump(index, fh, indent=1)


def load_training_logs(folder: Path) -> tuple[list[str], np.ndarray]:
    """The logs' texts and their true parameter vectors (rows in :data:`FIT_PARAMETERS` order)."""
    index = json.loads((folder / "draws.json").read_text())
    texts, rows = [], []
    for key in sorted(index):
        with open(folder / f"{key}.txt", encoding="utf-8", newline="") as fh:
            texts.append(fh.read())
        rows.append([index[key][p.name] for p in FIT_PARAMETERS])
    return texts, np.array(rows)
