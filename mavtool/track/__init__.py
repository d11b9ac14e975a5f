"""Obstacle tracking: constant-velocity Kalman filter with global association (SPEC §5)."""

from mavtool.track.tracker import Track, Tracker, bounded, predict

__all__ = ["Track", "Tracker", "bounded", "predict"]
