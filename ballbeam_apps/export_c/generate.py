"""``ballbeam export-c``: write a controller as C, with the firmware around it and a Makefile.

:func:`export_c` builds the named controller for ``BallBeam-v0`` (the environment's keyword
arguments as given), reads its numbers (:mod:`.params_lqr`, :mod:`.params_mlp`) into
``ctl_params.h`` and copies the C sources and the ``Makefile`` of ``templates/`` beside it,
with ``controller.json``, the card that :mod:`controllers.c_library` (the ``c:DIR``
controller) reads. ``docs/arduino.md`` describes the result and the measured budgets.
"""

from __future__ import annotations

import json
import math
import shutil
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_apps.export_c.params_lqr import (
    CLOCK_CAPACITY,
    CLOCK_DEDUP,
    c_array,
    c_number,
    lqr_definitions,
)
from ballbeam_apps.export_c.params_mlp import MLPSpec, mlp_definitions, residual_budget
from ballbeam_apps.files import atomic_write
from ballbeam_env.rollout import run_episode
from ballbeam_env.sensors import firmware as fwsensors
from controllers import make_controller
from controllers.c_library import CARD_FORMAT, CARD_NAME
from controllers.firmware import FirmwareParams
from controllers.firmware.avr import PI as FIRMWARE_PI
from controllers.ppo import LearnedController
from controllers.state_feedback import BenchStateFeedback

__all__ = ["TEMPLATES", "export_c", "params_header"]

TEMPLATES: tuple[str, ...] = (
    "Makefile",
    "controller.c",
    "controller.h",
    "ctl_clock.c",
    "ctl_clock.h",
    "ctl_lqr.c",
    "ctl_lqr.h",
    "ctl_mlp.c",
    "ctl_mlp.h",
    "ctl_real.h",
    "cycles.c",
    "firmware.c",
)
"""The files copied as they are from the package's ``templates/``."""


def _parts(
    ctrl: Any, over_budget: bool = False
) -> tuple[BenchStateFeedback | None, LearnedController | None]:
    if isinstance(ctrl, BenchStateFeedback):
        return ctrl, None
    if isinstance(ctrl, LearnedController):
        base = ctrl.base
        if base is not None and not isinstance(base, BenchStateFeedback):
            raise ValueError(
                f"export-c: a residual policy on {ctrl.layout.base!r} is not supported; its "
                "base must be one of the LQR state feedbacks (lqr_fast, lqr_bench)"
            )
        if base is not None and not over_budget:
            raise ValueError(
                f"export-c: policy {str(ctrl.path)!r} does not fit the ATmega328P: "
                f"{residual_budget(MLPSpec.from_policy(ctrl))} (or pass --over-budget for "
                "the host library and a firmware that does not fit)"
            )
        return base, ctrl
    raise ValueError(
        f"export-c: controller {getattr(ctrl, 'name', type(ctrl).__name__)!r} is not supported; "
        "allowed: the LQR state feedback (lqr_fast, lqr_bench, lqr) and plain PPO MLP "
        "policies (`ppo` or a policy file)"
    )


def firmware_definitions(env: Any) -> list[str]:
    """The firmware's numbers (firmware.c) and the servo's pulse path, from their sources."""
    plant = env.unwrapped
    servo = plant.servo.params
    fw = FirmwareParams()

    def table(rows: Any) -> str:
        text = ", ".join("{" + ", ".join(str(int(v)) for v in r) + "}" for r in rows)
        return "{" + text + "}"

    return [
        f"#define SERVO_LEVEL_US {c_number(servo.level_pulse_us)}",
        f"#define SERVO_US_PER_DEG {c_number(servo.us_per_deg)}",
        f"#define SERVO_TICK_US {c_number(servo.tick_us)}",
        f"#define SERVO_PULSE_RES {int(bool(servo.pulse_resolution))}",
        f"#define SERVO_DEADBAND_US {c_number(servo.deadband_us)}",
        f"#define FW_SERVO_OFFSET {int(round(servo.level_pulse_us / servo.tick_us))}",
        f"#define FW_COMMAND_LIMIT_DEG {c_number(math.degrees(plant.command_limit))}",
        f"#define FW_RANGE_LEVEL {{{', '.join(str(v) for v in fwsensors.RANGE_LEVEL_MM)}}}",
        f"#define FW_VOLT_LEVEL {table(fwsensors.VOLT_LEVEL_CODE)}",
        f"#define FW_MIN_RANGE {fwsensors.MIN_RANGE_MM}",
        f"#define FW_SET_RANGE {fwsensors.SET_RANGE_MM}",
        f"#define FW_MID_RANGE {fwsensors.MID_RANGE_MM}",
        f"#define FW_MAX_RANGE {fwsensors.MAX_RANGE_MM}",
        f"#define FW_VALID_LIMIT {fw.valid_limit}",
        f"#define FW_WAVE {fw.wave}",
        f"#define FW_TR_US {int(round(fw.reference_period * 1e6))}UL",
        f"#define FW_XR {fw.xr_mm / 1e3!r}f",
        f"#define FW_PEAK {fw.peak_mm / 1e3!r}f",
        f"#define FW_T {fw.sample_period!r}f",
        f"#define FW_PI {float(FIRMWARE_PI)!r}f",
    ]


def params_header(ctrl: Any, env: Any, over_budget: bool = False) -> tuple[str, dict[str, Any]]:
    """``ctl_params.h`` for ``ctrl`` built on ``env``, and what it holds (for the card)."""
    lqr, policy = _parts(ctrl, over_budget)
    macros = [
        f"#define CTL_OBS_DIM {int(env.unwrapped.observation_space.shape[0])}",
        *firmware_definitions(env),
    ]
    arrays: list[str] = []
    info: dict[str, Any] = {"parts": []}
    if lqr is not None:
        m, a = lqr_definitions(lqr, env)
        macros += m
        arrays += a
        info["parts"].append("lqr")
    else:
        macros += ["#define CTL_HAS_LQR 0", "#define LQR_CLOCK 0"]
    if policy is not None:
        m, a, mlp_info = mlp_definitions(policy)
        macros += m
        arrays += a
        info["parts"].append("mlp")
        info["mlp"] = mlp_info
    else:
        macros.append("#define CTL_HAS_MLP 0")
    host, avr = CLOCK_CAPACITY["host"], CLOCK_CAPACITY["avr"]
    names = ("CLK_MAX_HYP", "CLK_MAX_VERT", "CLK_MAX_KEPT")
    capacity = [
        "#if defined(__AVR__) || defined(CTL_AVR_CAPACITY)",
        *(f"#define {k} {v}" for k, v in zip(names, avr, strict=True)),
        "#define CLK_DEDUP 1",
        "#else",
        *(f"#define {k} {v}" for k, v in zip(names, host, strict=True)),
        "#define CLK_DEDUP 0",
        "#endif",
        f"#define CLK_DEDUP_U {c_number(CLOCK_DEDUP[0])}",
        f"#define CLK_DEDUP_P {c_number(CLOCK_DEDUP[1])}",
    ]
    if lqr is None or not lqr.clocks:
        capacity = [
            "#define CLK_MAX_HYP 1",
            "#define CLK_MAX_VERT 3",
            "#define CLK_MAX_KEPT 1",
            "#define CLK_DEDUP 0",
        ]
    info["clock_capacity"] = {"host": list(host), "avr": list(avr)}
    text = "\n".join(
        [
            "/* Written by `ballbeam export-c`: the controller's numbers. Do not edit. */",
            "#ifndef CTL_PARAMS_H",
            "#define CTL_PARAMS_H",
            '#include "ctl_real.h"',
            *macros,
            *capacity,
            *arrays,
            "#endif",
            "",
        ]
    )
    return text, info


def export_c(
    controller: str,
    out: str | Path,
    env_kwargs: dict[str, Any] | None = None,
    over_budget: bool = False,
) -> Path:
    """Write ``controller`` (a name or policy path) as C into ``out``; returns ``out``.

    Parameters
    ----------
    controller : str
        ``"lqr_fast"`` (or another LQR state feedback), or a name or file that
        :func:`~controllers.make_controller` builds into a plain PPO MLP policy (``"ppo"``,
        a policy ``.zip`` with its card).
    out : str or Path
        The folder to write (created; files of an earlier export are replaced).
    env_kwargs : dict, optional
        ``BallBeam-v0``'s keyword arguments the controller is built for (default: none, the
        UFPA bench with its sensor observation).
    over_budget : bool
        Write a residual policy (an LQR and a network) too, which does not fit the
        ATmega328P: for its host library (the firmware builds, but over the Uno's budgets).

    Raises
    ------
    ValueError
        For a controller the C port does not implement (the message says which part), and
        for a residual policy without ``over_budget`` (the message says what does not fit).
    """
    kwargs = dict(env_kwargs or {})
    env = gym.make("BallBeam-v0", **kwargs)
    try:
        ctrl = make_controller(controller, env)
        header, info = params_header(ctrl, env, over_budget)
    finally:
        env.close()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    templates = resources.files("ballbeam_apps.export_c") / "templates"
    for name in TEMPLATES:
        with resources.as_file(templates / name) as src:
            shutil.copyfile(src, out / name)
    _write(out / "ctl_params.h", header)
    _write(out / "cycles_obs.h", cycles_frames(controller, kwargs))
    card = {
        "format": CARD_FORMAT,
        "controller": controller,
        "env_id": "BallBeam-v0",
        "env_kwargs": kwargs,
        "obs_mode": "sensor",
        **info,
    }
    _write(out / CARD_NAME, json.dumps(card, indent=1) + "\n")
    return out


CYCLE_FRAMES = 150
"""Frames of the recorded episode that ``make cycles`` times (3 s of the square test from its
start, where the update clocks hold the most hypotheses)."""


class _Recorder:
    """A controller that records what it is given (the frames ``make cycles`` replays)."""

    def __init__(self, ctrl: Any) -> None:
        self.ctrl = ctrl
        self.obs: list[np.ndarray] = []
        self.x_ref: list[float] = []

    def reset(self) -> None:
        self.ctrl.reset()

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        self.obs.append(np.asarray(obs, dtype=np.float32).reshape(-1).copy())
        self.x_ref.append(float(info["x_ref"]))
        return self.ctrl.act(obs, info)


def cycles_frames(controller: str, env_kwargs: dict[str, Any], frames: int = CYCLE_FRAMES) -> str:
    """``cycles_obs.h``: the first ``frames`` observations and references of an episode of the
    Python controller on the square test (reset seed 0; if it loses the ball first, the next
    seed's episode continues the record), in flash, for the cycle count."""
    env = gym.make("BallBeam-v0", **{"reference": "square", **env_kwargs})
    try:
        recorder = _Recorder(make_controller(controller, env))
        seed = 0
        while len(recorder.obs) < frames:  # a controller that loses the ball: the next seed
            run_episode(env, recorder, seed=seed, steps=frames - len(recorder.obs))
            seed += 1
    finally:
        env.close()
    obs, x_ref = recorder.obs, recorder.x_ref
    return "\n".join(
        [
            "/* Written by `ballbeam export-c`: recorded frames for `make cycles`. */",
            '#include "ctl_real.h"',
            f"#define CYC_FRAMES {len(obs)}",
            c_array("CYC_OBS", np.asarray(obs, dtype=np.float32), "float"),
            c_array("CYC_XREF", np.asarray(x_ref, dtype=np.float32), "float"),
            "",
        ]
    )


def _write(path: Path, text: str) -> None:
    with atomic_write(path) as f:
        f.write(text)
