"""Stereo visual-inertial odometry building blocks (docs/methods.md §9)."""
