"""What a square-wave log can pin: the fit's statistics' sensitivity to each parameter.

At the prior's centre, per experiment (the firmware's square wave with a chosen ``peak``,
``period`` and ``Kp``), 60 s logs are simulated on ``--seeds`` reset seeds, and on
``--jac-seeds`` of the same seeds with each parameter moved by ± a quarter of its prior range.
The statistics are the half-periods' (:func:`~ballbeam_apps.fitting.features.step_rows`: the
step metrics, the hold's tail, the step-locked traces of ``x`` and ``theta``), per sign; their
noise C is the spread of the half-periods about their log's mean (pooled over the base runs,
shrunk toward its diagonal), divided by the number of half-periods per log; the Jacobian J is
per quarter range. The Fisher information ``Jᵀ C⁻¹ J`` of one log, taken as the cross product
of two Jacobians from disjoint halves of the seeds (the Jacobian's own noise would otherwise
add about m / 2S for m statistics and S seeds), gives per parameter 1.96 σ of an efficient
unbiased estimate, in quarter ranges (identifiable at 95 % needs ≤ 1): with every other
parameter known, with the worst single other one free, and with all free (when the estimated
information is positive definite). The sensor periods are measured directly: not included.

    nice -n 15 python scripts/fit_sensitivity.py --protocol 150,20 --protocol 150,8,0.45
    (66 runs per experiment, about 4 min of a core each on this project's machine)
"""

from __future__ import annotations

import argparse
import json
import pickle
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ballbeam_apps.fitting.features import ROW_NAMES, step_rows
from ballbeam_apps.fitting.log import parse_log
from ballbeam_apps.fitting.simulate import FIT_PARAMETERS, bench_from_vector, simulate_log
from controllers.firmware import FirmwareParams

_NOMINAL = np.array([0.5 * (p.low + p.high) for p in FIT_PARAMETERS])  # the prior's centre
_SKIP = ("sensors.period_left_s", "sensors.period_right_s")  # measured directly


def _run(job: tuple[np.ndarray, int, dict]) -> tuple[np.ndarray, np.ndarray, int, int]:
    values, seed, fw = job
    lines = simulate_log(bench_from_vector(values), seed, firmware=FirmwareParams(**fw))
    return step_rows(parse_log("\n".join(lines)))


def study(fw: dict, seeds: int, jac_seeds: int, pool: ProcessPoolExecutor, dump: str = "") -> dict:
    """Simulate the runs of one experiment (firmware settings ``fw``) and analyse them."""
    free = [i for i, p in enumerate(FIT_PARAMETERS) if p.name not in _SKIP]
    jobs = [(_NOMINAL, 9000 + s, fw) for s in range(seeds)]
    for i in free:
        h = 0.25 * FIT_PARAMETERS[i].span
        for sign in (1, -1):
            v = _NOMINAL.copy()
            v[i] += sign * h
            jobs += [(v, 9000 + s, fw) for s in range(jac_seeds)]
    out = list(pool.map(_run, jobs))
    if dump:
        tag = f"{fw['peak_mm']:g}-{fw['reference_period']:g}-{fw.get('Kp', 0.45):g}"
        with open(f"{dump}-{tag}.pkl", "wb") as fh:
            pickle.dump(out, fh)
    return analyse(out, fw, seeds, jac_seeds)


def analyse(out: list, fw: dict, seeds: int, jac_seeds: int) -> dict:
    """Each parameter's information from the runs of :func:`study` (base runs, then the +
    and − runs of each parameter), in quarter ranges.

    The Jacobian's own noise would add to ``Jᵀ W J`` (with m statistics and S seeds by about
    m / 2S): the information is the cross product of two Jacobians from disjoint halves of
    the seeds, which that noise leaves unbiased."""
    free = [i for i, p in enumerate(FIT_PARAMETERS) if p.name not in _SKIP]
    base = out[:seeds]
    mean = np.nanmean([b[0] for b in base], axis=0)
    resid = np.concatenate([b[1] for b in base])  # per half-period, minus its log's mean
    n_plus = np.mean([b[2] for b in base])
    n_minus = np.mean([b[3] for b in base])
    sigma = np.cov(np.nan_to_num(resid).T)
    shrink = 0.3  # toward the diagonal: few replicates for many statistics
    sigma = (1 - shrink) * sigma + shrink * np.diag(np.diag(sigma))
    d = sigma.shape[0]
    cov = np.zeros((2 * d, 2 * d))
    cov[:d, :d] = sigma / n_plus
    cov[d:, d:] = sigma / n_minus
    cols = np.isfinite(mean) & (np.diag(cov) > 1e-12)
    # a run whose ball left the beam lacks statistics: the Jacobian's other seeds stand in
    cov = cov[np.ix_(cols, cols)]
    weight = np.linalg.inv(cov)
    half = jac_seeds // 2
    ja, jb = [], []
    k = seeds
    for _ in free:
        plus = np.array([o[0][cols] for o in out[k : k + jac_seeds]])
        minus = np.array([o[0][cols] for o in out[k + jac_seeds : k + 2 * jac_seeds]])
        diff = 0.5 * (plus - minus)  # per quarter range, one per common seed
        ja.append(np.nanmean(diff[:half], axis=0))
        jb.append(np.nanmean(diff[half:], axis=0))
        k += 2 * jac_seeds
    ja, jb = np.array(ja).T, np.array(jb).T
    fisher = 0.5 * (ja.T @ weight @ jb + jb.T @ weight @ ja)
    names = [FIT_PARAMETERS[i].name for i in free]
    stat_names = np.array(
        [f"{n}{'+' if side == 0 else '-'}" for side in (0, 1) for n in ROW_NAMES]
    )[cols]
    sd = np.sqrt(np.diag(cov))
    single = np.sqrt(np.clip(ja * jb, 0, None)) / sd[:, None]
    alone = {n: _bound(fisher[i, i]) for i, n in enumerate(names)}
    informed = [i for i in range(len(names)) if fisher[i, i] > 0]
    sub = fisher[np.ix_(informed, informed)]
    crb = {}
    if len(sub) and np.linalg.eigvalsh(sub).min() > 0:
        crb = {
            names[i]: _bound(1 / c)
            for i, c in zip(informed, np.diag(np.linalg.inv(sub)), strict=True)
        }
    pairs = {}  # each parameter with one other free: the worst such partner
    for i in informed:
        worst = (alone[names[i]], "")
        for j in informed:
            f2 = fisher[np.ix_([i, j], [i, j])]
            if j != i and np.linalg.det(f2) > 0:
                b = _bound(1 / np.linalg.inv(f2)[0, 0])
                worst = max(worst, (b, names[j]))
            elif j != i:
                worst = max(worst, (float("inf"), names[j]))
        pairs[names[i]] = [worst[1], worst[0]]
    return {
        "firmware": fw,
        "steps_per_log": float(n_plus + n_minus),
        "statistics": int(cols.sum()),
        "half_width_alone": alone,
        "half_width_all_free": crb,
        "half_width_worst_pair": pairs,
        "parameters": names,
        "fisher": fisher.tolist(),
        "best_single_statistic": {
            n: [str(stat_names[np.argmax(single[:, i])]), float(1.96 / single[:, i].max())]
            for i, n in enumerate(names)
        },
    }


def _bound(information: float) -> float:
    """1.96 σ in quarter ranges from an information (inf where none is measured)."""
    return float(1.96 / np.sqrt(information)) if information > 0 else float("inf")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--protocol", action="append", default=[], help="peak_mm,period_s[,Kp]")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--jac-seeds", type=int, default=4)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", default=None)
    p.add_argument(
        "--dump", default="", help="keep the runs' statistics (pickle) under this prefix"
    )
    args = p.parse_args()
    results = []
    with ProcessPoolExecutor(args.workers) as pool:
        for spec in args.protocol or ["150,20"]:
            parts = [float(v) for v in spec.split(",")]
            fw = {"peak_mm": parts[0], "reference_period": parts[1]}
            if len(parts) > 2:
                fw["Kp"] = parts[2]
            start = time.perf_counter()
            r = study(fw, args.seeds, args.jac_seeds, pool, args.dump)
            r["seconds"] = time.perf_counter() - start
            results.append(r)
            print(
                f"{fw}: {r['steps_per_log']:.0f} half-periods, {r['statistics']} statistics, "
                f"{r['seconds']:.0f} s"
            )
            for name, a in r["half_width_alone"].items():
                c = r["half_width_all_free"].get(name, float("nan"))
                stat, one = r["best_single_statistic"][name]
                partner, pair = r["half_width_worst_pair"].get(name, ["", float("nan")])
                print(
                    f"  {name:30s} 1.96σ in quarter ranges: others known {a:6.2f}, "
                    f"with {partner or '-'} free {pair:6.2f}, all free {c:6.2f}; "
                    f"best single statistic {stat} {one:6.2f}"
                )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
