"""``ballbeam bench``: the headless benchmark of the bench's controllers.

Runs every controller on every scenario for a few seeds, scores the runs, and writes into
``--out`` (default ``results/``):

- ``benchmark.md`` (the tables), ``benchmark.csv`` (the same rows), ``benchmark.json`` (rows,
  per-episode and per-step metrics and the run's configuration), ``episodes.csv`` and
  ``steps.csv``;
- ``plots/<scenario>.png``: seed 1's Figs. 42–43 — reference, the theoretical response of
  ``G_mf`` (Eq. 22) and each controller's ball position, with the tilt commands below; a bar
  chart of what each flaw costs, and the spread over randomised benches;
- ``videos/<controller>_<scenario>.mp4`` and ``videos/<a>_vs_<b>_<scenario>.mp4``, rendered
  offscreen (OSMesa) from the recorded runs, with the reference marker and a time overlay.

Scenarios (``SCENARIOS``): seed 1's square and sine tests (§5.2), random set-points, a tap on
the ball at rest, the bench's flaws switched off one at a time, and randomised benches. See
``docs/benchmark.md`` for what each scenario and metric means.

Every episode's recording is cached in ``DIR/.cache/episodes`` under a hash of everything that
determines it (controller, scenario configuration, seed, duration, and the simulator's and the
controllers' source files), written atomically (temporary file, then rename). An interrupted
run therefore leaves no half-written file and a rerun resumes where it stopped; ``--force``
recomputes. Episodes run in ``--jobs`` spawned processes.

Usage: ``ballbeam bench [options]`` or ``python -m ballbeam_env.bench [options]``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import functools
import hashlib
import importlib
import importlib.resources
import inspect
import io
import json
import math
import os
import re
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "BenchConfig",
    "BenchError",
    "Episode",
    "SCENARIOS",
    "SCENARIO_NAMES",
    "DEFAULT_CONTROLLERS",
    "DEFAULT_SCENARIOS",
    "atomic_write",
    "build_parser",
    "episode_metrics",
    "flaw_variants",
    "main",
    "plan_episodes",
    "run_benchmark",
    "run_episode",
]

DEFAULT_CONTROLLERS = ("pd", "ppo", "lqr_fast")
"""The default comparison: seed 1's firmware, the shipped policy, and the most accurate classical
controller (seed 2's LQR tracking a reference model); the first two make the side-by-side video."""
DT = 0.02
"""s: the environment's control period (one PWM frame)."""
POLICY_SUFFIXES = (".zip", ".pt", ".pth", ".onnx", ".pkl")
# Keyword names a policy-loading controller factory may use for the file (the first present in
# its signature is used); see _build_controller.
POLICY_KWARGS = ("path", "policy", "policy_path", "model_path", "checkpoint")
MIN_STEP_M = 0.05
"""m: reference steps smaller than this are not scored for overshoot and settling (a 2 % band
of a smaller step is below the sensors' resolution, ≈ 5 mm at mid-range)."""
STEP_TAIL = 0.2
"""Fraction of each hold averaged for the steady-state error and searched for the ripple."""
RECOVERY_BAND_M = 0.010
"""m: the disturbance test's ball has recovered once |x − x_ref| stays within this."""


class BenchError(Exception):
    """Bad input or an environment problem found before or while benchmarking.

    The command line prints the message and exits with status 2.
    """


# =============================================================================================
# Scenarios
# =============================================================================================


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One benchmark scenario: a reference, a bench configuration and how to score it."""

    name: str
    title: str
    description: str
    duration: float
    """s, one episode (seed 1's tests: two square periods or four sine periods, 40 s)."""
    episodes: int
    """Default number of seeds (episodes per controller and variant)."""
    kind: str
    """``"steps"`` (piecewise-constant reference), ``"sine"`` or ``"disturbance"``."""
    reference: str
    reference_kwargs: dict[str, float]
    randomize: bool = False
    variants: bool = False
    """Whether the scenario is the flaw sweep (one variant per flaw switched off)."""
    theory: bool = False
    """Whether the theoretical response of G_mf is scored and plotted beside the runs."""
    plot: bool = True
    video: bool = False
    tap_fraction: float | None = None
    """Disturbance test: the tap comes at this fraction of the duration."""


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "square",
            "Square wave, period 20 s, ±175 mm (seed 1 Fig. 42)",
            "seed 1's square test: 2 periods (40 s), ball starting at rest in the middle",
            40.0,
            3,
            "steps",
            "square",
            {"amplitude": 0.175, "period": 20.0},
            theory=True,
            video=True,
        ),
        Scenario(
            "sine",
            "Sine wave, period 10 s, ±200 mm (seed 1 Fig. 43)",
            "seed 1's sine test: 4 periods (40 s), ball starting at rest in the middle",
            40.0,
            3,
            "sine",
            "sine",
            {"amplitude": 0.200, "period": 10.0},
            theory=True,
            video=True,
        ),
        Scenario(
            "random_steps",
            "Random set-points within ±175 mm, held 3–8 s",
            "random set-points (the episode's seed draws them), 30 s",
            30.0,
            3,
            "steps",
            "random_steps",
            {"amplitude": 0.175, "hold_min": 3.0, "hold_max": 8.0},
            theory=True,
        ),
        Scenario(
            "disturbance",
            "Tap on the ball at rest on +100 mm",
            "ball brought to +100 mm, then at 40 % of the episode a tap (velocity impulse, "
            "--tap-velocity, default -0.3 m/s); 20 s",
            20.0,
            3,
            "disturbance",
            "constant",
            {"value": 0.100},
            video=True,
            tap_fraction=0.4,
        ),
        Scenario(
            "flaws",
            "Square test with one flaw of the bench switched off at a time",
            "the square test with each servo/sensor flaw switched off in turn (and the ideal "
            "servo, the ideal sensor, both): which flaw costs each controller most",
            40.0,
            1,
            "steps",
            "square",
            {"amplitude": 0.175, "period": 20.0},
            variants=True,
            plot=True,
        ),
        Scenario(
            "robust",
            "Square test on randomised benches",
            "the square test on N randomised benches (randomize=True; seed i = bench i)",
            40.0,
            10,
            "steps",
            "square",
            {"amplitude": 0.175, "period": 20.0},
            randomize=True,
        ),
    )
}
SCENARIO_NAMES = tuple(SCENARIOS)
DEFAULT_SCENARIOS = SCENARIO_NAMES


def flaw_variants() -> dict[str, dict[str, Any]]:
    """The flaw sweep's bench variants: name -> environment configuration changes.

    ``nominal`` (every flaw on), then one variant per switch that exists: every boolean field of
    :class:`~ballbeam_env.servo.ServoParams` and :class:`~ballbeam_env.sensors.SensorParams`
    (found by introspection, so a switch added there joins the sweep), the sensors' LED spikes
    (heights 0) and ADC channel-switch lag, and the ideal servo, the ideal sensor and both.
    """
    from ballbeam_env.sensors import SensorParams
    from ballbeam_env.servo import ServoParams

    variants: dict[str, dict[str, Any]] = {"nominal": {}}
    for field in dataclasses.fields(ServoParams):
        if isinstance(getattr(ServoParams(), field.name), bool):
            variants[f"no_{field.name}"] = {"servo_changes": {field.name: False}}
    sensor_defaults = SensorParams()
    for field in dataclasses.fields(SensorParams):
        if isinstance(getattr(sensor_defaults, field.name), bool):
            variants[f"no_{field.name}"] = {"sensor_changes": {field.name: False}}
    if hasattr(sensor_defaults, "spike_height_max_code"):
        variants["no_spikes"] = {
            "sensor_changes": {"spike_height_min_code": 0, "spike_height_max_code": 0}
        }
    if getattr(sensor_defaults, "channel_switch_lag_samples", 0):
        variants["no_adc_channel_lag"] = {"sensor_changes": {"channel_switch_lag_samples": 0}}
    variants["ideal_servo"] = {"servo": "ideal"}
    variants["ideal_sensor"] = {"sensor": "ideal"}
    variants["ideal_both"] = {"servo": "ideal", "sensor": "ideal"}
    return variants


# Variants that switch off more than one flaw: shown, but not ranked as "the costliest flaw".
_COMPOUND_VARIANTS = ("ideal_servo", "ideal_sensor", "ideal_both")


# =============================================================================================
# Atomic files
# =============================================================================================


def _temp_name(path: Path) -> Path:
    # Hidden, in the target's directory (same file system, so the rename is atomic), and
    # recognisable for the clean-up of a killed run: ".<name>.<12 hex>.tmp".
    return path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")


_TEMP_PATTERN = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp$")


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", **open_kwargs: Any) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success rename it onto ``path``.

    The data is flushed and fsynced before the rename, so ``path`` is either its old content
    or the complete new one, whatever happens (an exception, a kill, a power cut). On an
    exception inside the block the temporary file is deleted and ``path`` left as it was.

    Parameters
    ----------
    path : path-like
        The target file; its directory must exist.
    mode : {"w", "wb"}
        Text or binary.
    **open_kwargs
        Passed to :func:`open` (e.g. ``newline=""`` for CSV, ``encoding``).

    Examples
    --------
    >>> with atomic_write("results/benchmark.md") as f:  # doctest: +SKIP
    ...     f.write("| ... |")
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode={mode!r}; allowed: 'w', 'wb'")
    target = Path(path)
    tmp = _temp_name(target)
    if mode == "w":
        open_kwargs.setdefault("encoding", "utf-8")
    try:
        with open(tmp, mode, **open_kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


_OUT_FOLDERS = ("", "plots", "videos", ".cache", ".cache/episodes", ".cache/videos")


def _remove_stale_temps(out: Path) -> int:
    """Delete the temporary files a killed run left in the bench's folders; returns how many.

    Only the bench's own folders of ``out`` are searched, and only names of the temporary
    pattern (``.<name>.<12 hex>.tmp``) removed; the caller holds the out dir's lock.
    """
    removed = 0
    for sub in _OUT_FOLDERS:
        directory = out / sub
        if not directory.is_dir():
            continue
        for entry in directory.iterdir():
            if entry.is_file() and _TEMP_PATTERN.match(entry.name):
                with contextlib.suppress(OSError):
                    entry.unlink()
                    removed += 1
    return removed


@contextlib.contextmanager
def _locked(directory: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``directory`` (two benches must not share an out dir)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock, still atomic writes
        yield
        return
    handle = open(directory / "lock", "a+")  # noqa: SIM115 - held for the block
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            raise BenchError(
                f"another `ballbeam bench` is writing into {str(directory.parent)!r} "
                "(--out); wait for it or choose another --out"
            ) from exc
        yield
    finally:
        handle.close()  # releases the lock


def _check_writable(out: Path) -> None:
    """Create ``out`` (and its subfolders) and prove it writable, before anything runs."""
    try:
        for sub in _OUT_FOLDERS:
            (out / sub).mkdir(parents=True, exist_ok=True)
        # A real file, not os.access: root ignores permission bits and some file systems lie.
        fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=".tmp", dir=out / ".cache")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise BenchError(
            f"--out {str(out)!r} is not a writable directory ({exc.strerror or exc}); "
            "choose a directory you can write to"
        ) from exc


# =============================================================================================
# Episodes
# =============================================================================================


@dataclasses.dataclass(frozen=True)
class Episode:
    """One controller on one scenario (variant) for one seed; ``key`` names its recording."""

    controller: str
    """As given: a registered name or a policy file path."""
    label: str
    """Short name used in tables and file names."""
    scenario: str
    variant: str
    """Flaw variant (``"nominal"`` …) for the flaw sweep, else ``""``."""
    seed: int
    duration: float
    env_config: str
    """Canonical JSON of the environment's configuration (see :func:`_make_env`)."""
    tap_time: float | None
    tap_velocity: float
    identity: str
    """Canonical JSON of the controller's identity (name, or policy path and hash)."""
    code_version: str
    """Hash of the simulator's and the controllers' source files."""

    @property
    def key(self) -> str:
        """Hash of everything that determines the recording (not the label or scenario name)."""
        payload = json.dumps(
            {
                "controller": self.identity,
                "env": self.env_config,
                "seed": self.seed,
                "duration": round(self.duration, 9),
                "tap_time": self.tap_time,
                "tap_velocity": self.tap_velocity if self.tap_time is not None else None,
                "code": self.code_version,
                "format": 1,
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:24]


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def _make_env(env_config: dict[str, Any]) -> Any:
    """A ``BallBeamEnv`` from a JSON-able configuration (usable in spawned workers).

    Keys: ``reference``, ``reference_kwargs``, ``servo``, ``sensor``, ``obs_mode``,
    ``randomize``, ``reset_noise_scale``, and ``servo_changes`` / ``sensor_changes`` (fields of
    ``ServoParams`` / ``SensorParams`` to change from the bench's defaults).
    """
    from ballbeam_env.env import BallBeamEnv
    from ballbeam_env.sensors import SensorParams
    from ballbeam_env.servo import ServoParams

    config = dict(env_config)
    servo_changes = config.pop("servo_changes", None) or {}
    sensor_changes = config.pop("sensor_changes", None) or {}
    kwargs: dict[str, Any] = dict(config)
    if servo_changes:
        base = ServoParams.ideal() if kwargs.get("servo") == "ideal" else ServoParams()
        kwargs["servo_params"] = base.replace(**servo_changes)
    if sensor_changes:
        kwargs["sensor_params"] = dataclasses.replace(SensorParams(), **sensor_changes)
    return BallBeamEnv(**kwargs)


def _is_policy_path(spec: str) -> bool:
    return (
        os.sep in spec
        or "/" in spec
        or spec.lower().endswith(POLICY_SUFFIXES)
        or (Path(spec).is_file() and not re.fullmatch(r"[A-Za-z_][\w-]*", spec))
    )


_OPTIONAL_CONTROLLER_MODULES = ("controllers.state_feedback", "controllers.ppo")
_IMPORT_ERRORS: dict[str, str] = {}


def _registered_controllers() -> dict[str, Callable[..., Any]]:
    """The controller registry, with the optional controller modules imported if they load."""
    from controllers import base

    base._load_builtin()
    # Controllers written by others register when their module is imported. One that is
    # missing or fails to import is not offered, and the reason is kept for the error message
    # (a broken PPO module must not stop a PD-only run).
    for module in _OPTIONAL_CONTROLLER_MODULES:
        if module in sys.modules or module in _IMPORT_ERRORS:
            continue
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            _IMPORT_ERRORS[module] = f"{module} is not installed ({exc})"
        except Exception as exc:
            _IMPORT_ERRORS[module] = f"{module} failed to import: {type(exc).__name__}: {exc}"
    return base.CONTROLLERS


def _build_controller(spec: str, env: Any) -> Any:
    """``make_controller`` for a registered name, or the policy-loading controller for a file."""
    from controllers import make_controller

    registry = _registered_controllers()
    if not _is_policy_path(spec):
        return make_controller(spec, env, **_controller_kwargs(spec))
    try:  # the factory may accept a path as the name itself
        return make_controller(spec, env)
    except ValueError as exc:
        if "not known" not in str(exc):
            raise
    factory = registry.get("ppo")
    if factory is None:
        raise BenchError(
            f"controller {spec!r} is a policy file, but no policy-loading controller ('ppo', "
            "controllers/ppo.py) is installed"
        )
    try:
        parameters = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins
        parameters = {}
    name = next((p for p in POLICY_KWARGS if p in parameters), None)
    if name is None:
        raise BenchError(
            f"controller {spec!r} is a policy file, but the 'ppo' factory takes none of the "
            f"keywords {', '.join(POLICY_KWARGS)} to load it from"
        )
    return make_controller("ppo", env, **{name: spec})


def _controller_kwargs(spec: str) -> dict[str, Any]:
    return {}


def _policy_file(spec: str) -> Path | None:
    """The policy file a controller loads: the shipped one for ``"ppo"``, ``spec`` for a path."""
    if _is_policy_path(spec):
        return Path(spec)
    if spec == "ppo":
        from controllers.ppo import default_policy_path

        return default_policy_path()
    return None


@functools.lru_cache(maxsize=16)
def _policy_obs_mode(path: str) -> str | None:
    """The ``obs_mode`` a policy was trained on, from its JSON card (None: no card)."""
    from controllers.ppo import load_policy_card

    try:
        card = load_policy_card(path)
    except FileNotFoundError:
        return None
    except ValueError as exc:
        raise BenchError(f"policy {path!r}: {exc}") from exc
    layout = card.get("layout") or {}
    mode = layout.get("obs_mode") if isinstance(layout, dict) else None
    return str(mode) if mode else None


def _controller_env_overrides(spec: str) -> dict[str, Any]:
    """Environment settings a controller needs: ``factory.env_kwargs``, or a policy's card.

    A learned policy sees the observation it was trained on (``obs_mode`` of its card); the
    bench itself (servo, sensors, reference) stays the same for every controller.
    """
    policy = _policy_file(spec)
    if _is_policy_path(spec):
        spec = "ppo"
    factory = _registered_controllers().get(spec)
    overrides = dict(getattr(factory, "env_kwargs", None) or {})
    if policy is not None and policy.is_file():
        mode = _policy_obs_mode(str(policy.resolve()))
        if mode is not None:
            overrides["obs_mode"] = mode
    allowed = {"obs_mode"}
    unknown = set(overrides) - allowed
    if unknown:
        raise BenchError(
            f"controller {spec!r} asks for environment settings {sorted(unknown)}; the bench "
            f"lets a controller choose only {sorted(allowed)} (the bench itself must be equal)"
        )
    return overrides


def run_episode(episode: Episode) -> dict[str, Any]:
    """Simulate one episode; the recording as arrays plus a ``meta`` dict.

    The controller acts once per 20 ms frame on the environment's observation; its ``act``
    is timed alone. Arrays per sample (the reset's sample first): ``t``, ``x`` (true ball
    position), ``x_ref``, ``x_sensed`` (the fused sensor reading the controller saw),
    ``theta``, ``theta_cmd``, ``qpos`` (for the videos); per action: ``action``, ``act_us``.
    The episode stops early if the ball is lost (``meta["termination"]``) or MuJoCo warns
    (``meta["truncation"]``).
    """
    env_config = json.loads(episode.env_config)
    env = _make_env(env_config)
    try:
        controller = _build_controller(episode.controller, env)
        physics = env.physics
        steps = int(round(episode.duration / DT))
        n = steps + 1
        rec = {
            name: np.full(n, np.nan)
            for name in ("t", "x", "x_ref", "x_sensed", "theta", "theta_cmd")
        }
        qpos = np.zeros((n, physics.model.nq), dtype=np.float32)
        action = np.full(steps, np.nan, dtype=np.float32)
        act_us = np.full(steps, np.nan, dtype=np.float32)

        obs, info = env.reset(seed=episode.seed)
        randomization = dict(info.get("randomization") or {})
        controller.reset()
        sensed = env.obs_mode == "sensor"

        def record(k: int, obs: np.ndarray, info: dict[str, Any]) -> None:
            rec["t"][k] = info["t"]
            rec["x"][k] = info["x"]
            rec["x_ref"][k] = info["x_ref"]
            rec["x_sensed"][k] = float(obs[2]) if sensed and obs[3] > 0.5 else np.nan
            rec["theta"][k] = info["theta"]
            rec["theta_cmd"][k] = info["theta_cmd"]
            qpos[k] = physics.data.qpos

        record(0, obs, info)
        termination = truncation = None
        tap_index = None
        wall = time.perf_counter()
        k = 0
        for k in range(steps):
            if (
                episode.tap_time is not None
                and tap_index is None
                and info["t"] >= episode.tap_time - 1e-9
            ):
                # The tap: a velocity impulse on the ball where it is (seated, rolling).
                physics.place_ball(
                    physics.ball_position(), physics.ball_velocity() + episode.tap_velocity
                )
                tap_index = k
            start = time.perf_counter_ns()
            a = controller.act(obs, info)
            act_us[k] = (time.perf_counter_ns() - start) * 1e-3
            action[k] = float(np.asarray(a, dtype=np.float64).reshape(-1)[0])
            obs, _reward, terminated, truncated, info = env.step(a)
            record(k + 1, obs, info)
            if terminated or truncated:
                termination = info.get("termination")
                truncation = info.get("truncation") or ("truncated" if truncated else None)
                break
        wall = time.perf_counter() - wall
        used = k + 2  # samples recorded
        arrays = {name: values[:used] for name, values in rec.items()}
        arrays["qpos"] = qpos[:used]
        arrays["action"] = action[: used - 1]
        arrays["act_us"] = act_us[: used - 1]
        meta = {
            "key": episode.key,
            "controller": episode.controller,
            "label": episode.label,
            "seed": episode.seed,
            "duration": episode.duration,
            "steps": used - 1,
            "termination": termination,
            "truncation": truncation,
            "tap_index": tap_index,
            "tap_velocity": episode.tap_velocity if tap_index is not None else None,
            "wall_s": wall,
            "randomization": {k: float(v) for k, v in randomization.items()},
            "env_config": env_config,
        }
        return {"arrays": arrays, "meta": meta}
    finally:
        env.close()


# --- the episode cache ------------------------------------------------------------------------


def _cache_path(cache_dir: Path, key: str) -> Path:
    return cache_dir / f"{key}.npz"


def _save_recording(path: Path, recording: dict[str, Any]) -> None:
    with atomic_write(path, "wb") as handle:
        np.savez(handle, meta=np.array(json.dumps(recording["meta"])), **recording["arrays"])


def _load_recording(path: Path) -> dict[str, Any] | None:
    """A cached recording, or None if absent or unreadable (then it is simply rerun)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in data.files if name != "meta"}
    except (OSError, ValueError, KeyError, EOFError, json.JSONDecodeError):
        return None
    return {"arrays": arrays, "meta": meta}


def _episode_job(episode: Episode, cache_dir: str) -> tuple[str, float]:
    """Worker entry point: simulate, store atomically, return (key, wall seconds)."""
    start = time.perf_counter()
    recording = run_episode(episode)
    _save_recording(_cache_path(Path(cache_dir), episode.key), recording)
    return episode.key, time.perf_counter() - start


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _catch_sigterm() -> None:
    """Make SIGTERM an interrupt, like Ctrl-C: files in progress are removed, not left half."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)


def _worker_init() -> None:
    # One thread per process: the machine's cores are the pool's, and a controller's compute
    # time (torch inference) is then measured the same way in every run.
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    _catch_sigterm()


# =============================================================================================
# Metrics
# =============================================================================================


def _finite(value: float) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def _g_mf() -> Any:
    """G_mf of seed 1 Eq. 22: the chosen gains (``SEED1_DESIGN``) on the bench's K."""
    from controllers.pd_design import SEED1_DESIGN, closed_loop_tf

    return closed_loop_tf(SEED1_DESIGN.Kp, SEED1_DESIGN.Kd)


def _theory_response(t: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """The theoretical ball position: G_mf (seed 1 Eq. 22) driven by the reference.

    The reference is piecewise constant over each control period (the environment holds it
    for the frame), so G_mf is discretised with a zero-order hold at the recording's step:
    exact at the samples, with each reference step at its own sample (a linear interpolation
    of the input would put it half a period early). Zero initial state: the ball at rest in
    the middle, as the scenarios start it.
    """
    import control

    t = np.asarray(t, dtype=float)
    u = np.asarray(x_ref, dtype=float)
    if t.size < 2:
        return np.zeros_like(u)
    dt = float(np.median(np.diff(t)))
    discrete = control.sample_system(_g_mf(), dt, method="zoh")
    response = control.forced_response(discrete, T=np.arange(t.size) * dt, U=u)
    return np.asarray(response.outputs, dtype=float).reshape(-1)


def _theory_frequency(period: float) -> tuple[float, float]:
    """|G_mf(jω)| and the phase lag −∠G_mf(jω) in degrees at ω = 2π/period."""
    import control

    value = complex(control.evalfr(_g_mf(), 2j * math.pi / period))
    return abs(value), -math.degrees(math.atan2(value.imag, value.real))


def episode_metrics(
    arrays: dict[str, np.ndarray],
    scenario: Scenario,
    meta: dict[str, Any] | None = None,
    x: np.ndarray | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Score one recording: scalar metrics and the per-step metrics.

    Parameters
    ----------
    arrays : dict of np.ndarray
        A recording (:func:`run_episode`): ``t``, ``x``, ``x_ref``, ``theta``, ``theta_cmd``,
        ``act_us`` (the last three optional).
    scenario : Scenario
        Says how to score (``kind``: steps, sine or disturbance).
    meta : dict, optional
        The recording's meta (loss, tap); default: not lost, no tap.
    x : np.ndarray, optional
        Score this position instead of ``arrays["x"]`` (the theoretical response).

    Returns
    -------
    (metrics, steps) : dict, list of dict
        See ``docs/benchmark.md`` for every key; SI units unless suffixed (``_mm``, ``_pct``,
        ``_us``, ``_deg``); non-finite values (a step that never settled) are ``inf``/``nan``.
    """
    from ballbeam_env import metrics as M

    meta = meta or {}
    t = np.asarray(arrays["t"], dtype=float)
    x = np.asarray(arrays["x"] if x is None else x, dtype=float)
    x_ref = np.asarray(arrays["x_ref"], dtype=float)
    e = x_ref - x
    nan = math.nan
    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    lost = bool(meta.get("termination"))
    out: dict[str, Any] = {
        "lost": int(lost),
        "lost_at_s": float(t[-1]) if lost else nan,
        "physics_warning": int(bool(meta.get("truncation"))),
        "duration_s": duration,
    }
    if t.size < 2:
        return out, []
    out["iae_m_s"] = M.iae(t, x, x_ref)
    out["mean_abs_error_mm"] = out["iae_m_s"] / duration * 1e3
    out["rms_error_mm"] = M.rms_error(t, x, x_ref) * 1e3
    if "theta_cmd" in arrays:
        out["effort_rad"] = M.control_effort(np.asarray(arrays["theta_cmd"], dtype=float))
        out["beam_travel_rad"] = M.control_effort(np.asarray(arrays["theta"], dtype=float))
    if "act_us" in arrays and np.size(arrays["act_us"]):
        act = np.asarray(arrays["act_us"], dtype=float)
        out["act_time_us"] = float(np.mean(act))
        out["act_time_p99_us"] = float(np.percentile(act, 99))
        out["act_time_max_us"] = float(np.max(act))
    steps: list[dict[str, Any]] = []

    if scenario.kind == "steps":
        for i, step in enumerate(M.reference_steps(t, x_ref, y_initial=x[0], min_step=MIN_STEP_M)):
            seg = slice(step.start, step.stop)
            if step.stop - step.start < 3:
                continue
            sm = M.step_metrics(
                t[seg], x[seg], step.y0, step.y_final, band=0.02, t0=step.t0, tail=STEP_TAIL
            )
            ts, tail_start = t[seg], t[step.start] + (1 - STEP_TAIL) * (t[step.stop - 1] - step.t0)
            ripple = M.oscillation_amplitude(x[seg][ts >= tail_start])
            # A hold cut short by the episode's end (or a loss) is scored but flagged.
            complete = step.stop < t.size or math.isclose(
                t[-1] - step.t0, _hold_length(scenario, step), rel_tol=0.05
            )
            steps.append(
                {
                    "step": i,
                    "t0_s": step.t0,
                    "from_mm": step.y0 * 1e3,
                    "to_mm": step.y_final * 1e3,
                    "overshoot_pct": sm.overshoot * 100.0,
                    "settling_time_s": sm.settling_time,
                    "rise_time_s": sm.rise_time,
                    "steady_state_error_mm": sm.steady_state_error * 1e3,
                    "oscillation_mm": ripple * 1e3,
                    "complete": int(bool(complete)),
                }
            )
        if steps:
            settled = [s["settling_time_s"] for s in steps if math.isfinite(s["settling_time_s"])]
            out["steps"] = len(steps)
            # A hold cut short by the record's end that has not settled yet is not counted as
            # unsettled: it had no full hold to do it in.
            out["unsettled_steps"] = sum(
                1 for s in steps if s["complete"] and not math.isfinite(s["settling_time_s"])
            )
            out["overshoot_pct"] = float(np.mean([s["overshoot_pct"] for s in steps]))
            out["overshoot_max_pct"] = float(np.max([s["overshoot_pct"] for s in steps]))
            # Mean over the steps that settled; the ones that did not are counted in
            # ``unsettled_steps`` (an ∞ would hide every settled step's time).
            out["settling_time_s"] = float(np.mean(settled)) if settled else math.nan
            out["rise_time_s"] = _mean_finite([s["rise_time_s"] for s in steps])
            out["steady_state_error_mm"] = float(
                np.mean([abs(s["steady_state_error_mm"]) for s in steps])
            )
            out["oscillation_mm"] = float(np.mean([s["oscillation_mm"] for s in steps]))
    elif scenario.kind == "sine":
        period = float(scenario.reference_kwargs["period"])
        # Skip the first period (the transient from rest), fit over whole periods after it.
        whole = math.floor((t[-1] - t[0] - period) / period + 1e-9)
        if whole >= 1:
            window = (t >= t[-1] - whole * period) & (t > t[0] + period - 1e-9)
            fit_ref = M.sine_fit(t[window], x_ref[window], period)
            fit_x = M.sine_fit(t[window], x[window], period)
            out["amplitude_ratio"] = fit_x.amplitude / fit_ref.amplitude
            lag = math.degrees(fit_ref.phase - fit_x.phase)
            out["phase_lag_deg"] = (lag + 180.0) % 360.0 - 180.0
            out["oscillation_mm"] = M.oscillation_amplitude(fit_x.residual) * 1e3
            last = t >= t[-1] - period
            out["steady_state_error_mm"] = M.rms_error(t[last], x[last], x_ref[last]) * 1e3
    elif scenario.kind == "disturbance":
        k = meta.get("tap_index")
        if k is not None and k + 2 < t.size:
            after = slice(k, None)
            ta, ea = t[after], np.abs(e[after])
            out["tap_velocity_m_s"] = meta.get("tap_velocity")
            out["peak_deviation_mm"] = float(ea.max()) * 1e3
            out["iae_after_tap_m_s"] = M.iae(ta, x[after], x_ref[after])
            outside = np.nonzero(ea > RECOVERY_BAND_M)[0]
            if outside.size == 0:
                recovery = 0.0
            elif outside[-1] == ea.size - 1:
                recovery = math.inf
            else:
                recovery = float(ta[outside[-1] + 1] - ta[0])
            out["recovery_time_s"] = recovery
            tail = t >= t[-1] - 0.25 * (t[-1] - t[k])
            out["steady_state_error_mm"] = float(np.mean(e[tail])) * 1e3
            out["oscillation_mm"] = M.oscillation_amplitude(x[tail]) * 1e3
    return out, steps


def _hold_length(scenario: Scenario, step: Any) -> float:
    if scenario.reference == "square":
        return float(scenario.reference_kwargs["period"]) / 2.0
    return math.inf


def _mean_finite(values: Iterable[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


# =============================================================================================
# Planning
# =============================================================================================


@dataclasses.dataclass
class BenchConfig:
    """Everything a benchmark run depends on (the command line's options)."""

    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    out: Path = Path("results")
    video: bool = True
    jobs: int = 2
    seeds: int | None = None
    """Seeds per scenario for every scenario (None: each scenario's default)."""
    episodes: dict[str, int] = dataclasses.field(default_factory=dict)
    """Per-scenario seed counts, overriding ``seeds``."""
    duration: float | None = None
    """s: cap on every episode's duration (None: each scenario's own)."""
    tap_velocity: float = -0.3
    video_fps: float = 25.0
    video_size: tuple[int, int] = (640, 480)
    video_preset: str = "veryfast"
    """x264 speed preset of the mp4s (``ultrafast`` … ``veryslow``)."""
    progress: bool = True
    force: bool = False

    def episodes_for(self, scenario: str) -> int:
        """Number of seeds for ``scenario``."""
        if scenario in self.episodes:
            return self.episodes[scenario]
        if self.seeds is not None:
            return self.seeds
        return SCENARIOS[scenario].episodes

    def duration_for(self, scenario: str) -> float:
        """Episode duration for ``scenario``, s."""
        own = SCENARIOS[scenario].duration
        return own if self.duration is None else min(own, self.duration)


@dataclasses.dataclass(frozen=True)
class Row:
    """One table row: a controller on a scenario (variant); ``keys`` its episodes."""

    scenario: str
    variant: str
    label: str
    keys: tuple[str, ...]


def _code_version() -> str:
    """Hash of the source files that determine a recording (simulator, assets, controllers).

    Editing the physics, the servo or a controller invalidates the cached episodes; editing
    the bench, the metrics, the plots or the rendering does not (they work on recordings).
    """
    import controllers

    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent
    files = [
        package / name
        for name in (
            "__init__.py",
            "env.py",
            "physics.py",
            "servo.py",
            "sensors.py",
            "params.py",
            "references.py",
            "callbacks.py",
        )
    ]
    assets = importlib.resources.files("ballbeam_env.assets")
    files += sorted(Path(str(p)) for p in assets.iterdir() if str(p).endswith(".xml"))
    root = Path(controllers.__file__).resolve().parent
    files += sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    for path in files:
        if path.is_file():
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=32)
def _file_hash(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _labels(controllers: Sequence[str]) -> dict[str, str]:
    labels: dict[str, str] = {}
    for spec in controllers:
        if _is_policy_path(spec):
            base = "policy-" + re.sub(r"[^A-Za-z0-9_-]+", "-", Path(spec).stem).strip("-")
        else:
            base = spec
        label, i = base, 2
        while label in labels.values():
            label, i = f"{base}-{i}", i + 1
        labels[spec] = label
    return labels


def plan_episodes(
    config: BenchConfig, code_version: str | None = None
) -> tuple[dict[str, Episode], list[Row]]:
    """The episodes to run (by key: a shared configuration runs once) and the table rows."""
    code_version = code_version or _code_version()
    labels = _labels(config.controllers)
    episodes: dict[str, Episode] = {}
    rows: list[Row] = []
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        duration = config.duration_for(name)
        variants = flaw_variants() if scenario.variants else {"": {}}
        for variant, changes in variants.items():
            for spec in config.controllers:
                env_config: dict[str, Any] = {
                    "reference": scenario.reference,
                    "reference_kwargs": dict(scenario.reference_kwargs),
                    "servo": "gs5515mg",
                    "sensor": "sharp",
                    "obs_mode": "sensor",
                    "randomize": scenario.randomize,
                    # Every scenario starts the ball at rest in the middle, as G_mf's
                    # theoretical response does.
                    "reset_noise_scale": 0.0,
                }
                env_config.update(_controller_env_overrides(spec))
                env_config.update(json.loads(json.dumps(changes)))
                if _is_policy_path(spec):
                    path = Path(spec).resolve()
                    identity = _canonical({"policy": str(path), "sha256": _file_hash(path)})
                else:
                    identity = _canonical({"name": spec})
                tap_time = (
                    None
                    if scenario.tap_fraction is None
                    else round(scenario.tap_fraction * duration / DT) * DT
                )
                keys = []
                for seed in range(config.episodes_for(name)):
                    episode = Episode(
                        controller=spec,
                        label=labels[spec],
                        scenario=name,
                        variant=variant,
                        seed=seed,
                        duration=duration,
                        env_config=_canonical(env_config),
                        tap_time=tap_time,
                        tap_velocity=config.tap_velocity,
                        identity=identity,
                        code_version=code_version,
                    )
                    episodes.setdefault(episode.key, episode)
                    keys.append(episode.key)
                rows.append(Row(name, variant, labels[spec], tuple(keys)))
    return episodes, rows


# =============================================================================================
# Aggregation
# =============================================================================================

# Per-episode metrics aggregated in the tables (mean ± spread over the seeds).
_AGGREGATED = (
    "mean_abs_error_mm",
    "iae_m_s",
    "rms_error_mm",
    "overshoot_pct",
    "overshoot_max_pct",
    "settling_time_s",
    "rise_time_s",
    "steady_state_error_mm",
    "oscillation_mm",
    "amplitude_ratio",
    "phase_lag_deg",
    "peak_deviation_mm",
    "recovery_time_s",
    "iae_after_tap_m_s",
    "effort_rad",
    "beam_travel_rad",
    "act_time_us",
    "act_time_p99_us",
)


def _aggregate(episode_rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, sample standard deviation, min and max over the episodes that kept the ball.

    Episodes that lost the ball (or stopped on a physics warning) are counted, not averaged:
    their shortened records would flatter every tracking metric. Compute times are averaged
    over all episodes.
    """
    kept = [r for r in episode_rows if not r["lost"] and not r["physics_warning"]]
    out: dict[str, Any] = {
        "episodes": len(episode_rows),
        "losses": sum(r["lost"] for r in episode_rows),
        "physics_warnings": sum(r["physics_warning"] for r in episode_rows),
        "steps": sum(r.get("steps", 0) for r in kept),
        "unsettled_steps": sum(r.get("unsettled_steps", 0) for r in kept),
    }
    for name in _AGGREGATED:
        pool = episode_rows if name.startswith("act_time") else kept
        values = [r[name] for r in pool if name in r and r[name] is not None]
        values = [v for v in values if not math.isnan(v)]
        if not values:
            continue
        arr = np.asarray(values, dtype=float)
        if np.all(np.isfinite(arr)):
            mean = float(arr.mean())
            # One value (e.g. a single episode had a settled step) has no spread: NaN, and
            # the table shows the value alone rather than "± 0".
            std = float(arr.std(ddof=1)) if arr.size > 1 else math.nan
        else:  # a settling time that never came: the mean is unbounded
            mean, std = math.inf, math.nan
        out[f"{name}"] = mean
        out[f"{name}_std"] = std
        out[f"{name}_min"] = float(arr.min())
        out[f"{name}_max"] = float(arr.max())
    return out


def _flaw_costs(summary: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per controller: each variant's IAE change against nominal, and the costliest flaw.

    The cost of a flaw is how much of the nominal IAE goes away when it alone is switched off,
    ``(IAE_nominal − IAE_without) / IAE_nominal`` (paired: the same seeds). A flaw that, once
    removed, stops ball losses is charged for the losses first.
    """
    result: dict[str, dict[str, Any]] = {}
    flaws = [r for r in summary if r["scenario"] == "flaws"]
    for label in dict.fromkeys(r["controller"] for r in flaws):
        rows = {r["variant"]: r for r in flaws if r["controller"] == label}
        nominal = rows.get("nominal")
        if nominal is None:
            continue
        base = nominal.get("iae_m_s", math.nan)
        costs = {}
        for variant, row in rows.items():
            if variant == "nominal":
                continue
            iae = row.get("iae_m_s", math.nan)
            cost = (base - iae) / base if base and math.isfinite(base) else math.nan
            costs[variant] = {
                "iae_m_s": iae,
                "cost_fraction": cost,
                "losses": row["losses"],
                "losses_saved": nominal["losses"] - row["losses"],
            }
        singles = {v: c for v, c in costs.items() if v not in _COMPOUND_VARIANTS}

        def rank(item: tuple[str, dict[str, Any]]) -> tuple[float, float]:
            cost = item[1]["cost_fraction"]
            return (item[1]["losses_saved"], cost if math.isfinite(cost) else -math.inf)

        worst = max(singles.items(), key=rank)[0] if singles else None
        result[label] = {"nominal_iae_m_s": base, "variants": costs, "costliest": worst}
    return result


# =============================================================================================
# Output: tables
# =============================================================================================


def _fmt(value: Any, digits: int = 1, scale: float = 1.0) -> str:
    if value is None:
        return "—"
    value = float(value)
    if math.isnan(value):
        return "—"
    if math.isinf(value):
        return "∞"
    return f"{value * scale:.{digits}f}"


def _pm(row: dict[str, Any], name: str, digits: int = 1) -> str:
    if name not in row:
        return "—"
    mean, std = row[name], row.get(f"{name}_std", math.nan)
    if math.isfinite(mean) and math.isfinite(std):
        return f"{_fmt(mean, digits)} ± {_fmt(std, digits)}"
    return _fmt(mean, digits)


_COLUMNS = {
    "steps": [
        ("lost", None, 0),
        ("mean abs e, mm", "mean_abs_error_mm", 1),
        ("IAE, m·s", "iae_m_s", 2),
        ("RMS, mm", "rms_error_mm", 1),
        ("overshoot, %", "overshoot_pct", 1),
        ("settling 2 %, s", "settling_time_s", 2),
        ("unsettled", None, 0),
        ("e_ss, mm", "steady_state_error_mm", 1),
        ("ripple, mm", "oscillation_mm", 1),
        ("effort, rad", "effort_rad", 2),
        ("act, µs", "act_time_us", 0),
    ],
    "sine": [
        ("lost", None, 0),
        ("mean abs e, mm", "mean_abs_error_mm", 1),
        ("IAE, m·s", "iae_m_s", 2),
        ("RMS, mm", "rms_error_mm", 1),
        ("gain", "amplitude_ratio", 3),
        ("lag, °", "phase_lag_deg", 1),
        ("RMS last period, mm", "steady_state_error_mm", 1),
        ("ripple, mm", "oscillation_mm", 1),
        ("effort, rad", "effort_rad", 2),
        ("act, µs", "act_time_us", 0),
    ],
    "disturbance": [
        ("lost", None, 0),
        ("peak dev., mm", "peak_deviation_mm", 1),
        ("recovery ±10 mm, s", "recovery_time_s", 2),
        ("IAE after tap, m·s", "iae_after_tap_m_s", 3),
        ("e_ss, mm", "steady_state_error_mm", 1),
        ("ripple, mm", "oscillation_mm", 1),
        ("effort, rad", "effort_rad", 2),
        ("act, µs", "act_time_us", 0),
    ],
}


def _cell(row: dict[str, Any], title: str, key: str | None, digits: int) -> str:
    if title == "lost":
        if row.get("theory"):
            return "—"
        return f"{row['losses']}/{row['episodes']}"
    if title == "unsettled":
        if not row.get("steps"):
            return "—"
        return f"{row['unsettled_steps']}/{row['steps']}"
    if key == "act_time_us" and row.get("theory"):
        return "—"
    return _pm(row, key, digits)


def _markdown(
    summary: list[dict[str, Any]],
    theory: list[dict[str, Any]],
    flaw_costs: dict[str, dict[str, Any]],
    meta: dict[str, Any],
) -> str:
    lines = [
        "# Benchmark results",
        "",
        f"`{meta['command']}` — {meta['finished']}, wall time {meta['wall_s']:.0f} s "
        f"({meta['episodes_run']} episodes simulated, {meta['episodes_cached']} from the cache)."
        " Mean ± sample standard deviation over the seeds; episodes that lost the ball are "
        "counted in *lost* and left out of the other columns. Definitions: "
        "`docs/benchmark.md`.",
        "",
    ]
    for name in dict.fromkeys(r["scenario"] for r in summary):
        scenario = SCENARIOS[name]
        rows = [r for r in summary if r["scenario"] == name]
        lines += [f"## {name}: {scenario.title}", ""]
        if scenario.variants:
            lines += _flaw_table(rows, flaw_costs)
            continue
        columns = _COLUMNS[scenario.kind]
        lines.append("| controller | " + " | ".join(c[0] for c in columns) + " |")
        lines.append("|---|" + "---:|" * len(columns))
        for row in rows + [r for r in theory if r["scenario"] == name]:
            label = "G_mf theory" if row.get("theory") else f"**{row['controller']}**"
            cells = [_cell(row, *c) for c in columns]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
        if scenario.kind == "sine":
            gain, lag = _theory_frequency(float(scenario.reference_kwargs["period"]))
            lines += [f"G_mf at this frequency: gain {gain:.3f}, lag {lag:.1f}°.", ""]
        if scenario.plot:
            lines += [f"![{name}](plots/{name}.png)", ""]
    return "\n".join(lines).rstrip() + "\n"


def _flaw_table(rows: list[dict[str, Any]], flaw_costs: dict[str, dict[str, Any]]) -> list[str]:
    labels = list(dict.fromkeys(r["controller"] for r in rows))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    by = {(r["variant"], r["controller"]): r for r in rows}
    lines = [
        "IAE (m·s) with the flaw switched off, and the share of the nominal IAE it removes "
        "(positive: the flaw hurts). Lost: episodes that lost the ball.",
        "",
        "| variant | " + " | ".join(f"{lab} IAE | {lab} Δ | {lab} lost" for lab in labels) + " |",
        "|---|" + "---:|---:|---:|" * len(labels),
    ]
    for variant in variants:
        cells = []
        for label in labels:
            row = by.get((variant, label))
            if row is None:
                cells += ["—", "—", "—"]
                continue
            cost = flaw_costs.get(label, {}).get("variants", {}).get(variant)
            delta = "" if cost is None else _fmt(cost["cost_fraction"] * 100, 0)
            if delta not in ("", "—"):
                delta += " %"
            cells += [
                _pm(row, "iae_m_s", 2),
                delta or "—",
                f"{row['losses']}/{row['episodes']}",
            ]
        lines.append(f"| {variant} | " + " | ".join(cells) + " |")
    lines.append("")
    for label in labels:
        worst = flaw_costs.get(label, {}).get("costliest")
        if worst:
            cost = flaw_costs[label]["variants"][worst]
            lines.append(
                f"- **{label}**: the costliest flaw is `{worst.removeprefix('no_')}` "
                f"({_fmt(cost['cost_fraction'] * 100, 0)} % of its IAE"
                + (f", {cost['losses_saved']} ball losses" if cost["losses_saved"] > 0 else "")
                + ")."
            )
    lines += ["", "![flaws](plots/flaws.png)", ""]
    return lines


def _csv_text(rows: list[dict[str, Any]]) -> str:
    columns = list(dict.fromkeys(key for row in rows for key in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(v) for k, v in row.items()})
    return buffer.getvalue()


def _csv_value(value: Any) -> Any:
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:.6g}"
    if isinstance(value, (dict, list)):
        return json.dumps(value, sort_keys=True)
    return value


def _json_safe(obj: Any) -> Any:
    """Strict JSON: non-finite floats become None (a step that never settled: ``null``)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return _json_safe(obj.item())
    return obj


# =============================================================================================
# Output: plots
# =============================================================================================

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _plot_scenario(
    path: Path, scenario: Scenario, recordings: dict[str, dict[str, Any]], theory: bool
) -> None:
    """Seed 1's Fig. 42/43 layout: positions on top, tilt commands below, one seed."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 6.4), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2.2, 1))
    first = next(iter(recordings.values()))["arrays"]
    t, x_ref = first["t"], first["x_ref"]
    t_end = t[-1]
    changes = np.flatnonzero(np.diff(x_ref) != 0.0) + 1
    if scenario.kind == "steps" and changes.size and t[-1] - t[changes[-1]] < 0.5:
        # The record ends just after the next period has begun (t = duration): that last
        # step is not drawn, so the plot ends on the test's last hold.
        t_end = t[changes[-1] - 1]
    theory_x = _theory_response(t, x_ref) if theory else None
    keep = t <= t_end
    top.plot(t[keep], x_ref[keep] * 1e3, color="black", lw=1.2, ls="--", label="reference")
    if theory_x is not None:
        top.plot(t[keep], theory_x[keep] * 1e3, color="0.55", lw=2.0, label="G_mf (Eq. 22)")
    for (label, rec), color in zip(recordings.items(), _COLORS, strict=False):
        arrays, meta = rec["arrays"], rec["meta"]
        name = label.upper() if len(label) <= 3 else label
        if meta.get("termination"):
            name += f" (ball lost at {arrays['t'][-1]:.1f} s)"
        shown = arrays["t"] <= t_end
        ts = arrays["t"][shown]
        top.plot(ts, arrays["x"][shown] * 1e3, color=color, lw=1.2, label=name)
        bottom.plot(ts, np.degrees(arrays["theta_cmd"][shown]), color=color, lw=0.9)
        if meta.get("tap_index") is not None:
            top.axvline(arrays["t"][meta["tap_index"]], color="0.3", lw=0.8, ls=":")
    top.set_ylabel("ball position x, mm")
    top.set_title(scenario.title)
    top.grid(alpha=0.3)
    top.legend(loc="upper right", fontsize=8, ncol=2)
    bottom.set_ylabel("tilt command θ_cmd, °")
    bottom.set_xlabel("time, s")
    bottom.grid(alpha=0.3)
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)


def _plot_flaws(path: Path, flaw_costs: dict[str, dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    labels = list(flaw_costs)
    variants = list(dict.fromkeys(v for c in flaw_costs.values() for v in c["variants"]))
    fig = Figure(figsize=(9, 0.45 * len(variants) + 1.6), layout="constrained")
    ax = fig.subplots()
    height = 0.8 / max(1, len(labels))
    y = np.arange(len(variants))
    for i, (label, color) in enumerate(zip(labels, _COLORS, strict=False)):
        values = [
            flaw_costs[label]["variants"].get(v, {}).get("cost_fraction", math.nan) * 100
            for v in variants
        ]
        ax.barh(y + i * height, values, height=height, color=color, label=label)
        for k, v in enumerate(variants):
            losses = flaw_costs[label]["variants"].get(v, {}).get("losses", 0)
            if losses:  # no IAE for a variant that lost the ball: say so where the bar is
                ax.text(
                    0,
                    y[k] + i * height,
                    f" {label}: ball lost ({losses})",
                    color=color,
                    va="center",
                    ha="left",
                    fontsize=7,
                )
    ax.set_yticks(y + height * (len(labels) - 1) / 2, variants)
    ax.invert_yaxis()
    ax.axvline(0, color="black", lw=0.8)
    ax.set_xlabel("share of the nominal IAE removed by switching the flaw off, %")
    ax.set_title("What each flaw of the bench costs (square test)")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=8)
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)


def _plot_spread(path: Path, scenario: Scenario, per_label: dict[str, list[float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    labels = list(per_label)
    data = [per_label[k] or [math.nan] for k in labels]
    ax.boxplot(data, tick_labels=labels, showmeans=True)
    for i, values in enumerate(data, start=1):
        ax.plot(np.full(len(values), i), values, "o", color="0.3", ms=3, alpha=0.6)
    ax.set_ylabel("mean |x − x_ref|, mm")
    ax.set_title(scenario.title)
    ax.grid(axis="y", alpha=0.3)
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)


# =============================================================================================
# Output: videos
# =============================================================================================


@dataclasses.dataclass(frozen=True)
class VideoJob:
    """The videos of one scenario: one per controller and a side-by-side of the first two."""

    scenario: str
    labels: tuple[str, ...]
    recordings: tuple[str, ...]
    """Cache files of the recordings, one per label."""
    outputs: tuple[str, ...]
    """mp4 paths: one per label, then the side-by-side (if two or more labels)."""
    fps: float
    size: tuple[int, int]
    key: str
    preset: str = "veryfast"
    """x264 preset of the encoders (:class:`~ballbeam_env.rendering.VideoWriter`)."""


def _draw_reference(frame: np.ndarray, col: float, row: float, size: int = 9) -> None:
    """A red downward triangle with its tip at (col, row): the reference, clearly visible.

    The model's own ``reference_marker`` site (moved by the renderer too) is a few pixels from
    the front camera; this draws the same position large enough to read in a video.
    """
    height, width = frame.shape[:2]
    for dy in range(size + 1):
        r = int(round(row)) - size - 3 + dy
        half = (size - dy) * 0.6
        c0, c1 = int(round(col - half)), int(round(col + half)) + 1
        if 0 <= r < height:
            frame[r, max(0, c0) : max(0, min(width, c1))] = (230, 30, 30)


def _video_job(job: VideoJob, marker_dir: str) -> list[str]:
    """Worker entry point: render the recordings again, write the mp4s atomically."""
    import mujoco

    from ballbeam_env.physics import BallBeamPhysics
    from ballbeam_env.rendering import FrameRenderer, VideoWriter, overlay_info, side_by_side

    recordings = [_load_recording(Path(p)) for p in job.recordings]
    if any(r is None for r in recordings):
        raise BenchError(f"a recording for the {job.scenario} videos is missing; rerun")
    stride = max(1, round(1.0 / (DT * job.fps)))
    fps = 1.0 / (DT * stride)
    width, height = job.size
    physics = BallBeamPhysics()
    model = physics.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    datas = [mujoco.MjData(model) for _ in recordings]
    site = model.site("reference_marker")
    beam_body, site_local = int(site.bodyid[0]), np.array(model.site_pos[site.id], dtype=float)
    n = max(r["arrays"]["t"].size for r in recordings)
    writers = [VideoWriter(path, fps, preset=job.preset) for path in job.outputs]
    # A recording that ended (ball lost) shows its last frame from then on: rendered once.
    last: dict[int, np.ndarray] = {}
    try:
        with FrameRenderer(model, width, height, "front") as renderer:
            for k in range(0, n, stride):
                frames = []
                for i, (label, rec, data) in enumerate(
                    zip(job.labels, recordings, datas, strict=True)
                ):
                    arrays, meta = rec["arrays"], rec["meta"]
                    j = min(k, arrays["t"].size - 1)
                    x_ref = float(arrays["x_ref"][j])
                    if j < k and i in last:
                        frame = last[i].copy()
                    else:
                        data.qpos[:] = arrays["qpos"][j]
                        mujoco.mj_forward(model, data)
                        frame = renderer.render(data, reference_x=x_ref)
                        # The reference's place on the beam (top of the marker site), pixels.
                        local = np.array([x_ref, site_local[1], site_local[2]])
                        point = data.xpos[beam_body] + data.xmat[beam_body].reshape(3, 3) @ local
                        with contextlib.suppress(ValueError):
                            _draw_reference(frame, *renderer.project(data, point))
                        if j == arrays["t"].size - 1:
                            last[i] = frame.copy()
                    extra = [f"x_ref = {x_ref * 1e3:+.0f} mm   x = {arrays['x'][j] * 1e3:+.0f} mm"]
                    if j < k or (meta.get("termination") and j == arrays["t"].size - 1):
                        extra.append("BALL LOST")
                    t_show = arrays["t"][0] + k * DT
                    overlay_info(
                        frame, t=t_show, controller=label, scenario=job.scenario, extra=extra
                    )
                    frames.append(frame)
                for writer, frame in zip(writers, frames, strict=False):
                    writer.append(frame)
                if len(writers) > len(frames):
                    writers[-1].append(side_by_side(frames[:2]))
        done = [str(w.close()) for w in writers]
    except BaseException:
        for writer in writers:
            writer.abort()
        raise
    with atomic_write(Path(marker_dir) / f"{job.scenario}.json") as handle:
        json.dump({"key": job.key, "outputs": done}, handle)
    return done


def _video_done(job: VideoJob, marker_dir: Path) -> bool:
    marker = marker_dir / f"{job.scenario}.json"
    try:
        data = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return data.get("key") == job.key and all(Path(p).is_file() for p in job.outputs)


# =============================================================================================
# The run
# =============================================================================================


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


def _validate(config: BenchConfig) -> None:
    """Refuse bad input before anything runs; the messages list the valid values."""
    if not config.controllers:
        raise BenchError("--controllers is empty; give at least one controller")
    if not config.scenarios:
        raise BenchError("--scenarios is empty; give at least one scenario")
    unknown = [s for s in config.scenarios if s not in SCENARIOS]
    if unknown:
        raise BenchError(
            f"--scenarios: unknown scenario(s) {', '.join(map(repr, unknown))}; "
            f"valid scenarios: {', '.join(SCENARIO_NAMES)}"
        )
    for name, lst in (("--controllers", config.controllers), ("--scenarios", config.scenarios)):
        dupes = sorted({x for x in lst if list(lst).count(x) > 1})
        if dupes:
            raise BenchError(f"{name} lists {', '.join(dupes)} more than once")
    for name in config.episodes:
        if name not in SCENARIOS:
            raise BenchError(
                f"--episodes: unknown scenario {name!r}; valid scenarios: "
                f"{', '.join(SCENARIO_NAMES)}"
            )
    registry = _registered_controllers()
    for spec in config.controllers:
        if spec == "ppo" and "ppo" in registry:
            policy = _policy_file(spec)
            if policy is not None and not policy.is_file():
                others = [c for c in config.controllers if c != "ppo"] or ["pd"]
                raise BenchError(
                    f"--controllers: 'ppo' loads the shipped policy {str(policy)!r}, which does "
                    "not exist yet. Make it with `ballbeam train --export "
                    "controllers/policies/ppo_ballbeam.zip` (issue 7; it writes the .zip and its "
                    "card), or give a checkpoint by path (e.g. --controllers "
                    "pd,runs/ppo_seed1/best/best_model.zip), or run without PPO: "
                    f"`ballbeam bench --controllers {','.join(others)}`"
                )
        if _is_policy_path(spec):
            if not Path(spec).is_file():
                raise BenchError(
                    f"--controllers: {spec!r} is neither a known controller nor an existing "
                    f"policy file; valid controllers: {', '.join(sorted(registry))}, or a "
                    "policy file path"
                )
        elif spec not in registry:
            reasons = "; ".join(_IMPORT_ERRORS.values())
            hint = f" ({reasons})" if reasons else ""
            raise BenchError(
                f"--controllers: unknown controller {spec!r}; valid controllers: "
                f"{', '.join(sorted(registry))}, or a policy file path{hint}"
            )
    if config.jobs < 1:
        raise BenchError(f"--jobs={config.jobs} must be >= 1")
    if config.seeds is not None and config.seeds < 1:
        raise BenchError(f"--seeds={config.seeds} must be >= 1")
    if any(n < 1 for n in config.episodes.values()):
        raise BenchError("--episodes: every count must be >= 1")
    duration = config.duration
    if duration is not None and not (math.isfinite(duration) and duration >= 1):
        raise BenchError(f"--duration={config.duration} must be a number of seconds >= 1")
    if not math.isfinite(config.tap_velocity) or abs(config.tap_velocity) > 2.0:
        raise BenchError(f"--tap-velocity={config.tap_velocity} must be within ±2 m/s")
    from ballbeam_env.rendering import X264_PRESETS

    if config.video_preset not in X264_PRESETS:
        raise BenchError(
            f"--video-preset={config.video_preset!r}; allowed: {', '.join(X264_PRESETS)}"
        )
    if not (math.isfinite(config.video_fps) and 1.0 <= config.video_fps <= 50.0):
        raise BenchError(f"--video-fps={config.video_fps} must be within 1..50 (the env's 50 Hz)")


def _preflight(config: BenchConfig) -> None:
    """Build each controller once on the nominal bench: a broken one fails here, not mid-run."""
    for spec in config.controllers:
        env_config = {"reference": "square", "reset_noise_scale": 0.0}
        env_config.update(_controller_env_overrides(spec))
        env = _make_env(env_config)
        try:
            obs, info = env.reset(seed=0)
            controller = _build_controller(spec, env)
            controller.reset()
            controller.act(obs, info)
        except BenchError:
            raise
        except Exception as exc:
            raise BenchError(
                f"controller {spec!r} could not be built or run: {type(exc).__name__}: {exc}"
            ) from exc
        finally:
            env.close()


def run_benchmark(config: BenchConfig, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark described by ``config``; returns the results written to ``--out``.

    Raises
    ------
    BenchError
        Bad input (unknown controller or scenario, an unwritable ``--out``), found before
        anything is simulated; or a controller that cannot be built.
    """
    started = time.perf_counter()
    _validate(config)
    out = Path(config.out)
    _check_writable(out)
    cache_dir = out / ".cache" / "episodes"
    marker_dir = out / ".cache" / "videos"
    with _locked(out / ".cache"):
        _remove_stale_temps(out)
        _preflight(config)
        episodes, rows = plan_episodes(config)
        todo = [
            ep
            for key, ep in episodes.items()
            if config.force or _load_recording(_cache_path(cache_dir, key)) is None
        ]
        # Episodes the videos need first, so that rendering can start early.
        todo.sort(key=lambda ep: (not (SCENARIOS[ep.scenario].video and ep.seed == 0), ep.scenario))
        jobs_video = _video_jobs(config, rows, episodes, cache_dir) if config.video else []
        pending_videos = [j for j in jobs_video if config.force or not _video_done(j, marker_dir)]
        cached = len(episodes) - len(todo)
        if config.progress:
            print(
                f"ballbeam bench: {len(episodes)} episodes ({cached} cached, {len(todo)} to run), "
                f"{len(pending_videos)} video set(s), {config.jobs} job(s) -> {out}",
                file=sys.stderr,
            )
        _execute(config, todo, pending_videos, cache_dir, marker_dir)
        results = _collect(config, rows, episodes, cache_dir)
        wall = time.perf_counter() - started
        meta = {
            "command": "ballbeam bench" + ("" if not argv else " " + " ".join(argv)),
            "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
            "wall_s": wall,
            "episodes_run": len(todo),
            "episodes_cached": cached,
            "config": _json_safe(
                {
                    **dataclasses.asdict(config),
                    "out": str(out),
                    "durations": {s: config.duration_for(s) for s in config.scenarios},
                    "seeds": {s: config.episodes_for(s) for s in config.scenarios},
                }
            ),
            "versions": _versions(),
            "cpu_count": os.cpu_count(),
        }
        results["meta"] = meta
        results["videos"] = [p for j in jobs_video for p in j.outputs]
        _write_outputs(out, results, config, rows, episodes, cache_dir)
    return results


def _video_jobs(
    config: BenchConfig, rows: list[Row], episodes: dict[str, Episode], cache_dir: Path
) -> list[VideoJob]:
    jobs = []
    videos = Path(config.out) / "videos"
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        if not scenario.video:
            continue
        scenario_rows = [r for r in rows if r.scenario == name]
        labels = tuple(r.label for r in scenario_rows)
        keys = tuple(r.keys[0] for r in scenario_rows)
        outputs = [str(videos / f"{label}_{name}.mp4") for label in labels]
        if len(labels) >= 2:
            outputs.append(str(videos / f"{labels[0]}_vs_{labels[1]}_{name}.mp4"))
        key = hashlib.sha256(
            _canonical(
                {
                    "keys": keys,
                    "labels": labels,
                    "fps": config.video_fps,
                    "size": config.video_size,
                    "preset": config.video_preset,
                    "outputs": outputs,
                }
            ).encode()
        ).hexdigest()[:24]
        jobs.append(
            VideoJob(
                scenario=name,
                labels=labels,
                recordings=tuple(str(_cache_path(cache_dir, k)) for k in keys),
                outputs=tuple(outputs),
                fps=config.video_fps,
                size=config.video_size,
                key=key,
                preset=config.video_preset,
            )
        )
    return jobs


def _execute(
    config: BenchConfig,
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
                _episode_job(ep, str(cache_dir))
                remaining.discard(ep.key)
                bar.update(postfix=f"{ep.label} {ep.scenario} {ep.variant} s{ep.seed}".strip())
            for job in videos:
                _video_job(job, str(marker_dir))
                vbar.update(postfix=job.scenario)
            return
        import concurrent.futures as cf
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(
            max_workers=config.jobs, mp_context=context, initializer=_worker_init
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
                    futures[pool.submit(_video_job, job, str(marker_dir))] = ("video", job)
                while queue and len(futures) < config.jobs + 1:
                    ep = queue.pop(0)
                    futures[pool.submit(_episode_job, ep, str(cache_dir))] = ("episode", ep)

            submit()
            try:
                while futures:
                    done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
                    for future in done:
                        kind, item = futures.pop(future)
                        future.result()  # re-raises a worker's exception
                        if kind == "episode":
                            remaining.discard(item.key)
                            bar.update(
                                postfix=f"{item.label} {item.scenario} {item.variant} "
                                f"s{item.seed}".strip()
                            )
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
                process.terminate()  # SIGTERM: an interrupt in the worker (_worker_init)
    deadline = time.monotonic() + grace
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()


def _collect(
    config: BenchConfig, rows: list[Row], episodes: dict[str, Episode], cache_dir: Path
) -> dict[str, Any]:
    """Score every recording and aggregate the rows (and the theory rows)."""
    scored: dict[tuple[str, str], tuple[dict, list]] = {}
    episode_rows: list[dict[str, Any]] = []
    step_rows: list[dict[str, Any]] = []
    summary: list[dict[str, Any]] = []
    theory: list[dict[str, Any]] = []
    for row in rows:
        scenario = SCENARIOS[row.scenario]
        per_episode = []
        for key in row.keys:
            recording = _load_recording(_cache_path(cache_dir, key))
            if recording is None:
                raise BenchError(f"episode {key} is missing from the cache after running")
            if (row.scenario, key) not in scored:
                scored[(row.scenario, key)] = episode_metrics(
                    recording["arrays"], scenario, recording["meta"]
                )
            metrics, steps = scored[(row.scenario, key)]
            ident = {
                "scenario": row.scenario,
                "variant": row.variant,
                "controller": row.label,
                "seed": recording["meta"]["seed"],
            }
            per_episode.append(metrics)
            episode_rows.append(
                {
                    **ident,
                    **metrics,
                    "termination": recording["meta"].get("termination"),
                    "wall_s": recording["meta"].get("wall_s"),
                    "key": key,
                }
            )
            step_rows += [{**ident, **s} for s in steps]
        summary.append(
            {
                "scenario": row.scenario,
                "variant": row.variant,
                "controller": row.label,
                **_aggregate(per_episode),
            }
        )
    # The theoretical response of G_mf to each scenario's references (the first controller's
    # recordings carry them; every controller sees the same reference for a seed).
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        if not scenario.theory:
            continue
        first = next(r for r in rows if r.scenario == name)
        per_episode = []
        for key in first.keys:
            arrays = _load_recording(_cache_path(cache_dir, key))["arrays"]
            theory_x = _theory_response(arrays["t"], arrays["x_ref"])
            clean = {k: v for k, v in arrays.items() if k in ("t", "x_ref")}
            metrics, _ = episode_metrics({**clean, "x": theory_x}, scenario)
            per_episode.append(metrics)
        theory.append(
            {
                "scenario": name,
                "variant": "",
                "controller": "G_mf theory",
                "theory": True,
                **_aggregate(per_episode),
            }
        )
    flaw_costs = _flaw_costs(summary)
    return {
        "summary": summary,
        "theory": theory,
        "flaw_costs": flaw_costs,
        "episodes": episode_rows,
        "steps": step_rows,
    }


def _versions() -> dict[str, str]:
    import importlib.metadata

    versions = {"python": sys.version.split()[0]}
    for name in ("ballbeam", "mujoco", "gymnasium", "numpy", "control", "torch"):
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            versions[name] = importlib.metadata.version(name)
    return versions


def _write_outputs(
    out: Path,
    results: dict[str, Any],
    config: BenchConfig,
    rows: list[Row],
    episodes: dict[str, Episode],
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
                _plot_flaws(path, results["flaw_costs"])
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
            _plot_spread(path, scenario, per_label)
            plots.append(str(path))
            continue
        first = {r.label: r.keys[0] for r in rows if r.scenario == name}
        recordings = {
            label: _load_recording(_cache_path(cache_dir, key)) for label, key in first.items()
        }
        _plot_scenario(path, scenario, recordings, scenario.theory)
        plots.append(str(path))
    results["plots"] = plots
    table = summary + theory
    with atomic_write(out / "benchmark.csv", newline="") as handle:
        handle.write(_csv_text(table))
    with atomic_write(out / "episodes.csv", newline="") as handle:
        handle.write(_csv_text(results["episodes"]))
    with atomic_write(out / "steps.csv", newline="") as handle:
        handle.write(_csv_text(results["steps"] or [{"scenario": ""}]))
    with atomic_write(out / "benchmark.md") as handle:
        handle.write(_markdown(summary, theory, results["flaw_costs"], results["meta"]))
    with atomic_write(out / "benchmark.json") as handle:
        json.dump(_json_safe(results), handle, indent=1, allow_nan=False)


def summary_text(results: dict[str, Any], out: Path) -> str:
    """The short summary printed at the end of a run."""
    lines = []
    for row in results["summary"]:
        if row["scenario"] == "flaws" and row["variant"] != "nominal":
            continue
        name = row["scenario"] + (f"/{row['variant']}" if row["variant"] else "")
        parts = [f"lost {row['losses']}/{row['episodes']}"]
        if "mean_abs_error_mm" in row:
            parts.append(f"mean|e| {_fmt(row['mean_abs_error_mm'])} mm")
        if "settling_time_s" in row:
            parts.append(f"settling {_fmt(row['settling_time_s'], 2)} s")
        if "overshoot_pct" in row:
            parts.append(f"overshoot {_fmt(row['overshoot_pct'])} %")
        if "recovery_time_s" in row:
            parts.append(f"recovery {_fmt(row['recovery_time_s'], 2)} s")
        if "act_time_us" in row:
            parts.append(f"act {_fmt(row['act_time_us'], 0)} µs")
        lines.append(f"  {name:<22} {row['controller']:<10} " + ", ".join(parts))
    for label, costs in results["flaw_costs"].items():
        if costs["costliest"]:
            c = costs["variants"][costs["costliest"]]
            lines.append(
                f"  costliest flaw for {label}: {costs['costliest'].removeprefix('no_')} "
                f"({_fmt(c['cost_fraction'] * 100, 0)} % of its IAE)"
            )
    meta = results["meta"]
    lines.append(
        f"  wall time {meta['wall_s']:.1f} s; table {out / 'benchmark.md'}, "
        f"plots {out / 'plots'}, "
        + (f"videos {out / 'videos'}" if results["videos"] else "no videos")
    )
    return "ballbeam bench:\n" + "\n".join(lines)


# =============================================================================================
# Command line
# =============================================================================================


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
        default=DEFAULT_SCENARIOS,
        metavar="LIST",
        help=f"comma-separated scenarios from: {', '.join(SCENARIO_NAMES)} (default: all)",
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
        help="video frame size per panel (default 640x480)",
    )
    parser.add_argument(
        "--video-preset",
        default="veryfast",
        metavar="P",
        help="x264 preset of the mp4s, ultrafast..veryslow (default veryfast)",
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
        "--list", action="store_true", help="list the controllers and scenarios and exit"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``ballbeam bench``: parse ``argv``, run, print the summary; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list:
        registry = _registered_controllers()
        print("controllers: " + ", ".join(sorted(registry)) + ", or a policy file path")
        print("scenarios:")
        for s in SCENARIOS.values():
            print(f"  {s.name:<13} {s.description}")
        if "nominal" in flaw_variants():
            print("flaw variants: " + ", ".join(flaw_variants()))
        return 0
    config = BenchConfig(
        controllers=tuple(args.controllers),
        scenarios=tuple(args.scenarios),
        out=args.out,
        video=args.video,
        jobs=args.jobs,
        seeds=args.seeds,
        episodes=args.episodes,
        duration=args.duration,
        tap_velocity=args.tap_velocity,
        video_fps=args.video_fps,
        video_size=args.video_size,
        video_preset=args.video_preset,
        progress=args.progress,
        force=args.force,
    )
    _worker_init()  # the in-process (--jobs 1) runs are timed single-threaded too
    # (and SIGTERM becomes an interrupt here too)
    try:
        results = run_benchmark(config, argv)
    except BenchError as exc:
        print(f"ballbeam bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "ballbeam bench: interrupted; finished episodes are cached, rerun to resume",
            file=sys.stderr,
        )
        return 130
    print(summary_text(results, Path(config.out)))
    return 0


if __name__ == "__main__":
    # Through the package, so that the worker processes find the same module (not __main__).
    from ballbeam_env import bench as _bench

    sys.exit(_bench.main())
