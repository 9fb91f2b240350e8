"""The environments' reward: tracking, tilt and smoothness parts, dm_control style, in [0, 1]."""

from __future__ import annotations

import dataclasses
import math

from ballbeam_env.checks import attributes

__all__ = ["RewardWeights", "reward", "tolerance"]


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
        names = ("tracking", "tilt", "smooth", "tracking_bound", "tracking_margin")
        attributes(self, non_negative=names)
        if not math.isclose(self.tracking + self.tilt + self.smooth, 1.0, rel_tol=1e-9):
            raise ValueError("RewardWeights: tracking + tilt + smooth must equal 1")
        if self.tracking_margin == 0:
            raise ValueError("RewardWeights.tracking_margin must be > 0")


def reward(
    w: RewardWeights, error: float, action: float, last_action: float
) -> tuple[float, dict[str, float]]:
    """One step's reward and its parts (``info``'s ``reward_tracking``, ``reward_tilt``,
    ``reward_smooth``), for a tracking error ``x − x_ref`` in m and actions in [−1, 1]."""
    tracking = w.tracking * tolerance(error, w.tracking_bound, w.tracking_margin)
    tilt = w.tilt * (1.0 - action * action)
    change = 0.5 * (action - last_action)
    smooth = w.smooth * (1.0 - change * change)
    return tracking + tilt + smooth, {
        "reward_tracking": tracking,
        "reward_tilt": tilt,
        "reward_smooth": smooth,
    }
