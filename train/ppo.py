"""Train a policy on BallBeam-v0: ``python train/ppo.py [--algo ppo|ppo_lstm|sac] ...``.

A thin script over :func:`ballbeam_apps.training.main` (also ``ballbeam train``); see
``--help`` and ``docs/learning.md``.
"""

import sys

from ballbeam_apps.training import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
