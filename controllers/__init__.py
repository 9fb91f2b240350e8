"""Controllers for BallBeam-v0: the firmware's PD, state feedback, learned policies.

The firmware's PD is Côrte Real (2021)'s, the state feedback Nascimento (2021)'s designs.
``make_controller(name, env)`` builds any of them (``available_controllers()`` names them);
every controller has ``reset()`` and ``act(obs, info)`` (see :mod:`controllers.base`).
"""

from controllers.base import (
    CONTROLLERS,
    Controller,
    available_controllers,
    make_controller,
    register_controller,
)

__all__ = [
    "CONTROLLERS",
    "Controller",
    "available_controllers",
    "make_controller",
    "register_controller",
]
