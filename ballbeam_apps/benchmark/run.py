"""One benchmark run: check the input, simulate (in worker processes), score, write.

The run holds a lock on its ``--out`` (two runs must not share one), removes the temporary
files a killed run left, simulates the episodes the cache lacks (the videos' first, so that
rendering can start early) and writes the plots, CSV, Markdown and, last, the JSON manifest,
each file atomically.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from ballbeam_apps.benchmark.cache import (
    cache_path,
    load_recording,
    read_recording,
    recording_problem,
    save_recording,
)
from ballbeam_apps.benchmark.config import BenchmarkConfig, BenchmarkError
from ballbeam_apps.benchmark.episodes import (
    Episode,
    Row,
    episode_job,
    make_env,
    plan_episodes,
    worker_init,
)
from ballbeam_apps.benchmark.plots import plot_flaws, plot_scenario, plot_spread
from ballbeam_apps.benchmark.randomized import (
    plot_error_histograms,
    randomized_markdown,
    randomized_summary,
)
from ballbeam_apps.benchmark.report import csv_text, json_safe, markdown
from ballbeam_apps.benchmark.scenarios import SCENARIO_NAMES, SCENARIOS
from ballbeam_apps.benchmark.scoring import score
from ballbeam_apps.benchmark.video import VideoJob, plan_videos, video_done, video_job
from ballbeam_apps.controller_specs import (
    ControllerSpecError,
    build_controller,
    controller_env_overrides,
    is_policy_path,
    policy_file,
    registered_controllers,
)
from ballbeam_apps.files import atomic_write, locked, remove_stale_temps, versions
from controllers.base import C_LIBRARY_PREFIX

__all__ = ["EpisodeExecutor", "run_benchmark"]

OUT_FOLDERS = ("", "plots", "videos", ".cache", ".cache/episodes", ".cache/videos")
"""The folders of ``--out`` the benchmark writes (and cleans of stale temporary files)."""
VERSIONS_OF = ("ballbeam", "mujoco", "gymnasium", "numpy", "control", "torch")
"""Packages whose versions the JSON manifest records."""


class EpisodeExecutor(Protocol):
    """Runs episodes somewhere other than the local pool (``ballbeam_apps.cluster``'s Ray).

    ``run`` simulates each episode (:func:`~.episodes.record_episode`) and hands its recording
    to ``done`` in this process, once per episode, in any order; the run stores it in the cache
    (so the workers need no shared disk). It raises if an episode cannot be simulated.
    """

    description: str

    def run(
        self, episodes: Sequence[Episode], done: Callable[[Episode, dict[str, Any]], None]
    ) -> None: ...


def _busy(out: Path) -> BenchmarkError:
    return BenchmarkError(
        f"another `ballbeam bench` is writing into {str(out)!r} (--out); wait for it or choose "
        "another --out"
    )


def _check_writable(out: Path) -> None:
    """Create ``out`` (and its subfolders) and prove it writable, before anything runs."""
    try:
        for sub in OUT_FOLDERS:
            (out / sub).mkdir(parents=True, exist_ok=True)
        # A real file, not os.access: root ignores permission bits and some file systems lie.
        fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=".tmp", dir=out / ".cache")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise BenchmarkError(
            f"--out {str(out)!r} is not a writable directory ({exc.strerror or exc}); "
            "choose a directory you can write to"
        ) from exc


class _Progress:
    """tqdm when available and wanted, else silent (tqdm is an optional dependency)."""

    def __init__(self, total: int, desc: str, enabled: bool, position: int = 0) -> None:
        self._bar = None
        if enabled and total:
            try:
                from tqdm.auto import tqdm
            except ImportError:  # pragma: no cover
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(
                    total=total,
                    desc=desc,
                    unit="ep" if position == 0 else "job",
                    position=position,
                    leave=True,
                    dynamic_ncols=True,
                )

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        if self._bar is not None:
            if postfix:
                self._bar.set_postfix_str(postfix, refresh=False)
            self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _validate(config: BenchmarkConfig) -> None:
    """Refuse bad input before anything runs; the messages list the valid values."""
    if not config.controllers:
        raise BenchmarkError("--controllers is empty; give at least one controller")
    if not config.scenarios:
        raise BenchmarkError("--scenarios is empty; give at least one scenario")
    unknown = [s for s in config.scenarios if s not in SCENARIOS]
    if unknown:
        raise BenchmarkError(
            f"--scenarios: unknown scenario(s) {', '.join(map(repr, unknown))}; "
            f"valid scenarios: {', '.join(SCENARIO_NAMES)}"
        )
    for name, lst in (("--controllers", config.controllers), ("--scenarios", config.scenarios)):
        dupes = sorted({x for x in lst if list(lst).count(x) > 1})
        if dupes:
            raise BenchmarkError(f"{name} lists {', '.join(dupes)} more than once")
    for name in config.episodes:
        if name not in SCENARIOS:
            raise BenchmarkError(
                f"--episodes: unknown scenario {name!r}; valid scenarios: "
                f"{', '.join(SCENARIO_NAMES)}"
            )
    registry = registered_controllers()
    for spec in config.controllers:
        if spec in registry:  # a registered name that loads a shipped policy file
            policy = policy_file(spec)
            if policy is not None and not policy.is_file():
                others = [c for c in config.controllers if c != spec] or ["pd"]
                config_name = "" if spec == "ppo" else f" --config {spec}"
                raise BenchmarkError(
                    f"--controllers: {spec!r} loads the shipped policy {str(policy)!r}, which "
                    f"does not exist yet. Make it with `ballbeam train{config_name} --export "
                    f"controllers/policies/{policy.name}` (it writes the .zip and its "
                    "card), or give a checkpoint by path (e.g. --controllers "
                    "pd,runs/ppo/best/best_model.zip), or run without it: "
                    f"`ballbeam bench --controllers {','.join(others)}`"
                )
        if is_policy_path(spec):
            if not Path(spec).is_file():
                raise BenchmarkError(
                    f"--controllers: {spec!r} is neither a known controller nor an existing "
                    f"policy file; valid controllers: {', '.join(sorted(registry))}, or a "
                    "policy file path"
                )
        elif spec not in registry and not spec.startswith(C_LIBRARY_PREFIX):
            raise BenchmarkError(
                f"--controllers: unknown controller {spec!r}; valid controllers: "
                f"{', '.join(sorted(registry))}, or a policy file path"
            )
    if config.jobs < 1:
        raise BenchmarkError(f"--jobs={config.jobs} must be >= 1")
    if config.seeds is not None and config.seeds < 1:
        raise BenchmarkError(f"--seeds={config.seeds} must be >= 1")
    if any(n < 1 for n in config.episodes.values()):
        raise BenchmarkError("--episodes: every count must be >= 1")
    duration = config.duration
    if duration is not None and not (math.isfinite(duration) and duration >= 1):
        raise BenchmarkError(f"--duration={config.duration} must be a number of seconds >= 1")
    if not math.isfinite(config.tap_velocity) or abs(config.tap_velocity) > 2.0:
        raise BenchmarkError(f"--tap-velocity={config.tap_velocity} must be within ±2 m/s")
    from ballbeam_env.rendering import X264_PRESETS

    if config.video_preset not in X264_PRESETS:
        raise BenchmarkError(
            f"--video-preset={config.video_preset!r}; allowed: {', '.join(X264_PRESETS)}"
        )
    if not (math.isfinite(config.video_fps) and 1.0 <= config.video_fps <= 50.0):
        raise BenchmarkError(
            f"--video-fps={config.video_fps} must be within 1..50 (the env's 50 Hz)"
        )


def _preflight(config: BenchmarkConfig) -> None:
    """Check what the run needs before simulating anything: OpenGL for the videos, and each
    controller built once on the nominal bench (a broken one fails here, not mid-run)."""
    if config.video:
        from ballbeam_env.rendering import gl_problem

        problem = gl_problem()
        if problem is not None:
            raise BenchmarkError(f"{problem}; or run with --no-video")
    for spec in config.controllers:
        env_config = {"reference": "square", "reset_noise_scale": 0.0}
        env_config.update(controller_env_overrides(spec))
        env = make_env(env_config)
        try:
            obs, info = env.reset(seed=0)
            controller = build_controller(spec, env)
            controller.reset()
            controller.act(obs, info)
        except BenchmarkError:
            raise
        except ControllerSpecError as exc:
            raise BenchmarkError(str(exc)) from exc
        except Exception as exc:
            raise BenchmarkError(
                f"controller {spec!r} could not be built or run: {type(exc).__name__}: {exc}"
            ) from exc
        finally:
            env.close()


def run_benchmark(
    config: BenchmarkConfig,
    argv: Sequence[str] | None = None,
    executor: EpisodeExecutor | None = None,
) -> dict[str, Any]:
    """Run the benchmark described by ``config``; returns the results written to ``--out``.

    ``executor`` simulates the episodes instead of the ``--jobs`` local processes (the videos
    are still rendered here, from the cache).

    Raises
    ------
    BenchmarkError
        Bad input (unknown controller or scenario, an unwritable ``--out``), found before
        anything is simulated; or a controller that cannot be built.
    """
    try:
        return _run(config, argv, executor)
    except ControllerSpecError as exc:
        raise BenchmarkError(str(exc)) from exc


def _run(
    config: BenchmarkConfig, argv: Sequence[str] | None, executor: EpisodeExecutor | None
) -> dict[str, Any]:
    started = time.perf_counter()
    _validate(config)
    out = Path(config.out)
    _check_writable(out)
    cache_dir = out / ".cache" / "episodes"
    marker_dir = out / ".cache" / "videos"
    with locked(out / ".cache", busy=lambda: _busy(out)):
        remove_stale_temps(out / sub for sub in OUT_FOLDERS)
        _preflight(config)
        episodes, rows = plan_episodes(config)
        # A cached file that is not a whole recording of its episode is simulated again.
        todo = [
            ep
            for key, ep in episodes.items()
            if config.force or load_recording(cache_path(cache_dir, key), ep) is None
        ]
        damaged = 0 if config.force else sum(cache_path(cache_dir, ep.key).is_file() for ep in todo)
        # Episodes the videos need first, so that rendering can start early.
        todo.sort(key=lambda ep: (not (SCENARIOS[ep.scenario].video and ep.seed == 0), ep.scenario))
        jobs_video = plan_videos(config, rows, cache_dir) if config.video else []
        pending_videos = [j for j in jobs_video if config.force or not video_done(j, marker_dir)]
        cached = len(episodes) - len(todo)
        where = f"{config.jobs} job(s)" if executor is None else executor.description
        if config.progress:
            print(
                f"ballbeam bench: {len(episodes)} episodes ({cached} cached, {len(todo)} to run"
                + (f", {damaged} of them damaged in the cache" if damaged else "")
                + "), "
                f"{len(pending_videos)} video set(s), {where} -> {out}",
                file=sys.stderr,
            )
        if executor is not None:
            _execute_elsewhere(config, executor, todo, cache_dir)
        _execute(config, todo if executor is None else [], pending_videos, cache_dir, marker_dir)
        results = score(config, rows, cache_dir)
        wall = time.perf_counter() - started
        meta = {
            "command": "ballbeam bench" + ("" if not argv else " " + " ".join(argv)),
            "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
            "wall_s": wall,
            "episodes_run": len(todo),
            "episodes_cached": cached,
            "episodes_resimulated": damaged,
            "config": json_safe(
                {
                    **dataclasses.asdict(config),
                    "out": str(out),
                    "durations": {s: config.duration_for(s) for s in config.scenarios},
                    "seeds": {s: config.episodes_for(s) for s in config.scenarios},
                }
            ),
            "versions": versions(VERSIONS_OF),
            "cpu_count": os.cpu_count(),
            "executor": where,
        }
        # The simulation's own cost, the same on a cached rerun: each episode's loop wall time
        # (one worker each), summed over the distinct episodes scored.
        walls = {r["key"]: r["wall_s"] for r in results["episodes"] if r.get("wall_s") is not None}
        meta["episodes_wall_s"] = float(sum(walls.values()))
        results["meta"] = meta
        results["videos"] = [p for j in jobs_video for p in j.outputs]
        _write_outputs(out, results, config, rows, cache_dir)
    return results


def _describe(ep: Episode) -> str:
    return f"{ep.label} {ep.scenario} {ep.variant} s{ep.seed}".strip()


def _execute_elsewhere(
    config: BenchmarkConfig, executor: EpisodeExecutor, todo: list[Episode], cache_dir: Path
) -> None:
    """Simulate ``todo`` through ``executor``; store each recording here, once checked."""
    bar = _Progress(len(todo), "episodes", config.progress)

    def done(ep: Episode, recording: dict[str, Any]) -> None:
        problem = recording_problem(recording, ep.key, ep)
        if problem is not None:
            raise BenchmarkError(f"{executor.description} returned episode {ep.key}: {problem}")
        save_recording(cache_path(cache_dir, ep.key), recording)
        bar.update(postfix=_describe(ep))

    try:
        executor.run(todo, done)
    finally:
        bar.close()


def _execute(
    config: BenchmarkConfig,
    todo: list[Episode],
    videos: list[VideoJob],
    cache_dir: Path,
    marker_dir: Path,
) -> None:
    """Simulate ``todo`` and render ``videos``, in-process or in ``--jobs`` spawned workers.

    A video job starts as soon as the recordings it needs are in the cache.
    """
    bar = _Progress(len(todo), "episodes", config.progress)
    vbar = _Progress(len(videos), "videos", config.progress and bool(videos), position=1)
    needed = {j.scenario: {Path(p).stem for p in j.recordings} for j in videos}
    remaining = {ep.key for ep in todo}

    def ready(job: VideoJob) -> bool:
        return not (needed[job.scenario] & remaining)

    try:
        if config.jobs == 1:
            for ep in todo:
                episode_job(ep, str(cache_dir))
                remaining.discard(ep.key)
                bar.update(postfix=_describe(ep))
            for job in videos:
                video_job(job, str(marker_dir))
                vbar.update(postfix=job.scenario)
            return
        import concurrent.futures as cf
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(
            max_workers=config.jobs, mp_context=context, initializer=worker_init
        ) as pool:
            futures: dict[cf.Future, tuple[str, Any]] = {}
            waiting = list(videos)
            queue = list(todo)

            def submit() -> None:
                # Only a few jobs queued ahead of the workers, videos first once their
                # recordings exist: a long video job then overlaps with the remaining
                # episodes instead of queueing behind all of them (and ending the run alone).
                for job in [j for j in waiting if ready(j)]:
                    waiting.remove(job)
                    futures[pool.submit(video_job, job, str(marker_dir))] = ("video", job)
                while queue and len(futures) < config.jobs + 1:
                    ep = queue.pop(0)
                    futures[pool.submit(episode_job, ep, str(cache_dir))] = ("episode", ep)

            submit()
            try:
                while futures:
                    done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
                    for future in done:
                        kind, item = futures.pop(future)
                        future.result()  # re-raises a worker's exception
                        if kind == "episode":
                            remaining.discard(item.key)
                            bar.update(postfix=_describe(item))
                        else:
                            vbar.update(postfix=item.scenario)
                    submit()
            except BaseException:
                # Interrupted (Ctrl-C, a kill of this process alone) or a job failed: stop the
                # workers' running jobs too, so that they abort their files and encoders.
                _stop_workers(pool)
                raise
    finally:
        bar.close()
        vbar.close()


def _stop_workers(pool: Any, grace: float = 10.0) -> None:
    """Interrupt the pool's worker processes (SIGTERM), then kill those still running.

    A worker's job catches the interrupt like a Ctrl-C: the temporary files of its outputs are
    deleted and its ffmpeg encoders killed (:func:`atomic_write`, ``VideoWriter.abort``). A
    Ctrl-C in a terminal reaches the workers directly; this covers a signal to this process
    alone. Only the pool's own processes are signalled.
    """
    processes = [p for p in dict(getattr(pool, "_processes", None) or {}).values() if p]
    # No further jobs; the workers exit once their running job has stopped.
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            if process.is_alive():
                process.terminate()  # SIGTERM: an interrupt in the worker (worker_init)
    deadline = time.monotonic() + grace
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()


def _write_outputs(
    out: Path,
    results: dict[str, Any],
    config: BenchmarkConfig,
    rows: list[Row],
    cache_dir: Path,
) -> None:
    """Plots first, then CSV, Markdown, JSON last: each file atomic, the JSON the manifest."""
    summary, theory = results["summary"], results["theory"]
    plots = []
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        if not scenario.plot:
            continue
        path = out / "plots" / f"{name}.png"
        if scenario.variants:
            if results["flaw_costs"]:
                plot_flaws(path, results["flaw_costs"])
                plots.append(str(path))
            continue
        if scenario.randomize:
            per_label = {
                r["controller"]: [
                    e["mean_abs_error_mm"]
                    for e in results["episodes"]
                    if e["scenario"] == name
                    and e["controller"] == r["controller"]
                    and not e["lost"]
                    and "mean_abs_error_mm" in e
                ]
                for r in summary
                if r["scenario"] == name
            }
            plot_spread(path, scenario, per_label)
            plots.append(str(path))
            continue
        first = {r.label: r.keys[0] for r in rows if r.scenario == name}
        recordings = {label: read_recording(cache_dir, key) for label, key in first.items()}
        plot_scenario(path, scenario, recordings, scenario.theory)
        plots.append(str(path))
    results["randomized"] = randomized_summary(results, rows, cache_dir)
    plots += plot_error_histograms(out / "plots", results["randomized"], results["episodes"])
    results["plots"] = plots
    table = summary + theory
    with atomic_write(out / "benchmark.csv", newline="") as handle:
        handle.write(csv_text(table))
    with atomic_write(out / "episodes.csv", newline="") as handle:
        handle.write(csv_text(results["episodes"]))
    with atomic_write(out / "steps.csv", newline="") as handle:
        handle.write(csv_text(results["steps"] or [{"scenario": ""}]))
    with atomic_write(out / "benchmark.md") as handle:
        handle.write(markdown(summary, theory, results["flaw_costs"], results["meta"]))
        handle.write(randomized_markdown(results["randomized"]))
    with atomic_write(out / "benchmark.json") as handle:
        json.dump(json_safe(results), handle, indent=1, allow_nan=False)
