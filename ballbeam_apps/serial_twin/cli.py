"""``ballbeam serial``: the simulated bench's Arduino on a pseudo-terminal."""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

__all__ = ["main"]

_EPILOG = """\
The first line on standard output is the device path; open it at 115200 baud, e.g.
`python -m serial.tools.miniterm PATH 115200` or pyserial's serial.Serial(PATH, 115200).
A command ends at a carriage return only (CR, "\\r"): set the terminal program to send CR
(Arduino's serial monitor: "Carriage return"). A CR LF line end puts its LF at the head of the
next command, which the firmware then ignores; LF alone never ends a command.
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ballbeam serial",
        description="A pty that behaves like the UFPA bench's Arduino at 115200 baud: the "
        "firmware's command interpreter and report, driving the simulated bench.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--speed",
        choices=("real", "max"),
        default="real",
        help="real: one 20 ms cycle per 20 ms of wall time (default); max: as fast as it goes",
    )
    p.add_argument("--bench", metavar="PATH", help="a bench file (ballbeam fit); default nominal")
    p.add_argument("--seed", type=int, default=0, help="the simulation's seed (default 0)")
    p.add_argument(
        "--cycles",
        type=int,
        default=None,
        help="stop after this many 20 ms cycles (default: never)",
    )
    return p


def _stop(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.cycles is not None and args.cycles < 0:
        raise SystemExit(f"ballbeam serial: --cycles={args.cycles}; allowed: an integer >= 0")
    from ballbeam_apps.serial_twin.pty_port import PtyPort
    from ballbeam_apps.serial_twin.twin import SerialTwin

    try:
        twin = SerialTwin(args.bench, seed=args.seed, realtime=args.speed == "real")
    except (OSError, ValueError) as exc:
        print(f"ballbeam serial: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _stop)
    with PtyPort(115200) as port:
        print(port.path, flush=True)
        try:
            twin.serve(port, args.cycles)
        except KeyboardInterrupt:
            pass
        finally:
            twin.close()
    return 0
