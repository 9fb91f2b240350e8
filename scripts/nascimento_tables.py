"""Print Nascimento (2021)'s design numbers and step-response table as Markdown.

The tables of ``docs/nascimento2021.md``. Usage (from the repository root)::

    python scripts/nascimento_tables.py > nascimento_tables.md

Three sections: the gains of §5.1–5.2 beside python-control's, the closed-loop eigenvalues of
Tables 2–4 beside python-control's, and the simulated overshoot and settling of every loop
beside what the paper reads off its figures (:mod:`controllers.state_feedback.tables`).
"""

from __future__ import annotations

import argparse

from controllers.state_feedback import (
    gains_markdown,
    lqr_markdown,
    nascimento_response_table,
    response_table_markdown,
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-step", type=float, default=1.0, help="step time, s (paper: 1 s)")
    parser.add_argument("--dt", type=float, default=1e-3, help="sample period, s")
    args = parser.parse_args(argv)
    print("### Gains (§5.1, §5.2)\n")
    print(gains_markdown())
    print("### LQR eigenvalues (§5.3, Tables 2–4)\n")
    print(lqr_markdown())
    print(f"### Step responses (step at t = {args.t_step:g} s, exact simulation)\n")
    print(response_table_markdown(nascimento_response_table(t_step=args.t_step, dt=args.dt)))


if __name__ == "__main__":
    main()
