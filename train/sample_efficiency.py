"""Sample efficiency of training runs: ``python train/sample_efficiency.py RUN_DIR [RUN_DIR ...]``.

Reads each run's ``eval.csv`` (written by the evaluation callback of
:func:`ballbeam_apps.training.main`) and ``config.json`` and prints a markdown table: for every
evaluation, the environment steps, the wall time, the steps per second, the score (mean of the
three scenarios' mean |x − x_ref| relative to the PD's, +1 per lost ball; lower is better,
1 = the PD) and the three mean errors in mm. The PD's own errors head the table.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path


def rows(run_dir: Path) -> list[dict[str, str]]:
    """The evaluations of one run (``eval.csv``), oldest first."""
    file = run_dir / "eval.csv"
    if not file.is_file():
        raise SystemExit(f"{str(file)!r} does not exist: is {str(run_dir)!r} a training run?")
    with file.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="train/sample_efficiency.py", description=__doc__)
    p.add_argument("runs", nargs="+", type=Path, help="run directories")
    args = p.parse_args(argv)
    out = [
        "| run | algo | steps | wall (s) | steps/s | score | square (mm) | sine (mm) "
        "| random steps (mm) | lost |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run_dir in args.runs:
        config = json.loads((run_dir / "config.json").read_text(encoding="utf-8"))
        algo = config["run"]["algo"]
        if config["hyperparams"].get("residual"):
            algo += " (residual on pd)"
        for r in rows(run_dir):
            steps, wall = int(r["timesteps"]), float(r["wall_time_s"])
            out.append(
                f"| {run_dir.name} | {algo} | {steps} | {wall:.0f} | {steps / wall:.0f} | "
                f"{float(r['score']):.3f} | {float(r['square_mae_mm']):.1f} | "
                f"{float(r['sine_mae_mm']):.1f} | {float(r['random_steps_mae_mm']):.1f} | "
                f"{r['lost']} |"
            )
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
