"""The learning curve of a training run: evaluation mean |e| against env steps and wall time.

    python scripts/learning_curve.py runs/ppo_seed1 --out docs/img/learning_curve.png

Reads the run's ``eval.csv`` (one row per evaluation of ``ballbeam train``'s callback: the
nominal bench's square, sine and random-step tests, 60 s each) and draws each scenario's mean
|x − x_ref| against the env steps (left) and the wall time (right), with the PD's and
``lqr_fast``'s errors on the same episodes as horizontal lines (evaluated here by the
training's own evaluation code). The figure is written atomically.
"""

from __future__ import annotations

import argparse
import csv
import os
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from ballbeam_apps.files import atomic_write  # noqa: E402
from ballbeam_apps.training.evaluation import EVAL_CASES, reference_scores  # noqa: E402

SCENARIOS = tuple(case.name for case in EVAL_CASES)
BASELINES = ("pd", "lqr_fast")
AXES = (("timesteps", "env steps (millions)", 1e-6), ("wall_time_s", "wall time (min)", 1 / 60))


def read_eval_csv(run_dir: Path) -> list[dict[str, float]]:
    """The rows of ``RUN/eval.csv`` as numbers (the file must exist and hold one row)."""
    path = run_dir / "eval.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: no such file (a run of `ballbeam train` with evaluation)")
    with path.open(newline="") as f:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    if not rows:
        raise SystemExit(f"{path}: no evaluation rows yet")
    return rows


def baseline_errors() -> dict[str, dict[str, float]]:
    """Mean |e| in mm of each baseline controller on the evaluation's nominal cases."""
    return {
        name: {k: 1e3 * v for k, v in reference_scores(EVAL_CASES, controller=name).items()}
        for name in BASELINES
    }


def plot(
    rows: Sequence[dict[str, float]], baselines: dict[str, dict[str, float]], out: Path
) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(SCENARIOS), 2, figsize=(10, 2.6 * len(SCENARIOS)), sharey="row")
    styles = {"pd": ("tab:gray", "--"), "lqr_fast": ("tab:green", ":")}
    for i, scenario in enumerate(SCENARIOS):
        column = f"{scenario}_mae_mm"
        for j, (xkey, xlabel, scale) in enumerate(AXES):
            ax = axes[i, j]
            ax.plot([scale * r[xkey] for r in rows], [r[column] for r in rows], "o-", label="ppo")
            for name, (colour, style) in styles.items():
                ax.axhline(baselines[name][scenario], color=colour, ls=style, label=name)
            ax.set_xlabel(xlabel)
            ax.set_ylabel(f"{scenario}: mean |e| (mm)")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("Evaluation on the nominal bench, 60 s per scenario")
    fig.tight_layout()
    with atomic_write(out, "wb") as f:
        fig.savefig(f, format="png", dpi=90)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path, help="a `ballbeam train` run folder")
    parser.add_argument("--out", type=Path, default=Path("learning_curve.png"), help="PNG path")
    args = parser.parse_args(argv)
    rows = read_eval_csv(args.run_dir)
    plot(rows, baseline_errors(), args.out)
    print(f"wrote {args.out} ({len(rows)} evaluations)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
