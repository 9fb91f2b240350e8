"""The firmware's PD, by its former module name: see :mod:`controllers.firmware`.

``from controllers.pd_predictor import FirmwareLoop`` (and the other names below) keeps working;
importing it registers the ``"pd"`` controller, as :mod:`controllers.firmware` does.
"""

from controllers.firmware import (
    FIRMWARE_K,
    PD_TUNABLES,
    TUNABLES,
    FirmwareLoop,
    FirmwareParams,
    FirmwareReport,
    PDController,
    PDPredictor,
    ReferenceGenerator,
    servo_out_ticks,
)

__all__ = [
    "FIRMWARE_K",
    "FirmwareLoop",
    "FirmwareParams",
    "FirmwareReport",
    "PDController",
    "PDPredictor",
    "PD_TUNABLES",
    "ReferenceGenerator",
    "TUNABLES",
    "servo_out_ticks",
]
