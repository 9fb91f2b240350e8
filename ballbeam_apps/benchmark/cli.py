"""``ballbeam bench``: the benchmark's command line (options, ``--list``, exit status)."""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from ballbeam_apps.benchmark.config import DEFAULT_CONTROLLERS, BenchmarkConfig, BenchmarkError
from ballbeam_apps.benchmark.episodes import worker_init
from ballbeam_apps.benchmark.randomized import randomized_text
from ballbeam_apps.benchmark.report import summary_text
from ballbeam_apps.benchmark.run import run_benchmark
from ballbeam_apps.benchmark.scenarios import (
    DEFAULT_SCENARIOS,
    SCENARIO_NAMES,
    SCENARIOS,
    flaw_variants,
)
from ballbeam_apps.controller_specs import registered_controllers

__all__ = ["build_parser", "main"]


def _csv_list(text: str) -> tuple[str, ...]:
    return tuple(item.strip() for item in text.split(",") if item.strip())


def _episodes_arg(text: str) -> dict[str, int]:
    result = {}
    for item in _csv_list(text):
        name, sep, count = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(
                f"{item!r}: expected NAME=N (e.g. robust=20,random_steps=5); scenarios: "
                f"{', '.join(SCENARIO_NAMES)}"
            )
        try:
            result[name.strip()] = int(count)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{item!r}: N must be an integer") from None
    return result


def _size_arg(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"(\d+)[x×](\d+)", text.strip())
    if not match:
        raise argparse.ArgumentTypeError(f"{text!r}: expected WIDTHxHEIGHT, e.g. 640x480")
    width, height = int(match[1]), int(match[2])
    if not (16 <= width <= 640 and 16 <= height <= 480):
        raise argparse.ArgumentTypeError(
            f"{text!r}: allowed 16x16 .. 640x480 (the scene's offscreen buffer)"
        )
    return width, height


def build_parser(prog: str = "ballbeam bench") -> argparse.ArgumentParser:
    """The ``ballbeam bench`` argument parser (its ``--help`` lists every scenario)."""
    scenario_help = "\n".join(
        f"  {s.name:<13} {s.description} [{s.duration:g} s, {s.episodes} seed(s)]"
        for s in SCENARIOS.values()
    )
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Compare the bench's controllers headless: tables, plots, videos.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            "scenarios:\n" + scenario_help + "\n\ncontrollers: any name make_controller knows "
            "(pd, place, lqr, ppo, ... as installed; `--list` shows them) or a policy file.\n"
            "Finished episodes are cached in DIR/.cache: a rerun resumes; --force recomputes."
        ),
    )
    parser.add_argument(
        "--controllers",
        type=_csv_list,
        default=DEFAULT_CONTROLLERS,
        metavar="LIST",
        help=f"comma-separated controllers (default: {','.join(DEFAULT_CONTROLLERS)})",
    )
    parser.add_argument(
        "--scenarios",
        type=_csv_list,
        default=None,
        metavar="LIST",
        help=f"comma-separated scenarios from: {', '.join(SCENARIO_NAMES)} (default: all; "
        "robust alone with --randomized)",
    )
    parser.add_argument(
        "--randomized",
        type=int,
        default=None,
        metavar="N",
        help="the robust scenario on N randomised benches (e.g. 10000), summarised as a loss "
        "rate with its confidence interval, error quantiles, a histogram and the worst benches",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run the episodes as Ray tasks on the cluster at ADDRESS (host:port or auto), or on "
        "a local Ray instance without ADDRESS (needs the extra: pip install 'ballbeam[cluster]')",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        metavar="DIR",
        help="output directory (default: results/)",
    )
    parser.add_argument(
        "--video",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="render the mp4 videos (default: on)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=min(2, os.cpu_count() or 1),
        metavar="N",
        help="parallel worker processes (default: min(2, cores))",
    )
    parser.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="N",
        help="seeds per scenario, for every scenario (default: each scenario's own, see below)",
    )
    parser.add_argument(
        "--episodes",
        type=_episodes_arg,
        default={},
        metavar="NAME=N,...",
        help="seeds for some scenarios, e.g. robust=20 (overrides --seeds)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="cap every episode at S seconds (quick runs, tests)",
    )
    parser.add_argument(
        "--tap-velocity",
        type=float,
        default=-0.3,
        metavar="V",
        help="the disturbance test's velocity impulse, m/s (default -0.3: toward the middle)",
    )
    parser.add_argument(
        "--video-fps",
        type=float,
        default=25.0,
        metavar="F",
        help="video frame rate; frames are every (50/F)-th control step (default 25: real time)",
    )
    parser.add_argument(
        "--video-size",
        type=_size_arg,
        default=(640, 480),
        metavar="WxH",
        help="video frame size per panel, the strip chart below it excluded (default 640x480)",
    )
    parser.add_argument(
        "--video-preset",
        default="veryfast",
        metavar="P",
        help="x264 preset of the mp4s, ultrafast..veryslow (default veryfast)",
    )
    parser.add_argument(
        "--video-strip",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="a strip chart of x(t) and x_ref(t) so far under each video panel (default: on)",
    )
    parser.add_argument(
        "--force", action="store_true", help="ignore the episode cache and recompute everything"
    )
    parser.add_argument(
        "--no-progress",
        dest="progress",
        action="store_false",
        help="no progress bars or start line",
    )
    parser.add_argument(
        "--bench", metavar="PATH", help="a bench file (`ballbeam fit`) instead of the nominal bench"
    )
    parser.add_argument(
        "--list", action="store_true", help="list the controllers and scenarios and exit"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``ballbeam bench``: parse ``argv``, run, print the summary; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list:
        registry = registered_controllers()
        print("controllers: " + ", ".join(sorted(registry)) + ", or a policy file path")
        print("scenarios:")
        for s in SCENARIOS.values():
            print(f"  {s.name:<13} {s.description}")
        if "nominal" in flaw_variants():
            print("flaw variants: " + ", ".join(flaw_variants()))
        return 0
    bench = None
    if args.bench is not None:
        from ballbeam_env.bench_file import load_bench, to_document

        try:
            bench = to_document(load_bench(args.bench))
        except (OSError, ValueError) as exc:
            print(f"ballbeam bench: error: --bench: {exc}", file=sys.stderr)
            return 2
    scenarios = args.scenarios
    if scenarios is None:
        scenarios = ("robust",) if args.randomized is not None else DEFAULT_SCENARIOS
    episodes = dict(args.episodes)
    if args.randomized is not None:
        if args.randomized < 1 or "robust" not in scenarios:
            parser.error(
                f"--randomized {args.randomized}: N >= 1 benches of the robust scenario "
                "(which --scenarios must then include)"
            )
        episodes["robust"] = args.randomized
    config = BenchmarkConfig(
        controllers=tuple(args.controllers),
        scenarios=tuple(scenarios),
        out=args.out,
        video=args.video,
        jobs=args.jobs,
        seeds=args.seeds,
        episodes=episodes,
        duration=args.duration,
        tap_velocity=args.tap_velocity,
        video_fps=args.video_fps,
        video_size=args.video_size,
        video_preset=args.video_preset,
        video_strip=args.video_strip,
        progress=args.progress,
        force=args.force,
        bench=bench,
    )
    worker_init()  # the in-process (--jobs 1) runs are timed single-threaded too
    # (and SIGTERM becomes an interrupt here too)
    executor = None
    try:
        if args.ray is not None:
            # Only here: the local path never imports Ray.
            from ballbeam_apps.cluster.executor import RayExecutor

            executor = RayExecutor(None if args.ray == "local" else args.ray)
        results = run_benchmark(config, argv, executor)
    except BenchmarkError as exc:
        print(f"ballbeam bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "ballbeam bench: interrupted; finished episodes are cached, rerun to resume",
            file=sys.stderr,
        )
        return 130
    finally:
        if executor is not None:
            executor.close()
    print(summary_text(results, Path(config.out)))
    if results["randomized"]:
        print(randomized_text(results["randomized"]))
    return 0
