"""``ballbeam fit``: a bench file fitted to a saved firmware log, simulation-based.

- :mod:`~ballbeam_apps.fitting.log`: the log parser (robust to garbage, truncation, gaps).
- :mod:`~ballbeam_apps.fitting.simulate`: the fitted parameters, their prior ranges, and
  logs simulated on a bench by the faithful firmware loop.
- :mod:`~ballbeam_apps.fitting.features`: a log's statistics.
- :mod:`~ballbeam_apps.fitting.model`: the regression and its calibrated uncertainties.
- :mod:`~ballbeam_apps.fitting.training_logs`: the simulated training logs.
- :mod:`~ballbeam_apps.fitting.fit`: :func:`fit_log`; :mod:`~ballbeam_apps.fitting.cli`.
"""

from ballbeam_apps.fitting.cli import main

__all__ = ["main"]
