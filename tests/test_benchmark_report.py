"""The benchmark's flaw ranking: a lost ball counts first, and a flaw that costs nothing is not
named the costliest."""

from __future__ import annotations

from ballbeam_apps.benchmark.report import flaw_verdict
from ballbeam_apps.benchmark.scoring import COSTLY_FRACTION, flaw_costs


def _rows(label: str, nominal: tuple[float, int], **variants: tuple[float, int]) -> list[dict]:
    rows = [{"scenario": "flaws", "controller": label, "variant": "nominal",
             "iae_m_s": nominal[0], "losses": nominal[1]}]  # fmt: skip
    rows += [
        {"scenario": "flaws", "controller": label, "variant": v, "iae_m_s": iae, "losses": lost}
        for v, (iae, lost) in variants.items()
    ]
    return rows


def test_the_flaw_whose_removal_cuts_the_iae_most_is_the_costliest() -> None:
    costs = flaw_costs(_rows("pd", (2.0, 0), no_slew=(1.8, 0), no_spikes=(1.98, 0)))["pd"]
    assert costs["costliest"] == "no_slew"
    assert abs(costs["variants"]["no_slew"]["cost_fraction"] - 0.1) < 1e-12
    assert flaw_verdict(costs) == "the costliest flaw is slew (10 % of its IAE)"


def test_a_lost_ball_outranks_any_iae() -> None:
    # With the spikes on, the nominal bench loses a ball (its IAE over a shorter episode is
    # small); switching them off saves it: that is the costliest flaw, whatever the IAE says.
    costs = flaw_costs(_rows("pd", (1.0, 1), no_slew=(0.5, 1), no_spikes=(1.6, 0)))["pd"]
    assert costs["costliest"] == "no_spikes"
    assert "saves 1 lost ball" in flaw_verdict(costs)


def test_no_flaw_named_when_none_costs_anything() -> None:
    # lqr_fast's case: every flaw's removal changes the IAE by well under 1 %.
    costs = flaw_costs(
        _rows("lqr_fast", (0.85, 0), no_pulse_resolution=(0.8499, 0), no_spikes=(0.851, 0))
    )["lqr_fast"]
    assert costs["costliest"] is None
    assert costs["max_cost_fraction"] < COSTLY_FRACTION
    assert flaw_verdict(costs) == (
        "no flaw costs more than 1 % of its IAE or saves a ball when switched off"
    )
