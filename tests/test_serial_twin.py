"""`ballbeam serial` and the byte-level interpreter (Côrte Real (2021), lines 320–588)."""

from __future__ import annotations

import re
import subprocess
import sys
import time

import pytest

from controllers.firmware import FirmwareLoop

serial = pytest.importorskip("serial")  # the `serial` extra; installed by `all`

REPORT = re.compile(r"^-?\d+ -?\d+\.\d\d -?\d+\.\d\d -?\d+\.\d -?\d+\.\d 225 -225 -?\d+\.\d $")


def _engaged() -> FirmwareLoop:
    loop = FirmwareLoop()
    loop.engage()
    return loop


def test_command_ends_at_cr_only_and_crlf_spoils_the_next_command() -> None:
    loop = FirmwareLoop()
    assert loop.receive(b"Kp 0.5") == b""  # no terminator yet: buffered
    assert loop.receive(b"\r") == b"Kp.....: 0.50\r\n"
    assert loop.receive(b"Kp 0.6\n") == b""  # LF does not end a command
    assert loop.params.Kp == pytest.approx(0.5)
    # The command string is "Kp", the parameter "0.6\n" (toFloat reads 0.6): it runs.
    assert loop.receive(b"\r") == b"Kp.....: 0.60\r\n"
    assert loop.params.Kp == pytest.approx(0.6, abs=1e-6)
    # CR LF: the LF heads the next command, which then matches nothing: no reply, no change.
    assert loop.receive(b"Kp 0.7\r\n") == b"Kp.....: 0.70\r\n"
    assert loop.receive(b"Kp 0.8\r") == b""
    assert loop.params.Kp == pytest.approx(0.7, abs=1e-6)


def test_unknown_command_is_silent_and_invalid_value_is_echoed() -> None:
    loop = FirmwareLoop()
    assert loop.receive(b"kp 0.5\r") == b""  # case-sensitive, unknown: no reply
    assert loop.receive(b"Kp 99\r") == "Kp 99 - Comando inválido!\r\n".encode()
    assert loop.params.Kp == pytest.approx(0.45)
    assert loop.receive(b"n 0.5\r") == "n 0.5 - Comando inválido!\r\n".encode()  # deviation


def test_report_and_control_on_silence_echoes_and_errors() -> None:
    loop = _engaged()
    assert loop.receive(b"Kp 99\r") == b""  # line 580: only with report or control off
    assert loop.receive(b"Kp 0.5\r") == b""  # line 466: no echo either
    assert loop.params.Kp == pytest.approx(0.5)
    assert loop.receive(b"report\r") == b""
    assert loop.receive(b"Kp 99\r") == "Kp 99 - Comando inválido!\r\n".encode()


def test_overflow_runs_the_truncated_command_then_flags_it() -> None:
    loop = FirmwareLoop()
    line = b"Kp 0.5" + b"0" * 200
    reply = loop.receive(line + b"\r")
    assert loop.params.Kp == pytest.approx(0.5)
    kept = line[:125]
    assert reply == b"Kp.....: 0.50\r\n" + kept + " - Comando inválido!\r\n".encode()


def test_status_block_and_help_in_crlf() -> None:
    loop = FirmwareLoop()
    status = loop.receive(b"status\r").decode()
    assert status.startswith("\r\nStatus\r\n\r\noffset..: 1860µs\r\n")
    assert "period..: 20s\r\n\r\n" in status
    assert "Descrição dos comandos" in loop.receive(b"help\r").decode()


def _readline(port: serial.Serial, deadline: float) -> str:
    while time.monotonic() < deadline:
        raw = port.readline()
        if raw:
            return raw.decode("utf-8", errors="replace").rstrip("\r\n")
    raise AssertionError("no line from the twin before the deadline")


def _until(port: serial.Serial, pattern: str, seconds: float = 20.0) -> list[str]:
    deadline = time.monotonic() + seconds
    lines = []
    while True:
        lines.append(_readline(port, deadline))
        if re.search(pattern, lines[-1]):
            return lines


def test_pyserial_session(tmp_path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "ballbeam_apps.cli", "serial", "--speed", "max"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), path
        with serial.Serial(path, 115200, timeout=0.5) as port:
            # Control engages after the validity wait; then report lines stream.
            first = _until(port, REPORT.pattern)
            assert REPORT.match(first[-1])
            port.write(b"status\r")  # status also switches the report off (line 383)
            block = _until(port, r"^period\.\.: ")
            assert "Status" in block and "Kp.....: 0.45" in block
            port.write(b"Kp 0.5\r")
            assert _until(port, r"^Kp\.")[-1] == "Kp.....: 0.50"
            port.write(b"status\r")
            assert "Kp.....: 0.50" in _until(port, r"^period\.\.: ")
            port.write(b"Kp 99\r")
            assert _until(port, "inválido")[-1] == "Kp 99 - Comando inválido!"
            port.write(b"period 2\r")  # a 2 s square: xr flips every 50 cycles
            assert _until(port, r"^period")[-1] == "period..: 2s"
            port.write(b"report\r")
            lines = _until(port, REPORT.pattern)[-1:]
            deadline = time.monotonic() + 30.0
            flips = []
            while len(flips) < 3:
                lines.append(_readline(port, deadline))
                assert REPORT.match(lines[-1]), lines[-1]
                numbers = [float(v) for v in lines[-1].split()]
                assert len(numbers) == 8
                if len(lines) > 1 and lines[-1].split()[0] != lines[-2].split()[0]:
                    flips.append(len(lines) - 1)
            # 50 report lines per simulated second: one per 20 ms cycle.
            assert flips[2] - flips[1] == 50 and flips[1] - flips[0] == 50
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, proc.stderr.read()
