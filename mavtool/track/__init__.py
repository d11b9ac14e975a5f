"""Obstacle tracking: constant-velocity Kalman filter with global association (docs/methods.md §5)."""

from mavtool.track.tracker import Track, Tracker, bounded, predict

__all__ = ["Track", "Tracker", "bounded", "predict"]
