"""The stereo MSCKF: one filter step per stereo frame (docs/methods.md §9.4).

State: the IMU (:mod:`mavtool.vio.state`) and a sliding window of IMU-pose clones, one per
processed frame, with the joint covariance (IMU 15, then 6 per clone, oldest first). A step:

1. propagate the IMU to the frame's time (RK4, :mod:`mavtool.vio.propagate`), with the
   first-estimate transition when ``fej``;
2. zero-velocity update instead of a clone when the MAV stands still (small feature motion and
   gyro rate): ``v = 0`` with std ``zupt_sigma``;
3. otherwise clone the IMU pose and add the frame's stereo observations to the window;
4. features to use: the tracks that ended this frame and, when the window is full, the live
   tracks seen by the oldest clone (their observations are then used up, the track starts
   over), each with at least ``min_track`` sightings, at most ``max_update_features`` (longest
   first);
5. triangulate them from the current clone estimates, project out the point errors (left null
   space), gate each at the chi-square 95 % quantile, stack, compress by QR, EKF update of the
   whole state; with ``fej`` the Jacobians use each clone's first estimate;
6. marginalise the oldest clone when the window is over ``max_clones``;
7. divergence check (non-finite values, speed, position std): reset, reported.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray
from mavtool.lie import so3_exp
from mavtool.vio.calibration import StereoCalibration
from mavtool.vio.feature_motion import feature_motion
from mavtool.vio.feature_table import FeatureTable
from mavtool.vio.frontend import StereoFrame, camera_rotation
from mavtool.vio.params import VioParams
from mavtool.vio.propagate import ImuSamples, propagate, propagate_covariance
from mavtool.vio.state import (
    BA,
    BG,
    CLONE_DIM,
    IMU_DIM,
    THETA,
    Clone,
    ImuState,
    augment,
    boxplus,
    remove_clones,
)
from mavtool.vio.state import P as POS
from mavtool.vio.state import V as VEL
from mavtool.vio.stereo_model import camera_poses
from mavtool.vio.triangulate import triangulate_batch
from mavtool.vio.update import compress, ekf_update, gate_features, project_features


@dataclass(frozen=True)
class Initial:
    """Where the filter starts: the IMU state, its covariance P0 (15, 15) and how it was found."""

    state: ImuState
    P0: FloatArray
    method: str


def initial_from_state(state: ImuState, params: VioParams, method: str = "state") -> Initial:
    """Start at a given state (e.g. the ground truth) with the prior stds of ``params``:
    orientation ``init_yaw_std`` per axis, position ``init_position_std``, velocity
    ``init_velocity_std``, gyro bias ``filter.init_gyro_bias_std``, accelerometer bias
    ``init_accel_bias_std``."""
    ip, fp = params.imu, params.filter
    P0 = diagonal_prior(ip.init_yaw_std, fp.init_gyro_bias_std, ip.init_velocity_std, ip.init_accel_bias_std,
                        ip.init_position_std)
    return Initial(state, P0, method)


def diagonal_prior(theta: float, b_g: float, v: float, b_a: float, p: float) -> FloatArray:
    """(15, 15) diagonal covariance of the IMU error with these per-axis stds (rad, rad/s, m/s, m/s^2, m)."""
    d = np.zeros(IMU_DIM)
    d[THETA], d[BG], d[VEL], d[BA], d[POS] = theta**2, b_g**2, v**2, b_a**2, p**2
    return np.diag(d)


@dataclass(frozen=True)
class StepReport:
    """What one step did: ``used`` / ``gated`` features, ``zupt``, ``reset`` (reason or ""),
    ``filter_ms`` wall time of the filter's part (propagation and update), ms."""

    used: int
    gated: int
    zupt: bool
    reset: str
    filter_ms: float


class Msckf:
    """The filter (see the module docstring). ``calib``: the stereo rig; ``params``: all of
    :class:`~mavtool.vio.params.VioParams` (the filter reads ``imu``, ``filter``, ``triangulation``)."""

    def __init__(self, calib: StereoCalibration, params: VioParams, initial: Initial) -> None:
        self.calib = calib
        self.rig = calib.rig()
        self.params = params
        self.sigma = params.filter.feature_sigma_px / (0.5 * (calib.left.focal + calib.right.focal))
        self.x = initial.state
        self.x_fe = initial.state
        self.P = np.asarray(initial.P0, np.float64).copy()
        self.clones: list[Clone] = []
        self.clones_fe: list[Clone] = []
        self.table = FeatureTable.empty()
        self.last_frame: StereoFrame | None = None
        self._last_good = initial.state

    # -- propagation -------------------------------------------------------------------------
    def propagate(self, imu: ImuSamples, t: float) -> FloatArray:
        """Propagate state and covariance to ``t`` (s, IMU clock); returns the gyro rotation
        R_I0_I1 of the IMU over the interval (for the front end's prediction)."""
        if t <= self.x.t:
            return np.eye(3)
        first = self.x_fe if self.params.filter.fej else None
        prop = propagate(self.x, imu, t, self.params.imu, first=first)
        R_I0_I1 = self.x.R.T @ prop.state.R
        self.P = propagate_covariance(self.P, prop.Phi, prop.Q_d)
        self.x = prop.state
        self.x_fe = prop.state
        return R_I0_I1

    def camera_rotation(self, R_I0_I1: FloatArray) -> FloatArray:
        """The left camera's rotation R_C0_C1 for the front end."""
        return camera_rotation(R_I0_I1, self.calib.T_I_C1[:3, :3])

    # -- the step ------------------------------------------------------------------------------
    def step(self, frame: StereoFrame, imu: ImuSamples, propagation_ms: float = 0.0) -> StepReport:
        """Everything after propagation for one front-end frame (the state must be at its time);
        ``propagation_ms`` (the time :meth:`propagate` took) is added to the reported filter time."""
        tic = time.perf_counter()
        fp = self.params.filter
        zupt = fp.zupt and self._still(frame, imu)
        used = gated = 0
        if zupt:
            self._zero_velocity_update()
        else:
            self.P = augment(self.P)
            self.clones.append(Clone(self.x.t, self.x.R.copy(), self.x.p.copy()))
            self.clones_fe.append(Clone(self.x.t, self.x.R.copy(), self.x.p.copy()))
            observed = self.table.add_frame(frame.ids, frame.xy_left, frame.xy_right)
            used, gated = self._feature_update(observed)
        self.last_frame = frame
        reason = self._divergence()
        if reason:
            self._reset()
        else:
            self._last_good = self.x
        ms = 1e3 * (time.perf_counter() - tic) + propagation_ms
        return StepReport(used, gated, zupt, reason, ms)

    def _still(self, frame: StereoFrame, imu: ImuSamples) -> bool:
        fp = self.params.filter
        disp = feature_motion(self.last_frame, frame)
        if disp is None or np.median(disp) > fp.zupt_max_disparity_px:
            return False
        lo, hi = np.searchsorted(imu.t, (self.x.t - 0.1, self.x.t), side="right")
        if hi <= lo:
            return False
        w = imu.w[lo:hi] - self.x.b_g
        return bool(np.linalg.norm(w.mean(axis=0)) <= fp.zupt_max_gyro)

    def _zero_velocity_update(self) -> None:
        n = self.P.shape[0]
        H = np.zeros((3, n))
        H[:, VEL] = np.eye(3)
        r = -self.x.v
        dx, self.P = ekf_update(self.P, r, H, self.params.filter.zupt_sigma)
        self._correct(dx)

    def _feature_update(self, observed: NDArray[np.bool_]) -> tuple[int, int]:
        fp = self.params.filter
        tab = self.table
        counts = tab.counts()
        lost = ~observed
        full = tab.clones > fp.max_clones
        consume = observed & tab.seen[:, 0] if full else np.zeros_like(observed)
        cand = np.flatnonzero((lost | consume) & (counts >= fp.min_track))
        if cand.size > fp.max_update_features:
            cand = cand[np.argsort(-counts[cand], kind="stable")[: fp.max_update_features]]
        used = gated = 0
        if cand.size:
            used, gated = self._update_rows(cand)
        tab.clear_rows(consume)
        tab.drop_rows(lost)
        if full:
            self._marginalize_oldest()
        return used, gated

    def _update_rows(self, rows: NDArray[np.int64]) -> tuple[int, int]:
        tab = self.table
        R_est = np.stack([c.R for c in self.clones])
        p_est = np.stack([c.p for c in self.clones])
        R_W_C1, p_W_C1, _, _ = camera_poses(self.rig, R_est, p_est)
        z, seen = tab.z[rows], tab.seen[rows]
        tri = triangulate_batch(R_W_C1, p_W_C1, self.rig.R_C1_C2, self.rig.p_C1_C2, z, seen,
                                self.params.triangulation)
        ok = np.flatnonzero(tri.ok)
        if ok.size == 0:
            return 0, 0
        if self.params.filter.fej:
            # the point of the Jacobians: its anchor-frame position placed by the anchor's first estimate
            R_lin = np.stack([c.R for c in self.clones_fe])
            p_lin = np.stack([c.p for c in self.clones_fe])
            R_A, p_A, _, _ = camera_poses(self.rig, R_lin[tri.anchor[ok]], p_lin[tri.anchor[ok]])
            th = tri.inv_depth[ok]
            f_A = np.concatenate([th[:, :2], np.ones((ok.size, 1))], axis=1) / th[:, 2:3]
            p_W_lin = p_A + np.einsum("nij,nj->ni", R_A, f_A)
        else:
            R_lin, p_lin, p_W_lin = R_est, p_est, tri.p_W[ok]
        feats = project_features(self.rig, R_lin, p_lin, R_est, p_est, tri.p_W[ok], z[ok], seen[ok],
                                 p_W_lin=p_W_lin)
        P_cc = self.P[IMU_DIM:, IMU_DIM:]
        good = gate_features(feats, P_cc, self.sigma)
        n_good = int(good.sum())
        if n_good == 0:
            return 0, int(ok.size)
        r = feats.r[good].reshape(-1)
        H_c = feats.H[good].reshape(-1, feats.H.shape[2])
        r, H_c = compress(r, H_c)
        H = np.zeros((H_c.shape[0], self.P.shape[0]))
        H[:, IMU_DIM:] = H_c
        dx, self.P = ekf_update(self.P, r, H, self.sigma)
        self._correct(dx)
        return n_good, int(ok.size) - n_good

    def _correct(self, dx: FloatArray) -> None:
        self.x = dataclasses.replace(boxplus(self.x, dx[:IMU_DIM]), t=self.x.t)
        if not self.clones:
            return
        d = dx[IMU_DIM:].reshape(-1, CLONE_DIM)
        R = np.stack([c.R for c in self.clones]) @ so3_exp(d[:, :3])
        self.clones = [Clone(c.t, R[i], c.p + d[i, 3:]) for i, c in enumerate(self.clones)]

    def _marginalize_oldest(self) -> None:
        self.P = remove_clones(self.P, [0])
        self.clones.pop(0)
        self.clones_fe.pop(0)
        self.table.drop_clone(0)

    # -- safety --------------------------------------------------------------------------------
    def _divergence(self) -> str:
        fp = self.params.filter
        x = self.x
        vals = np.concatenate([x.R.ravel(), x.v, x.p, x.b_g, x.b_a])
        if not np.all(np.isfinite(vals)) or not np.all(np.isfinite(self.P)):
            return "non-finite state or covariance"
        speed = float(np.linalg.norm(x.v))
        if speed > fp.max_speed:
            return f"speed {speed:.1f} m/s above filter.max_speed {fp.max_speed:g}"
        pos_std = float(np.sqrt(np.max(np.diag(self.P)[POS])))
        if pos_std > fp.max_position_std:
            return f"position std {pos_std:.2f} m above filter.max_position_std {fp.max_position_std:g}"
        return ""

    def _reset(self) -> None:
        """Restart from the last sane state: no clones, no features, a wide velocity and tilt prior."""
        fp, ip = self.params.filter, self.params.imu
        g = self._last_good
        self.x = ImuState(self.x.t, g.R, g.b_g, g.v, g.b_a, g.p)
        self.x_fe = self.x
        self.P = diagonal_prior(fp.reset_attitude_std, fp.init_gyro_bias_std, fp.reset_velocity_std,
                                ip.init_accel_bias_std, ip.init_position_std)
        self.clones, self.clones_fe = [], []
        self.table = FeatureTable.empty()

    # -- output --------------------------------------------------------------------------------
    def pose_covariance(self) -> FloatArray:
        """(6, 6) covariance of (dtheta, dp) of the IMU."""
        idx = np.r_[0:3, 12:15]
        return self.P[np.ix_(idx, idx)].copy()

    def velocity_covariance(self) -> FloatArray:
        return self.P[VEL, VEL].copy()
