"""``BallBeam-v0`` and ``BallBeamQuanser-v0``: the benches as Gymnasium MuJoCo environments.

The task layer: it joins :class:`~ballbeam_env.physics.BallBeamPhysics` (the plant),
:class:`~ballbeam_env.servo.ServoModel` (the GS-5515MG) and
:class:`~ballbeam_env.sensors.SensorPair` (two Sharp IR sensors and the Arduino's ADC) and adds
references, rewards, episode ends and domain randomisation. Physics knows nothing of these.
One class serves every bench: the preset (``"ufpa"``, ``"quanser"``) names the servo and sensor
fitted to it (seed 2's BB01: :class:`~ballbeam_env.srv02.SRV02Model` and
:class:`~ballbeam_env.track_sensor.TrackSensor`), its timing and its travel.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces, utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from ballbeam_env.params import bench_params
from ballbeam_env.physics import BallBeamPhysics, asset_path
from ballbeam_env.references import REFERENCE_NAMES, Reference, make_reference
from ballbeam_env.sensor_kernel import STATUS_NAMES, read_windows
from ballbeam_env.sensors import SensorPair, SensorParams
from ballbeam_env.servo import ServoModel, ServoParams
from ballbeam_env.srv02 import SRV02Model, SRV02Params
from ballbeam_env.track_sensor import TrackSensor, TrackSensorParams

__all__ = ["BallBeamEnv", "RewardWeights", "Randomization", "tolerance"]

# Seed 1 bench's choices; every bench allows its own (BenchParams.servo_model, .sensor_model)
# and "ideal".
SERVO_CHOICES = ("gs5515mg", "ideal")
SENSOR_CHOICES = ("sharp", "ideal")
OBS_MODES = ("sensor", "adc", "state")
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


def tolerance(x: float, bound: float, margin: float, value_at_margin: float = 0.1) -> float:
    """1 for |x| ≤ bound, then a Gaussian fall to ``value_at_margin`` at ``bound + margin``.

    dm_control's ``rewards.tolerance`` with the Gaussian sigmoid, for a scalar.
    """
    d = abs(x) - bound
    if d <= 0.0:
        return 1.0
    scale = math.sqrt(-2.0 * math.log(value_at_margin))
    return math.exp(-0.5 * (d * scale / margin) ** 2)


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights and widths of the reward's three parts; the weights sum to 1, so reward ∈ [0, 1].

    ``tracking``: :func:`tolerance` of |x − x_ref| (1 within ``tracking_bound``, 0.1 at
    ``tracking_bound + tracking_margin``); ``tilt``: 1 − (θ_cmd/θ_max)², small for a level beam;
    ``smooth``: 1 − (Δa/2)², small for steady commands (a the action in [−1, 1]).
    """

    tracking: float = 0.8
    tilt: float = 0.1
    smooth: float = 0.1
    tracking_bound: float = 0.005
    """m: ±5 mm counts as on target (about one sensor code at mid-range)."""
    tracking_margin: float = 0.1
    """m: the tracking part falls to 0.1 at 105 mm off target."""

    def __post_init__(self) -> None:
        for name in ("tracking", "tilt", "smooth", "tracking_bound", "tracking_margin"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"RewardWeights.{name}={value!r} must be a finite number >= 0")
        if not math.isclose(self.tracking + self.tilt + self.smooth, 1.0, rel_tol=1e-9):
            raise ValueError("RewardWeights: tracking + tilt + smooth must equal 1")
        if self.tracking_margin == 0:
            raise ValueError("RewardWeights.tracking_margin must be > 0")


@dataclasses.dataclass(frozen=True)
class Randomization:
    """Per-episode domain randomisation ranges (``randomize=True``), uniform draws.

    Only what the bench's numbers do not pin down: the seed measured one ball, one servo and
    two sensors once, with a ruler or from a datasheet.
    """

    ball_mass_fraction: float = 0.05
    """± fraction of the 110 g ball (its radius, hence K, is measured with a caliper: kept)."""
    rolling_resistance: tuple[float, float] = (0.0002, 0.003)
    """Rolling-resistance coefficient range (steel ball on aluminium edges; not measured)."""
    backlash_deg: tuple[float, float] = (1.2, 2.2)
    """Gear play range, ° (seed 1 measured 1.7° with a ruler)."""
    deadband_us: tuple[float, float] = (6.0, 10.0)
    """Dead band range, µs (datasheet 8 µs)."""
    speed_fraction: float = 0.15
    """± fraction of the 214 °/s no-load speed (supply voltage, wear)."""
    droop_deg_per_m: tuple[float, float] = (3.0, 5.0)
    """Droop range, °/m (seed 1's 4 °/m from a ruler at 320 mm)."""
    sensors: bool = True
    """Draw the sensors' gains, offsets and periods within the datasheet's spread (the BB01's
    track: gain and offset within ``TrackSensorParams``' spreads)."""
    recalibrate_sensors: bool = True
    """Seed 1's bench: True, a randomised bench is *recalibrated*: its firmware's ``voltLevel``
    table is the drawn units' own codes at the ``rangeLevel`` distances (seed 1's procedure,
    :func:`~ballbeam_env.sensors.calibrated_range_lut`), so only the table's own error
    (piecewise-linear zones, code steps) remains, as on the nominal bench. False: the firmware
    keeps seed 1's table for any units (a *miscalibrated* bench: with noise-free codes the
    fused position errs by up to ~50 mm within ±225 mm, against ≤ 5 mm recalibrated and
    2.5 mm on the nominal bench). Reported as ``info["randomization"]["recalibrate_sensors"]``.
    """
    srv02_efficiency_fraction: float = 0.10
    """BB01: ± fraction of the SRV02 motor's efficiency η_m, i.e. of its torque per volt (the
    unit-to-unit spread of a DC motor; Quanser's 0.69 is a nominal value)."""
    srv02_damping: tuple[float, float] = (0.010, 0.020)
    """BB01: range of the SRV02's viscous damping B_eq, N·m·s/rad (Quanser's nominal 0.015;
    bearings and gear mesh vary). The position loop keeps its nominal tuning."""


class BallBeamEnv(MujocoEnv, utils.EzPickle):
    r"""The UFPA ball & beam bench: keep a steel ball on a reference with a hobby servo.

    ## Description

    A 30 mm steel ball rolls on the two edges of a 600 mm aluminium U-channel hinged at its
    centre (seed 1, UFPA 2021). A GS-5515MG servo tilts the beam within a ±20° stop; two Sharp
    GP2Y0A21YK0F IR sensors at the ends measure the ball, read by an Arduino's ADC. The task is
    to make the ball follow a reference ``x_ref(t)``. Physics runs at 1 ms; the agent acts once
    per 20 ms PWM frame, like the bench's firmware. The servo's flaws (frame hold, 0.5 µs pulse
    resolution, 8 µs dead band, 214 °/s slew, ±1.7° gear backlash, 4 °/m droop) and the
    sensors' flaws (39.4/37.5 ms sample-and-hold, one period of latency, LED spikes, 19.5 mV
    steps, cross-talk, fold-back below 65 mm) are all simulated; ``servo="ideal"`` and
    ``sensor="ideal"`` remove them.

    ``BallBeamQuanser-v0`` (``preset="quanser"``) is seed 2's Quanser BB01: a 25.4 mm steel
    ball on the two-rod track of a 425.5 mm beam pivoted at its −x end, lifted at the +x end by
    a link from the arm (d = 25.4 mm) of an SRV02 servo — a closed kinematic chain, so the beam
    angle α follows the servo angle θ through the linkage (≈ (d/L) θ, ±2.8° at ±56°). The
    SRV02 (``servo="srv02"``) is a DC motor under a PD position loop, its ±10 V drive the speed
    and torque limit; the track (``sensor="track"``) is a potentiometer read by a 12-bit ADC,
    with the SRV02's 4096-count encoder beside it. It samples and acts at 500 Hz like a QuaRC
    controller, with no sampling-to-command delay (physics at 2 ms, one step per action).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``:

    | Num | Action                                         | Min | Max | Unit                   |
    |-----|------------------------------------------------|-----|-----|------------------------|
    | 0   | commanded beam angle θ_cmd as a fraction of 20° | -1  | 1   | θ_cmd = 20° · a (rad)  |

    The action of a step drives the servo during that step's 20 ms frame (pulse
    ``1860 µs + 10 µs/° · θ_cmd``, in 0.5 µs ticks as the firmware writes OCR1A). Out-of-range
    actions are clipped to [-1, 1] and counted in ``info["action_clipped"]``; NaN or infinite
    actions raise ``ValueError``.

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
    row, right row), as ``SensorPair.adc_windows``. Its 2-D shape draws stable-baselines3's
    ``check_env`` shape warning (a non-image 2-D Box); flatten it for MLP policies.

    ``obs_mode="state"``: ``Box(float32, (5,))``, the true ``(x [m], ẋ [m/s], θ [rad],
    θ̇ [rad/s], x_ref [m])`` now, with no delay: for seed 2's state feedback and debugging
    (θ is the beam angle: seed 2's α on the BB01).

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

    ``reward = tracking + tilt + smooth`` ∈ [0, 1] per step (dm_control style), parts in
    ``info`` (``reward_tracking``, ``reward_tilt``, ``reward_smooth``):

    - tracking: ``0.8 · tolerance(|x − x_ref|)``, 1 within 5 mm, 0.1 at 105 mm off;
    - tilt: ``0.1 · (1 − a²)``, a small cost for tilting;
    - smooth: ``0.1 · (1 − (Δa/2)²)``, a small cost for changing the command.

    See :class:`RewardWeights`.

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
    | `render_mode`       | `None`           | `None` or `"rgb_array"` (offscreen, OSMesa)     |
    | `reset_noise_scale` | the preset's     | m, initial ball position half-range (0.15/0.12) |
    | `width`, `height`   | `640`, `480`     | rendered frame size, px                         |
    | `camera_name`       | `"front"`        | a camera of `assets/scene.xml`                  |
    | `servo_params`      | `None`           | `ServoParams` (BB01 `SRV02Params`), over `servo` |
    | `sensor_params`     | `None`           | `SensorParams` (BB01 `TrackSensorParams`)       |
    | `reward_weights`    | `None`           | a `RewardWeights`                               |
    | `randomization`     | `None`           | a `Randomization` (ranges for `randomize=True`) |
    | `preset`            | `"ufpa"`         | `"ufpa"` or `"quanser"` (`params.PRESETS`)      |

    References default to the seed-1 bench's amplitudes scaled to the preset's sensed travel
    (BB01: × 0.18/0.225 = 0.8, e.g. ``random_steps`` within ±0.14 m, ``sine`` 0.16 m).

    ## Version History

    - v0: initial release (seed 1 bench, GS-5515MG servo, Sharp GP2Y0A21YK0F pair).
    - ``BallBeamQuanser-v0``: seed 2's Quanser BB01 (SRV02 servo through the linkage, resistive
      track, 500 Hz), the same class with ``preset="quanser"``.
    - v0, 2026-12-15: with ``randomize=True`` a bench's firmware is recalibrated for its drawn
      sensor units (``Randomization.recalibrate_sensors``, default True; False gives the
      earlier miscalibrated benches). Nominal episodes are unchanged, bit for bit, as they are
      by the compiled servo and sensor kernels of the same day.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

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
        )
        bench = bench_params(preset)
        # The bench's own servo and sensor are the defaults, "ideal" beside each.
        servo = bench.servo_model if servo is None else servo
        sensor = bench.sensor_model if sensor is None else sensor
        _choice("servo", servo, (bench.servo_model, "ideal"))
        _choice("sensor", sensor, (bench.sensor_model, "ideal"))
        _choice("obs_mode", obs_mode, OBS_MODES)
        _choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        if not isinstance(randomize, (bool, np.bool_)):
            raise ValueError(f"randomize={randomize!r} must be True or False")
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}={value!r} must be a positive integer (pixels)")
        servo_cls, servo_params_cls = _SERVO_MODELS[bench.servo_model]
        sensor_cls, sensor_params_cls = _SENSOR_MODELS[bench.sensor_model]
        _typed("servo_params", servo_params, servo_params_cls)
        _typed("sensor_params", sensor_params, sensor_params_cls)
        _typed("reward_weights", reward_weights, RewardWeights)
        _typed("randomization", randomization, Randomization)

        self.physics = BallBeamPhysics(preset)
        if reset_noise_scale is None:
            reset_noise_scale = bench.reset_range
        if not (
            isinstance(reset_noise_scale, (int, float))
            and math.isfinite(reset_noise_scale)
            and 0.0 <= reset_noise_scale <= bench.sensed_travel
        ):
            raise ValueError(
                f"reset_noise_scale={reset_noise_scale!r} must be a distance in metres within "
                f"0..{bench.sensed_travel} (the sensed travel)"
            )
        cameras = [self.physics.model.camera(i).name for i in range(self.physics.model.ncam)]
        _choice("camera_name", camera_name, tuple(cameras))

        self.servo_kind, self.sensor_kind, self.obs_mode = servo, sensor, obs_mode
        reference_kwargs = _scaled_reference_kwargs(reference, reference_kwargs, bench)
        self.reference = make_reference(reference, reference_kwargs, travel=bench.sensed_travel)
        self.randomize = bool(randomize)
        self.reset_noise_scale = float(reset_noise_scale)
        self.reward_weights = reward_weights or RewardWeights()
        self.randomization = randomization or Randomization()
        if servo_params is None:
            servo_params = servo_params_cls.ideal() if servo == "ideal" else servo_params_cls()
        self.nominal_servo_params = servo_params
        self.servo = servo_cls(self.physics, servo_params)
        self.sensors = sensor_cls(sensor_params, seed=0, bench=bench)
        self.nominal_ball_mass = float(self.physics.model.body("ball").mass[0])
        self.nominal_ball_inertia = self.physics.model.body("ball").inertia.copy()
        self.rolling_resistance = bench.rolling_resistance
        # The action's full scale: ±20° on seed 1's bench, the SRV02's ±56° on the BB01.
        self.command_limit = bench.command_limit
        self._ball_body = self.physics.model.body("ball").id
        self._marker_site = self.physics.model.site("reference_marker").id
        # Seed 1's firmware samples at the start of a frame for the next frame's pulse (1);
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
        self._last_action = 0.0
        self._action_clipped = 0
        self._x_ref = 0.0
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
            self._randomization_info.update(self._sensor_unit_info())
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
        a = np.asarray(action, dtype=np.float64)
        if a.shape not in ((1,), ()):
            raise ValueError(f"action has shape {a.shape}; expected (1,) (or a scalar)")
        value = float(a.reshape(-1)[0])
        if not math.isfinite(value):
            full_scale = f"±{math.degrees(self.command_limit):g}°"
            raise ValueError(
                f"action={value!r} must be finite (a fraction of {full_scale} in [-1, 1])"
            )
        if not -1.0 <= value <= 1.0:
            self._action_clipped += 1
            value = min(max(value, -1.0), 1.0)
        theta_cmd = value * self.command_limit
        physics = self.physics
        # Seed 1: the windows at the start of this frame; the BB01: the DAQ at its end.
        obs_raw = self._sample() if self._sense_first else None
        self.servo.command_angle(theta_cmd)
        self._simulate_frame()
        if not self._sense_first:
            obs_raw = self._sample()
        self._x_ref = self.reference(physics.time)
        obs, self._last_readings = self._observe(obs_raw, last_action=value)
        x = physics.ball_position()
        reward, reward_info = self._get_rew(value, x)
        self._last_action = value
        self._theta_cmd = theta_cmd

        terminated, truncated = False, False
        info = self._step_info(x)
        info.update(reward_info)
        if not physics.ball_on_beam():
            terminated, info["termination"] = True, "ball_left_beam"
        elif abs(x) > physics.params.sensed_travel:
            terminated, info["termination"] = True, "ball_left_sensed_travel"
        if physics.has_warnings():
            truncated, info["truncation"] = True, "physics_warning"
            info["physics_warnings"] = physics.warnings()
        return obs, reward, terminated, truncated, info

    def _simulate_frame(self) -> None:
        physics = self.physics
        # Rolling resistance: a force against the ball's motion along the beam, refreshed once
        # per frame (it changes the ball's speed by < 1e-3 m/s within a frame).
        if self.rolling_resistance > 0.0:
            physics.apply_rolling_resistance(self.rolling_resistance)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)

    # --- observation ---------------------------------------------------------------------------
    def _sample(self) -> np.ndarray | float | tuple[float, float]:
        """The sensors at the start of the frame: ADC windows, or the true x when ideal.

        The BB01's track: the DAQ's (code, encoder count), or the true (x, θ) when ideal.
        """
        physics = self.physics
        x = physics.ball_position()
        limit = physics.params.end_stop_x
        x = min(max(x, -limit), limit)  # a ball pressed into a face reads as touching it
        if self._track:
            counts = self.servo.encoder_counts()
            if self.sensor_kind != "ideal":
                return np.array([self.sensors.code(x), counts], dtype=np.int32)
            if self.obs_mode == "adc":
                return np.array([self.sensors.ideal_code(x), counts], dtype=np.int32)
            return (x, physics.horn_angle())
        if self.sensor_kind == "ideal":
            if self.obs_mode == "adc":
                return self.sensors.ideal_windows(x)
            return x
        # The windows are read within this step (mode filter): one buffer serves every step,
        # except where they are the observation itself, which must be a fresh array.
        out = None if self.obs_mode == "adc" else self._windows
        return self.sensors.adc_windows(physics.time, x, out=out)

    def _observe(
        self, raw: np.ndarray | float | tuple[float, float], last_action: float = 0.0
    ) -> tuple[np.ndarray, dict]:
        physics = self.physics
        x_ref = self._x_ref
        if self._track:
            if isinstance(raw, tuple):
                x_track, theta_encoder = raw
            else:
                x_track = self.sensors.position(int(raw[0]))
                theta_encoder = int(raw[1]) * self.servo.params.encoder_resolution
            readings = {"x_track": float(x_track), "theta_encoder": float(theta_encoder)}
            if self.obs_mode == "sensor":
                values = [readings["x_track"], readings["theta_encoder"], x_ref, last_action]
                return np.array(values, dtype=np.float32), readings
        elif self.sensor_kind == "ideal" and not isinstance(raw, np.ndarray):
            left_mm, right_mm = self.sensors.distances_mm(raw)
            readings = {
                "range_left": left_mm * 1e-3,
                "range_right": right_mm * 1e-3,
                "x_fused": float(raw),
                "reading_valid": 1.0,
            }
        else:
            # The firmware's mode filter, calibration, validity and fusion in one compiled call
            # (sensor_kernel; the same as the sensors module's functions, tested).
            left_mm, right_mm, status, x_fused = read_windows(raw, self.sensors.range_lut)
            readings = {
                "range_left": left_mm * 1e-3,
                "range_right": right_mm * 1e-3,
                "x_fused": x_fused,
                "reading_valid": 1.0 if status == 0 else 0.0,
            }
            if status:  # say why, as the firmware's validity logic sees it
                readings["reading_status"] = STATUS_NAMES[status]
        if self.obs_mode == "adc":
            obs = np.asarray(raw, dtype=self.observation_space.dtype)
        elif self.obs_mode == "state":
            obs = np.array(
                [
                    physics.ball_position(),
                    physics.ball_velocity(),
                    physics.beam_angle(),
                    physics.beam_rate(),
                    x_ref,
                ],
                dtype=np.float32,
            )
        else:
            obs = np.array(
                [
                    readings["range_left"],
                    readings["range_right"],
                    readings["x_fused"],
                    readings["reading_valid"],
                    x_ref,
                    last_action,
                ],
                dtype=np.float32,
            )
        return obs, readings

    # --- reward --------------------------------------------------------------------------------
    def _get_rew(self, action: float, x: float) -> tuple[float, dict[str, float]]:
        w = self.reward_weights
        error = x - self._x_ref
        tracking = w.tracking * tolerance(error, w.tracking_bound, w.tracking_margin)
        tilt = w.tilt * (1.0 - action * action)
        change = 0.5 * (action - self._last_action)
        smooth = w.smooth * (1.0 - change * change)
        reward = tracking + tilt + smooth
        return reward, {
            "reward_tracking": tracking,
            "reward_tilt": tilt,
            "reward_smooth": smooth,
        }

    def _step_info(self, x: float | None = None) -> dict[str, Any]:
        physics = self.physics
        info: dict[str, Any] = {
            "t": physics.time,
            "x": physics.ball_position() if x is None else x,
            "x_ref": self._x_ref,
            "theta": physics.beam_angle(),
            "theta_cmd": getattr(self, "_theta_cmd", 0.0),
            "action_clipped": self._action_clipped,
        }
        if physics.linkage is not None:
            info["servo_angle"] = physics.horn_angle()  # seed 2's θ; "theta" is the beam's α
        info.update(getattr(self, "_last_readings", {}))
        if self.sensor_kind != "ideal" and not self._track:
            faults = self.sensors.faults
            if faults[0] is not None or faults[1] is not None:
                info["sensor_faults"] = {
                    name: fault.kind
                    for name, fault in zip(("left", "right"), faults, strict=True)
                    if fault is not None
                }
        return info

    # --- domain randomisation ------------------------------------------------------------------
    def _randomize(self, rng: np.random.Generator) -> dict[str, float]:
        r = self.randomization
        if not self._track:  # the table the sensors' reset (after this) gives the firmware
            self.sensors.recalibrate = bool(r.recalibrate_sensors)
        m = self.model
        mass_factor = 1.0 + rng.uniform(-r.ball_mass_fraction, r.ball_mass_fraction)
        m.body_mass[self._ball_body] = self.nominal_ball_mass * mass_factor
        m.body_inertia[self._ball_body] = self.nominal_ball_inertia * mass_factor
        self.rolling_resistance = float(rng.uniform(*r.rolling_resistance))
        nominal = self.nominal_servo_params
        if isinstance(nominal, SRV02Params):
            return self._randomize_srv02(rng, nominal)
        params = nominal.replace(
            backlash_deg=float(rng.uniform(*r.backlash_deg)),
            deadband_us=float(rng.uniform(*r.deadband_us)),
            speed_deg_per_s=nominal.speed_deg_per_s
            * (1.0 + rng.uniform(-r.speed_fraction, r.speed_fraction)),
            droop_deg_per_m=float(rng.uniform(*r.droop_deg_per_m)),
        )
        self.servo.set_params(params)  # also recomputes the model's derived constants
        info = {
            "ball_mass": float(m.body_mass[self._ball_body]),
            "rolling_resistance": self.rolling_resistance,
            "backlash_deg": params.backlash_deg,
            "deadband_us": params.deadband_us,
            "speed_deg_per_s": params.speed_deg_per_s,
            "droop_deg_per_m": params.droop_deg_per_m,
        }
        return info

    def _randomize_srv02(self, rng: np.random.Generator, nominal: SRV02Params) -> dict[str, float]:
        # The motor differs from the datasheet; the lab's loop keeps its nominal tuning.
        r = self.randomization
        spread = r.srv02_efficiency_fraction
        params = nominal.with_gains().replace(
            motor_efficiency=nominal.motor_efficiency * (1.0 + rng.uniform(-spread, spread)),
            equivalent_damping=float(rng.uniform(*r.srv02_damping)),
        )
        self.servo.set_params(params)  # also recomputes the model's derived constants
        return {
            "ball_mass": float(self.model.body_mass[self._ball_body]),
            "rolling_resistance": self.rolling_resistance,
            "motor_efficiency": params.motor_efficiency,
            "equivalent_damping": params.equivalent_damping,
        }

    def _sensor_unit_info(self) -> dict[str, float]:
        unit = self.sensors.unit_params
        if self._track:
            return {"track_gain": unit.gain, "track_offset_v": unit.offset_v}
        return {
            "sensor_gain_left": unit.gain_left,
            "sensor_gain_right": unit.gain_right,
            "sensor_offset_left_v": unit.offset_left_v,
            "sensor_offset_right_v": unit.offset_right_v,
            "sensor_period_left_s": unit.period_left_s,
            "sensor_period_right_s": unit.period_right_s,
            "recalibrate_sensors": self.sensors.recalibrate,
        }

    # --- faults -------------------------------------------------------------------------------
    def inject_sensor_fault(
        self, sensor: str, kind: str | None, distance_mm: float | None = None
    ) -> None:
        """Make one of seed 1's sensor pathologies happen now (until the next reset).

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
        _choice("sensor", sensor, ("left", "right"))
        if self._track:
            raise ValueError("inject_sensor_fault: the BB01's track sensor has no modelled faults")
        if self.sensor_kind == "ideal":
            raise ValueError("inject_sensor_fault needs sensor='sharp' (the ideal sensor has none)")
        index = 0 if sensor == "left" else 1
        self.sensors.set_fault(index, kind, since_s=self.physics.time, distance_mm=distance_mm)

    # --- rendering -----------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        # The reference marker rides on the beam at x_ref.
        self.model.site_pos[self._marker_site, 0] = self._x_ref
        return super().render()


def _scaled_reference_kwargs(
    reference: object, reference_kwargs: dict | None, bench: object
) -> dict | None:
    """The named references' default amplitudes are the seed-1 bench's: scale them to this
    bench's sensed travel (the BB01's 0.18 m: × 0.8) unless the caller gave an amplitude."""
    scale = bench.sensed_travel / bench_params("ufpa").sensed_travel
    if scale == 1.0 or not isinstance(reference, str) or reference not in REFERENCE_NAMES:
        return reference_kwargs
    kwargs = dict(reference_kwargs or {})
    default = make_reference(reference).describe().get("amplitude")
    if default is not None and "amplitude" not in kwargs:
        kwargs["amplitude"] = float(default) * scale
    return kwargs


def _choice(name: str, value: object, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(
            f"{name}={value!r} is not valid; allowed values: {', '.join(map(repr, allowed))}"
        )


def _typed(name: str, value: object, cls: type) -> None:
    if value is not None and not isinstance(value, cls):
        raise ValueError(f"{name}={value!r} must be None or a {cls.__name__}")
