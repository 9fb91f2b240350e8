"""Train the fit's shipped model (ballbeam_apps/fitting/model_default.json).

Simulates N benches drawn from the fit's prior, one 60 s square-wave log each on the
firmware's defaults (resumable: the logs are kept in --logs), then trains and writes the model.

    nice -n 10 python scripts/fit_train.py --n 240 --logs fit-train-logs
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ballbeam_apps.files import atomic_write
from ballbeam_apps.fitting.features import features
from ballbeam_apps.fitting.log import parse_log
from ballbeam_apps.fitting.model import train_model
from ballbeam_apps.fitting.simulate import FIT_PARAMETERS
from ballbeam_apps.fitting.training_logs import load_training_logs, make_training_logs

OUT = Path(__file__).resolve().parents[1] / "ballbeam_apps" / "fitting" / "model_default.json"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--n", type=int, default=240, help="training benches (default 240)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--logs", type=Path, default=Path("fit-train-logs"))
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args()
    start = time.perf_counter()
    make_training_logs(args.logs, args.n, args.seed)
    texts, theta = load_training_logs(args.logs)
    texts, theta = texts[: args.n], theta[: args.n]
    x = np.array([features(parse_log(t)) for t in texts])
    model = train_model(x, theta, firmware={})
    with atomic_write(args.out) as fh:
        fh.write(model.to_json())
    print(f"{len(texts)} logs, {time.perf_counter() - start:.0f} s; model -> {args.out}")
    print(f"{'parameter':30s} {'span':>10s} {'q50':>10s} {'q95 (stated)':>13s} identifiable")
    for prior, width, err, ok in zip(
        FIT_PARAMETERS, model.half_width, model.cv_abs_error, model.identifiable(), strict=True
    ):
        print(f"{prior.name:30s} {prior.span:10.4g} {err['q50']:10.4g} {width:13.4g} {ok}")


if __name__ == "__main__":
    main()
