"""Coverage study of `ballbeam fit` on hidden benches (documented in docs/fitting.md).

nice -n 10 python scripts/fit_coverage.py --draws 40 --metric-draws 8 --seeds 5
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ballbeam_apps.fitting.coverage import hidden_draw, metrics_check, summary


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--draws", type=int, default=40)
    p.add_argument("--metric-draws", type=int, default=8)
    p.add_argument("--seeds", type=int, default=5, help="runs per bench for the spread")
    p.add_argument("--seed", type=int, default=7, help="the hidden draws' seed (training: 1)")
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args()
    start = time.perf_counter()
    draws = [hidden_draw(args.seed, i) for i in range(args.draws)]
    rows = summary(draws)
    fit_s = [d.fit_s for d in draws]
    print(
        f"{args.draws} hidden benches (seed {args.seed}); fit time per 60 s log: median "
        f"{np.median(fit_s):.2f} s, max {max(fit_s):.2f} s"
    )
    print(
        f"{'parameter':30s} {'coverage':>8s} {'median|e|':>10s} {'p90|e|':>10s} "
        f"{'stated ±':>10s} {'range/4':>10s} identifiable"
    )
    for r in rows:
        print(
            f"{r['parameter']:30s} {r['coverage']:8.2f} {r['median_abs_error']:10.4g} "
            f"{r['p90_abs_error']:10.4g} {r['stated_uncertainty']:10.4g} "
            f"{r['quarter_range']:10.4g} {r['identifiable']}"
        )
    checks = [metrics_check(d, args.seeds) for d in draws[: args.metric_draws]]
    for name in ("overshoot", "settling_s", "ripple_mm"):
        ok = [c[name]["within_2sigma"] for c in checks]
        print(
            f"metric {name:12s}: fitted bench within the hidden bench's 2σ on "
            f"{sum(ok)}/{len(ok)} draws"
        )
    print(f"total {time.perf_counter() - start:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "fit_s": fit_s, "metrics": checks}, fh, indent=1)


if __name__ == "__main__":
    main()
