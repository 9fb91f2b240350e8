"""``ballbeam sweep CONFIG``: ``ballbeam train`` configurations and seeds as Ray Tune trials.

Each trial (one CPU) runs ``ballbeam train`` in a child process into ``OUT/runs/<name>`` and
reports every row its evaluation callback appends to ``eval.csv`` (``score``, lower is better)
to Tune, which ranks the trials and stops the poor ones early (ASHA on the evaluation score).
A grid, or Optuna's sampler through Ray Tune's ``OptunaSearch`` (:mod:`.sweep_config`).

``OUT`` (default ``sweeps/<config name>``) holds::

    runs/<name>/          each trial's ballbeam train run (config.json, eval.csv, best/, ...)
    runs/<name>.log       its commands and output
    tune/                 Ray Tune's experiment state (``--resume`` continues it)
    sweep.csv             one row per trial: parameters, evaluations, best and last score,
                          node, state (done; stopped: early, or by an interrupted sweep; error)
    best.json             the best trial: parameters, score, run folder, its ballbeam train
                          command (and best_model.zip: the policy to benchmark)

Ctrl-C ends a sweep with Tune's state saved. ``--resume`` continues it: finished trials are
kept (a trial whose run had ended just before is not trained again either), unfinished ones
start again and their ``ballbeam train --resume`` continues from the last checkpoint, reporting
the evaluations it had made first (each step count once). The runs are written by the trials:
on a cluster of several machines ``OUT`` must be a folder every node shares.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ballbeam_apps.cluster.connect import RayMissing, connect, import_ray
from ballbeam_apps.cluster.sweep_config import METRIC, MODE, SweepConfig, load_sweep, run_name
from ballbeam_apps.files import atomic_write

__all__ = ["build_parser", "main", "run_sweep", "train_trial"]

POLL_S = 1.0
"""s between two looks at a running trial's ``eval.csv``."""


def _eval_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of ``eval.csv`` (a line still being appended is left for later)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return []
    complete = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(complete)))


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """The trial's ``ballbeam train`` gets SIGTERM if its trial's thread dies (Linux)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def finished(run_dir: Path) -> bool:
    """Whether the ``ballbeam train`` run in ``run_dir`` ended (its final model, written last)."""
    final = run_dir / "final"
    return (final / "final_model.zip").is_file() and (final / "vecnormalize.pkl").is_file()


class _Evaluations:
    """Reports a run's ``eval.csv`` rows to Tune as they are appended, each step count once and
    in order (a run resumed from a checkpoint older than its last evaluation evaluates those
    steps again)."""

    def __init__(self, run_dir: Path, name: str, node: str) -> None:
        self.path, self.extra = run_dir / "eval.csv", {"run": name, "node": node}
        self.read, self.reported, self.last = 0, 0, -math.inf

    def report_new(self) -> None:
        from ray import tune

        rows = _eval_rows(self.path)
        for row in rows[self.read :]:
            self.read += 1
            metrics = {k: float(v) for k, v in row.items() if v not in ("", None)}
            if metrics.get("timesteps", math.inf) <= self.last:
                continue
            self.last = metrics.get("timesteps", self.last)
            tune.report({**metrics, **self.extra})
            self.reported += 1


def train_trial(params: dict[str, Any], *, sweep: SweepConfig, runs: str) -> None:
    """A Tune trial: ``ballbeam train`` with ``params``, its evaluations reported as they come."""
    import ray
    from ray import tune

    name = run_name(params, tune.get_context().get_trial_id())
    run_dir, log_path = Path(runs) / name, Path(runs) / f"{name}.log"
    evaluations = _Evaluations(run_dir, name, ray.get_runtime_context().get_node_id())
    if finished(run_dir):  # a resumed sweep whose state was saved before the trial's end
        with open(log_path, "ab") as log:
            log.write(b"# the run had finished: its evaluations reported, not trained again\n")
        evaluations.report_new()
        return
    argv = sweep.train_argv(params, Path(runs), name)
    if (run_dir / "checkpoints").is_dir() and any((run_dir / "checkpoints").glob("state_*")):
        argv.append("--resume")
    command = [sys.executable, "-m", "ballbeam_apps.cli", "train", *argv]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with open(log_path, "ab") as log:
        log.write(f"$ {shlex.join(command)}\n".encode())
        log.flush()
        child = subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, env=env, preexec_fn=_die_with_parent
        )
    try:
        while True:
            ended = child.poll() is not None
            evaluations.report_new()
            if ended:
                break
            time.sleep(POLL_S)
        if child.returncode != 0:
            raise RuntimeError(
                f"ballbeam train exited with status {child.returncode}; see {log_path}"
            )
        if not evaluations.reported:
            raise RuntimeError(
                f"ballbeam train {shlex.join(argv)} made no evaluation: its timesteps must reach "
                "eval_freq at least once"
            )
    finally:
        if child.poll() is None:  # stopped early by the scheduler, or interrupted
            child.terminate()
            try:
                child.wait(30)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()


def _search(sweep: SweepConfig) -> tuple[Any, int]:
    """(Tune's search algorithm or None, its num_samples)."""
    if sweep.search == "grid":
        return None, sweep.samples
    import optuna
    from ray.tune.search.optuna import OptunaSearch

    sampler = optuna.samplers.TPESampler(seed=sweep.seed)
    return OptunaSearch(metric=METRIC, mode=MODE, sampler=sampler), sweep.samples


def _scheduler(sweep: SweepConfig) -> Any:
    if sweep.early_stopping is None:
        return None
    from ray.tune.schedulers import ASHAScheduler

    stop = sweep.early_stopping
    return ASHAScheduler(
        time_attr="training_iteration",
        grace_period=int(stop["grace_period"]),
        reduction_factor=float(stop["reduction_factor"]),
        max_t=int(stop["max_t"]),
    )


def run_sweep(
    sweep: SweepConfig,
    out: Path,
    address: str | None = None,
    resume: bool = False,
    verbose: int = 1,
) -> dict[str, Any]:
    """Run (or with ``resume``, continue) the sweep into ``out``; returns ``best.json``'s dict."""
    out = out.resolve()
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    ray = import_ray(address)
    owns = connect(address)
    try:
        from ray import tune

        trainable = tune.with_resources(
            tune.with_parameters(train_trial, sweep=sweep, runs=str(runs)), {"cpu": 1}
        )
        experiment = out / "tune"
        if resume and tune.Tuner.can_restore(str(experiment)):
            tuner = tune.Tuner.restore(str(experiment), trainable, resume_errored=True)
        else:
            if experiment.exists() and any(experiment.iterdir()):
                raise SystemExit(
                    f"{str(experiment)!r} holds a sweep: pass --resume to continue it, or "
                    "another --out"
                )
            search, samples = _search(sweep)
            tuner = tune.Tuner(
                trainable,
                param_space=sweep.param_space(),
                tune_config=tune.TuneConfig(
                    metric=METRIC,
                    mode=MODE,
                    search_alg=search,
                    scheduler=_scheduler(sweep),
                    num_samples=samples,
                ),
                run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=verbose),
            )
        grid = tuner.fit()
    finally:
        if owns:
            ray.shutdown()
    return _write_results(sweep, out, grid)


def _write_results(sweep: SweepConfig, out: Path, grid: Any) -> dict[str, Any]:
    rows = []
    for result in grid:
        params = dict(result.config or {})
        history = result.metrics_dataframe
        if history is not None and "timesteps" in history:  # a restarted trial reports again
            history = history.drop_duplicates("timesteps", keep="last")
        scores = [] if history is None or METRIC not in history else list(history[METRIC])
        finite = [s for s in scores if isinstance(s, (int, float)) and math.isfinite(s)]
        metrics = result.metrics or {}
        name = metrics.get("run") or run_name(params, metrics.get("trial_id", ""))
        # Stopped (early, or by an interrupted sweep): its run did not finish, or Tune did not
        # take all its evaluations.
        run = out / "runs" / name
        made = {r.get("timesteps") for r in _eval_rows(run / "eval.csv")}
        if result.error:
            state = "error"
        elif finished(run) and len(scores) >= len(made):
            state = "done"
        else:
            state = "stopped"
        rows.append(
            {
                "run": name,
                **{f"param.{k}": json.dumps(v) for k, v in sorted(params.items())},
                "evaluations": len(scores),
                "best_score": min(finite) if finite else math.nan,
                "last_score": finite[-1] if finite else math.nan,
                "timesteps": metrics.get("timesteps"),
                "node": metrics.get("node", ""),
                "state": state,
                "error": "" if not result.error else str(result.error).splitlines()[0][:200],
                "_params": params,
            }
        )
    # Best first; equal scores (untrained policies often tie) by run name: the same order on resume.
    rows.sort(key=lambda r: (math.isnan(r["best_score"]), r["best_score"], r["run"]))
    columns = list(dict.fromkeys(k for r in rows for k in r if not k.startswith("_")))
    with atomic_write(out / "sweep.csv", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    scored = [r for r in rows if math.isfinite(r["best_score"])]
    if not scored:
        raise SystemExit(f"ballbeam sweep: no trial made an evaluation; see {out / 'runs'}/*.log")
    best = scored[0]
    run_dir = out / "runs" / best["run"]
    argv = sweep.train_argv(best["_params"], out / "runs", best["run"])
    summary = {
        "metric": METRIC,
        "mode": MODE,
        "score": best["best_score"],
        "params": best["_params"],
        "run_dir": str(run_dir),
        "best_model": str(run_dir / "best" / "best_model.zip"),
        "command": "ballbeam train " + shlex.join(argv),
        "trials": len(rows),
        "trials_scored": len(scored),
        "trials_stopped": sum(r["state"] == "stopped" for r in rows),
        "source": sweep.source,
    }
    with atomic_write(out / "best.json") as handle:
        json.dump(summary, handle, indent=1)
    return summary


def build_parser() -> argparse.ArgumentParser:
    """The options of ``ballbeam sweep``."""
    p = argparse.ArgumentParser(
        prog="ballbeam sweep",
        description="Sweep ballbeam train configurations and seeds as Ray Tune trials "
        "(one per CPU; early stopping on the evaluation score). CONFIG: see docs/cluster.md.",
    )
    p.add_argument("config", type=Path, metavar="CONFIG", help="the sweep's YAML file")
    p.add_argument("--out", type=Path, default=None, help="default: sweeps/<CONFIG's name>")
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="a running Ray cluster (host:port or auto; default: a local Ray instance)",
    )
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out")
    p.add_argument("-v", "--verbose", type=int, default=1, help="Ray Tune's verbosity, 0-3")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``ballbeam sweep CONFIG [--out DIR] [--ray ADDRESS] [--resume]``."""
    args = build_parser().parse_args(list(argv) if argv is not None else None)
    try:
        sweep = load_sweep(args.config)
    except ValueError as exc:
        print(f"ballbeam sweep: error: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("sweeps") / args.config.stem
    try:
        best = run_sweep(sweep, out, args.ray, args.resume, args.verbose)
    except RayMissing as exc:
        print(f"ballbeam sweep: {exc}", file=sys.stderr)
        return 2
    print(
        f"ballbeam sweep: best of {best['trials']} trials: {METRIC} {best['score']:.4f} with "
        f"{json.dumps(best['params'])}; {best['run_dir']}; results in {out / 'sweep.csv'}, "
        f"{out / 'best.json'}"
    )
    if best["trials_stopped"]:
        print(
            f"ballbeam sweep: {best['trials_stopped']} trial(s) stopped before their run ended: "
            "by early stopping, or by an interrupt (`ballbeam sweep CONFIG --out OUT --resume` "
            "continues an interrupted sweep's)"
        )
    return 0
