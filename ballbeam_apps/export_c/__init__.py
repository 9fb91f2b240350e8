"""``ballbeam export-c``: a controller as C for the bench's Arduino Uno, and its host library.

:func:`~ballbeam_apps.export_c.generate.export_c` writes the folder; :func:`main` is the
command line. ``docs/arduino.md`` describes the folder, the builds and the measured budgets.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

from ballbeam_apps.export_c.generate import export_c

__all__ = ["export_c", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ballbeam export-c",
        description="Write a controller as C: the whole firmware for the ATmega328P with the "
        "controller in place of its PD, the host library, and a Makefile (make -C DIR avr | "
        "host | cycles).",
    )
    parser.add_argument(
        "--controller",
        required=True,
        help="lqr_fast (or lqr_bench, lqr), ppo (a plain policy), or a plain PPO policy file "
        "(.zip with its card)",
    )
    parser.add_argument("--out", required=True, help="the folder to write")
    parser.add_argument(
        "--over-budget",
        action="store_true",
        help="write a residual policy (lqr_fast and a network) too: it does not fit the "
        "ATmega328P's cycles and RAM, but its host library runs (c:DIR)",
    )
    parser.add_argument(
        "--env-kwargs",
        default="{}",
        help="BallBeam-v0's keyword arguments the controller is built for, as JSON "
        "(default: none: the UFPA bench, sensor observation)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``ballbeam export-c --controller NAME --out DIR``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        env_kwargs = json.loads(args.env_kwargs)
    except json.JSONDecodeError as exc:
        raise SystemExit(f"ballbeam export-c: --env-kwargs is not JSON: {exc}") from exc
    if not isinstance(env_kwargs, dict):
        raise SystemExit("ballbeam export-c: --env-kwargs must be a JSON object")
    try:
        out = export_c(args.controller, args.out, env_kwargs, over_budget=args.over_budget)
    except ValueError as exc:
        raise SystemExit(str(exc)) from exc
    print(f"wrote {out}: make -C {out} host (the controller step), make -C {out} avr (firmware)")
    return 0
