"""Beyond one machine: ``ballbeam bench --ray`` on a two-node Ray cluster, ``--randomized N``
and the local path without Ray.

The cluster is Ray's own test cluster (``ray.cluster_utils.Cluster``): a head and a second node
on this machine, one CPU each, listening on 127.0.0.1 only. Its benchmark must store exactly
the local run's recordings and metrics, show the local run's progress and survive a worker
process killed mid-episode. ``ballbeam sweep``'s tests: ``test_cluster_sweep.py``.
"""

from __future__ import annotations

import os

# Before Ray is imported: the nodes and the driver keep the loopback (see cluster.connect).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

import json
import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ballbeam_apps.benchmark import BenchmarkConfig, run_benchmark
from ballbeam_apps.benchmark.cli import main as bench_main
from ballbeam_apps.benchmark.randomized import loss_interval, replay
from ballbeam_apps.benchmark.scenarios import SCENARIOS
from ballbeam_apps.benchmark.scoring import episode_metrics

SMALL = {"video": False, "jobs": 1, "progress": False}


def _untimed(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the wall and compute timings (the only numbers that vary between runs)."""
    return [
        {k: v for k, v in r.items() if not k.startswith("act_") and k != "wall_s"} for r in rows
    ]


def _metrics(out: Path) -> dict[str, Any]:
    """benchmark.json's metrics: every table, episode and step row, untimed."""
    data = json.loads((out / "benchmark.json").read_text())
    return {
        "summary": _untimed(data["summary"] + data["theory"]),
        "episodes": _untimed(data["episodes"]),
        "steps": data["steps"],
        "flaw_costs": data["flaw_costs"],
        "randomized": data["randomized"],
    }


def _recordings(out: Path) -> dict[str, tuple[dict[str, np.ndarray], dict[str, Any]]]:
    found = {}
    for path in sorted((out / ".cache" / "episodes").glob("*.npz")):
        with np.load(path) as data:
            arrays = {n: data[n] for n in data.files if n not in ("meta", "act_us")}
            meta = json.loads(str(data["meta"]))
        meta.pop("wall_s")
        found[path.stem] = (arrays, meta)
    return found


def _assert_same_recordings(a: Path, b: Path) -> None:
    ra, rb = _recordings(a), _recordings(b)
    assert sorted(ra) == sorted(rb)
    for key, (arrays, meta) in ra.items():
        assert meta == rb[key][1]
        assert sorted(arrays) == sorted(rb[key][0])
        for name, value in arrays.items():
            np.testing.assert_array_equal(value, rb[key][0][name], err_msg=f"{key} {name}")


# --- the local path ---------------------------------------------------------------------------


def test_local_benchmark_never_imports_ray(tmp_path: Path) -> None:
    script = (
        "import sys\n"
        "from ballbeam_apps.cli import main\n"
        "import ballbeam_apps.cluster\n"
        "status = main(['bench', '--controllers', 'pd', '--randomized', '2', '--duration', '1',"
        " '--no-video', '--jobs', '1', '--no-progress', '--out', 'out'])\n"
        "assert status == 0, status\n"
        "assert not [m for m in sys.modules if m.split('.')[0] == 'ray'], 'ray imported'\n"
        "print('no ray')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "no ray" in done.stdout
    assert (tmp_path / "out" / "plots" / "robust_errors.png").stat().st_size > 10_000


# --- --randomized N (local pool) --------------------------------------------------------------


@pytest.mark.parametrize("losses, n", [(0, 1), (0, 10_000), (3, 60), (7, 7), (1, 2)])
def test_loss_interval_is_clopper_pearson(losses: int, n: int) -> None:
    from scipy.stats import binomtest

    low, high = loss_interval(losses, n)
    exact = binomtest(losses, n).proportion_ci(0.95, method="exact")
    assert low == pytest.approx(exact.low, abs=1e-12)
    assert high == pytest.approx(exact.high, abs=1e-12)
    if losses == 0:  # the closed form: 0 of n
        assert low == 0.0
        assert high == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)


def test_randomized_summary_and_replay(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    argv = ["--controllers", "pd,lqr_fast", "--randomized", "6", "--duration", "3"]
    status = bench_main([*argv, "--no-video", "--jobs", "2", "--no-progress", "--out", str(out)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "robust pd: lost" in printed and "Clopper-Pearson" in printed
    data = json.loads((out / "benchmark.json").read_text())
    assert data["meta"]["config"]["scenarios"] == ["robust"]
    assert {e["scenario"] for e in data["episodes"]} == {"robust"}
    entries = {e["controller"]: e for e in data["randomized"]}
    assert sorted(entries) == ["lqr_fast", "pd"]
    for label, entry in entries.items():
        episodes = [e for e in data["episodes"] if e["controller"] == label]
        assert entry["benches"] == len(episodes) == 6
        assert entry["losses"] == sum(e["lost"] for e in episodes)
        low, high = loss_interval(entry["losses"], 6)
        assert (entry["loss_ci_low"], entry["loss_ci_high"]) == (low, high)
        kept = sorted(e["mean_abs_error_mm"] for e in episodes if not e["lost"])
        quantiles = list(entry["error_quantiles_mm"].values())
        assert quantiles == sorted(quantiles)
        assert entry["error_quantiles_mm"]["p50"] == pytest.approx(float(np.median(kept)))
        assert entry["error_max_mm"] == pytest.approx(kept[-1])
        # The worst benches: every bench here (6 < WORST), worst first, with their draws.
        worst = entry["worst"]
        assert sorted(w["seed"] for w in worst) == list(range(6))
        errors = [w["mean_abs_error_mm"] for w in worst if not w["lost"]]
        assert errors == sorted(errors, reverse=True)
        for w in worst:
            drawn = w["randomization"]
            assert 1.2 <= drawn["backlash_deg"] <= 2.2 and 6.0 <= drawn["deadband_us"] <= 10.0
        assert len({w["randomization"]["ball_mass"] for w in worst}) == 6
    markdown = (out / "benchmark.md").read_text()
    assert "Clopper-Pearson" in markdown and "plots/robust_errors.png" in markdown
    assert (out / "plots" / "robust_errors.png").stat().st_size > 10_000

    # Replaying the worst bench gives its recording again, hence its metrics.
    pd_worst = entries["pd"]["worst"][0]
    recording = replay("pd", pd_worst["seed"], "robust", pd_worst["duration_s"])
    assert recording["meta"]["key"] == pd_worst["key"]
    assert recording["meta"]["randomization"] == pd_worst["randomization"]
    metrics, _ = episode_metrics(recording["arrays"], SCENARIOS["robust"], recording["meta"])
    assert metrics["mean_abs_error_mm"] == pd_worst["mean_abs_error_mm"]


def test_randomized_needs_the_robust_scenario(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        bench_main(["--randomized", "5", "--scenarios", "square", "--no-video"])
    assert exc.value.code == 2
    assert "robust" in capsys.readouterr().err


# --- the two-node cluster ---------------------------------------------------------------------


def two_nodes() -> Iterator[Any]:
    """A head and a second node, one CPU each, on 127.0.0.1; this process connected."""
    import ray
    from ray.cluster_utils import Cluster

    from ballbeam_apps.cluster.connect import neutral_cwd

    with neutral_cwd():  # the workers must import the installed ballbeam, not a checkout
        nodes = Cluster(
            initialize_head=True,
            head_node_args={
                "num_cpus": 1,
                "node_ip_address": "127.0.0.1",
                "include_dashboard": False,
            },
            enable_token_auth=False,
        )
    try:
        with neutral_cwd():
            nodes.add_node(num_cpus=1, node_ip_address="127.0.0.1")
            ray.init(address=nodes.address, _node_ip_address="127.0.0.1", include_dashboard=False)
        nodes.wait_for_nodes()
        assert ray.cluster_resources()["CPU"] == 2
        yield nodes
    finally:
        ray.shutdown()
        nodes.shutdown()


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    """The two-node cluster (:func:`two_nodes`) for this module's tests."""
    yield from two_nodes()


def _executor(cluster: Any) -> Any:
    from ballbeam_apps.cluster.executor import RayExecutor

    return RayExecutor(cluster.address)


def test_ray_benchmark_matches_the_local_pool(cluster: Any, tmp_path: Path) -> None:
    config = {"controllers": ("pd", "lqr_fast"), "scenarios": ("square", "robust"), "seeds": 3}
    config.update(duration=3.0, **SMALL)
    run_benchmark(BenchmarkConfig(out=tmp_path / "local", **config))
    executor = _executor(cluster)
    results = run_benchmark(BenchmarkConfig(out=tmp_path / "ray", **config), executor=executor)
    assert results["meta"]["executor"].startswith("Ray at 127.0.0.1")
    assert len(executor.placements) == results["meta"]["episodes_run"] == 12
    assert len({where["node"] for where in executor.placements.values()}) == 2  # both nodes
    assert _metrics(tmp_path / "ray") == _metrics(tmp_path / "local")
    _assert_same_recordings(tmp_path / "ray", tmp_path / "local")
    # The driver wrote the cache: a rerun (the command line's --ray) finds every episode there.
    argv = ["--controllers", "pd,lqr_fast", "--scenarios", "square,robust", "--seeds", "3"]
    argv += ["--duration", "3", "--no-video", "--no-progress", "--out", str(tmp_path / "ray")]
    assert bench_main([*argv, "--ray", cluster.address]) == 0
    again = json.loads((tmp_path / "ray" / "benchmark.json").read_text())
    assert again["meta"]["episodes_run"] == 0 and again["meta"]["episodes_cached"] == 12
    assert again["meta"]["executor"].startswith(f"Ray at {cluster.address}")


def _descends_from(pid: int, ancestor: int) -> bool:
    for _ in range(64):  # bounded: a process tree is shallow
        if pid == ancestor:
            return True
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return False
        pid = int(stat.rsplit(")", 1)[1].split()[1])
        if pid <= 1:
            return False
    return False


def our_processes(match: Callable[[list[bytes]], bool]) -> list[int]:
    """This test process's descendants (its cluster's, its drivers') whose argv ``match``
    accepts: never another process of the machine."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if match(argv) and _descends_from(int(entry.name), os.getpid()):
            found.append(int(entry.name))
    return found


def _episode_workers() -> list[int]:
    """Our cluster's worker processes running an episode task now (Ray names them so)."""
    return our_processes(lambda argv: argv[0].startswith(b"ray::record_on_worker"))


def test_ray_benchmark_survives_a_killed_worker(cluster: Any, tmp_path: Path) -> None:
    config = {"controllers": ("pd",), "scenarios": ("robust",), "seeds": 8, "duration": 15.0}
    config.update(SMALL)
    killed: list[int] = []

    def kill_one() -> None:
        deadline = time.monotonic() + 120
        while not killed and time.monotonic() < deadline:
            busy = _episode_workers()
            if busy:
                os.kill(busy[0], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.05)

    killer = threading.Thread(target=kill_one, daemon=True)
    killer.start()
    executor = _executor(cluster)
    results = run_benchmark(BenchmarkConfig(out=tmp_path / "ray", **config), executor=executor)
    killer.join(timeout=130)
    assert killed, "no episode task was seen running"
    # The killed worker's episode ran again elsewhere: every episode once, none from it.
    keys = [e["key"] for e in results["episodes"]]
    assert len(keys) == len(set(keys)) == 8
    assert len(executor.placements) == 8
    assert killed[0] not in {where["pid"] for where in executor.placements.values()}
    run_benchmark(BenchmarkConfig(out=tmp_path / "local", **config))
    assert _metrics(tmp_path / "ray") == _metrics(tmp_path / "local")
    assert math.isfinite(results["randomized"][0]["error_max_mm"])


def test_ray_benchmark_shows_the_local_progress(
    cluster: Any, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """The same header, progress bar and summary as a local run (``--jobs 1``)."""
    argv = ["--controllers", "pd", "--randomized", "3", "--duration", "1", "--no-video"]
    printed = {}
    for name, where in (("local", ["--jobs", "1"]), ("ray", ["--ray", cluster.address])):
        assert bench_main([*argv, *where, "--out", str(tmp_path / name)]) == 0
        printed[name] = capsys.readouterr()
    for name, executor in (("local", "1 job(s)"), ("ray", f"Ray at {cluster.address}")):
        err = printed[name].err
        header = f"ballbeam bench: 3 episodes (0 cached, 3 to run), 0 video set(s), {executor} -> "
        assert header in err, err[-2000:]
        bar = [line for line in err.replace("\r", "\n").splitlines() if "episodes:" in line]
        assert bar and "100%" in bar[-1] and "3/3" in bar[-1], bar[-3:]
    summary = {
        name: [line for line in out.out.splitlines() if line.startswith("  robust pd: lost")]
        for name, out in printed.items()
    }
    assert summary["ray"] == summary["local"] and len(summary["ray"]) == 1


def test_ray_without_address_starts_a_local_instance(tmp_path: Path) -> None:
    """``--ray`` alone: a local Ray instance (in a child process: this one may be connected to
    the module's cluster), the local pool's metrics."""
    argv = ["bench", "--controllers", "pd", "--randomized", "2", "--duration", "1", "--no-video"]
    argv += ["--no-progress"]
    done = subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", *argv, "--ray", "--out", "ray"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    meta = json.loads((tmp_path / "ray" / "benchmark.json").read_text())["meta"]
    assert meta["executor"].startswith("a local Ray instance") and meta["episodes_run"] == 2
    assert bench_main([*argv[1:], "--jobs", "1", "--out", str(tmp_path / "local")]) == 0
    assert _metrics(tmp_path / "ray") == _metrics(tmp_path / "local")
