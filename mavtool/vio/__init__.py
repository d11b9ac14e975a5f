"""Stereo visual-inertial odometry (an MSCKF, docs/methods.md §9): front end, IMU state and propagation, stereo measurement update."""
