"""``BallBeam-v0`` and ``BallBeamQuanser-v0``: the benches as Gymnasium MuJoCo environments.

The task layer: it joins :class:`~ballbeam_env.physics.BallBeamPhysics` (the plant),
:class:`~ballbeam_env.servo.ServoModel` (the GS-5515MG) and
:class:`~ballbeam_env.sensors.SensorPair` (two Sharp IR sensors and the Arduino's ADC) and adds
references, rewards, episode ends and domain randomisation. Physics knows nothing of these.
One class serves every bench: the preset (``"ufpa"``, ``"quanser"``) names the servo and sensor
fitted to it (the Quanser BB01 of Nascimento (2021): :class:`~ballbeam_env.srv02.SRV02Model` and
:class:`~ballbeam_env.track_sensor.TrackSensor`), its timing and its travel.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces, utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from ballbeam_env.bench_file import BenchFile, resolve_bench
from ballbeam_env.callbacks import check_installed
from ballbeam_env.checks import choice, flag, mapping, positive_int, real, real_array
from ballbeam_env.env_frame import CompiledFrame
from ballbeam_env.env_observe import Observations
from ballbeam_env.env_result import StepResults
from ballbeam_env.params import bench_params
from ballbeam_env.physics import BallBeamPhysics, asset_path
from ballbeam_env.randomization import Randomization, draw_plant, sensor_unit_info
from ballbeam_env.references import REFERENCE_NAMES, Reference, make_reference
from ballbeam_env.rewards import RewardWeights, reward, tolerance
from ballbeam_env.sensors import SensorPair, SensorParams
from ballbeam_env.servo import ServoModel, ServoParams
from ballbeam_env.srv02 import SRV02Model, SRV02Params
from ballbeam_env.track_sensor import TrackSensor, TrackSensorParams

__all__ = ["BallBeamEnv", "RewardWeights", "Randomization", "tolerance"]

# The UFPA bench's choices; every bench allows its own (BenchParams.servo_model, .sensor_model)
# and "ideal".
SERVO_CHOICES = ("gs5515mg", "ideal")
SENSOR_CHOICES = ("sharp", "ideal")
OBS_MODES = ("sensor", "adc", "state")
_ACTION = "a real number in [-1, 1], or an array of shape (1,) of one (int or float)"
# Observation "sensor": index of each entry (documented in the class docstring).
SENSOR_OBS_FIELDS = (
    "range_left",
    "range_right",
    "x_fused",
    "reading_valid",
    "x_ref",
    "last_action",
)
# Observation "sensor" of the BB01 (the track and the SRV02's encoder, as the DAQ reads them).
TRACK_OBS_FIELDS = ("x_track", "theta_encoder", "x_ref", "last_action")
# The servo and sensor models a bench can be fitted with (BenchParams.servo_model and
# .sensor_model name them), with their parameter classes.
_SERVO_MODELS: dict[str, tuple[type, type]] = {
    "gs5515mg": (ServoModel, ServoParams),
    "srv02": (SRV02Model, SRV02Params),
}
_SENSOR_MODELS: dict[str, tuple[type, type]] = {
    "sharp": (SensorPair, SensorParams),
    "track": (TrackSensor, TrackSensorParams),
}


class BallBeamEnv(StepResults, Observations, MujocoEnv, utils.EzPickle):
    r"""The UFPA ball & beam bench: keep a steel ball on a reference with a hobby servo.

    ## Description

    A 30 mm steel ball rolls on the two edges of a 600 mm aluminium U-channel hinged at its centre
    (the UFPA bench of Côrte Real (2021)). A GS-5515MG servo tilts the beam within a ±20° stop; two
    Sharp GP2Y0A21YK0F IR sensors at the ends measure the ball, read by an Arduino's ADC. The task
    is to make the ball follow a reference ``x_ref(t)``. Physics runs at 2 ms; the agent acts once
    per 20 ms PWM frame, like the bench's firmware. The servo's flaws (frame hold, 0.5 µs pulse
    resolution, 8 µs dead band, 214 °/s slew, ±1.7° gear backlash, 4 °/m droop) and the sensors'
    flaws (39.4/37.5 ms sample-and-hold, one period of latency, LED spikes, 19.5 mV steps,
    cross-talk, fold-back below 65 mm) are all simulated; ``servo="ideal"`` and ``sensor="ideal"``
    remove them.

    ``BallBeamQuanser-v0`` (``preset="quanser"``) is the Quanser BB01 of Nascimento (2021): a 25.4
    mm steel ball on the two-rod track of a 425.5 mm beam pivoted at its −x end, lifted at the +x
    end by a link from the arm (d = 25.4 mm) of an SRV02 servo — a closed kinematic chain, so the
    beam angle α follows the servo angle θ through the linkage (≈ (d/L) θ, ±2.8° at ±56°). The SRV02
    (``servo="srv02"``) is a DC motor under a PD position loop, its ±10 V drive the speed and torque
    limit; the track (``sensor="track"``) is a potentiometer read by a 12-bit ADC, with the SRV02's
    4096-count encoder beside it. It samples and acts at 500 Hz like a QuaRC controller, with no
    sampling-to-command delay (physics at 2 ms, one step per action).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``:

    | Num | Action                                         | Min | Max | Unit                   |
    |-----|------------------------------------------------|-----|-----|------------------------|
    | 0   | commanded beam angle θ_cmd as a fraction of 20° | -1  | 1   | θ_cmd = 20° · a (rad)  |

    The action of a step drives the servo during that step's 20 ms frame (pulse
    ``1860 µs + 10 µs/° · θ_cmd``, in 0.5 µs ticks as the firmware writes OCR1A). Out-of-range
    actions are clipped to [-1, 1] and counted in ``info["action_clipped"]``; NaN or infinite
    actions raise ``ValueError``, and so does anything but real numbers (a Python or NumPy int
    or float, a list or array of one; not a bool, string, complex number, None or object).

    ``BallBeamQuanser-v0``: the same box, the SRV02's commanded angle θ_cmd = 56° · a (rad,
    + lowers the beam's +x end; Quanser's ±56° travel), held for the 2 ms sample.

    ## Observation Space

    ``obs_mode="sensor"`` (default), ``Box(float32, (6,))`` — what the bench's Arduino has
    before its controller runs:

    | Num | Observation                                            | Min  | Max  | Unit |
    |-----|--------------------------------------------------------|------|------|------|
    | 0   | left sensor's distance, mode filter + firmware mapping | 0    | 0.61 | m    |
    | 1   | right sensor's distance, same                          | 0    | 0.61 | m    |
    | 2   | fused ball position (firmware handover; 0 if invalid)  | -0.3 | 0.3  | m    |
    | 3   | reading valid (1) or not (0): firmware validity logic  | 0    | 1    | —    |
    | 4   | reference x_ref at the time the action will act       | -0.3 | 0.3  | m    |
    | 5   | the previous action                                    | -1   | 1    | —    |

    With the Sharp sensors, distances lie in 0.065–0.32 m (the firmware's mapping clamps);
    with ``sensor="ideal"`` they are the true distances and x_fused the true x.
    **These readings are delayed and sampled**: each sensor updates every 39.4 / 37.5 ms and
    outputs what it measured one period earlier, and the windows are sampled at the start of
    the frame just simulated, so a policy needs memory (a frame stack or a recurrent policy),
    as the bench's estimator and predictor provide.

    ``obs_mode="adc"``: ``Box(0, 255, (2, 36), uint8)``, the raw ADC windows of the cycle (left
    row, right row; ADCH codes, 19.53 mV each), as ``SensorPair.adc_windows``. Its 2-D shape draws
    stable-baselines3's ``check_env`` shape warning (a non-image 2-D Box); flatten it for MLP
    policies.

    ``obs_mode="state"``: ``Box(float32, (5,))``, the true state now, with no delay: for the
    state feedback of Nascimento (2021) and debugging (θ is the beam angle: Nascimento's α on
    the BB01):

    | Num | Observation                                            | Min  | Max  | Unit  |
    |-----|--------------------------------------------------------|------|------|-------|
    | 0   | ball position x                                        | -inf | inf  | m     |
    | 1   | ball velocity ẋ                                        | -inf | inf  | m/s   |
    | 2   | beam angle θ                                           | -inf | inf  | rad   |
    | 3   | beam rate θ̇                                            | -inf | inf  | rad/s |
    | 4   | reference x_ref at the time the action will act       | -inf | inf  | m     |

    ``BallBeamQuanser-v0``, ``obs_mode="sensor"`` (default), ``Box(float32, (4,))`` — what the
    DAQ holds when the controller runs, sampled at the end of the step just simulated (the
    instant the action will act):

    | Num | Observation                                            | Min    | Max   | Unit |
    |-----|--------------------------------------------------------|--------|-------|------|
    | 0   | ball position from the track: 12-bit code, calibration | -0.4255 | 0.4255 | m  |
    | 1   | servo angle θ from the SRV02 encoder (4096 counts/rev) | -π/2   | π/2   | rad  |
    | 2   | reference x_ref at the time the action will act       | -0.3   | 0.3   | m    |
    | 3   | the previous action                                    | -1     | 1     | —    |

    The track reads the whole beam (±0.4255 m is the ADC's range through the calibration); its
    noise (3 mV ≈ 0.13 mm RMS) and 0.21 mm codes are there, no delay. With ``sensor="ideal"``
    entries 0–1 are the true x and θ. ``obs_mode="adc"``: ``Box(int32, (2,))``, the raw DAQ
    inputs ``(track code 0–4095, encoder count ±2048)`` (with ``sensor="ideal"`` the
    noise-free code). ``obs_mode="state"`` as above.

    ## Rewards

    ``reward = tracking + tilt + smooth`` per step (dm_control style), each part in ``info``:

    | Part       | ``info`` key      | Formula                          | Range      | Unit |
    |------------|-------------------|----------------------------------|------------|------|
    | tracking   | `reward_tracking` | 0.8 · tolerance(x − x_ref)       | 0 – 0.8    | —    |
    | tilt       | `reward_tilt`     | 0.1 · (1 − a²)                   | 0 – 0.1    | —    |
    | smooth     | `reward_smooth`   | 0.1 · (1 − (Δa/2)²)              | 0 – 0.1    | —    |
    | total      | (the reward)      | sum of the three                 | 0 – 1      | —    |

    ``tolerance`` is 1 within 5 mm of x_ref (x, x_ref in m) and falls to 0.1 at 105 mm off; a
    is the action in [−1, 1] and Δa its change since the previous step. A 1500-step episode
    scores at most 1500 (a 15000-step BB01 episode 15000). The weights: :class:`RewardWeights`.

    ## Starting State

    The ball at rest at a uniform random position within ±``reset_noise_scale`` (0.15 m), the
    servo settled at level under its load (backlash and droop on the ball's side), fresh sensor
    phases. ``reset`` simulates the first frame (servo at level) and returns its windows.
    ``BallBeamQuanser-v0``: within ±0.12 m, the SRV02 drooping under the beam and ball, fresh
    track noise; ``reset`` simulates the first 2 ms sample and returns what the DAQ reads after
    it.

    ## Episode End

    - Termination: the ball leaves the sensed travel (|x| > 225 mm, ``info["termination"] =
      "ball_left_sensed_travel"``) or leaves the beam (``"ball_left_beam"``).
    - Truncation: the time limit of the registration (1500 steps, 30 s), or a MuJoCo warning
      (``info["truncation"] = "physics_warning"``: the state is not trusted any further).
    - ``BallBeamQuanser-v0``: the sensed travel is |x| ≤ 0.18 m (the end stops hold the ball
      at 0.187 m); the time limit is 15000 steps, 30 s.

    ## Arguments

    ``gymnasium.make("BallBeam-v0", ...)``:

    | Parameter           | Default          | Description                                     |
    |---------------------|------------------|-------------------------------------------------|
    | `servo`             | the preset's     | `"gs5515mg"` (all flaws) or `"ideal"`;          |
    |                     |                  | BB01: `"srv02"` or `"ideal"` (stiffer loop)     |
    | `sensor`            | the preset's     | `"sharp"` (all flaws) or `"ideal"` (true x);    |
    |                     |                  | BB01: `"track"` or `"ideal"`                    |
    | `obs_mode`          | `"sensor"`       | `"sensor"`, `"adc"` or `"state"`                |
    | `reference`         | `"random_steps"` | a name (`REFERENCE_NAMES`) or a callable t → m  |
    | `reference_kwargs`  | `None`           | amplitude, period, offset, value, hold_min/max  |
    | `randomize`         | `False`          | per-episode domain randomisation                |
    | `render_mode`       | `None`           | `None`, `"rgb_array"` (offscreen) or `"human"`  |
    | `reset_noise_scale` | the preset's     | m, initial ball position half-range (0.15/0.12) |
    | `width`, `height`   | `640`, `480`     | rendered frame size, px                         |
    | `camera_name`       | `"front"`        | a camera of `assets/scene.xml`                  |
    | `servo_params`      | `None`           | `ServoParams` (BB01 `SRV02Params`), over `servo` |
    | `sensor_params`     | `None`           | `SensorParams` (BB01 `TrackSensorParams`)       |
    | `reward_weights`    | `None`           | a `RewardWeights`                               |
    | `randomization`     | `None`           | a `Randomization` (ranges for `randomize=True`) |
    | `preset`            | `"ufpa"`         | `"ufpa"` or `"quanser"` (`params.PRESETS`)      |
    | `bench`             | `None`           | a bench file (`ballbeam fit`), over the params  |

    References default to the UFPA bench's amplitudes scaled to the preset's sensed travel
    (BB01: × 0.18/0.225 = 0.8, e.g. ``random_steps`` within ±0.14 m, ``sine`` 0.16 m).

    ## Version History

    A change of a registered environment's behaviour registers a new version (``-v1``, ...) and
    keeps the old id registered with its old behaviour, as Gymnasium does.

    - v0: the current behaviour. ``BallBeam-v0``: the UFPA bench of Côrte Real (2021) (GS-5515MG
      servo, Sharp GP2Y0A21YK0F pair, the firmware's 20 ms frame); with ``randomize=True`` the
      firmware is recalibrated for the drawn sensor units (``Randomization.recalibrate_sensors``,
      default True; False keeps the listing's table). ``BallBeamQuanser-v0``: the Quanser BB01
      of Nascimento (2021) (SRV02 servo through the linkage, resistive track, 500 Hz), the same
      class with ``preset="quanser"``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        servo: str | None = None,
        sensor: str | None = None,
        obs_mode: str = "sensor",
        reference: str | Callable[[float], float] | Reference = "random_steps",
        reference_kwargs: dict | None = None,
        randomize: bool = False,
        render_mode: str | None = None,
        reset_noise_scale: float | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str = "front",
        servo_params: ServoParams | SRV02Params | None = None,
        sensor_params: SensorParams | TrackSensorParams | None = None,
        reward_weights: RewardWeights | None = None,
        randomization: Randomization | None = None,
        preset: str = "ufpa",
        bench: str | os.PathLike[str] | BenchFile | None = None,
    ) -> None:
        utils.EzPickle.__init__(
            self,
            servo,
            sensor,
            obs_mode,
            reference,
            reference_kwargs,
            randomize,
            render_mode,
            reset_noise_scale,
            width,
            height,
            camera_name,
            servo_params,
            sensor_params,
            reward_weights,
            randomization,
            preset,
            bench,
        )
        servo_params, sensor_params, rolling = resolve_bench(
            bench, servo_params, sensor_params, bench_params(preset).rolling_resistance, preset
        )
        bench = bench_params(preset)
        # The bench's own servo and sensor are the defaults, "ideal" beside each.
        servo = bench.servo_model if servo is None else servo
        sensor = bench.sensor_model if sensor is None else sensor
        choice("servo", servo, (bench.servo_model, "ideal"))
        choice("sensor", sensor, (bench.sensor_model, "ideal"))
        choice("obs_mode", obs_mode, OBS_MODES)
        if render_mode is not None:  # choice() matches strings only against strings
            choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        if render_mode == "human":  # a window needs a display: refused here, not at render
            from ballbeam_env.rendering.viewer import check_display

            check_display()
        flag("randomize", randomize)
        positive_int("width", width, "(pixels)")
        positive_int("height", height, "(pixels)")
        if render_mode is not None:  # the GL's largest buffer: refused here, not at render
            from ballbeam_env.rendering.gl import check_frame_size

            check_frame_size(int(width), int(height))
        reference_kwargs = mapping("reference_kwargs", reference_kwargs) or None
        servo_cls, servo_params_cls = _SERVO_MODELS[bench.servo_model]
        sensor_cls, sensor_params_cls = _SENSOR_MODELS[bench.sensor_model]
        _typed("servo_params", servo_params, servo_params_cls)
        _typed("sensor_params", sensor_params, sensor_params_cls)
        _typed("reward_weights", reward_weights, RewardWeights)
        _typed("randomization", randomization, Randomization)

        self.physics = BallBeamPhysics(preset)
        if reset_noise_scale is None:
            reset_noise_scale = bench.reset_range
        what = f"a distance in metres within 0..{bench.sensed_travel} (the sensed travel)"
        noise = real("reset_noise_scale", reset_noise_scale, what)
        if not (math.isfinite(noise) and 0.0 <= noise <= bench.sensed_travel):
            raise ValueError(f"reset_noise_scale={reset_noise_scale!r} must be {what}")
        cameras = [self.physics.model.camera(i).name for i in range(self.physics.model.ncam)]
        choice("camera_name", camera_name, tuple(cameras))

        self.servo_kind, self.sensor_kind, self.obs_mode = servo, sensor, obs_mode
        reference_kwargs = _scaled_reference_kwargs(reference, reference_kwargs, bench)
        self.reference = make_reference(reference, reference_kwargs, travel=bench.sensed_travel)
        self.randomize = bool(randomize)
        self.reset_noise_scale = noise
        self.reward_weights = reward_weights or RewardWeights()
        self.randomization = randomization or Randomization()
        if servo_params is None:
            servo_params = servo_params_cls.ideal() if servo == "ideal" else servo_params_cls()
        self.nominal_servo_params = servo_params
        self.randomization.check_servo(servo_params)
        self.servo = servo_cls(self.physics, servo_params)
        self.sensors = sensor_cls(sensor_params, seed=0, bench=bench)
        self.nominal_ball_mass = float(self.physics.model.body("ball").mass[0])
        self.nominal_ball_inertia = self.physics.model.body("ball").inertia.copy()
        self.rolling_resistance = rolling
        # The action's full scale: ±20° on the UFPA bench, the SRV02's ±56° on the BB01.
        self.command_limit = bench.command_limit
        self._ball_body = self.physics.model.body("ball").id
        self._marker_site = self.physics.model.site("reference_marker").id
        # The UFPA firmware samples at the start of a frame for the next frame's pulse (1);
        # the BB01's QuaRC loop samples and writes at the same instant (0).
        if bench.sensing_delay_frames not in (0, 1):
            raise ValueError(f"sensing_delay_frames={bench.sensing_delay_frames}: allowed 0, 1")
        self._sense_first = bench.sensing_delay_frames == 1
        self._track = bench.sensor_model == "track"
        if not self._track:  # the Sharp pair's ADC windows, rewritten every step (see _sample)
            self._windows = np.empty((2, self.sensors.params.samples_per_window), np.uint8)
        self.sensor_obs_fields = TRACK_OBS_FIELDS if self._track else SENSOR_OBS_FIELDS
        # MujocoEnv checks render_fps against 1/dt: the BB01 steps at 500 Hz.
        fps = round(1.0 / (bench.frame_skip * bench.timestep))
        if fps != self.metadata["render_fps"]:
            self.metadata = {**type(self).metadata, "render_fps": fps}

        MujocoEnv.__init__(
            self,
            asset_path(bench.model_file),
            bench.frame_skip,
            observation_space=self._make_observation_space(),
            render_mode=render_mode,
            width=int(width),
            height=int(height),
            camera_name=camera_name,
        )
        if render_mode == "human":  # MuJoCo's viewer, in place of Gymnasium's (viewer.py)
            from ballbeam_env.rendering.viewer import HumanViewer

            self.mujoco_renderer = HumanViewer(self)
        self._last_action = 0.0
        self._action_clipped = 0
        self._x_ref = 0.0
        self._obs_raw: np.ndarray | float | tuple[float, float] | None = None
        # The frame's scalar work compiled (frame_kernel) where the bench allows it.
        self._compiled = CompiledFrame(self) if CompiledFrame.applies(self) else None
        self._randomization_info: dict[str, float] = {}

    # --- MujocoEnv hooks -----------------------------------------------------------------------
    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        # The physics compiled the model already (with callbacks suspended); share it.
        model = self.physics.model
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, self.physics.data

    def _set_action_space(self) -> spaces.Box:
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        return self.action_space

    def _make_observation_space(self) -> spaces.Space:
        if self._track and self.obs_mode == "adc":
            half_turn = self.servo.params.encoder_counts_per_rev // 2
            return spaces.Box(
                low=np.array([0, -half_turn], dtype=np.int32),
                high=np.array([self.sensors.params.codes - 1, half_turn], dtype=np.int32),
                dtype=np.int32,
            )
        if self._track and self.obs_mode == "sensor":
            span = self.sensors.position_range
            low = np.array([-span, -0.5 * math.pi, -0.3, -1.0], dtype=np.float32)
            high = np.array([span, 0.5 * math.pi, 0.3, 1.0], dtype=np.float32)
            return spaces.Box(low, high, dtype=np.float32)
        if self.obs_mode == "adc":
            return spaces.Box(
                0, 255, shape=(2, self.sensors.params.samples_per_window), dtype=np.uint8
            )
        if self.obs_mode == "state":
            return spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float32)
        span = 2.0 * self.physics.params.sensor_face_x  # a true distance never exceeds this
        low = np.array([0.0, 0.0, -0.3, 0.0, -0.3, -1.0], dtype=np.float32)
        high = np.array([span, span, 0.3, 1.0, 0.3, 1.0], dtype=np.float32)
        return spaces.Box(low, high, dtype=np.float32)

    # --- episode -------------------------------------------------------------------------------
    def reset_model(self) -> np.ndarray:
        check_installed()  # as in step(): the reset simulates the first frame
        rng = self.np_random
        physics = self.physics
        physics.reset()
        self._randomization_info = self._randomize(rng) if self.randomize else {}
        x0 = float(rng.uniform(-self.reset_noise_scale, self.reset_noise_scale))
        self.servo.reset(ball_x=x0)
        physics.place_ball(x0)
        randomize_sensors = self.randomize and self.randomization.sensors
        self.sensors.reset(seed=int(rng.integers(2**63)), randomize=randomize_sensors)
        if randomize_sensors:
            self._randomization_info.update(
                sensor_unit_info(
                    self.sensors.unit_params,
                    track=self._track,
                    recalibrate=not self._track and self.sensors.recalibrate,
                )
            )
        self.reference.reset(np.random.default_rng(int(rng.integers(2**63))))
        self._last_action = 0.0
        self._theta_cmd = 0.0  # the servo starts the episode commanded level
        self._action_clipped = 0
        # The first frame: sampled at t = 0 with the servo at level, then simulated (the
        # BB01: simulated, then sampled).
        obs_raw = self._sample() if self._sense_first else None
        self._simulate_frame()
        if not self._sense_first:
            obs_raw = self._sample()
        self._x_ref = self.reference(physics.time)
        obs, self._last_readings = self._observe(obs_raw)
        return obs

    def _get_reset_info(self) -> dict[str, Any]:
        info = self._step_info()
        info["randomization"] = dict(self._randomization_info)
        return info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        check_installed()  # user code may have replaced MuJoCo's control callback: put it back
        value = self.checked_action(action)
        compiled = self._compiled
        if compiled is not None and compiled.whole:  # the whole frame in one compiled call
            obs, t, self._x_ref, out = compiled.step(value, self._last_action)
            return self._compiled_result(obs, t, self._x_ref, value, out)
        value = self._begin_frame(value)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        return self._end_frame(value)

    def checked_action(self, action: object) -> float:
        """The action as a float in [-1, 1] (clipped and counted); ValueError for a bad one."""
        if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":
            value = float(action[0])  # the common case, fast (float32 widens exactly)
            if math.isfinite(value):
                return self._clip(value)
        a = real_array("action", action, _ACTION)
        if a.shape not in ((1,), ()):
            raise ValueError(f"action has shape {a.shape}; expected (1,) (or a scalar)")
        value = float(a.reshape(-1)[0])
        if not math.isfinite(value):
            full_scale = f"±{math.degrees(self.command_limit):g}°"
            raise ValueError(
                f"action={value!r} must be finite (a fraction of {full_scale} in [-1, 1])"
            )
        return self._clip(value)

    def _clip(self, value: float) -> float:
        """A finite action clipped to [-1, 1], counted in ``info["action_clipped"]``."""
        if not -1.0 <= value <= 1.0:
            self._action_clipped += 1
            value = min(max(value, -1.0), 1.0)
        return value

    # A step is _begin_frame (sample, command, forces), the frame's physics (mj_step of
    # frame_skip substeps, which ballbeam_env.vector runs from worker threads: the servo's
    # state is in the data) and _end_frame (observe, reward, episode ends).
    def _begin_frame(self, value: float) -> float:
        """Before the frame's physics: the UFPA bench samples its windows at the start of the
        frame, the servo is commanded, the rolling resistance set. ``value``: a checked action."""
        if self._compiled is not None:  # the same, compiled (sampling commutes with the rest)
            self._obs_raw = self._compiled.begin(value)
            return value
        # The UFPA bench: the windows at the start of this frame; the BB01: the DAQ at its end.
        self._obs_raw = self._sample() if self._sense_first else None
        self.servo.command_angle(value * self.command_limit)
        self._apply_forces()
        return value

    def _end_frame(self, value: float) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """After the frame's physics: observation, reward, episode ends, info."""
        if self._compiled is not None:
            return self._end_compiled_frame(value)
        physics = self.physics
        obs_raw = self._obs_raw if self._sense_first else self._sample()
        self._obs_raw = None
        t = physics.time
        self._x_ref = self.reference(t)
        x, theta = physics.ball_position(), physics.beam_angle()
        on_beam, warned = physics.ball_on_beam(), physics.has_warnings()
        obs, self._last_readings = self._observe(obs_raw, last_action=value)
        reward, reward_info = self._get_rew(value, x)
        self._last_action = value
        self._theta_cmd = value * self.command_limit

        info = self._step_info(x, t, theta)
        info.update(reward_info)
        terminated, truncated = self._episode_end(info, x, on_beam, warned)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _apply_forces(self) -> None:
        # Rolling resistance: a force against the ball's motion along the beam, refreshed once
        # per frame (it changes the ball's speed by < 1e-3 m/s within a frame).
        if self.rolling_resistance > 0.0:
            self.physics.apply_rolling_resistance(self.rolling_resistance)

    def _simulate_frame(self) -> None:
        self._apply_forces()
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)

    # --- reward --------------------------------------------------------------------------------
    def _get_rew(self, action: float, x: float) -> tuple[float, dict[str, float]]:
        return reward(self.reward_weights, x - self._x_ref, action, self._last_action)

    def _step_info(
        self, x: float | None = None, t: float | None = None, theta: float | None = None
    ) -> dict[str, Any]:
        physics = self.physics
        info: dict[str, Any] = {
            "t": physics.time if t is None else t,
            "x": physics.ball_position() if x is None else x,
            "x_ref": self._x_ref,
            "theta": physics.beam_angle() if theta is None else theta,
            "theta_cmd": getattr(self, "_theta_cmd", 0.0),
            "action_clipped": self._action_clipped,
        }
        if physics.linkage is not None:
            info["servo_angle"] = physics.horn_angle()  # Nascimento's θ; "theta" is the beam's α
        info.update(getattr(self, "_last_readings", {}))
        if self.sensor_kind != "ideal" and not self._track:
            self._add_sensor_faults(info)
        return info

    def _add_sensor_faults(self, info: dict[str, Any]) -> None:
        """``info["sensor_faults"]``: the Sharp pair's faults in force, if any."""
        faults = self.sensors.faults
        if faults[0] is not None or faults[1] is not None:
            info["sensor_faults"] = {
                name: fault.kind
                for name, fault in zip(("left", "right"), faults, strict=True)
                if fault is not None
            }

    # --- domain randomisation ------------------------------------------------------------------
    def _randomize(self, rng: np.random.Generator) -> dict[str, float]:
        r = self.randomization
        if not self._track:  # the table the sensors' reset (after this) gives the firmware
            self.sensors.recalibrate = bool(r.recalibrate_sensors)
        self.rolling_resistance, params, info = draw_plant(
            r,
            rng,
            self.model,
            self._ball_body,
            self.nominal_ball_mass,
            self.nominal_ball_inertia,
            self.nominal_servo_params,
        )
        self.servo.set_params(params)  # also recomputes the model's derived constants
        return info

    # --- faults -------------------------------------------------------------------------------
    def inject_sensor_fault(
        self, sensor: str, kind: str | None, distance_mm: float | None = None
    ) -> None:
        """Make one of the UFPA bench's sensor pathologies happen now (until the next reset).

        Parameters
        ----------
        sensor : {"left", "right"}
        kind : {"stuck", "obstructed"} or None
            ``"stuck"``: the sensor stops updating (its output freezes); ``"obstructed"``: an
            object ``distance_mm`` from its face hides the ball (close to both sensors it
            conflicts with the other reading); None clears it. A ball in a sensor's blind zone
            needs no fault: put it beyond the sensed travel. ``info["sensor_faults"]`` names
            the faults in force; ``info["reading_valid"]`` and ``info["reading_status"]`` show
            how the firmware's validity logic judges the readings.

        Raises
        ------
        ValueError
            For an unknown sensor or kind, or with ``sensor="ideal"`` (no sensors to fault).
        """
        choice("sensor", sensor, ("left", "right"))
        if self._track:
            raise ValueError("inject_sensor_fault: the BB01's track sensor has no modelled faults")
        if self.sensor_kind == "ideal":
            raise ValueError("inject_sensor_fault needs sensor='sharp' (the ideal sensor has none)")
        index = 0 if sensor == "left" else 1
        self.sensors.set_fault(index, kind, since_s=self.physics.time, distance_mm=distance_mm)

    def close(self) -> None:
        """Close the renderer and switch the servo off (see ``ServoModel.close``)."""
        self.servo.close()
        super().close()

    # --- rendering -----------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        # The reference marker rides on the beam at x_ref.
        self.model.site_pos[self._marker_site, 0] = self._x_ref
        return super().render()


def _scaled_reference_kwargs(
    reference: object, reference_kwargs: dict | None, bench: object
) -> dict | None:
    """The named references' default amplitudes are the UFPA bench's: scale them to this
    bench's sensed travel (the BB01's 0.18 m: × 0.8) unless the caller gave an amplitude."""
    scale = bench.sensed_travel / bench_params("ufpa").sensed_travel
    if scale == 1.0 or not isinstance(reference, str) or reference not in REFERENCE_NAMES:
        return reference_kwargs
    kwargs = dict(reference_kwargs or {})
    default = make_reference(reference).describe().get("amplitude")
    if default is not None and "amplitude" not in kwargs:
        kwargs["amplitude"] = float(default) * scale
    return kwargs


def _typed(name: str, value: object, cls: type) -> None:
    if value is not None and not isinstance(value, cls):
        raise ValueError(f"{name}={value!r} must be None or a {cls.__name__}")
