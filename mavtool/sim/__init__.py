"""Synthetic D435i + IMU + OptiTrack logs with exact ground truth."""
