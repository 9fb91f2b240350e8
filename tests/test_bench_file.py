"""Bench files (ballbeam_env.bench_file): format, checks, and every reader's use of them."""

from __future__ import annotations

import json

import gymnasium
import pytest

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_env.bench_file import (
    BenchFile,
    FittedValue,
    dumps,
    from_document,
    load_bench,
    to_document,
)

VALUES = {
    "servo.deadband_us": FittedValue(7.25, 0.5, "run1.txt"),
    "servo.level_pulse_us": FittedValue(1863.0, 1.5, "run1.txt"),
    "sensors.period_left_s": FittedValue(0.041, 0.002, "run1.txt", {"identifiable": True}),
    "plant.rolling_resistance": FittedValue(0.002, None, "run1.txt"),
}


@pytest.mark.parametrize("fmt", ["json", "toml"])
def test_round_trip_and_env(tmp_path, fmt: str) -> None:
    path = tmp_path / f"bench.{fmt}"
    path.write_text(dumps(BenchFile(dict(VALUES)), fmt), encoding="utf-8")
    loaded = load_bench(path)
    assert loaded.parameters == VALUES
    env = gymnasium.make("BallBeam-v0", bench=str(path))
    plant = env.unwrapped
    assert plant.servo.params.deadband_us == 7.25
    assert plant.servo.params.level_pulse_us == 1863.0
    assert plant.sensors.params.period_left_s == 0.041
    assert plant.rolling_resistance == 0.002
    assert plant.servo.params.backlash_deg == 1.7  # not named: nominal
    env.close()


def test_refused_with_the_name(tmp_path) -> None:
    for name in ("servo.deadband_width", "servo.deadband", "plant.mass", "beam.length"):
        with pytest.raises(ValueError, match=name):  # unknown, a switch, not a bench number
            from_document({"parameters": {name: {"value": 1.0}}})
    with pytest.raises(ValueError, match="deadband_us"):
        from_document({"parameters": {"servo.deadband_us": {"value": -1.0}}})
    with pytest.raises(ValueError, match="uncertainty"):
        from_document({"parameters": {"servo.deadband_us": {"value": 1, "uncertainty": -1}}})
    (tmp_path / "b.yaml").write_text("{}")
    with pytest.raises(ValueError, match="suffix"):
        load_bench(tmp_path / "b.yaml")
    (tmp_path / "b.json").write_text("{not json")
    with pytest.raises(ValueError, match="b.json"):
        load_bench(tmp_path / "b.json")
    with pytest.raises(ValueError, match="preset"):
        gymnasium.make("BallBeamQuanser-v0", bench=BenchFile(dict(VALUES)))


def test_benchmark_and_twin_take_it(tmp_path) -> None:
    from ballbeam_apps.benchmark.cli import main as bench_main
    from ballbeam_apps.benchmark.config import BenchmarkConfig
    from ballbeam_apps.benchmark.episodes import make_env, plan_episodes
    from ballbeam_apps.serial_twin.twin import SerialTwin

    document = to_document(BenchFile(dict(VALUES)))
    episodes, _ = plan_episodes(
        BenchmarkConfig(controllers=("pd",), scenarios=("square",), bench=document), "code"
    )
    nominal, _ = plan_episodes(BenchmarkConfig(controllers=("pd",), scenarios=("square",)), "code")
    assert set(episodes).isdisjoint(nominal)  # the bench keys the cache
    env = make_env(json.loads(next(iter(episodes.values())).env_config))
    assert env.servo.params.deadband_us == 7.25 and env.rolling_resistance == 0.002
    path = tmp_path / "bench.json"
    path.write_text(dumps(BenchFile(dict(VALUES))), encoding="utf-8")
    twin = SerialTwin(str(path), realtime=False)
    assert twin.env.unwrapped.servo.params.level_pulse_us == 1863.0
    twin.close()
    (tmp_path / "broken.json").write_text('{"parameters": {"servo.x": 1}}')
    assert bench_main(["--bench", str(tmp_path / "broken.json"), "--out", str(tmp_path)]) == 2
