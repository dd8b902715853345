"""Learning from logs: a decision log's format, its replay, inverse active inference and off-policy evaluation.

- :mod:`~bandits.decision_log`: the log (netCDF, ``log/1``), from a run or built by hand;
- :mod:`~evaluation.logs.csv_log`: a user's CSV log converted;
- :mod:`~evaluation.logs.replay`: the beliefs before each logged decision, and what they imply;
- :mod:`~evaluation.logs.inverse_aif`: gamma and the preference that explain the choices (NUTS);
- :mod:`~evaluation.logs.off_policy`: IPS, SNIPS, doubly robust and PDIS estimates of another policy's value;
- :mod:`~evaluation.logs.figures`: the fit's and the evaluation's figures.
"""

from bandits.decision_log import check_log, has_propensity, logs_from_experiment, make_log, read_log, write_log

__all__ = ["check_log", "has_propensity", "logs_from_experiment", "make_log", "read_log", "write_log"]
