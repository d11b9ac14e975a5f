"""mavtool: flight-log evaluation for vision-based obstacle avoidance on MAVs.

The library is importable without the command line: ``mavtool.io`` reads logs and
trajectory files, ``mavtool.metrics`` computes the thesis's trajectory metrics,
``mavtool.sim`` writes synthetic logs, ``mavtool.calib`` holds the calibrations.
"""

__version__ = "0.1.0"
