"""Defaults of ``twin check`` that its parser shows, kept free of imports so that building
the ``twin`` parser stays cheap (the check's own modules import PyBullet and SciPy)."""

RESULTS = "check.json"
"""The file a check writes into its output folder, and a baseline folder must hold."""

DEFAULT_MARGIN = 0.10
"""Default baseline margin: 10 % of the bound's size (:attr:`twin.check.expect.Bound.scale`)."""

DEFAULT_LOW, DEFAULT_HIGH, DEFAULT_RESOLUTION = 0.0, 40.0, 0.1
"""Default push search bounds and resolution [N]: 0 N is the unpushed robot, 40 N ten times
the 4 N push the shipped Fig. 7 scenario assumes; 0.1 N takes nine rounds after the
bounds. A case whose high end is still rejected is reported as such, not as a threshold."""
