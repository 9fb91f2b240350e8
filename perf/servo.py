"""Cost of the GS-5515MG servo model per physics step, against raw ``mj_step``.

Run: ``python perf/servo.py [--seconds S]``. For the same model and the same
command sequence (one command per 20 ms frame), it times

* raw: the servo's gains in the model, callbacks suspended, ``ctrl`` written once per frame;
* servo: the full ServoModel (frame hold, resolution, dead band, slew in the control callback).

Two command sequences: holding level, and a 15° sine that keeps the servo slewing. It prints
µs per physics step and the overhead. A measurement, not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import mujoco

from ballbeam_env.callbacks import callbacks_suspended
from ballbeam_env.physics import BallBeamPhysics
from ballbeam_env.servo import ServoModel

Command = Callable[[int], float]


def _run(physics: BallBeamPhysics, frames: int, command: Command, raw: bool) -> float:
    """Best of 5, µs per physics step."""
    servo = physics.servo
    model, data = physics.model, physics.data
    skip = physics.params.frame_skip
    actuator = model.actuator("servo").id
    best = math.inf
    for _ in range(5):
        physics.reset()
        servo.reset(ball_x=0.1)
        physics.place_ball(0.1)
        start = time.perf_counter()
        for k in range(frames):
            if raw:
                data.ctrl[actuator] = command(k)
            else:
                servo.command_angle(command(k))
            mujoco.mj_step(model, data, nstep=skip)
        best = min(best, (time.perf_counter() - start) / (frames * skip))
    return best * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated time per run")
    args = parser.parse_args()
    physics = BallBeamPhysics()
    ServoModel(physics)
    frames = round(args.seconds / physics.params.control_period)
    commands: dict[str, Command] = {
        "holding level": lambda k: 0.0,
        "15° sine, slewing": lambda k: math.radians(15.0) * math.sin(k / 5.0),
    }
    print(f"timestep {physics.timestep * 1e3:g} ms, {frames} frames per run, best of 5")
    print(f"{'commands':<22}{'raw µs/step':>14}{'servo µs/step':>15}{'overhead':>10}")
    for name, command in commands.items():
        with callbacks_suspended():
            raw_us = _run(physics, frames, command, raw=True)
        servo_us = _run(physics, frames, command, raw=False)
        print(f"{name:<22}{raw_us:>14.2f}{servo_us:>15.2f}{servo_us / raw_us - 1:>+10.0%}")


if __name__ == "__main__":
    main()
