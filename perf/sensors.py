"""Cost of the sensor model: µs per ``SensorPair.adc_windows`` call (and of the firmware blocks).

The whole environment step's target is ≥ 165× real time on one core (≤ 121 µs per 20 ms
step), so one ``adc_windows`` call should cost a few tens of µs. Not a test: timings
depend on the machine and its load. Usage::

    python perf/sensors.py [--calls 20000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from ballbeam_env.sensors import (  # noqa: E402
    SensorPair,
    SensorParams,
    fuse_position,
    mode_filter,
    mode_filter_windows,
    range_from_code,
    readings_valid,
)


def per_call_us(function, calls: int, repeats: int) -> float:
    """Best of ``repeats`` runs of ``calls`` calls, µs per call (best: least disturbed)."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        function(calls)
        best = min(best, time.perf_counter() - start)
    return best / calls * 1e6


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    period = 0.02
    positions = 0.2 * np.sin(2 * np.pi * 0.1 * period * np.arange(args.calls))  # sine, 10 s
    positions = positions.tolist()

    def windows(params: SensorParams, randomize: bool = False):
        def run(calls: int) -> None:
            pair = SensorPair(params, seed=0, randomize=randomize)
            for k in range(calls):
                pair.adc_windows(k * period, positions[k])

        return run

    window = SensorPair(seed=0).adc_windows(0.0, 0.1)

    def firmware_blocks(calls: int) -> None:
        for _ in range(calls):
            left, right = mode_filter(window[0]), mode_filter(window[1])
            range_left, range_right = range_from_code(left, 0), range_from_code(right, 1)
            if readings_valid(range_left, range_right):
                fuse_position(range_left, range_right)

    def vector_mode(calls: int) -> None:
        for _ in range(calls):
            mode_filter_windows(window)

    rows = [
        ("adc_windows, bench sensors (cross-talk on)", windows(SensorParams())),
        ("adc_windows, cross-talk off", windows(SensorParams(crosstalk=False))),
        ("adc_windows, randomised units", windows(SensorParams(), randomize=True)),
        ("mode_filter_windows on (2, 36)", vector_mode),
        ("firmware blocks: 2 modes + 2 ranges + valid + fuse", firmware_blocks),
    ]
    print(f"{args.calls} calls, best of {args.repeats}")
    for name, function in rows:
        print(f"{name:55s} {per_call_us(function, args.calls, args.repeats):7.1f} µs/call")


if __name__ == "__main__":
    main()
