"""Closed-loop report: Côrte Real (2021)'s square test for ``pd``, ``place`` and ``lqr``.

Côrte Real (2021) §5.2: square reference, period 20 s, amplitude 175 mm, here for 60 s (three
periods, five set-point changes of 350 mm), on the full bench (GS-5515MG servo, Sharp sensors,
``obs_mode="sensor"``, no randomisation). Every controller runs with the sources' tuning and,
for ``place`` and ``lqr``, with the retuning for the simulated bench (``tuning="bench"``);
``lqr`` also with the reference model that it tracks (``tuning="fast"``).

For each run it prints (Markdown):

- IAE over the run, m·s (:func:`ballbeam_env.metrics.iae`), beside the *design's* IAE: the
  same test on the controller's own linear design (``linear_response``: Côrte Real (2021)'s
  G_mf for ``pd``, the sampled design model with a perfect estimate for ``place``/``lqr``);
- mean |x − x_ref|, mm, and the largest |x|, mm (the sensed travel ends at 225 mm);
- per set-point change (:func:`ballbeam_env.metrics.step_metrics`, from the change to the
  next one): the settling time in the 2 % band (7 mm, Côrte Real (2021) §4.2.1's criterion)
  and in the 5 % band (17.5 mm, the wide end of Nascimento (2021) §5.2's "2 % to 5 %"), and
  the overshoot, as the mean and the worst over the five changes, then every step in a
  second table;
- how often the ball was lost (the episode ended early and was restarted).

The computations are :mod:`ballbeam_apps.reports.closed_loop` and
:mod:`ballbeam_apps.reports.closed_loop_tables`.

Usage (from the repository root)::

    python scripts/closed_loop_report.py [--seed 0] [--duration 60] [--out FILE]
        [--ablation] [--estimators] [--settling]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ballbeam_apps.files import atomic_write
from ballbeam_apps.reports.closed_loop import run_square
from ballbeam_apps.reports.closed_loop_tables import (
    RUNS,
    ablation_table,
    estimator_table,
    markdown_tables,
    run_label,
    settling_table,
)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="env.reset seed (default 0)")
    parser.add_argument("--duration", type=float, default=60.0, help="s (default 60)")
    parser.add_argument("--out", type=Path, default=None, help="also write the tables here")
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="also run place/lqr variants with the servo or sensor flaws removed",
    )
    parser.add_argument(
        "--estimators",
        action="store_true",
        help="also measure the estimators on a held beam",
    )
    parser.add_argument(
        "--settling",
        action="store_true",
        help="also measure the 2 %% settling time with the sensing or the servo made ideal",
    )
    parser.add_argument(
        "--settling-seeds",
        type=int,
        default=3,
        help="--settling: reset seeds 0 … N−1 (default 3)",
    )
    args = parser.parse_args(argv)
    runs = []
    for name, kw in RUNS:
        runs.append(
            (run_label(name, kw), run_square(name, duration=args.duration, seed=args.seed, **kw))
        )
    text = markdown_tables(runs)
    if args.ablation:
        text += "\n" + ablation_table(seed=args.seed, duration=args.duration)
    if args.estimators:
        text += "\n" + estimator_table(seed=args.seed)
    if args.settling:
        if args.settling_seeds < 1:
            parser.error(f"--settling-seeds {args.settling_seeds}: allowed an integer >= 1")
        seeds = tuple(range(args.settling_seeds))
        text += "\n" + settling_table(seeds=seeds, duration=args.duration)
    command = "python scripts/closed_loop_report.py " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    text = f"<!-- {command.strip()} -->\n" + text
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(args.out, encoding="utf-8") as f:
            f.write(text)
    print(text)


if __name__ == "__main__":
    main()
