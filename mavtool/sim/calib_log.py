"""Synthetic camera-mocap calibration log (``mavtool synth calib-mocap``), App. A-3 / Fig. A-3.

A D435i (left infrared imager, rectified 424 x 240 at 15 Hz) on the MAV's mocap rigid body
M moves in front of a landmark board standing on the floor of a room; the board carries a
9 x 6 inner-corner chessboard and three mocap markers (centre = lower-left corner, right =
lower-right, top = upper-left). The camera looks down at the board, so the floor is in view
of the depth stream.

Frames (W world z up, floor z = 0): landmark L with origin at the centre marker, x to the
right marker, y to the top marker, z out of the board towards the camera; pattern P at the
first inner corner (top-left as seen from the camera), x along the columns, y down the rows,
z into the board. T_L_P is exact (printed pattern) and written with the pattern into the
metadata record ``mavtool.calib_target``. Truth ``T_M_C`` (4x4) is the nominal offset of
:class:`mavtool.sim.mocap_model.MocapParams` perturbed per seed (3 deg / 1 cm std per axis).

Rendering: the room by :func:`mavtool.sim.render.render` / ``shade_infrared``; the board is a
thin box (so depth and occlusion are exact) whose pixels are replaced by the chessboard,
box-filtered over each pixel by 4 x 4 supersampling of the ray-plane intersections, plus
exposure noise. Every ``blur_every``-th frame is smeared by a horizontal motion blur
(its stamp listed in the truth under ``blurred_stamps_ns``) to exercise the blur rejection.

Streams: ``/camera/infra1/image_rect_raw`` (mono8) + camera_info, ``/camera/depth/image_rect_raw``
(16UC1 mm, every ``depth_every``-th frame) + camera_info, ``/vrpn_client_node/mav/pose`` (T_W_M),
``/vrpn_client_node/landmark_{centre,right,top}/pose`` (marker positions, identity
orientation), all 150 Hz PoseStamped with the mocap noise of :mod:`mavtool.sim.mocap_model`.
Image stamps are the exposure times (camera and mocap synchronised for the calibration).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from mavtool.camera import PinholeCamera
from mavtool.geometry import FloatArray, se3, se3_inverse
from mavtool.io import rosmsg as rm
from mavtool.io import truth as tr
from mavtool.io.output import to_jsonable
from mavtool.io.writer import LogWriter
from mavtool.lie import so3_exp
from mavtool.params import Params
from mavtool.sim import mocap_model
from mavtool.sim.depth_sensor import depth_from_render
from mavtool.sim.generate import EPOCH_NS, WrittenLog, written_log
from mavtool.sim.render import render, shade_infrared
from mavtool.sim.shapes import Box, Primitive, Room

IMAGE = "/camera/infra1/image_rect_raw"
INFO = "/camera/infra1/camera_info"
DEPTH = "/camera/depth/image_rect_raw"
DEPTH_INFO = "/camera/depth/camera_info"
MAV = "/vrpn_client_node/mav/pose"
MARKERS = tuple(f"/vrpn_client_node/landmark_{k}/pose" for k in ("centre", "right", "top"))

ROOM_SIZE_M = (6.0, 6.0, 3.0)
ROOM_ORIGIN_M = (-2.5, -3.0, 0.0)
"""The room of the calibration log (m, frame W): x in [-2.5, 3.5], y in [-3, 3], z in [0, 3]."""


@dataclass(frozen=True)
class CalibLogParams(Params):
    """Scene and rates of the synthetic calibration log (lengths m, angles rad, rates Hz).

    The board (``cols`` x ``rows`` >= 2 inner corners) and the camera in front of it stay inside
    the room; grey levels are 0..255 with dark < light; ``depth_every`` / ``blur_every`` 0 switch
    depth frames / blurred frames off.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "cols": ">= 2", "rows": ">= 2", "square_m": "> 0", "margin_m": ">= 0",
        # inside the room; the camera stands 0.75..1.15 m in front of the board (-x_W, camera_trajectory)
        "board_x_m": "(-1.35, 3.49)", "board_left_y_m": "(-3, 3)", "board_bottom_z_m": "[0, 3)",
        "image_rate_hz": "(0, 90]", "depth_every": ">= 0", "blur_every": ">= 0", "blur_px": ">= 1", "dark_dn": "[0, 255]", "light_dn": "[0, 255]",
        "exposure_noise_dn": ">= 0", "supersample": "[1, 16]", "T_M_C_rot_std_rad": ">= 0", "T_M_C_trans_std_m": ">= 0",
    }
    cols: int = 9
    rows: int = 6
    square_m: float = 0.06
    margin_m: float = 0.08
    board_x_m: float = 2.0
    board_left_y_m: float = 0.38
    board_bottom_z_m: float = 0.40
    image_rate_hz: float = 15.0
    depth_every: int = 5
    blur_every: int = 25
    blur_px: int = 9
    dark_dn: float = 35.0
    light_dn: float = 205.0
    exposure_noise_dn: float = 2.0
    supersample: int = 4
    T_M_C_rot_std_rad: float = float(np.deg2rad(3.0))
    T_M_C_trans_std_m: float = 0.01

    def check(self) -> None:
        lo = list(ROOM_ORIGIN_M)
        hi = [o + d for o, d in zip(ROOM_ORIGIN_M, ROOM_SIZE_M, strict=True)]
        bw, bh = self.board_size_m
        self.require(lo[1] < self.board_left_y_m - bw, "board_left_y_m",
                     f"must put the {bw:g} m wide board inside the room (y > {lo[1]:g})")
        self.require(self.board_bottom_z_m + bh < hi[2], "board_bottom_z_m",
                     f"must put the {bh:g} m high board below the ceiling ({hi[2]:g} m)")
        self.require(self.dark_dn < self.light_dn, "dark_dn", f"must be < light_dn ({self.light_dn:g})")

    @property
    def board_size_m(self) -> tuple[float, float]:
        """(width, height) of the board (m): the squares plus a margin on each side."""
        return ((self.cols + 1) * self.square_m + 2 * self.margin_m, (self.rows + 1) * self.square_m + 2 * self.margin_m)

    def T_W_L(self) -> FloatArray:
        """Landmark frame in W: x along -y_W (right as seen from the camera at x < board_x), y up, z towards -x_W."""
        R = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        return se3(R, np.array([self.board_x_m, self.board_left_y_m, self.board_bottom_z_m]))

    def T_L_P(self) -> FloatArray:
        """Pattern frame P in L: origin at the top-left inner corner, x right, y down, z into the board."""
        _, h = self.board_size_m
        R = np.diag([1.0, -1.0, -1.0])
        return se3(R, np.array([self.margin_m + self.square_m, h - self.margin_m - self.square_m, 0.0]))


def _look_rotation(z_W: FloatArray, roll: FloatArray) -> FloatArray:
    """R_W_C (n, 3, 3) of optical frames looking along ``z_W`` (n, 3), x_C level (then rolled by ``roll``)."""
    z = z_W / np.linalg.norm(z_W, axis=1, keepdims=True)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))  # right = forward x up
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=-1)
    Rz = so3_exp(np.stack([np.zeros_like(roll), np.zeros_like(roll), roll], axis=1))
    out: FloatArray = R @ Rz
    return out


def camera_trajectory(t: FloatArray, p: CalibLogParams, phase: FloatArray) -> FloatArray:
    """T_W_C (n, 4, 4): smooth motion 0.75..1.15 m in front of the board, looking at it from above."""
    w = 2 * np.pi / np.array([17.0, 13.0, 11.0, 9.0, 7.0, 19.0])
    s = np.sin(t[:, None] * w + phase)
    bw, bh = p.board_size_m
    centre = np.array([p.board_x_m, p.board_left_y_m - 0.5 * bw, p.board_bottom_z_m + 0.5 * bh])
    o = np.stack([p.board_x_m - 0.95 + 0.2 * s[:, 0], centre[1] + 0.25 * s[:, 1], 1.2 + 0.12 * s[:, 2]], axis=1)
    target = centre + np.stack([np.zeros_like(t), 0.05 * s[:, 3], 0.04 * s[:, 4]], axis=1)
    R = _look_rotation(target - o, np.deg2rad(8.0) * s[:, 5])
    return se3(R, o)


def board_image(
    base: NDArray[np.uint8], mask: NDArray[np.bool_], T_W_C: FloatArray, cam: PinholeCamera, p: CalibLogParams, rng: np.random.Generator
) -> NDArray[np.uint8]:
    """``base`` with the board pixels (``mask``) replaced by the box-filtered chessboard plus noise."""
    out = base.copy()
    v, u = np.nonzero(mask)
    if u.size == 0:
        return out
    k = p.supersample
    off = (np.arange(k) + 0.5) / k - 0.5
    ou, ov = np.meshgrid(off, off)
    uu = u[:, None] + ou.ravel()[None, :]
    vv = v[:, None] + ov.ravel()[None, :]
    d_C = np.stack([(uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy, np.ones_like(uu)], axis=-1)
    T_L_C = se3_inverse(p.T_W_L()) @ T_W_C
    d_L = d_C @ T_L_C[:3, :3].T
    o_L = T_L_C[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -o_L[2] / d_L[..., 2]
    x = o_L[0] + s * d_L[..., 0]
    y = o_L[1] + s * d_L[..., 1]
    _, h = p.board_size_m
    a = np.floor((x - p.margin_m) / p.square_m)  # square column from the left
    b = np.floor((h - p.margin_m - y) / p.square_m)  # square row from the top
    inside = (a >= 0) & (a <= p.cols) & (b >= 0) & (b <= p.rows) & (s > 0)
    dark = inside & ((a + b) % 2 == 0)
    val = np.where(dark, p.dark_dn, p.light_dn).mean(axis=1)
    val += p.exposure_noise_dn * rng.standard_normal(val.shape)
    out[v, u] = np.clip(np.rint(val), 0, 255).astype(np.uint8)
    return out


def _blur(img: NDArray[np.uint8], px: int) -> NDArray[np.uint8]:
    import cv2

    kernel = np.full((1, px), 1.0 / px, dtype=np.float32)
    return np.asarray(cv2.filter2D(img, -1, kernel, borderType=cv2.BORDER_REPLICATE), dtype=np.uint8)


def _truth_T_M_C(rng: np.random.Generator, p: CalibLogParams) -> FloatArray:
    T0 = mocap_model.MocapParams().T_M_C()
    dR = so3_exp(rng.normal(scale=p.T_M_C_rot_std_rad, size=3))
    T = T0.copy()
    T[:3, :3] = T0[:3, :3] @ dR
    T[:3, 3] = T0[:3, 3] + rng.normal(scale=p.T_M_C_trans_std_m, size=3)
    return T


def write_calib_mocap_log(
    out: Path, fmt: str = "mcap", seed: int = 0, duration: float = 40.0, params: CalibLogParams = CalibLogParams(),
    show_progress: bool = False,
) -> dict[str, Any]:
    """Write the calibration log ``out`` (mcap / ros1 / ros2) and ``out.truth.json``; return the truth.

    The truth (also the metadata record ``mavtool.truth``) has ``T_M_C`` (4x4), ``T_L_P``,
    ``T_W_L``, the pattern, topics, ``blurred_stamps_ns`` and the seed.
    """
    return generate_calib_mocap_log(out, fmt, seed, duration, params, show_progress)[0]


def generate_calib_mocap_log(
    out: Path, fmt: str = "mcap", seed: int = 0, duration: float = 40.0, params: CalibLogParams = CalibLogParams(),
    show_progress: bool = False,
) -> tuple[dict[str, Any], WrittenLog]:
    """:func:`write_calib_mocap_log` that also returns what it wrote (topics, counts, size)."""
    from mavtool.progress import progress

    out = Path(out)
    p = params
    rng_T, rng_motion, rng_ir, rng_depth, rng_mocap = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5))
    T_M_C = _truth_T_M_C(rng_T, p)
    T_C_M = se3_inverse(T_M_C)
    phase = rng_motion.uniform(0, 2 * np.pi, 6)
    cam = PinholeCamera.d435i_infra1()
    mp = mocap_model.MocapParams()
    bw, bh = p.board_size_m
    T_W_L = p.T_W_L()
    board_centre = T_W_L @ np.array([0.5 * bw, 0.5 * bh, 0.0, 1.0])
    # thin box behind the board's front face (front face = plane z_L = 0, facing -x_W)
    board = Box((float(board_centre[0]) + 0.005, float(board_centre[1]), float(board_centre[2])), (0.01, bw, bh), 0.0)
    prims: list[Primitive] = [Room(ROOM_SIZE_M, ROOM_ORIGIN_M), board]
    markers_W = (T_W_L @ np.array([[0, 0, 0, 1.0], [bw, 0, 0, 1.0], [0, bh, 0, 1.0]]).T).T[:, :3]

    n_img = int(np.floor(duration * p.image_rate_hz - 1e-9)) + 1
    t_img = 0.02 + np.arange(n_img) / p.image_rate_hz
    t_img = t_img[t_img < duration]
    t_moc = mocap_model.stamps(mp.rate_hz, 0.0, duration)
    T_W_C_img = camera_trajectory(t_img, p, phase)
    T_W_M_moc = camera_trajectory(t_moc, p, phase) @ T_C_M
    meta = {
        "pattern": f"chessboard:{p.cols}x{p.rows}:{p.square_m:g}",
        "T_L_P": p.T_L_P(),
        "image_topic": IMAGE,
        "camera_body": MAV,
        "landmark_markers": list(MARKERS),
        "depth_topic": DEPTH,
    }
    blurred = [i for i in range(len(t_img)) if p.blur_every and i % p.blur_every == p.blur_every - 1]
    truth: dict[str, Any] = {
        "generator": "mavtool synth calib-mocap",
        "seed": seed,
        "duration_s": duration,
        "epoch_ns": EPOCH_NS,
        "T_M_C": T_M_C,
        "T_L_P": p.T_L_P(),
        "T_W_L": T_W_L,
        "markers_W": markers_W,
        "camera": cam.to_dict(),
        "blurred_stamps_ns": [int(EPOCH_NS + round(t_img[i] * 1e9)) for i in blurred],
        "calib_target": meta,
        "mocap": {"rate_hz": mp.rate_hz, "position_noise_m": mp.position_noise_m, "rotation_noise_rad": mp.rotation_noise_rad},
    }
    truth_json = to_jsonable(truth)

    def ns(t: FloatArray) -> NDArray[np.int64]:
        return EPOCH_NS + np.rint(np.asarray(t) * 1e9).astype(np.int64)

    with LogWriter(out, fmt) as writer:  # type: ignore[arg-type]
        for topic, mtype in [(IMAGE, "sensor_msgs/msg/Image"), (INFO, "sensor_msgs/msg/CameraInfo"), (DEPTH, "sensor_msgs/msg/Image"),
                             (DEPTH_INFO, "sensor_msgs/msg/CameraInfo"), (MAV, "geometry_msgs/msg/PoseStamped"),
                             *[(m, "geometry_msgs/msg/PoseStamped") for m in MARKERS]]:
            writer.add_topic(topic, mtype)
        tr.write_metadata(writer, truth_json)
        writer.add_metadata("mavtool.calib_target", {"json": json.dumps(to_jsonable(meta), sort_keys=True)})
        tn = ns(t_moc)
        writer.write_fixed_batch(MAV, tn, tn, rm.WORLD, rm.pose_values(mocap_model.noisy_poses(T_W_M_moc, mp, rng_mocap)))
        for k, topic in enumerate(MARKERS):
            pos = markers_W[k] + rng_mocap.normal(scale=mp.position_noise_m, size=(len(t_moc), 3))
            writer.write_fixed_batch(topic, tn, tn, rm.WORLD, rm.pose_values(se3(np.broadcast_to(np.eye(3), (len(t_moc), 3, 3)), pos)))
        blurred_set = set(blurred)
        for i in progress(range(len(t_img)), len(t_img), "synth calib-mocap", enabled=show_progress):
            T_W_C = T_W_C_img[i]
            stamp = int(ns(t_img[i]))
            rr = render(prims, T_W_C, cam)
            ir = shade_infrared(rr, prims, T_W_C, cam, rng_ir, exposure_noise_std=p.exposure_noise_dn)
            ir = board_image(ir, (rr.hit_id == 1) & (rr.normal_W[..., 0] < -0.5), T_W_C, cam, p, rng_ir)
            if i in blurred_set:
                ir = _blur(ir, p.blur_px)
            writer.write(IMAGE, stamp, rm.image_message(stamp, rm.INFRA1_FRAME, ir, "mono8"))
            writer.write(INFO, stamp, rm.camera_info_message(stamp, rm.INFRA1_FRAME, cam.camera_info_fields()))
            if p.depth_every and i % p.depth_every == 0:
                depth = depth_from_render(rr, prims, T_W_C, cam, rng_depth)
                writer.write(DEPTH, stamp, rm.image_message(stamp, rm.DEPTH_FRAME, depth, "16UC1"))
                writer.write(DEPTH_INFO, stamp, rm.camera_info_message(stamp, rm.DEPTH_FRAME, cam.camera_info_fields()))
    log = written_log(writer)
    tr.write_sidecar(out, truth_json)
    out_truth: dict[str, Any] = truth_json
    return out_truth, log
