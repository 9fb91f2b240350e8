"""The firmware's PD, by its former module name: see :mod:`controllers.firmware`.

``from controllers.pd_predictor import FirmwareLoop`` (and the other names below) keeps working;
importing it registers the ``"pd"`` controller, as :mod:`controllers.firmware` does.
"""

# The redundant aliases mark explicit re-exports.
from controllers import firmware
from controllers.firmware import FIRMWARE_K as FIRMWARE_K
from controllers.firmware import PD_TUNABLES as PD_TUNABLES
from controllers.firmware import TUNABLES as TUNABLES
from controllers.firmware import FirmwareLoop as FirmwareLoop
from controllers.firmware import FirmwareParams as FirmwareParams
from controllers.firmware import FirmwareReport as FirmwareReport
from controllers.firmware import PDController as PDController
from controllers.firmware import PDPredictor as PDPredictor
from controllers.firmware import ReferenceGenerator as ReferenceGenerator
from controllers.firmware import servo_out_ticks as servo_out_ticks

__all__ = firmware.__all__
