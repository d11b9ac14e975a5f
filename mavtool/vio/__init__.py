"""Stereo visual-inertial odometry: front end, filter and their parameters."""
