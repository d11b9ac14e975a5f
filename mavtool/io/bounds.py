"""Plausibility bounds of the inputs: values beyond them are corrupt, not measurements."""

from __future__ import annotations

#: stamps must fit int64 nanoseconds (the unit of logs and EuRoC files): |t| < 2^63 ns, seconds
MAX_ABS_STAMP_S = 9.2e9
#: a position farther from the origin than this is not a trajectory in metres (the Moon is at
#: 3.8e8 m); squares of larger values would also overflow a closed-form alignment near 1e154 m
MAX_ABS_POSITION_M = 1e9
