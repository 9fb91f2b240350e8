"""``ballbeam bench`` (ballbeam_apps.benchmark): scoring, determinism, outputs, resume, bad input.

The scoring is checked on hand-made signals whose metrics are known in closed form (a
second-order step response, constant and sinusoidal errors, an exponential recovery); the
runs use short episodes (a few seconds) and tiny videos, so the whole file takes seconds.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from scipy.optimize import brentq

from ballbeam_apps import benchmark
from ballbeam_apps.benchmark import (
    SCENARIOS,
    BenchmarkConfig,
    BenchmarkError,
    episode_metrics,
)
from ballbeam_apps.benchmark import episodes as benchmark_episodes
from ballbeam_apps.benchmark import run as benchmark_run
from ballbeam_apps.files import atomic_write
from controllers.pd_design import theory_response

# --- closed-form references ----------------------------------------------------------------


def second_order_step(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    """Unit step response of ωn²/(s² + 2ζωn s + ωn²), 0 < ζ < 1."""
    wd = wn * math.sqrt(1.0 - zeta**2)
    phi = math.acos(zeta)
    return 1.0 - np.exp(-zeta * wn * t) / math.sqrt(1.0 - zeta**2) * np.sin(wd * t + phi)


def analytic_settling(zeta: float, wn: float, band: float = 0.02) -> float:
    """Last time |1 − y| = band for the second-order step (root finding on the closed form).

    |e| peaks at t_k = kπ/ωd with |e(t_k)| = exp(−ζωn t_k); after the last peak above the
    band, |e| falls through it before its next zero ((k + 1)π − φ)/ωd.
    """
    wd = wn * math.sqrt(1.0 - zeta**2)
    phi = math.acos(zeta)
    k = math.floor(-math.log(band) / (zeta * wn) / (math.pi / wd))

    def f(t: float) -> float:
        return abs(1.0 - second_order_step(np.array([t]), zeta, wn)[0]) - band

    return brentq(f, k * math.pi / wd, ((k + 1) * math.pi - phi) / wd, xtol=1e-12)


def overshoot(zeta: float) -> float:
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))


# --- metrics on hand-made signals ----------------------------------------------------------


@pytest.mark.parametrize("zeta", [0.3, 0.6, 0.87])
def test_second_order_step_gives_its_overshoot_and_settling(zeta: float) -> None:
    wn, step, dt = 1.74, 0.175, 1e-3
    t = np.arange(0.0, 10.0 + dt / 2, dt)
    x_ref = np.full_like(t, step)  # the reference steps at t = 0 from the ball's x[0] = 0
    x = step * second_order_step(t, zeta, wn)
    metrics, steps = episode_metrics({"t": t, "x": x, "x_ref": x_ref}, SCENARIOS["square"])
    assert len(steps) == 1
    assert steps[0]["from_mm"] == pytest.approx(0.0, abs=1e-9)
    assert steps[0]["to_mm"] == pytest.approx(175.0)
    assert steps[0]["overshoot_pct"] == pytest.approx(100 * overshoot(zeta), rel=1e-4)
    assert steps[0]["settling_time_s"] == pytest.approx(analytic_settling(zeta, wn), abs=dt)
    assert metrics["overshoot_pct"] == steps[0]["overshoot_pct"]
    assert metrics["unsettled_steps"] == 0


def test_theory_rows_of_the_square_test_match_g_mf_in_closed_form() -> None:
    # G_mf = K Kp/(s² + K Kd s + K Kp) with Kp = Kd: ωn = √(K Kp), ζ = K Kd/(2 ωn).
    from ballbeam_env.params import bench_params
    from controllers.pd_design import FIRMWARE_DESIGN

    K = bench_params("ufpa").K
    wn = math.sqrt(K * FIRMWARE_DESIGN.Kp)
    zeta = K * FIRMWARE_DESIGN.Kd / (2 * wn)
    t = np.round(np.arange(0.0, 40.0 + 1e-9, benchmark.DT), 9)
    x_ref = np.where((t // 10) % 2 == 0, 0.175, -0.175)  # the square test's reference
    theory = theory_response(t, x_ref)
    metrics, steps = episode_metrics({"t": t, "x": theory, "x_ref": x_ref}, SCENARIOS["square"])
    assert [round(s["to_mm"]) for s in steps] == [175, -175, 175, -175]
    for s in steps:
        assert s["overshoot_pct"] == pytest.approx(100 * overshoot(zeta), rel=0.02)
        # Linear interpolation inside a 20 ms sample interval: within a few ms.
        assert s["settling_time_s"] == pytest.approx(analytic_settling(zeta, wn), abs=5e-3)


def test_iae_rms_effort_steady_state_and_ripple_of_known_signals() -> None:
    dt = 1e-3
    t = np.arange(0.0, 10.0 + dt / 2, dt)
    x_ref = np.full_like(t, 0.1)
    # A constant 10 mm error: IAE = 0.01 m × 10 s, RMS = 10 mm.
    m, _ = episode_metrics({"t": t, "x": x_ref - 0.01, "x_ref": x_ref}, SCENARIOS["disturbance"])
    assert m["iae_m_s"] == pytest.approx(0.1, rel=1e-9)
    assert m["rms_error_mm"] == pytest.approx(10.0, rel=1e-9)
    assert m["mean_abs_error_mm"] == pytest.approx(10.0, rel=1e-9)
    # A sinusoidal error of amplitude A over whole periods: mean |e| = 2A/π, RMS = A/√2.
    a = 0.02
    e = a * np.sin(2 * np.pi * t / 0.5)
    theta_cmd = 0.1 * np.sin(2 * np.pi * t / 2.0)  # 5 periods: travel 4 × 0.1 rad each
    m, _ = episode_metrics(
        {"t": t, "x": x_ref - e, "x_ref": x_ref, "theta_cmd": theta_cmd, "theta": theta_cmd},
        SCENARIOS["disturbance"],
    )
    assert m["mean_abs_error_mm"] == pytest.approx(2 * a / math.pi * 1e3, rel=1e-4)
    assert m["rms_error_mm"] == pytest.approx(a / math.sqrt(2) * 1e3, rel=1e-4)
    assert m["effort_rad"] == pytest.approx(5 * 4 * 0.1, rel=1e-4)
    # A hold that ends 4 mm short with a 3 mm ripple: e_ss = 4 mm, oscillation = 3 mm.
    x = 0.175 * (1 - np.exp(-t / 0.3)) - 0.004 * (t > 3) + 0.003 * np.sin(2 * np.pi * t / 0.4)
    x_ref = np.full_like(t, 0.175)
    _, steps = episode_metrics({"t": t, "x": x, "x_ref": x_ref}, SCENARIOS["square"])
    assert steps[0]["steady_state_error_mm"] == pytest.approx(4.0, abs=0.05)
    assert steps[0]["oscillation_mm"] == pytest.approx(3.0, abs=0.01)


def test_disturbance_recovery_and_sine_gain_and_lag() -> None:
    dt = 1e-3
    t = np.arange(0.0, 20.0 + dt / 2, dt)
    x_ref = np.full_like(t, 0.1)
    k = int(round(8.0 / dt))  # the tap at 8 s: |e| = 50 mm · exp(−(t − 8)/0.7)
    e = np.where(t >= t[k], 0.05 * np.exp(-(t - t[k]) / 0.7), 0.0)
    m, _ = episode_metrics(
        {"t": t, "x": x_ref + e, "x_ref": x_ref}, SCENARIOS["disturbance"], {"tap_index": k}
    )
    assert m["peak_deviation_mm"] == pytest.approx(50.0)
    assert m["recovery_time_s"] == pytest.approx(0.7 * math.log(0.05 / 0.010), abs=dt)
    # Sine: the response has 0.8 of the amplitude and lags 30°.
    period, amplitude = 10.0, 0.2
    t = np.arange(0.0, 40.0 + benchmark.DT / 2, benchmark.DT)
    ref = amplitude * np.sin(2 * np.pi * t / period)
    x = 0.8 * amplitude * np.sin(2 * np.pi * t / period - math.radians(30.0))
    m, _ = episode_metrics({"t": t, "x": x, "x_ref": ref}, SCENARIOS["sine"])
    assert m["amplitude_ratio"] == pytest.approx(0.8, rel=1e-6)
    assert m["phase_lag_deg"] == pytest.approx(30.0, abs=1e-6)
    assert m["oscillation_mm"] == pytest.approx(0.0, abs=1e-9)


def test_a_small_reference_step_is_not_scored_and_ends_the_step_before_it() -> None:
    t = np.arange(0.0, 12.0, 0.01)
    # 0, then +100 mm at 1 s, +20 mm more at 4 s (below MIN_STEP_M), −120 mm at 8 s.
    x_ref = np.select([t < 1, t < 4, t < 8], [0.0, 0.1, 0.12], 0.0)
    x = x_ref.copy()  # a perfect follower
    _, steps = episode_metrics({"t": t, "x": x, "x_ref": x_ref}, SCENARIOS["random_steps"])
    assert [(round(s["from_mm"]), round(s["to_mm"])) for s in steps] == [(0, 100), (120, 0)]
    # The first step stops at 4 s, where the reference moves on: scored up to 8 s against
    # 100 mm, the perfect follower would be 20 mm off and never settled.
    for s in steps:
        assert s["settling_time_s"] == 0.0 and s["overshoot_pct"] == 0.0
        assert s["steady_state_error_mm"] == pytest.approx(0.0, abs=1e-9)


# --- episodes: determinism -----------------------------------------------------------------


def _episode(seed: int, scenario: str = "random_steps", duration: float = 3.0) -> benchmark.Episode:
    config = BenchmarkConfig(controllers=("pd",), scenarios=(scenario,), duration=duration, seeds=2)
    episodes, _ = benchmark.plan_episodes(config)
    return next(e for e in episodes.values() if e.seed == seed)


def test_same_seed_same_numbers_other_seed_other_numbers() -> None:
    a, b, c = (benchmark.record_episode(_episode(s)) for s in (0, 0, 1))
    for name in ("x", "x_ref", "theta", "theta_cmd", "action", "qpos"):
        np.testing.assert_array_equal(a["arrays"][name], b["arrays"][name])
    assert not np.array_equal(a["arrays"]["x_ref"], c["arrays"]["x_ref"])
    ma, _ = episode_metrics(a["arrays"], SCENARIOS["random_steps"], a["meta"])
    mb, _ = episode_metrics(b["arrays"], SCENARIOS["random_steps"], b["meta"])
    assert {k: v for k, v in ma.items() if not k.startswith("act_")} == {
        k: v for k, v in mb.items() if not k.startswith("act_")
    }


def test_the_tap_is_a_velocity_impulse_on_the_ball() -> None:
    recording = benchmark.record_episode(_episode(0, "disturbance", duration=3.0))
    arrays, meta = recording["arrays"], recording["meta"]
    k = meta["tap_index"]
    assert arrays["t"][k] == pytest.approx(0.4 * 3.0)
    # Position continuous across the tap, velocity changed by the impulse (−0.3 m/s): the
    # ball moves at about −0.3 m/s in the next frame (it sat at rest on +100 mm).
    x = arrays["x"]
    assert abs(x[k] - x[k - 1]) < 2e-3
    velocity_after = (x[k + 2] - x[k + 1]) / benchmark.DT
    assert velocity_after == pytest.approx(-0.3, abs=0.05)


# --- a tiny benchmark run: outputs, resume, atomic writes ----------------------------------


def _tiny(out: Path, **changes: object) -> BenchmarkConfig:
    config = BenchmarkConfig(
        controllers=("pd", "lqr"),
        scenarios=("square", "flaws"),
        out=out,
        duration=2.0,
        seeds=1,
        video=True,
        video_size=(160, 120),
        video_fps=10.0,
        jobs=1,
        progress=False,
    )
    for name, value in changes.items():
        setattr(config, name, value)
    return config


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("benchmark") / "results"
    return out, benchmark.run_benchmark(_tiny(out, jobs=2))  # the parallel path


def test_tiny_run_writes_every_output(tiny_run: tuple[Path, dict]) -> None:
    out, results = tiny_run
    variants = len(benchmark.flaw_variants())
    table = list(csv.DictReader((out / "benchmark.csv").open(encoding="utf-8")))
    # square: pd, lqr and the G_mf row; flaws: every variant for both controllers.
    assert len(table) == 3 + 2 * variants
    data = json.loads((out / "benchmark.json").read_text(encoding="utf-8"))
    assert len(data["summary"]) == 2 + 2 * variants
    # The flaw sweep's nominal bench is the square test: those episodes run once.
    assert data["meta"]["episodes_run"] == 2 * variants
    md = (out / "benchmark.md").read_text(encoding="utf-8")
    assert "| **pd** |" in md and "| **lqr** |" in md and "G_mf theory" in md
    assert "the costliest flaw" in md or "no flaw costs more than" in md  # ranked: see
    # tests/test_benchmark_report.py for the ranking itself
    assert (out / "plots" / "square.png").stat().st_size > 10_000
    assert (out / "plots" / "flaws.png").stat().st_size > 5_000
    steps = list(csv.DictReader((out / "steps.csv").open(encoding="utf-8")))
    assert {s["controller"] for s in steps if s["scenario"] == "square"} == {"pd", "lqr"}
    # One mp4 per controller and the side-by-side; 2 s at 10 frames/s.
    videos = out / "videos"
    assert sorted(p.name for p in videos.iterdir()) == [
        "lqr_square.mp4",
        "pd_square.mp4",
        "pd_vs_lqr_square.mp4",
    ]
    single = iio.imread(videos / "pd_square.mp4")
    both = iio.imread(videos / "pd_vs_lqr_square.mp4")
    # Each panel: the 160 x 120 scene and the 40 px strip chart of x(t), x_ref(t) under it.
    assert single.shape[1:] == (120 + 40, 160, 3)
    assert both.shape[1:] == (120 + 40, 2 * 160 + 4, 3)
    # The strip's curves build up: ever more of it differs from the first frame's.
    strip = single[:, 120:].astype(int)
    drawn = [np.count_nonzero(np.abs(f - strip[0]).sum(axis=2) > 60) for f in strip]
    assert drawn[-1] > drawn[10] > drawn[1] > 0
    assert single.shape[0] == both.shape[0] == 21  # t = 0, 0.1, …, 2.0 s
    assert not [p for p in out.rglob("*.tmp")]

    # The same numbers in every format.
    def is_pd_square(row: dict) -> bool:
        return row["scenario"] == "square" and row["controller"] == "pd"

    pd_csv = next(r for r in table if is_pd_square(r))
    pd_json = next(r for r in data["summary"] if is_pd_square(r))
    assert float(pd_csv["iae_m_s"]) == pytest.approx(pd_json["iae_m_s"], rel=1e-5)
    assert f"{pd_json['iae_m_s']:.2f}" in md


def test_rerun_resumes_from_the_cache(tiny_run: tuple[Path, dict]) -> None:
    out, first = tiny_run
    cache = out / ".cache" / "episodes"
    files = sorted(cache.glob("*.npz"))
    files[0].unlink()  # as if the run had been stopped before this episode
    again = benchmark.run_benchmark(_tiny(out))
    assert again["meta"]["episodes_run"] == 1
    assert again["meta"]["episodes_cached"] == len(files) - 1
    assert again["summary"] == first["summary"] or all(
        {k: v for k, v in a.items() if not k.startswith("act_")}
        == {k: v for k, v in b.items() if not k.startswith("act_")}
        for a, b in zip(again["summary"], first["summary"], strict=True)
    )
    full = benchmark.run_benchmark(_tiny(out))
    assert full["meta"]["episodes_run"] == 0


def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "benchmark.json"
    target.write_text("old", encoding="utf-8")
    with pytest.raises(KeyboardInterrupt), atomic_write(target) as handle:
        handle.write('{"half": ')
        raise KeyboardInterrupt
    assert target.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["benchmark.json"]


def test_an_interrupted_run_keeps_complete_outputs_and_cleans_up(
    tiny_run: tuple[Path, dict], monkeypatch: pytest.MonkeyPatch
) -> None:
    out, _ = tiny_run
    before = (out / "benchmark.json").read_bytes()
    stale = out / "plots" / ".square.png.0123456789ab.tmp"  # left by a killed run
    stale.write_bytes(b"half a png")

    def interrupted(obj: object, handle: object, **kwargs: object) -> None:
        handle.write('{"summary": [')  # type: ignore[attr-defined]
        raise KeyboardInterrupt

    monkeypatch.setattr(json, "dump", interrupted)
    with pytest.raises(KeyboardInterrupt):
        benchmark.run_benchmark(_tiny(out))
    assert (out / "benchmark.json").read_bytes() == before
    assert not [p for p in out.rglob("*.tmp")]  # the stale one removed, the new one undone


def test_a_terminated_run_leaves_no_partial_file_and_resumes(tmp_path: Path) -> None:
    import signal
    import time

    out = tmp_path / "results"
    command = [
        sys.executable, "-m", "ballbeam_apps.benchmark", "--controllers", "pd", "--scenarios",
        "square", "--duration", "10", "--seeds", "3", "--video-size", "160x120",
        "--video-fps", "10", "--jobs", "2", "--no-progress", "--out", str(out),
    ]  # fmt: skip
    # From a neutral folder: the checkout's root on sys.path would shadow the installed package.
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        cache = out / ".cache" / "episodes"
        while time.monotonic() < deadline and not (cache.is_dir() and any(cache.glob("*.npz"))):
            time.sleep(0.05)
        assert process.poll() is None, process.stderr.read()  # type: ignore[union-attr]
        process.send_signal(signal.SIGTERM)  # mid-run: episodes and the videos in progress
        _, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert "rerun to resume" in err
    assert not list(out.rglob("*.tmp")), err
    assert not (out / "benchmark.json").exists()
    cached = len(list(cache.glob("*.npz")))
    assert 1 <= cached < 3, err
    resumed = benchmark.run_benchmark(
        BenchmarkConfig(
            controllers=("pd",),
            scenarios=("square",),
            duration=10.0,
            seeds=3,
            video_size=(160, 120),
            video_fps=10.0,
            video_strip=False,
            jobs=1,
            progress=False,
            out=out,
        )
    )
    assert resumed["meta"]["episodes_cached"] == cached
    assert resumed["meta"]["episodes_run"] == 3 - cached
    assert [p.name for p in (out / "videos").iterdir()] == ["pd_square.mp4"]
    assert iio.imread(out / "videos" / "pd_square.mp4").shape[1:] == (120, 160, 3)  # no strip


# --- bad input -----------------------------------------------------------------------------


def _no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*args: object, **kwargs: object) -> None:
        raise AssertionError("an episode was simulated before the input was checked")

    monkeypatch.setattr(benchmark_episodes, "record_episode", fail)
    monkeypatch.setattr(benchmark_run, "_preflight", fail)


def test_unknown_controller_or_scenario_lists_the_valid_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _no_simulation(monkeypatch)
    with pytest.raises(BenchmarkError, match="unknown controller 'pid'") as info:
        benchmark.run_benchmark(_tiny(tmp_path, controllers=("pd", "pid")))
    for name in ("pd", "place", "lqr", "ppo", "policy file"):
        assert name in str(info.value)
    with pytest.raises(BenchmarkError, match="unknown scenario") as info:
        benchmark.run_benchmark(_tiny(tmp_path, scenarios=("square", "triangle")))
    assert all(name in str(info.value) for name in benchmark.SCENARIO_NAMES)
    with pytest.raises(BenchmarkError, match="neither a known controller nor an existing policy"):
        benchmark.run_benchmark(_tiny(tmp_path, controllers=("runs/none/best_model.zip",)))
    with pytest.raises(BenchmarkError, match="--jobs"):
        benchmark.run_benchmark(_tiny(tmp_path, jobs=0))
    assert not (tmp_path / ".cache").exists()  # nothing was even created


def test_unwritable_out_fails_before_any_simulation(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _no_simulation(monkeypatch)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory", encoding="utf-8")
    with pytest.raises(BenchmarkError, match="--out .* is not a writable directory"):
        benchmark.run_benchmark(_tiny(blocker / "results"))
    status = benchmark.main(["--controllers", "pd", "--out", str(blocker / "results")])
    assert status == 2
    assert "not a writable directory" in capsys.readouterr().err


def test_missing_ppo_policy_fails_early_saying_how_to_make_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import controllers.ppo

    _no_simulation(monkeypatch)
    monkeypatch.setattr(
        controllers.ppo, "default_policy_path", lambda name="ppo": tmp_path / "none.zip"
    )
    with pytest.raises(BenchmarkError, match="ballbeam train --export") as info:
        benchmark.run_benchmark(_tiny(tmp_path / "out", controllers=("pd", "ppo")))
    assert "--controllers pd" in str(info.value)
    assert not (tmp_path / "out").exists()


def test_command_line_entry_points(tmp_path: Path) -> None:
    from ballbeam_apps import cli

    assert cli.main(["bench", "--controllers", "pd,nope", "--out", str(tmp_path)]) == 2
    listing = subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.benchmark", "--list"],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ},
        timeout=60,
        cwd=tmp_path,
    ).stdout
    assert all(name in listing for name in benchmark.SCENARIO_NAMES)
    assert "pd" in listing and "lqr" in listing


def test_video_strip_is_on_by_default_and_can_be_turned_off() -> None:
    from ballbeam_apps.benchmark.cli import build_parser

    parser = build_parser()
    assert parser.parse_args([]).video_strip is True
    assert parser.parse_args(["--no-video-strip"]).video_strip is False
    assert BenchmarkConfig().video_strip is True
