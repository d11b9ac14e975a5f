"""The inputs of ``mavtool vio``: a log or a EuRoC folder turned into the filter's arrays.

- a ROS 1 bag, ROS 2 bag or MCAP (:func:`mavtool.io.log.open_log`) with realsense-ros topics
  found by role: the left and right infrared images (mono8), their camera_info, /tf_static,
  accel + gyro topics or a united IMU topic (:func:`mavtool.io.imu.choose_topics`);
- a EuRoC ASL folder (:mod:`mavtool.io.euroc`: cam0 left, cam1 right, imu0).

Time: stereo stamps are the images' header stamps in the camera clock (s); IMU and truth
stamps are in the IMU clock (s); ``calibration.time_shift`` relates them
(``t_imu = t_cam + time_shift``). The IMU samples sit on the gyro stamps with the
accelerometer linearly interpolated onto them (realsense-ros ``linear_interpolation``);
a united topic's held accelerometer samples (``copy``) are dropped first
(:func:`mavtool.io.imu_checks.remove_duplicates`).

Stereo pairs are the left and right images with exactly equal header stamps (realsense stamps
both imagers of a frame alike); the others are dropped and counted. Images are decoded
lazily, one pair at a time, in a read-ahead thread (:func:`mavtool.io.prefetch.prefetched`),
and checked against the calibration (size, mono8).

Stamps are float64 seconds since the epoch of the log (``sec + nanosec 1e-9``: near 2023 they
resolve 0.24 us; truth states closer than that keep the first).

Calibration: :mod:`mavtool.odometry.calibration_sources`; pairs: :mod:`mavtool.odometry.stereo_stream`.

Bad input (exit 3, one line naming file, topic and problem): no stereo pair, missing
camera_info or /tf_static extrinsics, images that do not match the calibration, image or IMU
stamps going backwards, IMU gaps longer than :data:`GAP_FACTOR` median periods, NaN samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray, quat_wxyz_to_matrix, se3
from mavtool.io import truth as io_truth
from mavtool.io.cdr import decode_odometry_block, odometry_layout_candidates
from mavtool.io.euroc import EurocFolder, is_euroc_folder, read_euroc
from mavtool.io.imu import ImuCollector, ImuSeries, ImuStreams, choose_topics, table_streams
from mavtool.io.imu_checks import check_finite, check_magnitude, remove_duplicates, stamp_report
from mavtool.io.kalibr import read_camchain, read_imu_yaml
from mavtool.io.log import Log, open_log
from mavtool.io.roles import IMAGE_TYPES, pick_topic
from mavtool.io.stamps import ns_to_s, stamp_ns
from mavtool.odometry import calibration_sources as cs
from mavtool.odometry.stereo_stream import StereoStream, euroc_stream, first_of, scan_log
from mavtool.vio.calibration import StereoCalibration
from mavtool.vio.params import ImuParams
from mavtool.vio.propagate import ImuSamples

#: an IMU interval longer than this many median periods is a gap (bad input)
GAP_FACTOR = 10.0
#: share of exact repeats above which a sensor of a united topic is held (realsense-ros ``copy``)
HELD_FRACTION = 0.2

__all__ = ["GAP_FACTOR", "StereoStream", "TruthStates", "VioInput", "imu_samples", "open_vio_input"]


@dataclass(frozen=True)
class TruthStates:
    """Ground-truth IMU states: t (n,) s IMU clock, R_W_I (n, 3, 3), p_W_I (n, 3) m, v_W (n, 3) m/s in W."""

    t: FloatArray
    R_W_I: FloatArray
    p_W_I: FloatArray
    v_W: FloatArray
    source: str = ""

    def __post_init__(self) -> None:
        n = len(self.t)
        if n == 0 or self.R_W_I.shape != (n, 3, 3) or self.p_W_I.shape != (n, 3) or self.v_W.shape != (n, 3):
            raise BadInput(self.source or None, "ground truth: empty, or its arrays disagree in length")
        if np.any(np.diff(self.t) <= 0):
            raise BadInput(self.source or None, "ground truth: stamps do not increase")
        if not (np.isfinite(self.R_W_I).all() and np.isfinite(self.p_W_I).all() and np.isfinite(self.v_W).all()):
            raise BadInput(self.source or None, "ground truth: NaN or infinite state")

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(R_W_I (3, 3), p_W_I (3,), v_W (3,)) at ``t`` (s, IMU clock): p and v linear, R slerp.

        BadInput when ``t`` is outside the stamps."""
        from mavtool.lie import interpolate_poses

        if not self.t[0] <= t <= self.t[-1]:
            raise BadInput(self.source or None, f"ground truth covers [{self.t[0]:.6f}, {self.t[-1]:.6f}] s, "
                                                f"not t = {t:.6f} s")
        T, _ = interpolate_poses(self.t, se3(self.R_W_I, self.p_W_I), np.array([t]), np.inf)
        v = np.array([np.interp(t, self.t, self.v_W[:, j]) for j in range(3)])
        return T[0, :3, :3].copy(), T[0, :3, 3].copy(), v


@dataclass(frozen=True)
class VioInput:
    """Everything the VIO reads: stereo pairs, IMU samples, calibration, noise, truth, topics by role."""

    path: str
    stereo: StereoStream
    imu: ImuSamples
    calibration: StereoCalibration
    imu_params: ImuParams | None
    truth: TruthStates | None
    topics: dict[str, str] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """What was read, JSON-ready: topics, pair and sample counts, the calibration's source and numbers."""
        c = self.calibration
        t = np.asarray(self.imu.t)
        cams = {side: {"width": m.camera.width, "height": m.camera.height, "fx": m.camera.fx, "fy": m.camera.fy,
                       "cx": m.camera.cx, "cy": m.camera.cy, "model": m.model, "coeffs": list(m.coeffs)}
                for side, m in (("left", c.left), ("right", c.right))}
        return {
            "path": self.path,
            "topics": dict(self.topics),
            "stereo_pairs": len(self.stereo),
            "dropped_unpaired": self.stereo.dropped_unpaired,
            "imu_samples": int(t.size),
            "imu_rate_hz": float((t.size - 1) / (t[-1] - t[0])) if t.size > 1 and t[-1] > t[0] else None,
            "calibration": {"source": c.source, "time_shift_s": c.time_shift, "baseline_m": c.baseline,
                            "T_I_C1": c.T_I_C1.tolist(), "T_C1_C2": c.T_C1_C2.tolist(), **cams},
            "imu_noise": None if self.imu_params is None else {
                "gyro_white": self.imu_params.gyro_white, "gyro_walk": self.imu_params.gyro_walk,
                "accel_white": self.imu_params.accel_white, "accel_walk": self.imu_params.accel_walk},
            "truth": self.truth is not None,
        }


# ------------------------------------------------------------------------------ IMU


def _gap_check(series: ImuSeries, path: str) -> None:
    rep = stamp_report(series.t_ns, path, series.topic)  # raises when time goes backwards or stands
    dt = np.diff(series.t_ns) * 1e-9
    big = np.flatnonzero(dt > GAP_FACTOR * rep.dt_median_s)
    if big.size:
        i = int(big[np.argmax(dt[big])])
        raise BadInput(path, f"{series.sensor} gap of {dt[i]:.4f} s after the sample at {ns_to_s(series.t_ns[i]):.6f} s "
                             f"(more than {GAP_FACTOR:g} x the median period {rep.dt_median_s * 1e3:.3f} ms; "
                             f"{big.size} such gaps)", series.topic)


def imu_samples(streams: ImuStreams, R_G_A: FloatArray | None = None) -> ImuSamples:
    """The filter's IMU samples of ``streams``: checked (NaN, magnitude, order, gaps), on the gyro
    stamps within the accelerometer's span, the accelerometer linearly interpolated onto them
    and rotated by ``R_G_A`` (gyro frame <- accel frame) when given (the lever arm between the two
    sensors of one IMU chip is neglected)."""
    path = streams.source
    united = streams.united_topic is not None
    out = []
    for s in (streams.accel, streams.gyro):
        check_finite(s, path)
        check_magnitude(s, path)
        s = remove_duplicates(s, path, HELD_FRACTION if united else np.inf)
        _gap_check(s, path)
        out.append(s)
    acc, gyr = out
    keep = (gyr.t_ns >= acc.t_ns[0]) & (gyr.t_ns <= acc.t_ns[-1])
    if keep.sum() < 2:
        raise BadInput(path, f"the accelerometer ({acc.topic}) and gyroscope ({gyr.topic}) samples do not overlap in time")
    tg = gyr.t_ns[keep]
    rel_a, rel_g = (acc.t_ns - tg[0]).astype(np.float64), (tg - tg[0]).astype(np.float64)
    a = np.stack([np.interp(rel_g, rel_a, acc.values[:, j]) for j in range(3)], axis=1)
    if R_G_A is not None:
        a = a @ np.asarray(R_G_A).T
    return ImuSamples(np.asarray(ns_to_s(tg), dtype=np.float64), np.ascontiguousarray(gyr.values[keep]), a)


# ------------------------------------------------------------------------------ truth


class _TruthRows:
    """Rows (stamp ns, p_W_I, q_W_I wxyz, v_W) of /truth/imu_state messages (nav_msgs/Odometry:
    pose T_W_I, twist.linear v in W; :mod:`mavtool.io.truth`), fed as stored; fixed-layout
    payloads are decoded in blocks (:mod:`mavtool.io.cdr`), each block's layout confirmed on its
    first message against the generic decoder, others one by one."""

    BLOCK = 4096

    def __init__(self, path: Any) -> None:
        self.path = path
        self.rows: list[FloatArray] = []
        self.t_ns: list[np.ndarray] = []
        self._pending: list[Any] = []

    def __call__(self, m: Any) -> None:
        self._pending.append(m)
        if len(self._pending) >= self.BLOCK:
            self.flush()

    def _generic(self, m: Any) -> tuple[int, list[float]]:
        try:
            msg = m.decode()
            p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
            return stamp_ns(msg.header), [p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z]
        except (AttributeError, BadInput) as exc:
            raise BadInput(self.path, f"not a nav_msgs/Odometry truth state ({exc})", io_truth.IMU_STATE) from exc

    def flush(self) -> None:
        msgs, self._pending = self._pending, []
        if not msgs:
            return
        t0, ref = self._generic(msgs[0])
        size = len(msgs[0].raw)
        for cand in odometry_layout_candidates(msgs[0].raw):
            t, p, q, v = decode_odometry_block([msgs[0].raw], cand)
            if int(t[0]) == t0 and np.concatenate([p[0], q[0], v[0]]).tolist() == ref and all(len(m.raw) == size for m in msgs):
                t, p, q, v = decode_odometry_block([m.raw for m in msgs], cand)
                self.t_ns.append(t)
                self.rows.append(np.concatenate([p, q, v], axis=1))
                return
        rows = [self._generic(m) for m in msgs]
        self.t_ns.append(np.array([r[0] for r in rows], dtype=np.int64))
        self.rows.append(np.array([r[1] for r in rows], dtype=np.float64).reshape(-1, 10))


def _truth_from_log(log: Log, rows: _TruthRows) -> TruthStates | None:
    """The truth states of the rows of :class:`_TruthRows`; None when there are none."""
    topic = io_truth.IMU_STATE
    rows.flush()
    if not rows.rows:
        return None
    t_ns = np.concatenate(rows.t_ns)
    back = np.flatnonzero(np.diff(t_ns) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise BadInput(log.path, f"truth stamps do not increase at message {i} ({t_ns[i - 1]} -> {t_ns[i]} ns)", topic)
    # states nanoseconds apart (the accelerometer and gyro stamps of the merged grid) share one
    # float64 second near the epoch: the first of each is kept
    t = np.asarray(ns_to_s(t_ns), dtype=np.float64)
    keep = np.concatenate([[True], np.diff(t) > 0])
    a = np.concatenate(rows.rows)[keep]
    q = a[:, 3:7] / np.linalg.norm(a[:, 3:7], axis=1, keepdims=True)
    return TruthStates(t[keep], quat_wxyz_to_matrix(q), a[:, :3].copy(), a[:, 7:10].copy(), f"{log.path}: {topic}")


def _truth_from_euroc(folder: EurocFolder) -> TruthStates | None:
    """The ground truth of the body B moved to the IMU I (T_W_I = T_W_B T_B_I); v_W from its csv
    (by differences of p_W_I when the csv has no velocity or I is away from B)."""
    gt = folder.truth
    if gt is None:
        return None
    T_B_I = folder.imu.T_B_S
    T = se3(quat_wxyz_to_matrix(gt.q_wxyz), gt.p) @ T_B_I
    t = np.asarray(ns_to_s(gt.t_ns), dtype=np.float64)
    if gt.v is not None and np.allclose(T_B_I[:3, 3], 0.0):
        v = gt.v.copy()
    else:
        v = np.gradient(T[:, :3, 3], t, axis=0) if len(t) > 1 else np.zeros((len(t), 3))
    return TruthStates(t, T[:, :3, :3].copy(), T[:, :3, 3].copy(), v, str(folder.path))


# ------------------------------------------------------------------------------ logs


def _image_topic(log: Log, role: str, given: str | None, param: str, what: str) -> str:
    if given is None:
        raw = [t for t in log.topics_by_role(role) if log.topics[t].msgtype.endswith("/Image") and log.topics[t].count]
        if len(raw) == 1:
            given = raw[0]
    return pick_topic(log, role, given, param=param, what=what, types=IMAGE_TYPES)


def stereo_topics(log: Log, left_topic: str | None, right_topic: str | None) -> tuple[str, str]:
    """The left and right infrared image topics: as given (checked) or by role; BadInput when the
    log has no stereo pair of topics."""
    lefts, rights = ([t for t in log.topics_by_role(r) if log.topics[t].count] for r in ("infra_left", "infra_right"))
    if (left_topic is None and not lefts) or (right_topic is None and not rights):
        images = [t for t, i in log.topics.items() if i.msgtype in IMAGE_TYPES]
        side = "left" if left_topic is None and not lefts else "right"
        raise BadInput(log.path, f"no stereo pair: no {side} infrared image topic (image topics: "
                                 f"{', '.join(images) or 'none'})", hint=f"give {{{side}_topic}}")
    left = _image_topic(log, "infra_left", left_topic, "left_topic", "left infrared image")
    right = _image_topic(log, "infra_right", right_topic, "right_topic", "right infrared image")
    if left == right:
        raise BadInput(log.path, "the left and right image topics are the same: no stereo pair", left)
    return left, right


def _first_frame_id(log: Log, topic: str) -> str:
    m = first_of(log.messages([topic]))
    return "" if m is None else str(getattr(getattr(m.decode(), "header", None), "frame_id", "") or "")


def _imu_frames(log: Log, a_t: str | None, g_t: str | None, u_t: str | None) -> tuple[str, str]:
    accel = a_t if a_t is not None else u_t
    gyro = g_t if g_t is not None else u_t
    assert accel is not None and gyro is not None
    return _first_frame_id(log, accel), _first_frame_id(log, gyro)


def _open_log(path: Path, left_topic: str | None, right_topic: str | None, accel_topic: str | None,
              gyro_topic: str | None, imu_topic: str | None, calib: str | None, imu_calib: str | None,
              time_shift: float | None) -> VioInput:
    chain = read_camchain(calib) if calib not in (None, "truth") else None
    imu_params = cs.kalibr_imu_params(read_imu_yaml(imu_calib)) if imu_calib is not None else None
    R_G_A = None
    with open_log(path) as log:
        if chain is not None:  # the camchain's topics, where the log has them
            left_topic = left_topic or next((t for t in [chain.cameras["cam0"].rostopic] if t in log.topics), None)
            right_topic = right_topic or next((t for t in [chain.cameras["cam1"].rostopic] if t in log.topics), None)
        left, right = stereo_topics(log, left_topic, right_topic)
        a_t, g_t, u_t = choose_topics(log, accel_topic, gyro_topic, imu_topic)
        topics = {"left": left, "right": right}
        topics.update({k: v for k, v in (("accel", a_t), ("gyro", g_t), ("imu", u_t)) if v is not None})
        if calib is None:  # before the pass over the images: a missing calibration is told at once
            accel_frame, gyro_frame = _imu_frames(log, a_t, g_t, u_t)
            frames = {"imu": gyro_frame, "left": _first_frame_id(log, left), "right": _first_frame_id(log, right)}
            calibration = cs.log_calibration(log, left, right, frames, 0.0 if time_shift is None else time_shift)
            topics["left_camera_info"] = cs.camera_info_topic(log, left)
            topics["right_camera_info"] = cs.camera_info_topic(log, right)
            topics["tf_static"] = log.topics_by_role("tf_static")[0]
            if accel_frame and gyro_frame and accel_frame != gyro_frame:
                R = cs.static_transform(log, gyro_frame, accel_frame, "gyro -> accel frame")[:3, :3]
                R_G_A = None if np.allclose(R, np.eye(3), atol=1e-9) else R
        elif calib == "truth":
            calibration, truth_params = cs.truth_calibration(io_truth.read_truth(log, path), path, time_shift)
            imu_params = imu_params or truth_params
        else:
            assert chain is not None
            calibration = cs.kalibr_calibration(chain, time_shift)
        truth_rows = _TruthRows(log.path)
        imu = ImuCollector(log, a_t, g_t, u_t)
        imu.path = str(path)
        stream = scan_log(log, left, right, {io_truth.IMU_STATE: truth_rows, **{t: imu.add for t in imu.topics}})
        truth = _truth_from_log(log, truth_rows)
        if truth is not None:
            topics["truth"] = io_truth.IMU_STATE
    streams = imu.streams()
    stream = stream.checked_against(calibration)
    return VioInput(str(path), stream, imu_samples(streams, R_G_A), calibration, imu_params, truth, topics)


# ------------------------------------------------------------------------------ EuRoC


def _open_euroc(path: Path, left_topic: str | None, right_topic: str | None, calib: str | None,
                imu_calib: str | None, time_shift: float | None) -> VioInput:
    left, right = left_topic or "cam0", right_topic or "cam1"
    folder = read_euroc(path, (left, right))
    for name, param in ((left, "left_topic"), (right, "right_topic")):
        if name not in folder.cameras:
            raise BadInput(path, f"no stereo pair: no camera folder mav0/{name}", hint=f"give {{{param}}}")
    if calib == "truth":
        raise BadInput(path, "a EuRoC folder has no synthetic truth for calib='truth'",
                       hint="give {calib} as a Kalibr camchain, or leave it out to read the sensor.yaml files")
    if calib is None:
        calibration = cs.euroc_calibration(folder, left, right, time_shift)
    else:
        calibration = cs.kalibr_calibration(read_camchain(calib), time_shift)
    imu_params = cs.kalibr_imu_params(read_imu_yaml(imu_calib)) if imu_calib is not None else cs.euroc_imu_params(folder)
    imu = folder.imu
    mav0 = cs.euroc_mav0(path)
    streams = table_streams(str(mav0 / "imu0" / "data.csv"), imu.t_ns, imu.accel, imu.gyro)
    stream = euroc_stream(folder, left, right).checked_against(calibration)
    topics = {"left": left, "right": right, "imu": "imu0"}
    truth = _truth_from_euroc(folder)
    if truth is not None:
        topics["truth"] = "state_groundtruth_estimate0" if (mav0 / "state_groundtruth_estimate0").is_dir() else "gt0"
    return VioInput(str(path), stream, imu_samples(streams), calibration, imu_params, truth, topics)


def open_vio_input(
    path: str | Path,
    *,
    left_topic: str | None = None,
    right_topic: str | None = None,
    accel_topic: str | None = None,
    gyro_topic: str | None = None,
    imu_topic: str | None = None,
    calib: str | None = None,
    imu_calib: str | None = None,
    time_shift: float | None = None,
) -> VioInput:
    """The VIO's input from a log or a EuRoC ASL folder (see the module docstring).

    Args:
        path: ROS 1 bag, ROS 2 bag folder, MCAP file, or EuRoC folder (holding ``mav0``).
        left_topic, right_topic: image topics (EuRoC: camera folders, default cam0 / cam1);
            by role when None.
        accel_topic, gyro_topic, imu_topic: IMU topics (:func:`mavtool.io.imu.choose_topics`).
        calib: None: from the log (camera_info + /tf_static) or the EuRoC sensor.yaml files;
            ``"truth"``: the synthetic truth; else a Kalibr camchain yaml.
        imu_calib: a Kalibr imu.yaml: the noise densities of ``imu_params``.
        time_shift: t_imu = t_cam + time_shift (s), overriding Kalibr's or the truth's; else 0.
    """
    p = Path(path)
    if not p.exists():
        raise BadInput(p, "no such file or folder")
    if is_euroc_folder(p):
        return _open_euroc(p, left_topic, right_topic, calib, imu_calib, time_shift)
    return _open_log(p, left_topic, right_topic, accel_topic, gyro_topic, imu_topic, calib, imu_calib, time_shift)

