"""Stereo visual-inertial odometry (MSCKF): IMU state, propagation, initialisation, updates."""
