"""Loose inputs refused where they enter, naming the argument; valid NumPy inputs accepted.

Randomization's ranges (no draw may give a non-physical bench), the action's type, the
reference's keyword arguments, NumPy scalars, ServoParams' switches and pulse range, the
rendered frame against the GL's buffer, and the UFPA bench's LQR retunings on the BB01.
"""

from __future__ import annotations

import math
import types

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ballbeam_env  # noqa: F401 - registers the ids
from ballbeam_env import Randomization
from ballbeam_env.env import BallBeamEnv
from ballbeam_env.randomization import draw_plant
from ballbeam_env.references import make_reference
from ballbeam_env.rendering.gl import max_frame_size
from ballbeam_env.servo import ServoParams
from ballbeam_env.srv02 import SRV02Params
from ballbeam_env.track_sensor import TrackSensorParams

# --- Randomization ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "bad"),
    [
        ("ball_mass_fraction", 2.0),  # 1 ± 2: a ball of -0.11 kg on some draws
        ("ball_mass_fraction", 1.0),  # a massless ball at the edge
        ("ball_mass_fraction", -0.05),
        ("ball_mass_fraction", math.nan),
        ("ball_mass_fraction", "0.05"),
        ("ball_mass_fraction", True),
        ("speed_fraction", 1.5),  # a negative no-load speed on some seeds only
        ("speed_fraction", math.inf),
        ("srv02_efficiency_fraction", 1.0),
        ("rolling_resistance", (-0.001, 0.002)),  # a push along the motion
        ("rolling_resistance", (0.003, 0.0002)),  # low > high
        ("rolling_resistance", (0.0, math.inf)),
        ("backlash_deg", (2.2, 1.2)),
        ("backlash_deg", (-0.5, 1.0)),
        ("backlash_deg", (1.0, 10.0)),  # ServoParams allows below 10°
        ("backlash_deg", "ab"),
        ("backlash_deg", (1.0, 2.0, 3.0)),
        ("backlash_deg", (True, True)),
        ("deadband_us", (-1.0, 8.0)),
        ("deadband_us", (6.0, math.nan)),
        ("droop_deg_per_m", (0.0, 4.0)),  # no droop: an infinitely stiff loop
        ("droop_deg_per_m", (-3.0, 5.0)),
        ("srv02_damping", (-0.01, 0.02)),
        ("srv02_damping", None),
        ("sensors", "yes"),
        ("recalibrate_sensors", 1),
    ],
)
def test_randomization_refuses_ranges_with_non_physical_draws(field: str, bad: object) -> None:
    with pytest.raises(ValueError, match=rf"^Randomization\.{field}="):
        Randomization(**{field: bad})


def test_randomization_bounds_are_where_the_bench_stops_being_physical() -> None:
    # Just inside every bound, every draw is a valid bench: positive mass, ServoParams accepts
    # the servo (positive speed and droop, backlash below 10°, dead band >= 0).
    env = BallBeamEnv(randomize=True)
    r = Randomization(
        ball_mass_fraction=0.999,
        speed_fraction=0.999,
        rolling_resistance=(0.0, 0.0),
        backlash_deg=(0.0, 9.999),
        deadband_us=(0.0, 0.0),
        droop_deg_per_m=(1e-6, 1e-6),
    )
    for seed in range(200):
        _, params, info = draw_plant(
            r,
            np.random.default_rng(seed),
            env.model,
            env.unwrapped._ball_body,
            env.nominal_ball_mass,
            env.nominal_ball_inertia,
            env.nominal_servo_params,
        )
        assert 0.0 < info["ball_mass"] < 2.0 * env.nominal_ball_mass
        assert np.all(env.model.body_inertia[env.unwrapped._ball_body] > 0.0)
        assert params.speed_deg_per_s > 0.0 and 0.0 <= params.backlash_deg < 10.0
    env.close()


def test_randomization_checks_the_srv02_efficiency_against_the_bench() -> None:
    eta = SRV02Params().motor_efficiency  # Quanser's nominal 0.69
    too_wide = 1.0 / eta - 1.0 + 0.01  # draws up to eta (1 + f) > 1: more work out than in
    with pytest.raises(ValueError, match=r"^Randomization\.srv02_efficiency_fraction=") as info:
        gym.make(
            "BallBeamQuanser-v0",
            randomize=True,
            randomization=Randomization(srv02_efficiency_fraction=too_wide),
        )
    assert f"{1.0 / eta - 1.0:.4f}" in str(info.value)  # the largest allowed fraction
    env = gym.make(
        "BallBeamQuanser-v0",
        randomize=True,
        randomization=Randomization(srv02_efficiency_fraction=1.0 / eta - 1.0 - 1e-6),
    )
    for seed in range(20):
        _, info = env.reset(seed=seed)
        assert 0.0 < info["randomization"]["motor_efficiency"] <= 1.0
    env.close()
    # The GS-5515MG has no efficiency: the SRV02's range does not concern the UFPA bench.
    gym.make("BallBeam-v0", randomization=Randomization(srv02_efficiency_fraction=0.9)).close()


def test_randomization_takes_numpy_values_and_draws_the_same_benches() -> None:
    numpy_ranges = Randomization(
        ball_mass_fraction=np.float64(0.05),
        rolling_resistance=np.array([0.0002, 0.003]),
        backlash_deg=[1.2, 2.2],
        deadband_us=(np.float32(6.0), np.int64(10)),
        sensors=np.bool_(True),
    )
    assert numpy_ranges == Randomization()
    assert type(numpy_ranges.deadband_us) is tuple
    assert all(type(v) is float for v in numpy_ranges.deadband_us)
    runs = []
    for r in (Randomization(), numpy_ranges):
        env = gym.make("BallBeam-v0", randomize=True, randomization=r)
        obs, info = env.reset(seed=5)
        trajectory = [obs]
        for k in range(40):
            trajectory.append(env.step(np.array([0.25 * math.sin(k / 5)]))[0])
        runs.append((np.array(trajectory), info["randomization"]))
        env.close()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]


# --- actions ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad",
    [
        "0.5",
        b"0.5",
        0.5 + 1j,
        np.complex128(0.5),
        True,
        np.bool_(False),
        None,
        object(),
        {"a": 0.5},
        ["0.5"],
        [None],
        np.array(["0.5"]),
        np.array([0.5 + 1j]),
        np.array([True]),
        np.array([0.5], dtype=object),
    ],
    ids=repr,
)
def test_actions_other_than_real_numbers_are_refused_before_anything_moves(bad: object) -> None:
    env = gym.make("BallBeam-v0")
    env.reset(seed=0)
    qpos, t = env.unwrapped.data.qpos.copy(), env.unwrapped.data.time
    with pytest.raises(ValueError, match=r"^action=.*must be a real number in \[-1, 1\]"):
        env.step(bad)
    np.testing.assert_array_equal(env.unwrapped.data.qpos, qpos)
    assert env.unwrapped.data.time == t
    env.step(np.array([0.0]))  # still usable
    env.close()


_NOT_REAL = st.one_of(
    st.text(max_size=6),
    st.binary(max_size=4),
    st.complex_numbers(allow_nan=False),
    st.booleans(),
    st.none(),
    st.lists(st.text(max_size=3), min_size=1, max_size=1),
    st.lists(st.booleans(), min_size=1, max_size=1),
    st.dictionaries(st.text(max_size=2), st.floats(), max_size=2),
)


def test_no_action_that_is_not_a_real_number_gets_through() -> None:
    env = BallBeamEnv()
    env.reset(seed=0)
    t = env.data.time

    @settings(max_examples=60, deadline=None)
    @given(bad=_NOT_REAL)
    def refused(bad: object) -> None:
        with pytest.raises(ValueError, match=r"^action="):
            env.step(bad)
        assert env.data.time == t  # nothing moved

    refused()
    env.close()


@pytest.mark.parametrize("env_id", ["BallBeam-v0", "BallBeamQuanser-v0"])
def test_numeric_actions_of_every_kind_give_the_same_trajectory(env_id: str) -> None:
    # Values a float32 holds exactly, so that every kind means the same number.
    values = [0.5, -0.25, 0.0, 1.0, -1.0, 0.125, 2.0, -0.75] * 4
    kinds = {
        "float64 array": lambda v: np.array([v]),
        "float32 array": lambda v: np.array([v], dtype=np.float32),
        "float16 array": lambda v: np.array([v], dtype=np.float16),
        "python float": float,
        "numpy float32": np.float32,
        "numpy float64": np.float64,
        "0-d array": np.array,
        "list": lambda v: [v],
        "int where whole": lambda v: int(v) if v == int(v) else v,
        "numpy int where whole": lambda v: np.int64(v) if v == int(v) else v,
    }
    runs = {}
    for kind, convert in kinds.items():
        env = gym.make(env_id)
        obs, _ = env.reset(seed=11)
        trajectory, rewards = [obs], []
        for v in values:
            obs, reward, *_ = env.step(convert(v))
            trajectory.append(obs)
            rewards.append(reward)
        runs[kind] = (np.array(trajectory), rewards)
        env.close()
    reference = runs["float64 array"]
    for kind, (trajectory, rewards) in runs.items():
        np.testing.assert_array_equal(trajectory, reference[0], err_msg=kind)
        assert rewards == reference[1], kind


@pytest.mark.parametrize("bad", [np.float32("nan"), math.inf, [-math.inf]], ids=repr)
def test_non_finite_actions_of_any_kind_still_say_finite(bad: object) -> None:
    env = gym.make("BallBeam-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action=.*must be finite"):
        env.step(bad)
    env.close()


# --- reference_kwargs ------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [[("amplitude", 0.1)], "amplitude", 0.1, {1: 0.1}], ids=repr)
def test_reference_kwargs_must_be_a_mapping(bad: object) -> None:
    for make in (
        lambda: gym.make("BallBeam-v0", reference="sine", reference_kwargs=bad),
        lambda: gym.make("BallBeamQuanser-v0", reference="sine", reference_kwargs=bad),
        lambda: make_reference("sine", bad),
    ):
        with pytest.raises(ValueError, match=r"^reference_kwargs=.*mapping"):
            make()


def test_reference_kwargs_any_mapping_and_numpy_values() -> None:
    plain = make_reference("sine", {"amplitude": 0.125, "period": 8.0})
    for kwargs in (
        types.MappingProxyType({"amplitude": 0.125, "period": 8.0}),
        {"amplitude": np.float32(0.125), "period": np.int64(8)},
    ):
        other = make_reference("sine", kwargs)
        assert [other(t) for t in np.linspace(0, 20, 41)] == [
            plain(t) for t in np.linspace(0, 20, 41)
        ]
        assert other.describe() == plain.describe()


# --- NumPy scalars where a number is accepted ------------------------------------------------


def _run(env_id: str, **kwargs: object) -> np.ndarray:
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=2)
    trajectory = [obs]
    for k in range(30):
        trajectory.append(env.step(np.array([0.5 if k % 10 < 5 else -0.5]))[0])
    env.close()
    return np.array(trajectory)


@pytest.mark.parametrize(
    ("env_id", "numpy_kwargs", "plain_kwargs"),
    [
        ("BallBeam-v0", {"reset_noise_scale": np.float32(0.125)}, {"reset_noise_scale": 0.125}),
        ("BallBeam-v0", {"reset_noise_scale": np.int64(0)}, {"reset_noise_scale": 0.0}),
        ("BallBeam-v0", {"width": np.int64(320), "height": np.int32(240)}, {}),
        ("BallBeam-v0", {"randomize": np.bool_(True)}, {"randomize": True}),
        (
            "BallBeam-v0",
            {"servo_params": ServoParams(backlash_deg=np.float32(1.5), frame_hold=np.bool_(True))},
            {"servo_params": ServoParams(backlash_deg=1.5)},
        ),
        (
            "BallBeamQuanser-v0",
            {"servo_params": SRV02Params(encoder_counts_per_rev=np.int64(4096))},
            {"servo_params": SRV02Params(encoder_counts_per_rev=4096)},
        ),
        (
            "BallBeamQuanser-v0",
            {"sensor_params": TrackSensorParams(adc_bits=np.int64(12))},
            {"sensor_params": TrackSensorParams(adc_bits=12)},
        ),
    ],
    ids=lambda v: v if isinstance(v, str) else ",".join(v),
)
def test_numpy_scalars_are_accepted_and_change_nothing(
    env_id: str, numpy_kwargs: dict, plain_kwargs: dict
) -> None:
    np.testing.assert_array_equal(_run(env_id, **numpy_kwargs), _run(env_id, **plain_kwargs))


# --- ServoParams ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "flag", ["frame_hold", "pulse_resolution", "deadband", "slew", "backlash", "droop"]
)
@pytest.mark.parametrize("bad", ["no", 0, 1.0, None])
def test_servo_switches_must_be_bools(flag: str, bad: object) -> None:
    with pytest.raises(ValueError, match=rf"^ServoParams\.{flag}=.*True or False"):
        ServoParams(**{flag: bad})


@pytest.mark.parametrize(
    ("field", "bad"),
    [
        ("pulse_max_us", math.inf),
        ("pulse_max_us", math.nan),
        ("level_pulse_us", math.nan),
        ("pulse_min_us", -math.inf),
        ("slew_accel_fraction", math.nan),
        ("pulse_max_us", "2400"),
    ],
)
def test_servo_numbers_must_be_finite(field: str, bad: object) -> None:
    with pytest.raises(ValueError, match=rf"^ServoParams\.{field}="):
        ServoParams(**{field: bad})


# --- the rendered frame against the GL's largest buffer ----------------------------------


def test_the_gl_reports_its_largest_buffer() -> None:
    limit = max_frame_size()
    assert isinstance(limit, int) and limit >= 640  # the scene's own buffer fits


@pytest.mark.parametrize("env_id", ["BallBeam-v0", "BallBeamQuanser-v0"])
@pytest.mark.parametrize("name", ["width", "height"])
def test_a_frame_past_the_gls_buffer_is_refused_at_make(env_id: str, name: str) -> None:
    limit = max_frame_size()
    kwargs = {"width": 64, "height": 48, name: limit + 1}
    with pytest.raises(ValueError, match=rf"^{name}={limit + 1} exceeds") as info:
        gym.make(env_id, render_mode="rgb_array", **kwargs)
    message = str(info.value)
    assert f"1..{limit}" in message and ("offwidth" if name == "width" else "offheight") in message


def test_a_frame_at_the_gls_buffer_renders() -> None:
    limit = max_frame_size()
    env = gym.make("BallBeam-v0", render_mode="rgb_array", width=limit, height=8)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (8, limit, 3)
    assert frame.std() > 0.0  # a picture, not an empty buffer
    env.close()


# --- the UFPA bench's LQR retunings on the BB01 ---------------------------------------------


@pytest.mark.parametrize("name", ["lqr_fast", "lqr_bench"])
def test_ufpa_retunings_on_the_bb01_name_the_bench_and_what_serves_it(name: str) -> None:
    from controllers import make_controller

    env = gym.make("BallBeamQuanser-v0")
    with pytest.raises(ValueError, match=rf"^controller='{name}'") as info:
        make_controller(name, env)
    message = str(info.value)
    assert "BallBeam-v0" in message and "BallBeamQuanser-v0" in message
    assert "'place'" in message and "'lqr'" in message
    assert "tuning" not in message  # an argument the user never gave
    for served in ("place", "lqr"):  # what the message offers works
        make_controller(served, env)
    env.close()


def test_frame_renderer_refuses_a_frame_past_the_gls_buffer_before_making_a_context() -> None:
    import copy

    from ballbeam_env.physics import BallBeamPhysics
    from ballbeam_env.rendering import FrameRenderer

    limit = max_frame_size()
    model = copy.deepcopy(BallBeamPhysics().model)
    model.vis.global_.offwidth = limit + 1  # the model's buffer alone would allow it
    with pytest.raises(ValueError, match=rf"^width={limit + 1} exceeds .*1\.\.{limit}"):
        FrameRenderer(model, width=limit + 1, height=8)


def test_the_tracks_gain_spread_keeps_every_drawn_gain_positive() -> None:
    with pytest.raises(ValueError, match=r"^TrackSensorParams\.gain_spread=1\.0 must be < 1"):
        TrackSensorParams(gain_spread=1.0)
    wide = TrackSensorParams(gain_spread=0.999)
    gains = [wide.randomized(np.random.default_rng(seed)).gain for seed in range(200)]
    assert min(gains) > 0.0 and max(gains) < 2.0 * wide.gain
