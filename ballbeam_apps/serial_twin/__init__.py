"""``ballbeam serial``: a pseudo-terminal that behaves like the UFPA bench's Arduino.

- :mod:`~ballbeam_apps.serial_twin.pty_port`: the raw 115 200 baud pty.
- :mod:`~ballbeam_apps.serial_twin.twin`: :class:`SerialTwin`, the cycle loop behind the pty.
- :mod:`~ballbeam_apps.serial_twin.cli`: the command line.

The faithful firmware loop (:class:`controllers.firmware.FirmwareLoop`) driving
``BallBeam-v0`` is :class:`ballbeam_apps.firmware_drive.FirmwareDrive`, shared with
``ballbeam fit``.
"""

from ballbeam_apps.serial_twin.cli import main

__all__ = ["main"]
