"""One way to name a trajectory on the command line: a file or ``LOG:TOPIC``.

``flight.bag:/vrpn_client_node/bebop/pose`` reads a pose topic from a log (see
:mod:`mavtool.io.poses`), ``run.mcap:/tf:world.base_link`` a TF chain; anything else is a
trajectory file (TUM, EuRoC csv, KITTI; see :mod:`mavtool.io.trajfile`).
"""

from __future__ import annotations

import os
from pathlib import Path

from mavtool.io.trajfile import TrajFormat, read_trajectory
from mavtool.trajectory import Trajectory


def split_spec(spec: str) -> tuple[Path, str | None]:
    """The file (or ROS 2 bag folder) that ``spec`` reads and its topic: (log, topic) of
    ``LOG:TOPIC``, else (``spec``, None)."""
    if ":" in spec and not Path(spec).is_file():
        from mavtool.io.poses import parse_log_spec

        parsed = parse_log_spec(spec)
        if parsed is not None:
            return parsed
    return Path(spec), None


def source_path(spec: str) -> Path:
    """The file (or ROS 2 bag folder) that ``spec`` reads: the log of ``LOG:TOPIC``, else ``spec`` itself."""
    return split_spec(spec)[0]


def is_log_spec(spec: str) -> bool:
    """Whether ``spec`` names a topic of a log (``LOG:TOPIC``) rather than a trajectory file."""
    return source_path(spec) != Path(spec)


def load_trajectory(
    spec: str, fmt: TrajFormat | None = None, times: str | os.PathLike[str] | None = None, name: str | None = None
) -> Trajectory:
    """Read the trajectory named by ``spec`` (a file, or ``LOG:TOPIC``)."""
    if ":" in spec and not Path(spec).is_file():  # the log readers are imported only when needed
        from mavtool.io.poses import parse_log_spec, read_pose_topic

        parsed = parse_log_spec(spec)
        if parsed is not None:
            log_path, topic = parsed
            return read_pose_topic(log_path, topic, name=name or topic)
    return read_trajectory(Path(spec), fmt, times, name)
