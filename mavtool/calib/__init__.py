"""Calibrations: IMU noise (Allan variance), camera-mocap extrinsics, dynamics identification."""
