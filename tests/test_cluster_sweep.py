"""``ballbeam sweep`` on the two-node Ray cluster of ``test_cluster.py`` (one CPU a node).

Tiny ``ballbeam train`` trials (256-2048 steps; an evaluation, three 60 s episodes, is most of a
trial's time): four grid trials finish, one per CPU, and name their best; ASHA stops a
deliberately bad trial after its first evaluation; an interrupted sweep resumes without
training its finished trials again; Optuna's TPE sampler draws the trials of ``search: optuna``;
and a relative ``hyperparams`` is the configuration file's, wherever the trials run.
"""

from __future__ import annotations

import os

# Before Ray is imported: the nodes and the driver keep the loopback (see cluster.connect).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

import csv
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from test_cluster import our_processes, two_nodes

SETTINGS = """\
algo: ppo
eval_freq: 256
set: {n_envs: 1, n_steps: 128, batch_size: 64, n_epochs: 1, eval_randomized: 0,
      checkpoint_freq: 256}
train_args: [--vec-env, dummy]
"""
"""What every tiny trial shares: one evaluation (and one checkpoint) per 256 steps."""
TINY_SWEEP = (
    SETTINGS
    + """\
timesteps: 256
space:
  seed: {grid: [1, 2]}
  learning_rate: {grid: [3.0e-4, 1.0e-3]}
search: grid
early_stopping: {grace_period: 1, reduction_factor: 2, max_t: 4}
"""
)
"""Four trials of 256 steps, one evaluation each (ASHA may end a trial at it, before its run
writes its final model: the run of four uses ``early_stopping: false``)."""


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    yield from two_nodes()


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "sweep.csv").open() as handle:
        return list(csv.DictReader(handle))


def _eval_steps(run: Path) -> list[int]:
    with (run / "eval.csv").open() as handle:
        return [int(float(r["timesteps"])) for r in csv.DictReader(handle)]


def _commands(log: Path) -> list[str]:
    """The ``ballbeam train`` commands a trial's log records (one per session)."""
    return [line for line in log.read_text(errors="replace").splitlines() if line.startswith("$ ")]


def test_sweep_config_checks_and_arguments(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ray.tune.schedulers import ASHAScheduler

    from ballbeam_apps.cluster.sweep import _scheduler, _search
    from ballbeam_apps.cluster.sweep_config import load_sweep, run_name

    path = tmp_path / "tiny.yml"
    path.write_text(TINY_SWEEP)
    sweep = load_sweep(path)
    argv = sweep.train_argv({"seed": 2, "learning_rate": 0.001}, tmp_path, "r")
    assert argv[argv.index("--seed") + 1] == "2" and "--timesteps" in argv
    sets = argv[argv.index("--set") + 1 : argv.index("--vec-env")]
    assert "learning_rate=0.001" in sets and "n_envs=1" in sets
    params = {"seed": 1, "learning_rate": 0.001}
    assert run_name(params, "ab_00001") == run_name(dict(reversed(params.items())), "ab_00001")
    # Two trials that drew the same parameters (samples > 1, Optuna) get two folders.
    assert run_name(params, "ab_00001") != run_name(params, "ab_00002")
    assert isinstance(_scheduler(sweep), ASHAScheduler)  # ASHA on the evaluations
    path.write_text(TINY_SWEEP.replace("search: grid", "search: optuna\nsamples: 3"))
    optuna_sweep = load_sweep(path)
    search, samples = _search(optuna_sweep)
    assert type(search).__name__ == "OptunaSearch" and samples == 3
    assert type(optuna_sweep.param_space()["seed"]).__name__ == "Categorical"  # grid: a choice
    path.write_text(TINY_SWEEP.replace("early_stopping: {", "early_stopping: false\n#"))
    assert _scheduler(load_sweep(path)) is None
    # A relative hyperparams is the file's, not the working directory's.
    (tmp_path / "hp").mkdir()
    (tmp_path / "hp" / "ppo.yml").write_text("BallBeam-v0: {}\n")
    path.write_text(TINY_SWEEP + "hyperparams: hp/ppo.yml\n")
    monkeypatch.chdir(tmp_path / "hp")
    assert load_sweep(path).hyperparams == str((tmp_path / "hp" / "ppo.yml").resolve())
    bad = {
        "search: grid\nspace: {lr: {uniform: [0, 1]}}": "search: optuna",
        "space: {lr: {normal: [0, 1]}}": "space.lr",
        "space: {seed: {grid: [1]}}\nsearch: bayes": "allowed: grid, optuna",
        "space: {seed: {grid: [1]}}\nwho: me": "unknown key",
        "space: {seed: {grid: [1]}}\nhyperparams: nowhere.yml": "configuration file's folder",
        "space: {seed: {grid: [1]}}\ntrain_args: [--seed, '3']": "use space.seed",
        "space: {seed: {grid: [1]}}\ntrain_args: [--log-dir=x]": "--out of ballbeam sweep",
    }
    for text, message in bad.items():
        path.write_text(text)
        with pytest.raises(ValueError, match=message):
            load_sweep(path)


def test_sweep_of_four_tiny_trials(cluster: Any, tmp_path: Path) -> None:
    from ballbeam_apps.cluster.sweep import run_sweep
    from ballbeam_apps.cluster.sweep_config import load_sweep

    config = tmp_path / "tiny.yml"
    config.write_text(TINY_SWEEP.replace("early_stopping: {", "early_stopping: false\n#"))
    sweep = load_sweep(config)
    out = tmp_path / "sweep"
    best = run_sweep(sweep, out, cluster.address, verbose=0)
    rows = _rows(out)
    assert len(rows) == 4 and {r["state"] for r in rows} == {"done"}
    assert {(r["param.seed"], r["param.learning_rate"]) for r in rows} == {
        (s, lr) for s in ("1", "2") for lr in ("0.0003", "0.001")
    }
    scores = [float(r["best_score"]) for r in rows]
    assert best["score"] == min(scores) and best["trials"] == 4
    assert json.loads((out / "best.json").read_text()) == best
    # Every trial is a whole ballbeam train run next to the results, its score from eval.csv.
    spans: dict[str, list[tuple[float, float]]] = {}
    for row in rows:
        run = out / "runs" / row["run"]
        final = run / "final" / "final_model.zip"
        assert final.is_file()
        with (run / "eval.csv").open() as handle:
            evaluated = [float(r["score"]) for r in csv.DictReader(handle)]
        assert min(evaluated) == pytest.approx(float(row["best_score"]), abs=1e-9)
        spans.setdefault(row["node"], []).append(
            ((run / "config.json").stat().st_mtime, final.stat().st_mtime)
        )
    # One trial per CPU: both one-CPU nodes ran trials, each never two at once.
    assert len(spans) == 2
    for node in spans.values():
        node.sort()
        assert all(later[0] >= earlier[1] for earlier, later in zip(node, node[1:], strict=False))
    assert Path(best["best_model"]).is_file()
    assert f"--run-name {Path(best['run_dir']).name}" in best["command"]
    # A finished sweep resumes to the same result without training again.
    stamp = {r["run"]: (out / "runs" / r["run"] / "eval.csv").stat().st_mtime for r in rows}
    assert run_sweep(sweep, out, cluster.address, resume=True, verbose=0) == best
    assert stamp == {r: (out / "runs" / r / "eval.csv").stat().st_mtime for r in stamp}
    with pytest.raises(SystemExit, match="--resume"):
        run_sweep(sweep, out, cluster.address, verbose=0)


STOP_EARLY = (
    SETTINGS
    + """\
hyperparams: hp/ppo.yml      # relative: the configuration file's folder
timesteps: 512               # two evaluations a trial, unless stopped
space:                       # two residuals on lqr_fast, then no base controller at all
  residual: {grid: [{base: lqr_fast, scale: 0.05}, {base: lqr_fast, scale: 0.02}, null]}
search: grid
early_stopping: {grace_period: 1, reduction_factor: 2, max_t: 4}
"""
)
"""An untrained residual policy is about its base controller (its output starts near 0: score
about 0.5); without a base, the untrained policy barely moves the beam (score about 5): a
deliberately bad trial, last in the grid, so that it starts (one trial per CPU) once a good one
has scored its first evaluation, and ASHA compares it with that."""


def test_sweep_stops_a_bad_trial_early(
    cluster: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from importlib import resources

    from ballbeam_apps.cluster.sweep import run_sweep
    from ballbeam_apps.cluster.sweep_config import load_sweep
    from ballbeam_apps.training.config import HYPERPARAMS_PACKAGE

    folder = tmp_path / "configs"
    (folder / "hp").mkdir(parents=True)
    hyperparams = folder / "hp" / "ppo.yml"
    hyperparams.write_text(resources.files(HYPERPARAMS_PACKAGE).joinpath("ppo.yml").read_text())
    (folder / "stop.yml").write_text(STOP_EARLY)
    monkeypatch.chdir(tmp_path)  # not the configuration's folder
    sweep = load_sweep(Path("configs") / "stop.yml")
    out = tmp_path / "sweep"
    best = run_sweep(sweep, out, cluster.address, verbose=0)
    rows = _rows(out)
    (bad,) = [r for r in rows if json.loads(r["param.residual"]) is None]
    good = [r for r in rows if r is not bad]
    assert len(good) == 2
    # ASHA stopped the bad trial at its first evaluation (its ballbeam train was ended).
    assert bad["state"] == "stopped" and bad["evaluations"] == "1"
    assert float(bad["best_score"]) > max(float(r["best_score"]) for r in good)
    # The first good trial always runs its two evaluations (nothing to compare it with yet).
    assert any(r["state"] == "done" and r["evaluations"] == "2" for r in good)
    assert best["params"]["residual"] is not None
    # Every trial read the hyperparameters next to the configuration file.
    for row in rows:
        config = json.loads((out / "runs" / row["run"] / "config.json").read_text())
        assert config["hyperparams"]["_source"] == str(hyperparams.resolve())


RESUME = (
    SETTINGS
    + """\
space:
  timesteps: {grid: [256, 2048]}    # one evaluation, and eight
search: grid
early_stopping: false
"""
)


def _wait_for(condition: Any, seconds: float, what: str, poll_s: float = 0.5) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(poll_s)


def _training(run_name: str) -> list[int]:
    """Our processes running ``ballbeam train`` into the run ``run_name``."""
    return our_processes(lambda argv: b"train" in argv and run_name.encode() in argv)


def test_interrupted_sweep_resumes(cluster: Any, tmp_path: Path) -> None:
    from ballbeam_apps.cluster.sweep import run_sweep
    from ballbeam_apps.cluster.sweep_config import load_sweep

    config = tmp_path / "resume.yml"
    config.write_text(RESUME)
    out = tmp_path / "sweep"
    command = [sys.executable, "-m", "ballbeam_apps.cli", "sweep", str(config), "--out", str(out)]
    with (tmp_path / "driver.log").open("wb") as log:
        driver = subprocess.Popen(
            [*command, "--ray", cluster.address, "-v", "0"],
            cwd=tmp_path,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    held: list[int] = []
    try:

        def run(steps: int) -> Path | None:
            found = [p for p in (out / "runs").glob(f"timesteps{steps}_*") if p.is_dir()]
            return found[0] if found else None

        def evaluated(trial: Path, steps: int) -> bool:  # eval.csv may be mid-append
            try:
                return steps in _eval_steps(trial)
            except (OSError, ValueError, KeyError):
                return False

        def ready() -> bool:
            """The short trial done; the long one checkpointed and its first evaluation made
            (stopped between the two, it would resume after that step and never make it)."""
            short, long = run(256), run(2048)
            return bool(
                short
                and long
                and (short / "final" / "final_model.zip").is_file()
                and any((long / "checkpoints").glob("state_*_steps.json"))
                and evaluated(long, 256)
            )

        _wait_for(ready, 600, "a finished and a checkpointed trial", poll_s=0.05)
        # On an idle machine the long trial's last steps take a few seconds, less than Tune's
        # shutdown: hold its ``ballbeam train`` still, so that the Ctrl-C lands mid-run. The
        # sweep's shutdown still ends it (its SIGTERM waits for the SIGCONT, a SIGKILL doesn't).
        held = _training(run(2048).name)  # type: ignore[union-attr]
        for pid in held:
            os.kill(pid, signal.SIGSTOP)
        driver.send_signal(signal.SIGINT)  # Ctrl-C: Tune saves its state and ends the run
        driver.wait(180)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
        for pid in held:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
    short, long = run(256), run(2048)
    assert short and long
    assert not (long / "final" / "final_model.zip").exists(), "the long trial had finished"
    _wait_for(lambda: not _training(long.name), 60, "the interrupted ballbeam train to end")
    short_stamp = (short / "eval.csv").stat().st_mtime

    best = run_sweep(load_sweep(config), out, cluster.address, resume=True, verbose=0)
    rows = {r["run"]: r for r in _rows(out)}
    assert set(rows) == {short.name, long.name} and best["trials"] == 2
    # The finished trial was kept, not trained again.
    assert (short / "eval.csv").stat().st_mtime == short_stamp
    assert len(_commands(out / "runs" / f"{short.name}.log")) == 1
    assert rows[short.name]["state"] == "done" and rows[short.name]["evaluations"] == "1"
    # The interrupted one continued from its checkpoint, to the end; Tune saw every
    # evaluation once (those made before the interruption first). (A checkpoint is saved
    # before the evaluation of the same step: a run interrupted between the two resumes
    # after that step and never evaluates it.)
    log = out / "runs" / f"{long.name}.log"
    sessions = _commands(log)
    assert len(sessions) == 2 and sessions[1].endswith("--resume")
    assert "resuming" in log.read_text() and "from 0 steps" not in log.read_text()
    made = sorted(set(_eval_steps(long)))
    assert made[0] == 256 and made[-1] == 2048
    assert rows[long.name]["state"] == "done" and rows[long.name]["evaluations"] == str(len(made))
    assert float(rows[long.name]["timesteps"]) == 2048


OPTUNA = (
    SETTINGS
    + """\
timesteps: 256
space:
  learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
search: optuna
samples: 2
seed: 7
early_stopping: false
"""
)


def test_optuna_sweep_samples_with_tpe(cluster: Any, tmp_path: Path) -> None:
    import optuna

    from ballbeam_apps.cluster.sweep import run_sweep
    from ballbeam_apps.cluster.sweep_config import load_sweep

    config = tmp_path / "optuna.yml"
    config.write_text(OPTUNA)
    out = tmp_path / "sweep"
    best = run_sweep(load_sweep(config), out, cluster.address, verbose=0)
    rows = _rows(out)
    assert len(rows) == 2 and {r["state"] for r in rows} == {"done"}
    drawn = sorted(float(r["param.learning_rate"]) for r in rows)
    # The draws are those of Optuna's TPE sampler with the file's seed (its first trials).
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=7))
    space = {"learning_rate": optuna.distributions.FloatDistribution(1e-4, 1e-3, log=True)}
    expected = sorted(study.ask(fixed_distributions=space).params["learning_rate"] for _ in "ab")
    assert drawn == pytest.approx(expected, rel=1e-12)
    for row in rows:  # what each trial's ballbeam train was given
        run_config = json.loads((out / "runs" / row["run"] / "config.json").read_text())
        assert run_config["hyperparams"]["learning_rate"] == float(row["param.learning_rate"])
    assert best["score"] == min(float(r["best_score"]) for r in rows)
