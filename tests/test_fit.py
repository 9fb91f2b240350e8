"""`ballbeam fit`: the log parser's robustness, and the fit on hidden simulated benches."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_apps.fitting.coverage import hidden_draw, metrics_check
from ballbeam_apps.fitting.fit import fit_log
from ballbeam_apps.fitting.log import parse_log
from ballbeam_apps.fitting.model import default_model
from ballbeam_apps.fitting.simulate import FIT_PARAMETERS, simulate_log

HIDDEN_DRAWS = 10  # CI: 10 hidden benches (~40 s); scripts/fit_coverage.py runs the larger study


@pytest.fixture(scope="module")
def lines() -> list[str]:
    return simulate_log(None, seed=3, seconds=30.0)


def test_parser_handles_every_kind_of_damage(lines: list[str]) -> None:
    damaged = (
        ["12:00:00.000 -> " + line for line in lines[:300]]  # serial monitor timestamps
        + ["\x00\xff garbage", "150 139.3", lines[300] + lines[301], "random words here"]
        + lines[302:600]
        + ["", "Status", "", "offset..: 1860µs", "Kp.....: 0.50", "period..: 10s", ""]
        + ["Kp 99 - Comando inválido!"]
        + lines[600:900]
        + [f"[{i * 0.02:.3f}] {line}" for i, line in enumerate(lines[900:1200])]
        + [line.replace("150 ", "100 ", 1) for line in lines[1200:1400]]  # peak changed
    )
    log = parse_log("\r\n".join(damaged))
    assert log.counts["truncated"] == 2 and log.counts["garbage"] == 2
    assert log.counts["invalid_reply"] == 1
    assert log.counts["report"] == 1400 - 2  # two lines were replaced by the damage
    # Garbage inside a run: lost cycles, the run keeps its 20 ms timing.
    assert log.segments[0].cycles == 602 and log.segments[0].lost == 4
    assert log.segments[0].settings["Kp"] == 0.45
    assert log.segments[1].settings["Kp"] == 0.50 and log.segments[1].settings["period"] == 10
    assert any("amplitude changes" in n for n in log.notes)
    assert any("refused 'Kp 99'" in n for n in log.notes)


@pytest.mark.parametrize(
    "text",
    ["", "\x00" * 100, "status\r\nStatus\r\n", "1 2 3\n" * 50, "\n".join(["150 1.00"] * 10)],
)
def test_no_report_lines_is_an_error_not_a_crash(text: str) -> None:
    log = parse_log(text)
    assert log.segments == []
    with pytest.raises(ValueError, match="no report lines"):
        fit_log(text, "empty.txt")


def test_status_block_settings_are_compared_with_the_model(lines: list[str]) -> None:
    from controllers.firmware import FirmwareLoop

    status = FirmwareLoop().receive(b"status\r").decode()
    same = fit_log(status + "\r\n".join(lines), "defaults.txt")
    assert not any("differ" in n for n in same.notes) and same.log.settings_seen
    tuned = fit_log(status.replace("Kp.....: 0.45", "Kp.....: 0.60") + "\n".join(lines), "k.txt")
    assert any("{'Kp': 0.6}" in n and "--train" in n for n in tuned.notes)


def test_fit_on_a_damaged_log_still_runs(lines: list[str]) -> None:
    text = "\n".join(lines[:700] + ["report", "garbage"] + lines[700:])
    result = fit_log(text, "damaged.txt")
    assert np.all(np.isfinite(result.values))
    assert any("30 s of report lines" in n or "s of report lines" in n for n in result.notes)


@pytest.fixture(scope="module")
def draws() -> list:
    return [hidden_draw(seed=11, i=i) for i in range(HIDDEN_DRAWS)]


def test_hidden_benches_within_stated_uncertainty(draws: list) -> None:
    model = default_model()
    within = np.array([d.within for d in draws])
    for j, p in enumerate(FIT_PARAMETERS):
        width = model.half_width[j]
        if model.identifiable()[j]:
            # Their errors lie far inside the stated width (docs/fitting.md): 9 of 10 is firm.
            assert within[:, j].mean() >= 0.9, (p.name, within[:, j])
            assert width <= 0.25 * p.span, p.name
        else:
            # Honest: a parameter the log does not pin down is stated as such, its width a
            # 95 % conformal band; 10 draws test it loosely (at 95 %, 6 of 10 or fewer has
            # a chance of 1e-3); the 40-draw study measures its coverage.
            assert width > 0.25 * p.span, p.name
            assert within[:, j].mean() >= 0.7, (p.name, within[:, j])
    names = [p.name for p, ok in zip(FIT_PARAMETERS, model.identifiable(), strict=True) if ok]
    assert set(names) >= {
        "servo.backlash_deg",
        "servo.level_pulse_us",
        "sensors.period_left_s",
        "sensors.period_right_s",
    }


def test_fitted_bench_reproduces_the_square_response(draws: list) -> None:
    check = metrics_check(draws[0], seeds=3)
    for name, row in check.items():
        assert row["within_2sigma"], (name, row)


def test_cli_writes_a_bench_file_the_env_takes(tmp_path, lines: list[str]) -> None:
    log = tmp_path / "run.txt"
    log.write_text("\r\n".join(lines) + "\r\n", encoding="utf-8")
    out = tmp_path / "run.toml"
    proc = subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", "fit", str(log), "-o", str(out)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "servo.backlash_deg" in proc.stdout
    env = gymnasium.make("BallBeam-v0", bench=str(out))
    assert env.unwrapped.servo.params.backlash_deg != 1.7  # the fitted value
    env.close()
    bad = subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", "fit", str(tmp_path / "missing.txt")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "missing.txt" in bad.stderr
