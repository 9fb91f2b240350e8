"""Compare controllers on BallBeam-v0: ``python train/evaluate.py --controllers pd,ppo``.

A thin script over :func:`ballbeam_apps.training.evaluate_main`; see ``--help`` and
``docs/learning.md``.
"""

import sys

from ballbeam_apps.training import evaluate_main

if __name__ == "__main__":
    sys.exit(evaluate_main(sys.argv[1:]))
