"""The physics layer: rolling dynamics against Côrte Real (2021) Eq. 7, robustness, read-outs, bad
input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballbeam_env.physics import BallBeamPhysics


def _measured_acceleration(theta_deg: float, x0: float = -0.2) -> tuple[float, float]:
    """Hold the beam at theta, release the ball at rest at x0; fit x(t) over 0.2 s."""
    physics = BallBeamPhysics()
    physics.set_beam_angle(math.radians(theta_deg))
    physics.place_ball(x0)
    physics.advance(0.02)  # let the contact settle into its (tiny) static penetration
    times, xs = [], []
    for _ in range(round(0.2 / physics.timestep)):
        physics.step()
        times.append(physics.time)
        xs.append(physics.ball_position())
    accel = 2.0 * np.polyfit(times, xs, 2)[0]
    return float(accel), physics.beam_angle()


@pytest.mark.parametrize("theta_deg", [2.0, 5.0, 10.0, 15.0])
def test_rolling_acceleration_matches_corte_real_eq7(theta_deg: float) -> None:
    """ẍ = K sin θ, K = g(20R² − 5W²)/(28R² − 5W²), within 0.5 % (Côrte Real (2021) Eqs. 7, 11)."""
    physics = BallBeamPhysics()
    p = physics.params
    R, W, g = p.ball.radius, p.ball.contact_spacing, p.gravity  # noqa: N806
    K = g * (20 * R**2 - 5 * W**2) / (28 * R**2 - 5 * W**2)  # noqa: N806
    assert K == pytest.approx(6.70, abs=0.005)  # the source's Eq. 11 value
    accel, theta = _measured_acceleration(theta_deg)
    assert theta == pytest.approx(math.radians(theta_deg), abs=1e-5)
    assert accel == pytest.approx(K * math.sin(theta), rel=5e-3)


def test_rolling_is_not_sliding_nor_a_point_mass() -> None:
    """The measured K sits far from both wrong models: a sliding ball (g) and W = 0 (5g/7)."""
    accel, theta = _measured_acceleration(10.0)
    k_measured = accel / math.sin(theta)
    g = BallBeamPhysics().params.gravity
    assert abs(k_measured - 5 * g / 7) > 0.01  # a ball rolling on a flat track: 7.0
    assert abs(k_measured - g) > 1.0


def _random_trajectory(rng: np.random.Generator, duration: float, dt: float) -> np.ndarray:
    """A smooth random beam motion within ±20°, rates up to about the servo's 214 °/s."""
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    theta = np.zeros(n)
    for _ in range(6):
        freq = rng.uniform(0.05, 1.2)
        theta += rng.uniform(0.3, 1.0) * np.sin(2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi))
    theta *= math.radians(19.9) / np.max(np.abs(theta))
    return theta


def test_sixty_seconds_of_random_beam_motion_keeps_the_ball_on_the_beam() -> None:
    physics = BallBeamPhysics()
    rng = np.random.default_rng(1234)
    trajectory = _random_trajectory(rng, 60.0, physics.timestep)
    physics.set_beam_angle(float(trajectory[0]))
    physics.place_ball(0.0)
    stop = physics.params.end_stop_x
    max_abs_x, max_abs_y, seated_steps = 0.0, 0.0, 0
    for theta in trajectory:
        physics.set_beam_angle(float(theta))
        physics.step()
        assert physics.ball_on_beam(), f"ball left the beam at t={physics.time:.3f} s"
        x, y, _ = physics.ball_in_beam_frame()
        max_abs_x, max_abs_y = max(max_abs_x, abs(x)), max(max_abs_y, abs(y))
        seated_steps += physics.ball_seated()
    assert physics.warnings() == {}
    # Between the rails all along (it never drifts across the channel), and seated on them
    # nearly all the time: hops happen only when it hits a sensor face.
    assert max_abs_y < 1e-3
    assert seated_steps > 0.95 * len(trajectory)
    # The ball did reach the brackets and they stopped it. An impact at ≈ 1 m/s sinks into the
    # 4 ms soft contact by about v·τ/e ≈ 1.5 mm before it rebounds: allow 3 mm.
    assert max_abs_x > stop - 0.005
    assert max_abs_x < stop + 3e-3
    # The hold followed the trajectory: the beam is where it was told to be.
    assert physics.beam_angle() == pytest.approx(float(trajectory[-1]), abs=math.radians(0.1))


def test_end_stop_holds_a_ball_rolling_into_it() -> None:
    physics = BallBeamPhysics()
    physics.set_beam_angle(math.radians(20.0))
    physics.place_ball(0.25, v=1.5)
    physics.advance(2)
    x = physics.ball_position()
    assert x == pytest.approx(physics.params.end_stop_x, abs=1e-3)
    assert abs(physics.ball_velocity()) < 1e-3
    assert physics.ball_seated()


def test_place_ball_seats_the_ball_rolling() -> None:
    physics = BallBeamPhysics()
    physics.set_beam_angle(0.0)
    physics.place_ball(0.1, v=0.3)
    assert physics.ball_position() == pytest.approx(0.1, abs=1e-9)
    assert physics.ball_velocity() == pytest.approx(0.3, abs=1e-9)
    physics.advance(0.1)  # level beam: the ball keeps rolling at 0.3 m/s, no slip to dissipate
    assert physics.ball_velocity() == pytest.approx(0.3, rel=2e-3)
    assert physics.ball_position() == pytest.approx(0.1 + 0.3 * 0.1, abs=1e-4)


def test_ball_velocity_is_the_derivative_of_ball_position_on_a_moving_beam() -> None:
    physics = BallBeamPhysics()
    # MuJoCo's semi-implicit step advances q with the new velocity, so a finite difference of
    # x(q) matches ẋ only to O(dt · θ̇ · ẋ): a 0.1 ms step makes that 10 times smaller than the
    # bound below, while an error in the read-out's formula (a missing θ̇ z term is 0.1 m/s here)
    # would show.
    physics.model.opt.timestep = 1e-4
    physics.set_beam_angle(0.0)
    physics.place_ball(0.15)
    xs, vs = [], []
    for k in range(4000):
        physics.set_beam_angle(0.2 * math.sin(2 * math.pi * 1.5 * k * physics.timestep))
        physics.step()
        xs.append(physics.ball_position())
        vs.append(physics.ball_velocity())
    fd = np.diff(np.array(xs)) / physics.timestep
    assert np.max(np.abs(vs)) > 0.3
    assert np.max(np.abs(fd - np.array(vs)[1:])) < 2e-4


def test_readouts_agree_with_the_model_sensors() -> None:
    physics = BallBeamPhysics()
    physics.set_beam_angle(0.1)
    physics.place_ball(-0.12, v=0.2)
    for k in range(75):
        physics.set_beam_angle(0.1 + 0.1 * math.sin(k * 0.04))
        physics.step()
    physics.forward()
    m, d = physics.model, physics.data

    def sensor(name: str) -> np.ndarray:
        s = m.sensor(name)
        return d.sensordata[s.adr[0] : s.adr[0] + s.dim[0]]

    assert sensor("ball_pos_beam")[0] == pytest.approx(physics.ball_position(), abs=1e-12)
    assert sensor("ball_vel_beam")[0] == pytest.approx(physics.ball_velocity(), abs=1e-9)
    assert sensor("beam_angle")[0] == pytest.approx(physics.beam_angle(), abs=1e-12)
    assert sensor("horn_angle")[0] == pytest.approx(physics.horn_angle(), abs=1e-12)


def test_horn_follows_the_beam_while_held() -> None:
    physics = BallBeamPhysics()
    physics.set_beam_angle(math.radians(12.0))
    physics.place_ball(0.2)
    physics.advance(0.2)
    assert physics.horn_angle() == pytest.approx(math.radians(12.0), abs=1e-5)
    assert physics.gear_play() == pytest.approx(0.0, abs=1e-5)


def test_same_inputs_same_trajectory() -> None:
    runs = []
    for _ in range(2):
        physics = BallBeamPhysics()
        physics.set_beam_angle(0.05)
        physics.place_ball(-0.1, v=0.05)
        for k in range(300):
            physics.set_beam_angle(0.05 * math.cos(0.01 * k))
            physics.step()
        runs.append(physics.data.qpos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_reset_returns_to_the_level_keyframe() -> None:
    physics = BallBeamPhysics()
    physics.set_beam_angle(0.2)
    physics.place_ball(0.2)
    physics.advance(0.05)
    physics.reset()
    assert physics.time == 0.0
    assert physics.beam_angle() == 0.0
    assert physics.ball_position() == 0.0
    assert not physics.beam_held


@pytest.mark.parametrize("x", [0.2901, -0.2901, 0.5, -3.0])
def test_place_ball_beyond_the_end_stops_is_refused(x: float) -> None:
    physics = BallBeamPhysics()
    with pytest.raises(ValueError, match=r"end stops.*0\.290"):
        physics.place_ball(x)


@pytest.mark.parametrize("x", [math.nan, math.inf])
def test_place_ball_rejects_non_finite(x: float) -> None:
    with pytest.raises(ValueError, match="finite"):
        BallBeamPhysics().place_ball(x)


def test_place_ball_at_the_end_stop_is_allowed() -> None:
    physics = BallBeamPhysics()
    physics.place_ball(physics.params.end_stop_x)
    assert physics.ball_position() == pytest.approx(physics.params.end_stop_x)


@pytest.mark.parametrize("theta", [math.radians(20.01), -0.36, 1.0, math.nan])
def test_set_beam_angle_beyond_the_stop_is_refused(theta: float) -> None:
    with pytest.raises(ValueError, match=r"theta"):
        BallBeamPhysics().set_beam_angle(theta)


def test_set_beam_angle_message_names_the_limit() -> None:
    with pytest.raises(ValueError, match=r"20°"):
        BallBeamPhysics().set_beam_angle(0.5)


def test_unknown_preset_lists_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"preset='bogus'.*ufpa"):
        BallBeamPhysics(preset="bogus")
