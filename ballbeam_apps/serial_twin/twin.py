"""The serial twin: the firmware on the simulated bench, behind a pty, cycle by cycle.

Each 20 ms cycle, in the firmware's order: the loop runs on the frame's ADC windows and prints
its report line (lines 148–318), the env simulates the frame with the new pulse, then the
interpreter reads what the client sent (lines 320–588) and its reply is written. Real time
paces the cycles on the wall clock (no catch-up burst after a stall); ``max`` runs them as fast
as they go. When the ball leaves the beam or the sensed travel the env is reset — the ball is
put back at rest, as a person at the bench would, and held there while the firmware, which
keeps running, waits its 50 valid cycles before it engages again; a line on standard error
says so. The ball is held the same way at power-on.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from ballbeam_apps.firmware_drive import FirmwareDrive, make_twin_env
from ballbeam_apps.serial_twin.pty_port import PtyPort

__all__ = ["SerialTwin"]

CYCLE_S = 0.020  # the firmware's frame (line 10), one env step
_STALL_S = 0.2  # real time: fall this far behind and the schedule restarts from now


class SerialTwin:
    """The simulated bench's Arduino on a pty.

    Parameters
    ----------
    bench
        A bench file (path), or ``None`` for the nominal bench.
    seed
        The env's first reset seed (the ball's start, the sensors' phases).
    realtime
        Pace the cycles at 20 ms of wall time (``False``: as fast as they go).
    log
        Where the twin's notices go (the ball put back, output dropped).
    """

    def __init__(
        self,
        bench: Any = None,
        *,
        seed: int = 0,
        realtime: bool = True,
        log: TextIO | None = None,
    ) -> None:
        self.env = make_twin_env(bench)
        self.drive = FirmwareDrive(self.env)
        self.realtime = realtime
        self.log = sys.stderr if log is None else log
        self.cycles = 0
        self.balls_put_back = 0
        self._obs, _ = self.env.reset(seed=seed)
        self.drive.reset()

    def step(self, received: bytes) -> bytes:
        """One cycle; ``received`` is what the client sent since the last one. Returns the
        bytes the firmware prints this cycle (report line, then the interpreter's reply)."""
        self.drive.hold_ball()
        action, line = self.drive.cycle(self._obs)
        out = b"" if line is None else (line + "\r\n").encode("ascii")
        self._obs, _, terminated, truncated, info = self.env.step([action])
        self.cycles += 1
        if terminated or truncated:
            self._put_ball_back(info.get("termination") or info.get("truncation"))
        return out + self.drive.loop.receive(received)

    def _put_ball_back(self, why: object) -> None:
        self._obs, info = self.env.reset()
        self.drive.start_holding()
        self.balls_put_back += 1
        print(
            f"ballbeam serial: t = {self.cycles * CYCLE_S:.2f} s: {why}; the ball is put back "
            f"at rest at x = {info['x'] * 1e3:.0f} mm (the firmware keeps running)",
            file=self.log,
            flush=True,
        )

    def serve(self, port: PtyPort, cycles: int | None = None) -> None:
        """Run on ``port`` for ``cycles`` cycles (default: until interrupted)."""
        wait = 0.0 if self.realtime else 0.5  # `max`: wait for a slow reader, a little
        deadline = time.monotonic()
        received = b""
        stalled = False
        n = 0
        while cycles is None or n < cycles:
            out = self.step(received)
            n += 1
            if out and port.write(out, 0.0 if stalled else wait):
                if not stalled:
                    print(
                        "ballbeam serial: no one reads the port; output is dropped",
                        file=self.log,
                        flush=True,
                    )
                stalled = True
            elif out:
                stalled = False
            if self.realtime:
                deadline += CYCLE_S
                now = time.monotonic()
                if now - deadline > _STALL_S:
                    deadline = now
                received = b""
                while True:  # read what arrives until the next frame
                    left = deadline - time.monotonic()
                    received += port.read(max(left, 0.0))
                    if left <= 0.0:
                        break
            else:
                received = port.read(0.0)

    def close(self) -> None:
        self.env.close()
