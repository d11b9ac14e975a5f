"""Small realsense-like logs written here for the VIO input tests: two infrared topics with their
camera_info, /tf_static and accel + gyro topics, each part removable or breakable."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.camera import PinholeCamera
from mavtool.io import rosmsg as rm
from mavtool.io.writer import Format, LogWriter
from mavtool.lie import so3_exp

T0 = 1_700_000_000 * 1_000_000_000
LEFT, RIGHT = "/camera/infra1/image_rect_raw", "/camera/infra2/image_rect_raw"
INFO1, INFO2 = "/camera/infra1/camera_info", "/camera/infra2/camera_info"
ACCEL, GYRO, UNITED = "/camera/accel/sample", "/camera/gyro/sample", "/camera/imu"
ACCEL_FRAME, GYRO_FRAME = "camera_accel_optical_frame", "camera_gyro_optical_frame"
LINK = "camera_link"
CAM = PinholeCamera(48, 32, 40.0, 41.0, 23.5, 15.5)


def rigid(phi: tuple[float, float, float], p: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = so3_exp(np.asarray(phi, dtype=np.float64))
    T[:3, 3] = p
    return T


#: realsense-ros's tree: camera_link -> infra frames -> optical frames; camera_link -> IMU frames
T_LINK_INFRA1 = rigid((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
T_INFRA1_OPT = rigid((-1.2091995761561452, 1.2091995761561452, -1.2091995761561452), (0.0, 0.0, 0.0))
T_LINK_INFRA2 = rigid((0.001, -0.002, 0.0005), (0.0, -0.0501, 0.0002))
T_INFRA2_OPT = T_INFRA1_OPT
T_LINK_GYRO = rigid((-1.2091995761561452, 1.2091995761561452, -1.2091995761561452), (-0.01174, -0.00552, 0.0051))
T_LINK_ACCEL = T_LINK_GYRO


@dataclass
class SmallLog:
    """What to write; defaults: a good log of ``n_frames`` pairs at 15 Hz and 1 s of IMU."""

    n_frames: int = 8
    right_stamp_offset_ns: dict[int, int] = field(default_factory=dict)  # frame -> shift of its right image
    left: bool = True
    right: bool = True
    camera_info: bool = True
    tf_links: tuple[str, ...] = ("infra1", "infra2", "gyro", "accel")
    image_size: tuple[int, int] | None = None  # (width, height) of the right images when not the camera's
    encoding: str = "mono8"
    distortion_model: str = "plumb_bob"
    distortion: tuple[float, ...] = (0.01, -0.002, 0.0003, 0.0001, 0.0)
    accel_values: Any = None  # (n, 3) replacing the accelerometer samples
    gyro_stamps_ns: Any = None  # replacing the gyro stamps
    left_stamps_ns: Any = None  # replacing the left image stamps
    T_link_accel: Any = None  # the accelerometer frame in camera_link when not the gyro's pose
    united_copy: bool = False  # one /camera/imu topic at the gyro stamps, the last accelerometer value held
    compressed: bool = False  # the images as CompressedImage png (topics .../image_rect_raw/compressed)
    truth_stamps_ns: Any = None  # stamps of /truth/imu_state (T_W_I: x = 0.1 k m, v_W = (k, 0, 0)) when given
    fmt: Format = "mcap"

    def accel_stamps(self) -> np.ndarray:
        return T0 + np.arange(250) * 4_000_000

    def gyro_stamps(self) -> np.ndarray:
        return T0 + 1_000_000 + np.arange(400) * 2_500_000 if self.gyro_stamps_ns is None else self.gyro_stamps_ns

    def image_stamps(self) -> np.ndarray:
        return T0 + 50_000_000 + np.arange(self.n_frames) * 66_666_667

    def write(self, path: Path) -> Path:
        fields = CAM.camera_info_fields()
        fields = {**fields, "distortion_model": self.distortion_model, "d": list(self.distortion)}
        with LogWriter(path, self.fmt) as w:
            w.add_topic("/tf_static", "tf2_msgs/msg/TFMessage")
            kind = "sensor_msgs/msg/CompressedImage" if self.compressed else "sensor_msgs/msg/Image"
            left_t, right_t = (f"{t}/compressed" for t in (LEFT, RIGHT)) if self.compressed else (LEFT, RIGHT)
            for t in (left_t, right_t):
                w.add_topic(t, kind)
            for t in (INFO1, INFO2):
                w.add_topic(t, "sensor_msgs/msg/CameraInfo")
            for t in ((UNITED,) if self.united_copy else (ACCEL, GYRO)):
                w.add_topic(t, "sensor_msgs/msg/Imu")
            links = {"infra1": [(LINK, "camera_infra1_frame", T_LINK_INFRA1),
                                ("camera_infra1_frame", rm.INFRA1_FRAME, T_INFRA1_OPT)],
                     "infra2": [(LINK, "camera_infra2_frame", T_LINK_INFRA2),
                                ("camera_infra2_frame", rm.INFRA2_FRAME, T_INFRA2_OPT)],
                     "gyro": [(LINK, GYRO_FRAME, T_LINK_GYRO)], "accel": [(LINK, ACCEL_FRAME, T_LINK_ACCEL if self.T_link_accel is None else self.T_link_accel)]}
            tfs = [rm.transform_stamped(T0, a, b, T) for k in self.tf_links for a, b, T in links[k]]
            w.write("/tf_static", T0, rm.tf_message(tfs))
            ta, tg = self.accel_stamps(), self.gyro_stamps()
            acc = np.tile([0.1, -9.8, 0.2], (len(ta), 1)) if self.accel_values is None else self.accel_values
            acc = acc + 0.001 * np.arange(len(ta))[:, None]
            gyr = np.tile([0.01, 0.02, -0.03], (len(tg), 1)) + 1e-4 * np.arange(len(tg))[:, None]
            va = np.zeros((len(ta), 37))
            va[:, 25:28] = acc
            vg = np.zeros((len(tg), 37))
            vg[:, 13:16] = gyr
            # log times increase whatever the header stamps do (a reader sorts by log time)
            if self.united_copy:  # realsense-ros unite_imu_method: copy
                last = np.searchsorted(ta, tg, side="right") - 1
                ok = last >= 0
                vg[:, 25:28] = acc[np.maximum(last, 0)]
                w.write_fixed_batch(UNITED, tg[ok], tg[ok], GYRO_FRAME, vg[ok])
            else:
                w.write_fixed_batch(ACCEL, ta, ta, ACCEL_FRAME, va)
                w.write_fixed_batch(GYRO, np.sort(tg), tg, GYRO_FRAME, vg)
            if self.truth_stamps_ns is not None:
                ts = np.asarray(self.truth_stamps_ns, dtype=np.int64)
                w.add_topic("/truth/imu_state", "nav_msgs/msg/Odometry")
                k = np.arange(len(ts), dtype=np.float64)
                T = np.broadcast_to(np.eye(4), (len(ts), 4, 4)).copy()
                T[:, 0, 3] = 0.1 * k
                v = np.stack([k, np.zeros_like(k), np.zeros_like(k)], axis=1)
                w.write_fixed_batch("/truth/imu_state", np.sort(ts), ts, rm.WORLD, rm.odometry_values(T, v, np.zeros((len(ts), 3))),
                                    rm.IMU_FRAME)
            rng = np.random.default_rng(0)
            stamps = self.image_stamps() if self.left_stamps_ns is None else self.left_stamps_ns
            for k, (t, t_log) in enumerate(zip(stamps.tolist(), np.sort(stamps).tolist(), strict=True)):
                img = rng.integers(0, 255, (CAM.height, CAM.width), dtype=np.uint8)
                if self.left:
                    w.write(left_t, t_log, self.message(t, rm.INFRA1_FRAME, img))
                    if self.camera_info:
                        w.write(INFO1, t_log, rm.camera_info_message(t, rm.INFRA1_FRAME, fields))
                tr = t + self.right_stamp_offset_ns.get(k, 0)
                if self.right:
                    size = self.image_size or (CAM.width, CAM.height)
                    img2 = np.ascontiguousarray(np.resize(img[::-1], (size[1], size[0])))
                    w.write(right_t, tr, self.message(tr, rm.INFRA2_FRAME, img2))
                    if self.camera_info:
                        w.write(INFO2, tr, rm.camera_info_message(tr, rm.INFRA2_FRAME, fields))
        return path

    def message(self, stamp: int, frame: str, img: np.ndarray) -> Any:
        if self.compressed:
            from mavtool.io.image_encode import encode_compressed

            return encode_compressed(img, "png", stamp_ns=stamp, frame_id=frame)
        data = img.astype(np.uint16) * 256 if self.encoding == "mono16" else img
        return rm.image_message(stamp, frame, data, self.encoding)

    def left_images(self) -> list[np.ndarray]:
        rng = np.random.default_rng(0)
        return [rng.integers(0, 255, (CAM.height, CAM.width), dtype=np.uint8) for _ in range(self.n_frames)]
