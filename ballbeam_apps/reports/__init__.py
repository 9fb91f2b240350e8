"""Report computations that ``scripts/`` print: the closed-loop square test on the UFPA bench
(:mod:`.closed_loop`, :mod:`.closed_loop_tables`) and the Quanser step runs (:mod:`.quanser`).

Every episode runs through :func:`ballbeam_env.rollout.run_episode`.
"""
