"""``ballbeam perf``'s vector-env and PPO-training figures: they run and print (no timings are
asserted: speed is measured, not tested)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from ballbeam_apps import perf, perf_vector


def test_measure_vector_gives_every_case() -> None:
    calls = []

    def raw() -> float:
        calls.append(1)
        return 1e-3

    times, cpu, cores = perf_vector.measure_vector(
        20, raw, 10, sizes=(1, 4), workers=(1, 2), rounds=1
    )
    assert set(times) == set(cpu) == {"raw", (1, 1), (1, 2), (4, 1), (4, 2)}
    assert times["raw"] == pytest.approx(100.0)  # 1 ms for 10 frames
    assert all(value > 0 for value in times.values()) and len(calls) == 2
    assert all(value > 0 for key, value in cpu.items() if key != "raw")  # the benches' steps
    assert all(cores[key] > 0 for key in cpu if key != "raw")


def test_the_perf_workload_keeps_the_ball_on_the_beam() -> None:
    """The figures time env steps, not resets: the workload's law holds the ball (the busy
    open-loop command sequence the raw physics gets loses it every ~40 steps)."""
    import numpy as np

    from ballbeam_env.vector import BallBeamVectorEnv

    vec = BallBeamVectorEnv(8, workers=1, reference="sine")
    holder = perf_vector.BallHolder(8, vec.envs[0].dt)
    obs, _ = vec.reset(seed=0)
    holder.reset(obs[:, 2])
    ends, open_loop_ends = 0, 0
    for _ in range(1000):  # 20 s of 8 benches
        obs, _, terminated, truncated, _ = vec.step(holder(obs[:, 2], obs[:, 4]))
        ends += int((terminated | truncated).sum())
    vec.reset(seed=0)
    for a in perf._commands(1000):
        _, _, terminated, truncated, _ = vec.step(np.full((8, 1), a, dtype=np.float32))
        open_loop_ends += int((terminated | truncated).sum())
    vec.close()
    assert ends <= 2 and open_loop_ends >= 8000 / 60, (ends, open_loop_ends)
    # The single bench's scalar form is the same law.
    single = perf_vector.BallHolder(1, 0.02)
    single.reset(np.array([0.01]))
    holder.reset(np.full(8, 0.01))
    for x, x_ref in ((0.02, 0.0), (0.05, 0.1), (-0.03, 0.1)):
        assert single.one(x, x_ref)[0] == holder(np.full(8, x), np.full(8, x_ref))[0, 0]


def test_measure_training_runs_ballbeam_train_and_reads_its_rate(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen = {}

    def fake_run(command: list[str], **kwargs: object) -> subprocess.CompletedProcess:
        seen["command"], seen["cwd"] = command, kwargs["cwd"]
        out = (
            "trained 512 steps, 3 s wall in total (150 steps/s this session, 171 steps/s in "
            "learn: rollouts and updates); run dir 'x'\n"
        )
        return subprocess.CompletedProcess(command, 0, out, "")

    monkeypatch.setattr(perf_vector.subprocess, "run", fake_run)
    assert perf_vector.measure_training(512, perf_vector.PPO_VECTOR) == 171.0
    command = seen["command"]
    assert command[2:5] == ["ballbeam_apps.cli", "train", "--algo"]
    assert command[command.index("--timesteps") + 1] == "512"
    assert command[-len(perf_vector.PPO_VECTOR) :] == list(perf_vector.PPO_VECTOR)
    assert not Path(str(seen["cwd"])).exists()  # a temporary folder, removed


def test_perf_prints_the_vector_table(capsys: pytest.CaptureFixture) -> None:
    perf._print_vector(frames=10, bench_steps=16, rounds=1)
    out = capsys.readouterr().out
    assert "native vector env (ballbeam_env.vector)" in out
    for n in (1, 8, 32, 64):
        assert any(line.split()[:1] == [str(n)] for line in out.splitlines())


def test_the_throughput_bound_adds_the_learner_and_the_physics_per_step() -> None:
    # A learner at 20 000 steps/s (50 µs a step) and 80 µs of physics over 2 cores (40 µs):
    # 90 µs a step, 11 111 steps/s; more cores only shrink the physics' share.
    assert perf_vector.throughput_bound(20_000.0, 80.0, 2) == pytest.approx(1e6 / 90.0)
    assert perf_vector.throughput_bound(20_000.0, 80.0, 8) == pytest.approx(1e6 / 60.0)
    assert perf_vector.throughput_bound(20_000.0, 0.0, 2) == pytest.approx(20_000.0)
