"""The ``c:DIR`` controller: the C code written by ``ballbeam export-c``, run through ctypes.

``make_controller("c:DIR", env)`` loads ``DIR/build/libcontroller.so`` (``make -C DIR host``),
the same C source that ``make -C DIR avr`` builds into the firmware, and calls its
``ctl_step(obs, x_ref)`` once per frame: the benchmark then scores exactly the code that would
be flashed, in IEEE binary32 as on the AVR (``docs/arduino.md`` lists what still differs).
``DIR/controller.json`` (the export's card) says what the library was built for.
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import C_LIBRARY_PREFIX, Controller

__all__ = ["CARD_FORMAT", "CARD_NAME", "C_PREFIX", "CLibraryController", "LIBRARY_PATH"]

C_PREFIX = C_LIBRARY_PREFIX
"""A controller spec ``c:DIR`` names an exported C controller in the folder DIR."""
CARD_NAME = "controller.json"
CARD_FORMAT = "ballbeam-c-export/1"
LIBRARY_PATH = Path("build") / "libcontroller.so"
"""The host library inside an export's folder."""


class CLibraryController(Controller):
    """An exported controller's host library driving ``BallBeam-v0``.

    Parameters
    ----------
    env : gymnasium.Env
        A ``BallBeam-v0`` with the observation the export was made for (``obs_mode`` of the
        card, ``"sensor"``).
    path : str or Path
        The export's folder (``ballbeam export-c --out DIR``), built with ``make -C DIR host``.

    Raises
    ------
    FileNotFoundError
        If the folder has no card or no built library (the message says how to make it).
    ValueError
        If the card is not an export's, or the environment's observation is not the one the
        library reads.
    """

    def __init__(self, env: Any, path: str | Path) -> None:
        self.path = Path(path)
        card_file = self.path / CARD_NAME
        if not card_file.is_file():
            raise FileNotFoundError(
                f"c:{path}: {str(card_file)!r} does not exist; write the folder with "
                f"`ballbeam export-c --controller NAME --out {path}`"
            )
        card = json.loads(card_file.read_text(encoding="utf-8"))
        if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
            raise ValueError(f"c:{path}: {str(card_file)!r} is not a {CARD_FORMAT!r} card")
        self.card = card
        library = self.path / LIBRARY_PATH
        if not library.is_file():
            raise FileNotFoundError(
                f"c:{path}: {str(library)!r} does not exist; build it with `make -C {path} host`"
            )
        plant = env.unwrapped
        if plant.obs_mode != card["obs_mode"]:
            raise ValueError(
                f"c:{path} reads obs_mode={card['obs_mode']!r}; this environment has "
                f"obs_mode={plant.obs_mode!r}"
            )
        self.name = f"{C_PREFIX}{card['controller']}"
        lib = ctypes.CDLL(str(library.resolve()))
        real = ctypes.c_double if lib.ctl_real_size() == 8 else ctypes.c_float
        lib.ctl_step.argtypes = [ctypes.POINTER(ctypes.c_float), real]
        lib.ctl_step.restype = ctypes.c_float
        lib.ctl_diag.argtypes = [ctypes.c_int]
        lib.ctl_diag.restype = ctypes.c_long
        self._lib = lib
        self.obs_dim = int(lib.ctl_obs_dim())
        if self.obs_dim != int(np.prod(plant.observation_space.shape)):
            raise ValueError(
                f"c:{path} takes {self.obs_dim} observation values; this environment gives "
                f"{int(np.prod(plant.observation_space.shape))}"
            )
        self._obs = np.zeros(self.obs_dim, dtype=np.float32)
        self._ptr = self._obs.ctypes.data_as(ctypes.POINTER(ctypes.c_float))
        self.reset()

    def reset(self) -> None:
        self._lib.ctl_reset()

    def diagnostics(self) -> dict[str, int]:
        """The library's counters: clock restarts, hypotheses and polygons dropped for room."""
        names = ("clock_restarts", "clock_hypotheses_dropped", "clock_polygons_dropped")
        return {n: int(self._lib.ctl_diag(i)) for i, n in enumerate(names)}

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        self._obs[:] = np.asarray(obs, dtype=np.float32).reshape(-1)
        action = self._lib.ctl_step(self._ptr, float(info["x_ref"]))
        return np.array([action], dtype=np.float32)


def make_c_controller(env: Any, spec: str, **kwargs: Any) -> CLibraryController:
    """The controller of ``spec`` = ``"c:DIR"`` (it takes no keyword arguments)."""
    if kwargs:
        raise ValueError(f"{spec}: an exported C controller takes no keyword arguments")
    return CLibraryController(env, spec[len(C_PREFIX) :])
