"""The two Sharp GP2Y0A21YK0F IR sensors and the Arduino's ADC, as the bench's firmware sees them.

Two modules, so that nothing is written twice:

- :mod:`~ballbeam_env.sensors.firmware`: the firmware's sensor blocks (Côrte Real (2021),
  Appendix A; "line N" is a line of that listing): the constants of lines 31–41, the mode
  filter, the calibration mapping, the validity test and the fusion of the two readings, each
  with the firmware's float32 arithmetic.
- :mod:`~ballbeam_env.sensors.sharp` and :mod:`~ballbeam_env.sensors.pair`: the sensor model
  (Côrte Real (2021) §2.3.2): :class:`SensorParams` (the units) and :class:`SensorPair`, which
  turns the ball's position history into the raw ADC windows of every 20 ms frame.

Conventions: sensor index 0 is the left sensor (at −x), 1 the right (at +x); distances in mm
from the sensor face to the ball's near surface, as the firmware speaks them; codes are
``ADCH`` values 0–255 (8 bits of a 5 V reference). See ``docs/sensors.md`` for every modelling
choice and how far to trust it.
"""

from __future__ import annotations

from ballbeam_env.sensors.firmware import (
    LEFT,
    MAX_RANGE_MM,
    MID_RANGE_MM,
    MIN_RANGE_MM,
    RANGE_LEVEL_MM,
    RIGHT,
    SET_RANGE_MM,
    VOLT_LEVEL_CODE,
    build_range_lut,
    fuse_position,
    fuse_positions,
    mode_filter,
    mode_filter_windows,
    range_from_code,
    ranges_from_codes,
    reading_status,
    readings_valid,
    readings_valid_array,
)
from ballbeam_env.sensors.pair import SensorFault, SensorPair
from ballbeam_env.sensors.sharp import (
    SensorParams,
    calibrated_range_lut,
    calibration_codes,
    transfer_code,
)

__all__ = [
    "LEFT",
    "MAX_RANGE_MM",
    "MID_RANGE_MM",
    "MIN_RANGE_MM",
    "RANGE_LEVEL_MM",
    "RIGHT",
    "SET_RANGE_MM",
    "VOLT_LEVEL_CODE",
    "SensorFault",
    "SensorPair",
    "SensorParams",
    "build_range_lut",
    "calibrated_range_lut",
    "calibration_codes",
    "fuse_position",
    "fuse_positions",
    "mode_filter",
    "mode_filter_windows",
    "range_from_code",
    "ranges_from_codes",
    "reading_status",
    "readings_valid",
    "readings_valid_array",
    "transfer_code",
]
