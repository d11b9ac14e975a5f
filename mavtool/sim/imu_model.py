"""D435i IMU model (BMI055): specific force and angular rate with white noise and bias random walk.

Model (docs/methods.md §1, thesis App. A-1, Kalibr's discrete-time convention), per axis:

    a_meas[k] = f_I(t_k) + b_a(t_k) + n_a[k],   f_I = R_W_I^T (a_W - g_W),  g_W = (0, 0, -9.81)
    w_meas[k] = omega_I(t_k) + b_g(t_k) + n_g[k]

- White noise: n[k] ~ N(0, sigma^2) with sigma = N * sqrt(rate_nominal), N the noise density
  (accel 1.317e-3 m/s^2/sqrt(Hz), gyro 1.143e-4 rad/s/sqrt(Hz), Table A-1). Its Allan
  deviation is N / sqrt(tau).
- Bias random walk: b(t_k) = b(t_{k-1}) + K sqrt(t_k - t_{k-1}) w[k], w ~ N(0, 1), i.e. Brownian
  motion sampled exactly at the (irregular) sample times; at the nominal rate this is the
  per-sample sigma K / sqrt(rate) (accel 3.163e-4 m/s^3/sqrt(Hz), gyro 3.013e-6 rad/s^2/sqrt(Hz)).
  Initial biases are drawn from N(0, initial_bias_std^2) per axis.
- Clocks: accelerometer (~250 Hz) and gyroscope (~400 Hz) sample on their own clocks, each
  with its own start phase, a rate error in ppm and Gaussian jitter of the sample instants
  (stamps are the true sample instants: the jitter is irregular sampling, not stamp error).
- Camera-IMU time shift (Table A-2, 6.81776 ms, Kalibr convention t_imu = t_cam + shift):
  IMU stamps are true time; camera stamps are true exposure time minus the shift (see
  :mod:`mavtool.sim.generate`).
- The IMU frame I is the body frame B (FLU); readings are published as realsense-ros does,
  in the IMU frame named in the message header.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from mavtool.camera import D435I_IMU_NOISE
from mavtool.params import Params
from mavtool.sim.motion import BodyState, G, MavMotion

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ImuNoise(Params):
    """Table A-1 noise densities and the initial-bias spread.

    accel_white: m/s^2/sqrt(Hz); accel_walk: m/s^3/sqrt(Hz); gyro_white: rad/s/sqrt(Hz);
    gyro_walk: rad/s^2/sqrt(Hz); initial biases: std of the per-axis start value (m/s^2, rad/s).
    Densities and spreads are >= 0 (0 switches that noise off).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "accel_white": ">= 0", "accel_walk": ">= 0", "gyro_white": ">= 0", "gyro_walk": ">= 0",
        "accel_bias_init_std": ">= 0", "gyro_bias_init_std": ">= 0",
    }

    accel_white: float = D435I_IMU_NOISE["accel_white"]
    accel_walk: float = D435I_IMU_NOISE["accel_walk"]
    gyro_white: float = D435I_IMU_NOISE["gyro_white"]
    gyro_walk: float = D435I_IMU_NOISE["gyro_walk"]
    accel_bias_init_std: float = 0.02
    gyro_bias_init_std: float = 2e-3

    @classmethod
    def noise_free(cls) -> ImuNoise:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ImuClock(Params):
    """One sensor clock: nominal rate (Hz, > 0; by default the D435i accelerometer's 250 Hz), start
    phase (s, within the first sample period), rate error (ppm, a period that stays > 0) and jitter
    std of the sample instants (s, below the sample period: the stamps stay increasing)."""

    LIMITS: ClassVar[Mapping[str, str]] = {
        "rate_hz": "> 0", "phase_s": ">= 0", "rate_error_ppm": "(-1e6, 1e6)", "jitter_s": ">= 0",
    }
    rate_hz: float = 250.0
    phase_s: float = 0.0
    rate_error_ppm: float = 0.0
    jitter_s: float = 0.0

    @property
    def period_s(self) -> float:
        """The actual sample period (s): the nominal one stretched by the rate error."""
        return (1.0 + 1e-6 * self.rate_error_ppm) / self.rate_hz

    def check(self) -> None:
        period = self.period_s
        self.require(period > 0.0 and np.isfinite(period), "rate_hz", "must give a finite sample period")
        self.require(self.phase_s < period, "phase_s", f"must be < the sample period ({period:g} s)")
        self.require(self.jitter_s < period, "jitter_s", f"must be < the sample period ({period:g} s)")

    def stamps(self, t0: float, t1: float, rng: np.random.Generator) -> FloatArray:
        """Sample instants in [t0, t1) (true time, s), strictly increasing."""
        dt = self.period_s
        n = max(int(np.floor((t1 - t0 - self.phase_s) / dt)), 0)
        t: FloatArray = t0 + self.phase_s + dt * np.arange(n, dtype=np.float64)
        if self.jitter_s > 0.0 and n:
            t += np.clip(rng.standard_normal(n) * self.jitter_s, -0.3 * dt, 0.3 * dt)
        out: FloatArray = t[(t >= t0) & (t < t1)]
        return out


@dataclass(frozen=True)
class ImuParams(Params):
    """The IMU: two clocks, the noise model and the camera-IMU time shift (s, t_imu = t_cam + shift;
    within +-1 s, the size of an offset a calibration estimates)."""

    LIMITS: ClassVar[Mapping[str, str]] = {"time_shift_cam_imu_s": "[-1, 1]"}

    accel_clock: ImuClock = ImuClock(250.0, 0.0011, 12.0, 20e-6)
    gyro_clock: ImuClock = ImuClock(400.0, 0.0003, -7.0, 15e-6)
    noise: ImuNoise = ImuNoise()
    time_shift_cam_imu_s: float = 6.81776e-3

    def to_dict(self) -> dict[str, object]:
        n = self.noise
        return {
            "accelerometer_noise_density": n.accel_white,
            "accelerometer_random_walk": n.accel_walk,
            "gyroscope_noise_density": n.gyro_white,
            "gyroscope_random_walk": n.gyro_walk,
            "accel_bias_init_std": n.accel_bias_init_std,
            "gyro_bias_init_std": n.gyro_bias_init_std,
            "accel_rate_hz": self.accel_clock.rate_hz,
            "gyro_rate_hz": self.gyro_clock.rate_hz,
            "accel_clock": vars(self.accel_clock),
            "gyro_clock": vars(self.gyro_clock),
            "timeshift_cam_imu_s": self.time_shift_cam_imu_s,
            "units": "accel m/s^2/sqrt(Hz), m/s^3/sqrt(Hz); gyro rad/s/sqrt(Hz), rad/s^2/sqrt(Hz)",
        }


def specific_force_I(state: BodyState) -> FloatArray:
    """f_I = R_W_I^T (a_W - g_W), (n, 3) m/s^2: what an ideal accelerometer on I reads."""
    a_minus_g = state.a_W + np.array([0.0, 0.0, G])
    return np.einsum("nji,nj->ni", state.R_W_X, a_minus_g)


def random_walk(
    t: FloatArray, density: float, b_prev: FloatArray, t_prev: float, rng: np.random.Generator
) -> FloatArray:
    """Brownian motion b(t) (n, 3) continuing from b(t_prev) = b_prev: increments density sqrt(dt) N(0, 1).

    Pass ``t_prev = t[0]`` to start the walk at ``b_prev`` on the first stamp.
    """
    n = t.shape[0]
    steps = rng.standard_normal((n, 3))
    if n == 0:
        return np.zeros((0, 3))
    dt = np.diff(t, prepend=t_prev)
    steps *= density * np.sqrt(np.maximum(dt, 0.0))[:, None]
    return b_prev + np.cumsum(steps, axis=0)


@dataclass(frozen=True)
class BiasTrack:
    """True biases on the merged (sorted, unique) accel+gyro stamp grid ``t`` (s)."""

    t: FloatArray
    b_a: FloatArray
    b_g: FloatArray

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Biases at stamps that belong to the grid (exact lookup)."""
        idx = np.searchsorted(self.t, t)
        return self.b_a[idx], self.b_g[idx]


def simulate_biases(
    t_accel: FloatArray,
    t_gyro: FloatArray,
    noise: ImuNoise,
    rngs: tuple[np.random.Generator, np.random.Generator],
    b_prev: tuple[FloatArray, FloatArray],
    t_prev: float | None = None,
) -> BiasTrack:
    """Bias random walks on the union of both clocks' stamps (exact Brownian sampling), continuing
    from the biases ``b_prev = (b_a, b_g)`` at ``t_prev`` (None: start there on the first stamp).
    ``rngs``: the accelerometer's and the gyroscope's bias streams."""
    t = np.union1d(t_accel, t_gyro)
    t0 = float(t[0]) if t_prev is None and len(t) else (t_prev or 0.0)
    b_a = random_walk(t, noise.accel_walk, b_prev[0], t0, rngs[0])
    b_g = random_walk(t, noise.gyro_walk, b_prev[1], t0, rngs[1])
    return BiasTrack(t, b_a, b_g)


@dataclass(frozen=True)
class ImuWindow:
    """IMU output over one time window: accel stamps/readings, gyro stamps/readings, true biases."""

    t_accel: FloatArray
    accel: FloatArray
    t_gyro: FloatArray
    gyro: FloatArray
    bias: BiasTrack


class ImuSimulator:
    """Generates the IMU streams of a body motion window by window (deterministic per seed).

    Each random stream (clock jitter, accel/gyro white noise, accel/gyro bias walks) has its own
    generator, so the output does not depend on how the time span is cut into windows.
    """

    def __init__(self, motion: MavMotion, params: ImuParams, duration_s: float, seed_seq: np.random.SeedSequence) -> None:
        self.motion = motion
        self.params = params
        r_clock_a, r_clock_g, r_init, r_ba, r_bg, r_wa, r_wg = (np.random.default_rng(s) for s in seed_seq.spawn(7))
        self.t_accel_all = params.accel_clock.stamps(0.0, duration_s, r_clock_a)
        self.t_gyro_all = params.gyro_clock.stamps(0.0, duration_s, r_clock_g)
        self.b0 = initial_biases(params.noise, r_init)
        self._rng_bias = (r_ba, r_bg)
        self._rng_white = (r_wa, r_wg)
        self._b_prev = self.b0
        self._t_prev: float | None = None

    def window(self, t0: float, t1: float) -> ImuWindow:
        """Samples with stamps in [t0, t1) (s); call with consecutive windows."""
        ta = self.t_accel_all[(self.t_accel_all >= t0) & (self.t_accel_all < t1)]
        tg = self.t_gyro_all[(self.t_gyro_all >= t0) & (self.t_gyro_all < t1)]
        noise = self.params.noise
        bias = simulate_biases(ta, tg, noise, self._rng_bias, self._b_prev, self._t_prev)
        if len(bias.t):
            self._b_prev = (bias.b_a[-1], bias.b_g[-1])
            self._t_prev = float(bias.t[-1])
        ba, _ = bias.at(ta)
        _, bg = bias.at(tg)
        acc = accel_samples(self.motion.state(ta), ba, noise, self.params.accel_clock.rate_hz, self._rng_white[0])
        gyr = gyro_samples(self.motion.state(tg), bg, noise, self.params.gyro_clock.rate_hz, self._rng_white[1])
        return ImuWindow(ta, acc, tg, gyr, bias)


def initial_biases(noise: ImuNoise, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """Initial accel (m/s^2) and gyro (rad/s) biases, (3,) each."""
    return rng.standard_normal(3) * noise.accel_bias_init_std, rng.standard_normal(3) * noise.gyro_bias_init_std


def white(n: int, density: float, rate_hz: float, rng: np.random.Generator) -> FloatArray:
    """(n, 3) white noise with density ``density`` (unit/sqrt(Hz)) discretised at ``rate_hz``."""
    out = rng.standard_normal((n, 3))
    out *= density * np.sqrt(rate_hz)
    return out


def accel_samples(
    state: BodyState, bias: FloatArray, noise: ImuNoise, rate_hz: float, rng: np.random.Generator
) -> FloatArray:
    """(n, 3) accelerometer readings (m/s^2) at the state's times."""
    return specific_force_I(state) + bias + white(len(state.t), noise.accel_white, rate_hz, rng)


def gyro_samples(
    state: BodyState, bias: FloatArray, noise: ImuNoise, rate_hz: float, rng: np.random.Generator
) -> FloatArray:
    """(n, 3) gyroscope readings (rad/s) at the state's times."""
    return state.omega_X + bias + white(len(state.t), noise.gyro_white, rate_hz, rng)
