"""The depth camera (the pinhole model of :mod:`mavtool.sim.camera`) and the fixed rotation
between the camera's optical and body axes.

Frames: C is the camera optical frame (x right, y down, z forward); B is the camera-
centred body frame of SPEC §4.3 (FLU: x forward, y left, z up), in which the cube is
computed. ``R_B_C`` maps optical-frame vectors into B: x_B = z_C, y_B = -x_C, z_B = -y_C.
"""

from __future__ import annotations

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.sim.camera import PinholeCamera

#: rotation of the optical frame C in the body frame B (columns: C's axes in B)
R_B_C: FloatArray = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
R_C_B: FloatArray = R_B_C.T.copy()


#: RealSense D435i left infrared / depth intrinsics at 424x240 (SPEC §1, Table A-2)
D435I_DEPTH = PinholeCamera.d435i_infra1()
