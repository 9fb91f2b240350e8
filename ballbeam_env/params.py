"""The bench's physical numbers: one typed source of truth, each field with its source's section.

Côrte Real (2021) describes the UFPA bench; Nascimento (2021) is the UFGD study with the Quanser
BB01's numbers (References in README.md). SI units throughout; a field keeps the bench's own unit
only where its name carries the suffix (``_deg``, ``_mm``).

The MJCF files in ``assets/`` carry the same numbers; ``tests/test_model.py`` checks the compiled
model against these dataclasses, so neither can drift from the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ballbeam_env.linkage import FourBarLinkage

__all__ = [
    "BallParams",
    "BeamParams",
    "BenchParams",
    "LinkageParams",
    "PRESETS",
    "TrackBeamParams",
    "bench_params",
]


@dataclass(frozen=True)
class BallParams:
    """The ball (Côrte Real (2021) §2.2.4, §2.3.1.2.4, §3.1.2)."""

    radius: float = 15e-3
    """R, m: Ø 30 mm solid steel ball (§2.2.4; §3.1.4 measured R = 15 mm with a caliper)."""
    mass: float = 0.110
    """m, kg: 110 g (§2.3.1.2.4: the droop test load had 'the same mass as the ball')."""
    contact_spacing: float = 11e-3
    """W, m: distance between the ball's two contact points on the channel edges (§3.1.4,
    Fig. 25, measured with a caliper). Rules the rolling radius r² = R² − W²/4 (§3.1.2)."""

    @property
    def rolling_radius(self) -> float:
        """r, m: distance from the ball's centre to the line through its contact points."""
        return math.sqrt(self.radius**2 - self.contact_spacing**2 / 4.0)

    @property
    def inertia(self) -> float:
        """J, kg·m²: solid sphere, 2 m R² / 5 (§3.1.2)."""
        return 0.4 * self.mass * self.radius**2


@dataclass(frozen=True)
class BeamParams:
    """The aluminium U-channel and what rides on it (Côrte Real (2021) §2.2.4, Table 1)."""

    length: float = 0.600
    """m: 600 mm channel (Table 1 item 25, §2.2.4)."""
    width: float = 15.5e-3
    """m: outer width of the U (Table 1 item 25: 1 × 15.5 × 24 mm)."""
    height: float = 24e-3
    """m: outer height of the U (Table 1 item 25)."""
    wall: float = 1e-3
    """m: wall thickness (Table 1 item 25)."""
    density: float = 2700.0
    """kg/m³: aluminium (handbook value; the source gives no mass)."""
    pivot_below_web: float = 15e-3
    """m: height of the web's underside above the hinge axis (the centre bracket, angle
    3 × 20 × 25 × 50 mm, Table 1 item 20; not dimensioned in the source: estimated, low trust)."""
    rail_radius: float = 0.5e-3
    """m: radius of the two contact rails (half the 1 mm wall: the flange tips' rounding).
    Only the contact spacing W matters to the rolling; this sets where the rails sit."""
    centre_bracket_mass: float = 0.040
    """kg: angle 3 × 20 × 25 × 50 mm steel (≈ 22 g) plus the stand-up shaft support and bolts
    (Table 1 items 19–22); estimated, low trust. Sits on the hinge, adds little inertia."""
    sensor_bracket_mass: float = 0.029
    """kg per end: steel angle 2 × 15.5 × 60 × 60 mm (Table 1 item 28): 3.66 cm³ × 7850 kg/m³."""
    sensor_mass: float = 3.5e-3
    """kg per sensor: GP2Y0A21YK0F datasheet weight (about 3.5 g)."""

    @property
    def profile_area(self) -> float:
        """m²: cross-section of the U (web plus two flanges)."""
        return self.width * self.wall + 2.0 * (self.height - self.wall) * self.wall

    @property
    def mass(self) -> float:
        """kg: the channel alone, from its dimensions and aluminium's density."""
        return self.profile_area * self.length * self.density

    @property
    def rail_axis_height(self) -> float:
        """m: the contact rails' axes above the hinge axis (the flange tips, less the rails'
        radius)."""
        return self.pivot_below_web + self.height - self.rail_radius


@dataclass(frozen=True)
class TrackBeamParams:
    """A beam pivoted at one end carrying a two-rod track: the Quanser BB01.

    Nascimento (2021) gives only L (Table 1 / script); the rest is the BB01's public documentation
    or an estimate, as each field says (``docs/quanser.md``, "The preset's numbers").
    """

    length: float = 0.4255
    """L, m: pivot to the link joint (the script of Nascimento (2021), ``L=0.4255``; BB01 user
    manual "beam length 42.55 cm", Quanser's ``config_bb.m`` 16.75 in). Table 1 of Nascimento (2021)
    prints 0.4225, a transposition of the same digits."""
    mass: float = 0.30
    """kg: the moving beam (aluminium frame, steel rod, resistive strip, end blocks). Not
    published; the BB01 module weighs 0.65 kg with its support arm, link and base: estimated,
    low trust. It loads the servo through the linkage only ((d/L)² ≈ 0.004 of its inertia)."""
    rail_radius: float = 3.175e-3
    """m: radius of the two rails the ball rolls on, the steel rod and the wire-wound strip
    (both modelled as ¼-inch rods). Estimated from photographs; low trust."""
    rail_spacing: float = 15.875e-3
    """m: the rails' centre-to-centre spacing (5/8 inch), so that the ball's contact points lie
    R·s/(R + r_rail) = 12.7 mm apart. Not published: estimated from photographs, low trust.
    It rules the ball's acceleration (the effective rolling radius), not the model of Nascimento
    (2021)."""
    rail_axis_height: float = 0.020
    """m: the rails' axes above the pivot axis (the pivot bolt sits in the frame below the
    track). Estimated; only the picture and the ball's height depend on it."""
    end_face_x: float = 0.200
    """m: the track's end blocks stop the ball's surface at ±this from the middle (the pivot
    and link brackets take the last 12.75 mm of each end). Estimated, low trust."""


@dataclass(frozen=True)
class LinkageParams:
    """The servo arm and coupling link that lift the BB01's free end (Nascimento (2021) Fig. 10, Eq.
    4.8).

    The beam's length L is :attr:`TrackBeamParams.length`; the chain's kinematics are
    :class:`ballbeam_env.linkage.FourBarLinkage`.
    """

    lever_arm: float = 0.0254
    """d, m: servo shaft to the link's joint on the arm (Nascimento (2021) Table 1 and script
    ``d=0.0254``; BB01 manual r_arm = 1 in)."""
    link_length: float = 0.12
    """ℓ, m: the coupling link, vertical with the beam level and the arm horizontal. Not in
    Nascimento (2021); estimated from the BB01's drawings (the manual's "lever arm length"), low
    trust. It only enters α(θ) at second order."""
    servo_travel_deg: float = 56.0
    """±°: the servo angles the BB01 is driven within (Quanser ``config_bb.m``: THETA_MIN/MAX
    = ∓56°; the encoder is zeroed at the −56° rest). Sets the action's full scale."""
    servo_offset_y: float = 0.035
    """m: the arm and link run this far behind the track (+y), beside the beam. Visual layout,
    estimated; the connect constraint carries the offset."""


@dataclass(frozen=True)
class BenchParams:
    """One ball & beam bench: geometry, limits and the sensor layout.

    Actuator and sensor flaws live in :class:`ballbeam_env.servo.ServoParams` and
    :class:`ballbeam_env.sensors.SensorParams`; this holds what the plant itself is.
    """

    name: str = "ufpa"
    model_file: str = "scene.xml"
    """Scene file in the packaged ``assets/`` (it includes the plant file)."""
    gravity: float = 9.8
    """g, m/s²: Côrte Real (2021) §3.1.4 takes 9.8 (K = 6.70 follows from it)."""
    ball: BallParams = field(default_factory=BallParams)
    beam: BeamParams | TrackBeamParams = field(default_factory=BeamParams)
    linkage: LinkageParams | None = None
    """The servo arm and link that lift a beam pivoted at one end (the BB01); None when the
    servo shaft drives the beam directly at its centre (as Côrte Real (2021) describes it)."""
    tilt_limit_deg: float = 20.0
    """Mechanical stop of the beam, ± degrees (§2 'giro de 20°', §4.2.1 Fig. 30). On a linkage
    bench: the tilt the linkage reaches both ways at the servo's travel (derived)."""
    sensor_face_x: float = 0.305
    """m: the two IR sensor faces at ±305 mm, facing inward (firmware midRange = 290 mm with
    the ball centred, minRange = 65 mm at |x| = 225 mm, so face = 290 + R). NaN: no IR
    sensors (the BB01, whose track is its sensor)."""
    end_face_x: float | None = None
    """m: faces at ±this stop the ball's surface; None: the sensor faces are the end stops
    (Côrte Real (2021): the Sharp bodies)."""
    sensed_travel: float = 0.225
    """m: the ball's controlled travel, |x| ≤ 225 mm, the central 450 mm (§4.2.1)."""
    reset_range: float = 0.15
    """m: half-range of the ball's random start position (two thirds of the sensed travel)."""
    rolling_resistance: float = 0.001
    """Rolling-resistance coefficient c_rr of the ball on the channel's edges (force c_rr m g
    against the motion). Not measured in the source: a hard steel ball on a metal track is of the
    order of 0.0005–0.001 (handbook); low trust (randomised in 0.0002–0.003)."""
    pivot_height: float = 0.200
    """m: hinge axis above the table (chassis plates 250 mm tall, §2.2.1; estimated)."""
    timestep: float = 2e-3
    """s: physics step; divides the 20 ms control period (docs/interface.md, conventions). 2 ms: 10
    steps per PWM frame, fine for the servo (its fastest mode, ≈ 170 rad/s, is 0.34 rad a step) and
    for the contacts (2 ms time constant at 1 ms gives the same rolling within 3e-5); half
    the cost of 1 ms (see assets/README.md)."""
    control_period: float = 20e-3
    """T, s: the servo's PWM frame and the firmware's loop period (§4.2.5)."""
    sensing_delay_frames: int = 1
    """Control periods from sampling the sensors to the command acting: 1 on the UFPA bench
    (the firmware samples at the start of a frame and its pulse drives the next one, §4.3.1.1,
    double-buffered OCR1A); 0 where the controller reads and writes at the same instant."""
    servo_model: str = "gs5515mg"
    """The servo fitted to the bench (``BallBeamEnv``'s ``servo`` besides ``"ideal"``)."""
    sensor_model: str = "sharp"
    """The position sensor fitted to the bench (``BallBeamEnv``'s ``sensor`` besides
    ``"ideal"``)."""

    # --- derived numbers -------------------------------------------------------------------
    @property
    def tilt_limit(self) -> float:
        """rad: the mechanical stop."""
        return math.radians(self.tilt_limit_deg)

    @property
    def four_bar(self) -> FourBarLinkage | None:
        """The linkage's kinematics (None on a direct-drive bench)."""
        if self.linkage is None:
            return None
        return FourBarLinkage(self.beam.length, self.linkage.lever_arm, self.linkage.link_length)

    @property
    def tilt_range(self) -> tuple[float, float]:
        """rad: the beam hinge's range (low, high). The UFPA bench: ±the stop; a linkage bench: the
        beam angles at the servo's −/+ travel (slightly asymmetric: the link tilts)."""
        four_bar = self.four_bar
        if four_bar is None:
            return (-self.tilt_limit, self.tilt_limit)
        travel = math.radians(self.linkage.servo_travel_deg)
        return (four_bar.beam_angle(-travel), four_bar.beam_angle(travel))

    @property
    def command_limit(self) -> float:
        """rad: the full scale of the action, a servo output angle. The UFPA bench: the ±20° stop
        (the shaft drives the beam directly); a linkage bench: the servo's travel."""
        if self.linkage is None:
            return self.tilt_limit
        return math.radians(self.linkage.servo_travel_deg)

    @property
    def stop_face_x(self) -> float:
        """m: the faces at ±this that stop the ball (the sensor faces unless ``end_face_x``)."""
        return self.sensor_face_x if self.end_face_x is None else self.end_face_x

    @property
    def end_stop_x(self) -> float:
        """m: the farthest the ball's centre can go: it touches an end face."""
        return self.stop_face_x - self.ball.radius

    @property
    def pivot_offset_x(self) -> float:
        """m: the hinge axis's x in the beam's frame, whose origin is the middle of the beam
        (x is measured from there, docs/interface.md): 0 on the UFPA bench's centre-hinged beam,
        −L/2 on a beam pivoted at its −x end."""
        return 0.0 if self.linkage is None else -0.5 * self.beam.length

    @property
    def rolling_radius_ratio(self) -> float:
        """1 + 2R²/(5r²): the ball's effective mass over its mass, rolling at radius r on two
        contact lines W apart (r² = R² − W²/4); ẍ = g sin θ divided by it (= K/g)."""
        R, r = self.ball.radius, self.ball.rolling_radius  # noqa: N806
        return 1.0 + 2.0 * R * R / (5.0 * r * r)

    @property
    def K(self) -> float:  # noqa: N802 - the source's symbol
        """m/s²/rad: ẍ = K sin θ, K = g(20R² − 5W²)/(28R² − 5W²) (Côrte Real (2021) Eqs. 7, 11)."""
        r2 = self.ball.radius**2
        w2 = self.ball.contact_spacing**2
        return self.gravity * (20.0 * r2 - 5.0 * w2) / (28.0 * r2 - 5.0 * w2)

    @property
    def rail_offset_y(self) -> float:
        """m: rail axes at ±this, so that the contact points are W apart.

        The contact point lies on the line from the ball's centre to the rail axis, at R from
        the centre: y_contact = a R / (R + r_rail) = W/2.
        """
        R, rr = self.ball.radius, self.beam.rail_radius  # noqa: N806
        return 0.5 * self.ball.contact_spacing * (R + rr) / R

    @property
    def rail_axis_z(self) -> float:
        """m: rail axes' height above the hinge axis (the flange tips, less the rail radius)."""
        return self.beam.rail_axis_height

    @property
    def ball_rest_z(self) -> float:
        """m: the ball's centre above the hinge axis, resting on the rails (no penetration)."""
        R, rr = self.ball.radius, self.beam.rail_radius  # noqa: N806
        return self.rail_axis_z + math.sqrt((R + rr) ** 2 - self.rail_offset_y**2)

    @property
    def frame_skip(self) -> int:
        """Physics steps per control period."""
        n = round(self.control_period / self.timestep)
        if not math.isclose(n * self.timestep, self.control_period, rel_tol=1e-9):
            raise ValueError(
                f"timestep={self.timestep} must divide control_period={self.control_period}"
            )
        return n


def _quanser_bb01() -> BenchParams:
    """the Quanser BB01 of Nascimento (2021) (Table 1 and script; the BB01's public specifications).

    Where each number comes from and how far to trust it: ``docs/quanser.md``, "The preset's
    numbers". Derived numbers (the contact spacing, the tilt reach) are computed here from the
    geometry, never typed.
    """
    beam = TrackBeamParams()
    radius = 0.0127  # R, m: Nascimento (2021) Table 1 / script "R= 0.0127"; BB01 ball Ø 1 in
    # The ball touches each rail on the line from its centre to the rail's axis, R from its
    # centre: the contact points are R·s/(R + r_rail) apart.
    contact = beam.rail_spacing * radius / (radius + beam.rail_radius)
    # m: Nascimento (2021), "m=0.064"
    ball = BallParams(radius=radius, mass=0.064, contact_spacing=contact)
    linkage = LinkageParams()
    four_bar = FourBarLinkage(beam.length, linkage.lever_arm, linkage.link_length)
    travel = math.radians(linkage.servo_travel_deg)
    reach = min(-four_bar.beam_angle(-travel), four_bar.beam_angle(travel))
    return BenchParams(
        name="quanser",
        model_file="quanser_scene.xml",
        gravity=9.81,  # Nascimento (2021) Table 1 / script "g=9.81"
        ball=ball,
        beam=beam,
        linkage=linkage,
        tilt_limit_deg=math.degrees(reach),
        sensor_face_x=math.nan,  # no IR sensors: the track is the sensor
        end_face_x=beam.end_face_x,
        # The task's travel: the whole track is sensed; episodes end 7 mm short of the end
        # stops (0.187 m), before the ball strikes an end block. A task choice, not a spec.
        sensed_travel=0.18,
        reset_range=0.12,
        rolling_resistance=0.001,  # steel ball on a steel rod and a wire winding: as the UFPA bench
        pivot_height=0.200,  # m: the pivot above the table (visual; BB01 support arm, estimated)
        timestep=2e-3,
        # QuaRC runs Quanser's SRV02 labs at 500 Hz–1 kHz; 2 ms, one physics step per sample.
        control_period=2e-3,
        # QuaRC reads the DAQ and writes the amplifier command at the same sample instant.
        sensing_delay_frames=0,
        servo_model="srv02",
        sensor_model="track",
    )


PRESETS: dict[str, BenchParams] = {"ufpa": BenchParams(), "quanser": _quanser_bb01()}
"""Known benches: ``"ufpa"`` (the UFPA bench) and ``"quanser"`` (the BB01 of Nascimento (2021))."""


def bench_params(preset: str = "ufpa") -> BenchParams:
    """Return the :class:`BenchParams` of a named bench.

    Raises
    ------
    ValueError
        If ``preset`` is not one of :data:`PRESETS`.
    """
    try:
        return PRESETS[preset]
    except (KeyError, TypeError):
        raise ValueError(
            f"preset={preset!r} is not a known bench; allowed values: {sorted(PRESETS)}"
        ) from None
