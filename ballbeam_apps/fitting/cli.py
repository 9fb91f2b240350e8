"""``ballbeam fit LOG``: fit a bench file to a saved firmware log."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ballbeam fit",
        description="Fit the servo, sensors, rolling resistance and level of a bench to a "
        "saved log of the firmware's report lines (simulation-based); write a bench file.",
    )
    p.add_argument("log", type=Path, help="the saved log (serial monitor or pyserial script)")
    p.add_argument(
        "-o",
        "--out",
        type=Path,
        default=None,
        help="the bench file, .json or .toml (default: LOG with suffix .bench.json)",
    )
    p.add_argument(
        "--train",
        type=int,
        default=None,
        metavar="N",
        help="when the log's firmware settings are not the defaults: train on N simulated "
        "logs with its settings (a few CPU seconds each)",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from ballbeam_apps.files import atomic_write
    from ballbeam_apps.fitting.fit import fit_log
    from ballbeam_apps.fitting.simulate import FIT_PARAMETERS
    from ballbeam_env.bench_file import dumps

    out = args.out or args.log.with_name(args.log.name + ".bench.json")
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("json", "toml"):
        print(f"ballbeam fit: --out {out}: suffix .{fmt}; allowed: .json, .toml", file=sys.stderr)
        return 2
    try:
        raw = args.log.read_bytes()
    except OSError as exc:
        print(f"ballbeam fit: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        result = fit_log(raw.decode("utf-8", errors="replace"), args.log.name, train=args.train)
    except ValueError as exc:
        print(f"ballbeam fit: {exc}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    with atomic_write(out) as fh:
        fh.write(dumps(result.bench, fmt))
    log = result.log
    print(
        f"{args.log}: {log.counts['report']} report lines in {len(log.segments)} segment(s); "
        f"fitted in {elapsed:.1f} s -> {out}"
    )
    for note in result.notes:
        print(f"  note: {note}")
    print(f"  {'parameter':30s} {'value':>12s} {'±':>10s}  identifiable")
    for i, prior in enumerate(FIT_PARAMETERS):
        print(
            f"  {prior.name:30s} {result.values[i]:12.5g} {result.uncertainties[i]:10.3g}  "
            f"{'yes' if result.identifiable[i] else 'no'}"
        )
    return 0
