"""A controller's C export scored beside the Python controller: the benchmark within 5 %?

    python scripts/export_c_scores.py CONTROLLER [--out DIR] [--seeds 3] [--jobs 1]

CONTROLLER is what ``ballbeam export-c --controller`` takes (``lqr_fast``, ``ppo``, a plain
policy file). The script exports it into ``DIR/c``, builds the host library as flashed
(``make host CAPACITY=avr``: binary32, the AVR's update-clock capacities), runs
``ballbeam bench`` on the Python controller and ``c:c`` (square, sine, random steps, no video)
into ``DIR/bench`` and prints each scenario's mean |e| for both and their ratio. Exits 1 when a
ratio is off by more than 5 % or the two lose different numbers of balls.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from ballbeam_apps.export_c import export_c
from controllers.base import is_policy_path

SCENARIOS = ("square", "sine", "random_steps")
TOLERANCE = 0.05
"""The C's mean |e| may differ from the Python's by this fraction."""


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("controller", help="a name or plain policy file export-c takes")
    parser.add_argument("--out", default="export_c_scores", help="working folder")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per scenario (default 3)")
    parser.add_argument("--jobs", type=int, default=1, help="benchmark worker processes")
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    controller = args.controller
    if is_policy_path(controller):
        controller = str(Path(controller).resolve())
    folder = export_c(controller, out / "c")
    subprocess.run(["make", "-C", str(folder), "host", "CAPACITY=avr"], check=True)
    # Run from `out` so the C controller's label is the short `c:c`.
    subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", "bench", "--controllers",
         f"{controller},c:c", "--scenarios", ",".join(SCENARIOS), "--seeds", str(args.seeds),
         "--jobs", str(args.jobs), "--no-video", "--no-progress", "--out", "bench"],
        check=True, cwd=out,
    )  # fmt: skip
    rows = json.loads((out / "bench" / "benchmark.json").read_text())["summary"]
    labels = list(dict.fromkeys(r["controller"] for r in rows))
    python_label = next(label for label in labels if label != "c:c")
    score = {(r["scenario"], r["controller"]): r for r in rows}
    print(f"\n| scenario | {python_label} mean abs e | c:c mean abs e | ratio | losses |")
    print("|---|---|---|---|---|")
    ok = True
    for scenario in SCENARIOS:
        py, c = score[(scenario, python_label)], score[(scenario, "c:c")]
        ratio = c["mean_abs_error_mm"] / py["mean_abs_error_mm"]
        ok = ok and abs(ratio - 1.0) <= TOLERANCE and c["losses"] == py["losses"]
        print(
            f"| {scenario} | {py['mean_abs_error_mm']:.2f} mm | {c['mean_abs_error_mm']:.2f} mm "
            f"| {ratio:.3f} | {py['losses']} / {c['losses']} of {py['episodes']} |"
        )
    print(f"\nwithin {TOLERANCE:.0%}: {'yes' if ok else 'no'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
