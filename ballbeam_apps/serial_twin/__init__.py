"""``ballbeam serial``: a pseudo-terminal that behaves like the UFPA bench's Arduino.

- :mod:`~ballbeam_apps.serial_twin.pty_port`: the raw 115 200 baud pty.
- :mod:`~ballbeam_apps.serial_twin.drive`: :class:`FirmwareDrive`, the faithful firmware loop
  (:class:`controllers.firmware.FirmwareLoop`) driving ``BallBeam-v0``.
- :mod:`~ballbeam_apps.serial_twin.twin`: :class:`SerialTwin`, the cycle loop behind the pty.
- :mod:`~ballbeam_apps.serial_twin.cli`: the command line.
"""

from ballbeam_apps.serial_twin.cli import main
from ballbeam_apps.serial_twin.drive import FirmwareDrive, make_twin_env

__all__ = ["FirmwareDrive", "main", "make_twin_env"]
