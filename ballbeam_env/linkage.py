"""The closed kinematic chain that lifts a beam pivoted at one end (the Quanser BB01).

Nascimento (2021) (Fig. 10, Eq. 4.8) links the servo angle θ to the beam angle α by α = (d/L) θ. On
the bench the relation is a four-bar linkage: the ground (pivot to servo shaft), the beam (pivot to
the link joint, length L), the coupling link (length ℓ) and the servo's arm (lever arm d). This
module solves it exactly, in the beam's vertical plane:

* the pivot P at the origin, x along the level beam toward its lifted end, z up;
* the link joint on the beam E(α) = L (cos α, −sin α): α > 0 lowers the lifted (+x) end, the
  project's sign (docs/interface.md);
* the servo shaft S = (L − d, −ℓ), below the level link joint by the link's length, the arm
  tip T(θ) = S + d (cos θ, −sin θ): θ > 0 turns the arm down, so it lowers the +x end too;
* at θ = 0 the arm is horizontal and the link vertical, so E moves perpendicular to the beam
  and dα/dθ = d/L exactly there (Eq. 4.8 is the linkage's first-order term).

The same geometry is in ``assets/quanser_bb01.xml``, where MuJoCo closes the chain with an
equality ``connect`` constraint; ``tests/test_quanser.py`` checks that the two agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["FourBarLinkage"]


@dataclass(frozen=True)
class FourBarLinkage:
    """Exact kinematics of the servo-arm / link / beam chain (angles in rad, lengths in m).

    Parameters
    ----------
    beam_length : float
        L: pivot to the link joint on the beam.
    lever_arm : float
        d: servo shaft to the arm's joint with the link.
    link_length : float
        ℓ: the coupling link, joint to joint.
    """

    beam_length: float
    lever_arm: float
    link_length: float

    def __post_init__(self) -> None:
        for name in ("beam_length", "lever_arm", "link_length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"FourBarLinkage.{name}={value!r} must be a positive length")
        if self.lever_arm >= self.link_length:
            # Otherwise the arm could pass through the link's line (a toggle position) within
            # its working range and the branch chosen below would not be the bench's.
            raise ValueError("FourBarLinkage: the lever arm must be shorter than the link")

    @property
    def first_order_gain(self) -> float:
        """dα/dθ at level, = d/L (Nascimento (2021) Eq. 4.8)."""
        return self.lever_arm / self.beam_length

    def beam_angle(self, theta: float) -> float:
        """α, rad, that the servo angle ``theta`` (rad) gives the beam.

        The link closes |E(α) − T(θ)| = ℓ, i.e. u cos α + v sin α = w with u = L − d + d cos θ,
        v = ℓ + d sin θ, w = (L² + u² + v² − ℓ²)/(2L); the branch through α = 0 at θ = 0 is
        α = atan2(v, u) − acos(w/√(u² + v²)).

        Raises
        ------
        ValueError
            If the linkage cannot reach ``theta`` (it cannot within ±90°).
        """
        L, d, ell = self.beam_length, self.lever_arm, self.link_length  # noqa: N806
        u = L - d + d * math.cos(theta)
        v = ell + d * math.sin(theta)
        rho = math.hypot(u, v)
        w = (L * L + rho * rho - ell * ell) / (2.0 * L)
        if not abs(w) <= rho:
            raise ValueError(f"beam_angle: the linkage cannot reach theta={theta!r} rad")
        return math.atan2(v, u) - math.acos(w / rho)

    def servo_angle(self, alpha: float) -> float:
        """θ, rad, that holds the beam at ``alpha`` (rad): :meth:`beam_angle` inverted.

        With p = L cos α − (L − d), q = ℓ − L sin α (E − S), the arm tip closes
        p cos θ − q sin θ = (p² + q² + d² − ℓ²)/(2d); the branch through θ = 0 at α = 0 is
        θ = acos(w'/√(p² + q²)) − atan2(q, p).

        Raises
        ------
        ValueError
            If no arm position gives ``alpha``.
        """
        L, d, ell = self.beam_length, self.lever_arm, self.link_length  # noqa: N806
        p = L * math.cos(alpha) - (L - d)
        q = ell - L * math.sin(alpha)
        rho = math.hypot(p, q)
        w = (rho * rho + d * d - ell * ell) / (2.0 * d)
        if not abs(w) <= rho:
            raise ValueError(f"servo_angle: no arm position gives alpha={alpha!r} rad")
        return math.acos(w / rho) - math.atan2(q, p)

    def link_angle(self, theta: float, alpha: float) -> float:
        """The link's angle relative to the servo arm, rad (the MJCF's ``link_joint``).

        The link points from the arm tip T(θ) to the beam's joint E(α); its absolute angle,
        a rotation about +y from vertical, is atan2(Δx, Δz), and the arm has turned by θ.
        """
        L, d, ell = self.beam_length, self.lever_arm, self.link_length  # noqa: N806
        dx = L * math.cos(alpha) - (L - d) - d * math.cos(theta)
        dz = -L * math.sin(alpha) + ell + d * math.sin(theta)
        return math.atan2(dx, dz) - theta

    def gain(self, theta: float, step: float = 1e-6) -> float:
        """dα/dθ at ``theta`` (central difference of :meth:`beam_angle`)."""
        return (self.beam_angle(theta + step) - self.beam_angle(theta - step)) / (2.0 * step)
