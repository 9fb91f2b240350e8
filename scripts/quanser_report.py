"""Nascimento (2021)'s designs on its own bench: linear simulation against the MuJoCo BB01.

For the paper's third pole set (−4.5 ± 1i, −6 ± 2i, §5.2) and its Q = diag(1, 0, 1, 0),
R = 0.002 LQR (§5.3 Table 3), a 0.05 m step from the middle of the beam, this prints (Markdown):

1. the plant numbers that part the bench from the paper's model: the effective rolling radius
   on the two rods, the push of the beam's angular acceleration on the ball, the linkage's
   α(θ) against Eq. 4.8, the SRV02's limits and the track's quantisation;
2. overshoot and 2 % settling time, one row per departure added (linear models, then the
   MuJoCo bench with each of its parts switched on in turn), state feedback and observer;
3. what the bench's uncertain numbers do (rolling resistance, the SRV02 loop's tuning, the
   track's noise and calibration) and where the servo's limits bind (larger steps);
4. the return of both controllers on the registered ``BallBeamQuanser-v0`` (30 s episodes,
   random steps), the basis of its ``reward_threshold``.

The computations are :mod:`ballbeam_apps.reports.quanser`.

Usage (from the repository root; about a minute on one core)::

    nice -n 10 python scripts/quanser_report.py [--episodes 20] [--seeds 3]
"""

from __future__ import annotations

import argparse

from ballbeam_apps.reports.quanser import (
    limits_section,
    plant_section,
    staged_section,
    threshold_section,
    uncertainty_section,
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per controller")
    parser.add_argument("--seeds", type=int, default=3, help="noise/randomisation seeds")
    parser.add_argument("--seed", type=int, default=0, help="episode seed of the staged table")
    parser.add_argument("--skip-returns", action="store_true", help="skip the return section")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.seeds < 1:
        parser.error("--episodes and --seeds must be at least 1")
    sections = [plant_section(), staged_section(args.seed), uncertainty_section(args.seeds)]
    sections.append(limits_section())
    if not args.skip_returns:
        sections.append(threshold_section(args.episodes))
    print("\n\n".join(sections))


if __name__ == "__main__":
    main()
