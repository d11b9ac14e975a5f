"""The VIO run over a log: its inputs (stereo pairs, IMU, calibration, truth), the run, its outputs."""
