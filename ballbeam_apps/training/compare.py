"""``train/evaluate.py``: compare controllers on training's evaluation cases, as tables.

Each controller (a registered name or a checkpoint path) runs the nominal cases and, with
``--randomized N``, the same references on N randomised benches (held-out reset seeds); the
tables give the mean error, lost balls and the square test's step responses.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_apps.files import atomic_write
from ballbeam_apps.training.evaluation import EpisodeResult, EvalCase, evaluate_cases

__all__ = ["controller_factory", "evaluate_main"]


def controller_factory(name: str) -> Callable[[Any], Any]:
    """``f(env)`` building the controller ``name`` (registered, or a checkpoint path)."""
    from controllers import make_controller

    return lambda env: make_controller(name, env)


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    """Print the comparison tables (``train/evaluate.py``; see ``--help``)."""
    p = argparse.ArgumentParser(
        prog="train/evaluate.py", description="Compare controllers on BallBeam-v0."
    )
    p.add_argument(
        "--controllers",
        default="pd,ppo",
        help="registered names (pd, place, lqr, lqr_bench, lqr_fast, ppo) or checkpoint .zip paths",
    )
    p.add_argument("--scenarios", default="square,sine,random_steps")
    p.add_argument("--seeds", default="1", help="reset seeds for random_steps, e.g. 1,2,3")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--randomized", type=int, default=0, help="also N randomised benches")
    p.add_argument("--randomized-seed0", type=int, default=1000)
    p.add_argument("--json", default=None, help="write all results to this file")
    args = p.parse_args(list(argv) if argv is not None else None)
    import torch

    torch.set_num_threads(1)

    names = [c for c in args.controllers.split(",") if c]
    kinds = [s for s in args.scenarios.split(",") if s]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    nominal = []
    for kind in kinds:
        for seed in seeds if kind == "random_steps" else seeds[:1]:
            label = kind if kind != "random_steps" or len(seeds) == 1 else f"{kind}#{seed}"
            nominal.append(EvalCase(label, kind, seed, args.seconds))
    randomized = [
        EvalCase(f"{kind}@rand{i}", kind, args.randomized_seed0 + i, args.seconds, True)
        for i in range(args.randomized)
        for kind in kinds
    ]
    results: dict[str, list[EpisodeResult]] = {}
    for name in names:
        t0 = time.perf_counter()
        results[name] = evaluate_cases(controller_factory(name), nominal + randomized)
        print(f"# {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    print(_table(names, results, nominal, randomized))
    if args.json:
        data = {n: [r.to_dict() for r in rs] for n, rs in results.items()}
        with atomic_write(Path(args.json)) as f:
            f.write(json.dumps(data, indent=1))
    return 0


def _table(
    names: Sequence[str],
    results: dict[str, list[EpisodeResult]],
    nominal: Sequence[EvalCase],
    randomized: Sequence[EvalCase],
) -> str:
    lines = ["## Full bench (no randomisation): mean |x − x_ref| (mm), balls lost", ""]
    head = "| scenario | " + " | ".join(names) + " |"
    if len(names) > 1:
        head += " " + " | ".join(f"{n} vs {names[0]}" for n in names[1:]) + " |"
    lines += [head, "|" + "---|" * (head.count("|") - 1)]
    by = {n: {r.scenario: r for r in rs} for n, rs in results.items()}
    for s in nominal:
        cells = [f"{1e3 * by[n][s.name].mean_abs_error:.1f}" for n in names]
        cells = [
            c + (" LOST" if by[n][s.name].lost else "") for c, n in zip(cells, names, strict=True)
        ]
        base = by[names[0]][s.name].mean_abs_error
        rel = [f"{100 * (by[n][s.name].mean_abs_error / base - 1):+.0f} %" for n in names[1:]]
        lines.append(f"| {s.name} | " + " | ".join(cells + rel) + " |")
    squares = [s for s in nominal if s.reference == "square"]
    if squares:
        lines += ["", "## Square test, 350 mm steps (2 % band = 7 mm)", ""]
        lines += [
            "| controller | step t0 (s) | settling 2 % (s) | overshoot (%) | effort (° TV, 5 s) |",
            "|---|---|---|---|---|",
        ]
        for n in names:
            for st in by[n][squares[0].name].steps:
                ts = st["settling_time"]
                lines.append(
                    f"| {n} | {st['t0']:.1f} | {'∞' if ts is None else f'{ts:.2f}'} | "
                    f"{100 * st['overshoot']:.1f} | {st['effort_deg']:.0f} |"
                )
    if randomized:
        lines += ["", f"## {len(randomized)} randomised episodes", ""]
        lines += ["| controller | mean of mean |e| (mm) | worst (mm) | lost | wins vs first |"]
        lines += ["|---|---|---|---|---|"]
        for n in names:
            rs = [by[n][s.name] for s in randomized]
            maes = np.array([r.mean_abs_error for r in rs])
            wins = sum(
                by[n][s.name].mean_abs_error < by[names[0]][s.name].mean_abs_error
                for s in randomized
            )
            lines.append(
                f"| {n} | {1e3 * maes.mean():.1f} | {1e3 * maes.max():.1f} | "
                f"{sum(r.lost for r in rs)} | {wins}/{len(rs)} |"
            )
    return "\n".join(lines)
