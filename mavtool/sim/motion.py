"""Smooth analytic motions with exact derivatives: the MAV body and moving obstacles.

Everything here is a sum of sinusoids (C-infinity), so position, velocity, acceleration
and jerk are exact closed forms, and the IMU model can compute specific force and
angular rate without numerical differentiation.

Frames and units: W is the mocap world (z up, metres); the MAV body frame B is FLU
(x forward, y left, z up) and the IMU frame I coincides with B (Table A-2's rotation
maps FLU axes to the optical frame). Times are float64 seconds of true time.

MAV attitude: yaw psi(t) is a sum of sinusoids; roll and pitch follow the horizontal
acceleration as a quadrotor's thrust direction must (small-angle differential
flatness): in the yaw-aligned frame, pitch theta = a_fwd / g and roll phi = -a_left / g.
R_W_B = Rz(psi) Ry(theta) Rx(phi) (ZYX Euler) and the body rate follows from the Euler
rates: omega_B = [phi' - psi' sin(theta), theta' cos(phi) + psi' cos(theta) sin(phi),
-theta' sin(phi) + psi' cos(theta) cos(phi)].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
G = 9.81
"""Gravity magnitude (m/s^2); g_W = (0, 0, -G)."""


@dataclass(frozen=True)
class Sinusoids:
    """f(t) = offset + rate * t + sum_k amp_k sin(omega_k t + phase_k) for one scalar signal.

    Units: whatever the signal is (m, rad); omega in rad/s, rate in units/s.
    """

    offset: float = 0.0
    amp: tuple[float, ...] = ()
    omega: tuple[float, ...] = ()
    phase: tuple[float, ...] = ()
    rate: float = 0.0

    def __post_init__(self) -> None:
        if not (len(self.amp) == len(self.omega) == len(self.phase)):
            raise ValueError("Sinusoids: amp, omega and phase need the same length")

    def derivative(self, t: FloatArray, order: int) -> FloatArray:
        """The ``order``-th time derivative at times ``t`` (s); order 0 is the value."""
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros_like(t)
        if order == 0:
            out += self.offset + self.rate * t
        elif order == 1:
            out += self.rate
        if self.amp:
            a = np.asarray(self.amp)
            w = np.asarray(self.omega)
            ph = np.asarray(self.phase)
            arg = t[..., None] * w + ph + order * np.pi / 2.0  # d^n/dt^n sin(x) = sin(x + n pi/2)
            out += (a * w**order * np.sin(arg)).sum(axis=-1)
        return out

    def max_abs_derivative(self, order: int) -> float:
        """Upper bound of |d^order f / dt^order| (sum of amplitudes)."""
        bound = sum(abs(a) * abs(w) ** order for a, w in zip(self.amp, self.omega, strict=True))
        return bound + (abs(self.rate) if order == 1 else 0.0)

    def to_dict(self) -> dict[str, object]:
        return {"offset": self.offset, "amp": self.amp, "omega": self.omega, "phase": self.phase, "rate": self.rate}


@dataclass(frozen=True)
class BodyState:
    """Kinematic state of a moving frame X at n times (true time).

    Attributes:
        t: (n,) s.  p_W, v_W, a_W: (n, 3) position (m), velocity (m/s), acceleration (m/s^2) of X in W.
        R_W_X: (n, 3, 3) orientation.  omega_X: (n, 3) angular velocity of X relative to W,
        expressed in X (rad/s), what a gyro fixed to X measures.
    """

    t: FloatArray
    p_W: FloatArray
    v_W: FloatArray
    a_W: FloatArray
    R_W_X: FloatArray
    omega_X: FloatArray

    @property
    def T_W_X(self) -> FloatArray:
        T = np.zeros((len(self.t), 4, 4))
        T[:, :3, :3] = self.R_W_X
        T[:, :3, 3] = self.p_W
        T[:, 3, 3] = 1.0
        return T


def euler_zyx_matrix(phi: FloatArray, theta: FloatArray, psi: FloatArray) -> FloatArray:
    """R = Rz(psi) Ry(theta) Rx(phi), (n, 3, 3)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    R = np.empty((*np.shape(phi), 3, 3))
    R[..., 0, 0] = cp * ct
    R[..., 0, 1] = cp * st * sf - sp * cf
    R[..., 0, 2] = cp * st * cf + sp * sf
    R[..., 1, 0] = sp * ct
    R[..., 1, 1] = sp * st * sf + cp * cf
    R[..., 1, 2] = sp * st * cf - cp * sf
    R[..., 2, 0] = -st
    R[..., 2, 1] = ct * sf
    R[..., 2, 2] = ct * cf
    return R


@dataclass(frozen=True)
class MavMotion:
    """MAV body (= IMU) trajectory: per-axis position sinusoids in W and a yaw signal.

    Roll and pitch follow from the acceleration (module docstring), so the attitude is
    that of a quadrotor flying the path. ``tilt_from_accel=False`` keeps the body level.
    """

    x: Sinusoids
    y: Sinusoids
    z: Sinusoids
    yaw: Sinusoids = field(default_factory=Sinusoids)
    tilt_from_accel: bool = True

    def _axes(self, t: FloatArray, order: int) -> FloatArray:
        return np.stack([s.derivative(t, order) for s in (self.x, self.y, self.z)], axis=-1)

    def state(self, t: FloatArray) -> BodyState:
        """Exact kinematic state of the body frame B at true times ``t`` (s)."""
        t = np.asarray(t, dtype=np.float64)
        p = self._axes(t, 0)
        v = self._axes(t, 1)
        a = self._axes(t, 2)
        psi = self.yaw.derivative(t, 0)
        dpsi = self.yaw.derivative(t, 1)
        if self.tilt_from_accel:
            j = self._axes(t, 3)
            c, s = np.cos(psi), np.sin(psi)
            a_fwd = c * a[:, 0] + s * a[:, 1]
            a_left = -s * a[:, 0] + c * a[:, 1]
            # d/dt of the yaw-frame accelerations (rotation of the frame adds the psi' terms)
            j_fwd = c * j[:, 0] + s * j[:, 1] + dpsi * a_left
            j_left = -s * j[:, 0] + c * j[:, 1] - dpsi * a_fwd
            theta, dtheta = a_fwd / G, j_fwd / G
            phi, dphi = -a_left / G, -j_left / G
        else:
            theta = dtheta = phi = dphi = np.zeros_like(t)
        R = euler_zyx_matrix(phi, theta, psi)
        omega = np.stack(
            [
                dphi - dpsi * np.sin(theta),
                dtheta * np.cos(phi) + dpsi * np.cos(theta) * np.sin(phi),
                -dtheta * np.sin(phi) + dpsi * np.cos(theta) * np.cos(phi),
            ],
            axis=-1,
        )
        return BodyState(t, p, v, a, R, omega)

    def max_speed_bound(self) -> float:
        """Upper bound of the speed (m/s)."""
        return float(np.sqrt(sum(s.max_abs_derivative(1) ** 2 for s in (self.x, self.y, self.z))))

    def to_dict(self) -> dict[str, object]:
        return {
            "x": self.x.to_dict(),
            "y": self.y.to_dict(),
            "z": self.z.to_dict(),
            "yaw": self.yaw.to_dict(),
            "tilt_from_accel": self.tilt_from_accel,
        }


def smooth_triangle(period_s: float, harmonics: int = 5) -> Sinusoids:
    """A smooth back-and-forth signal in [-1, 1]: the triangle wave's Fourier series truncated
    to ``harmonics`` odd terms and rescaled to peak 1 (near-constant speed, smooth turns).

    The speed on the straight parts is about 4 / period (units of the half-stroke per second).
    """
    n = np.arange(harmonics) * 2 + 1
    coef = (8.0 / np.pi**2) * ((-1.0) ** ((n - 1) // 2)) / n**2
    coef = coef / np.abs(coef).sum()  # peak value 1 at t = period/4
    w = 2.0 * np.pi / period_s * n
    return Sinusoids(0.0, tuple(float(c) for c in coef), tuple(float(x) for x in w), tuple(0.0 for _ in n))


@dataclass(frozen=True)
class LinearWalk:
    """An obstacle walking back and forth on the segment start -> end (W, m), heading fixed along it.

    s(t) = smooth_triangle(t + phase), position = mid + s (end - start) / 2. The box yaw is the
    segment direction (a 0.8 x 0.8 m walker's box looks the same both ways).
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    speed_mps: float = 1.2
    phase_s: float = 0.0
    harmonics: int = 5

    def _signal(self) -> Sinusoids:
        length = float(np.linalg.norm(np.subtract(self.end, self.start)))
        # straight-part speed of smooth_triangle is ~ 2 * half_stroke * 2 / period
        period = 2.0 * length / self.speed_mps
        return smooth_triangle(period, self.harmonics)

    def centre_yaw(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(centre (n,3) m, velocity (n,3) m/s, yaw (n,) rad) at true times ``t`` (s)."""
        t = np.asarray(t, dtype=np.float64) + self.phase_s
        sig = self._signal()
        a = np.asarray(self.start, dtype=np.float64)
        b = np.asarray(self.end, dtype=np.float64)
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        s = sig.derivative(t, 0)
        ds = sig.derivative(t, 1)
        yaw = float(np.arctan2(half[1], half[0]))
        return mid + s[:, None] * half, ds[:, None] * half, np.full(t.shape, yaw)

    def to_dict(self) -> dict[str, object]:
        return {
            "kind": "linear_walk",
            "start": self.start,
            "end": self.end,
            "speed_mps": self.speed_mps,
            "phase_s": self.phase_s,
        }


@dataclass(frozen=True)
class Static:
    """An obstacle at rest: centre (W, m) and yaw (rad)."""

    center: tuple[float, float, float]
    yaw: float = 0.0

    def centre_yaw(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.asarray(t, dtype=np.float64)
        n = t.shape[0]
        return np.tile(np.asarray(self.center, float), (n, 1)), np.zeros((n, 3)), np.full(n, self.yaw)

    def to_dict(self) -> dict[str, object]:
        return {"kind": "static", "center": self.center, "yaw": self.yaw}


ObstacleMotion = LinearWalk | Static
