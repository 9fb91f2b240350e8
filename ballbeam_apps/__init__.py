"""The applications built on the simulation and the controllers: the ``ballbeam`` command.

The benchmark (:mod:`ballbeam_apps.benchmark`), training (:mod:`ballbeam_apps.training`), the
speed measurements (:mod:`ballbeam_apps.perf`) and the reports. This package sits on top: it
imports :mod:`controllers` and :mod:`ballbeam_env`, and neither of them imports it.
"""
