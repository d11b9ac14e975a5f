"""The bad-input matrix of issue 14: a table of bad command lines over every command, and its fixtures.

Each :class:`Case` is one bad input with the exit code it must give: 2 for usage errors, bad
parameters (YAML configs, ``--set``, flags) and outputs that would overwrite an input; 3 for
bad input data (logs, trajectory, table, extrinsic and YAML files that cannot be read or hold
nonsense) and for outputs that cannot be written. Command lines use two placeholders:
``{FX}`` (the session's fixture folder: the inputs, built once by :func:`build_fixtures`) and
``{W}`` (a fresh work folder per case, where outputs go).

The rows are generated: every log-reading command x every damaged log, every parameter field
of every parameter class a command loads x each kind of bad value (NaN, +-inf, wrong type,
unknown enum, out of the field's declared range), every numeric and enum flag x bad values,
every output option x (an input, an unwritable place, a path of the wrong kind), ...
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import typing
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "data"

FX = "{FX}"
W = "{W}"

#: exit code of an input path that does not exist or is a folder where a file is read: bad input
#: (one line naming the file), the same in every command (issue 14: "a missing file exits 2 in
#: some commands and 3 in others")
MISSING_INPUT = 3


@dataclass(frozen=True)
class Case:
    """One bad command line.

    ``argv``: the arguments after ``mavtool`` with ``{FX}``/``{W}`` placeholders; ``code``: the
    exit code it must give; ``kind``: its class (for the counts); ``warnings``: whether
    ``mavtool: warning:`` lines may come before the error line; ``setup``: paths under ``{W}``
    made before the run (bytes: a file, None: a folder); ``files``: fixture files under
    ``{FX}/c`` (name, bytes) the case needs, written once with the other fixtures; ``mentions``:
    text the error line must contain (``{FX}``/``{W}`` expanded).
    """

    id: str
    kind: str
    argv: tuple[str, ...]
    code: int
    warnings: bool = False
    setup: tuple[tuple[str, bytes | None], ...] = ()
    files: tuple[tuple[str, bytes], ...] = ()
    mentions: tuple[str, ...] = ()  # the error line names these (a parameter key, a file, a topic, an option)


def expand(arg: str, fx: Path, work: Path) -> str:
    return arg.replace(FX, str(fx)).replace(W, str(work))


# -- fixture logs ---------------------------------------------------------------------------------
#: the valid logs, by name under {FX}
SO = f"{FX}/so.mcap"  # static-obstacles, 1 s, depth at 15 Hz (detect, plan replay, info)
SO_BAG = f"{FX}/so.bag"  # the same as a ROS 1 bag (0.5 s)
SO_ROS2 = f"{FX}/so_ros2"  # and as a ROS 2 bag folder
IMU = f"{FX}/imu.mcap"  # imu-static, 60 s (allan)
CAL = f"{FX}/cal.mcap"  # calib-mocap, 5 s
SYS = f"{FX}/sys.mcap"  # sysid, 30 s
VIO = f"{FX}/vio_lab.mcap"  # copy of data/sample/vio_lab.mcap (+ .truth.json)
GT = f"{FX}/gt.txt"  # copies of data/tum_fr1_xyz
EST = f"{FX}/est.txt"
KGT = f"{FX}/kitti_gt.txt"  # the first 200 poses of gt.txt as KITTI 3x4 rows
KEST = f"{FX}/kitti_est.txt"  # est.txt's first 200 poses as KITTI
PLAN_SHORT = {"sim": {"time_limit": 0.5}}  # so a plan sim that wrongly runs stops soon

DEPTH = "/camera/depth/image_rect_raw"
MOCAP_MAV = "/vrpn_client_node/mav/pose"


def _synth(scenario: str, out: Path, fmt: str, duration: float, depth_rate: float | None = None) -> None:
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario

    opts = SynthOptions(fmt=fmt, duration_s=duration, seed=0, depth_rate_hz=depth_rate, show_progress=False)  # type: ignore[arg-type]
    synthesize(get_scenario(scenario), out, opts)


def _stamp(ns: int) -> Any:
    from mavtool.io.serialize import TYPESTORE

    Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


Edit = Callable[[int, Any], Any]


def rewrite_log(src: Path, dst: Path, edits: dict[str, Edit] | None = None, drop: Iterable[str] = ()) -> None:
    """Copy the log ``src`` to the MCAP ``dst`` with the messages of some topics changed or dropped.

    ``edits[topic](i, msg)`` gets the i-th decoded message of the topic and returns the message to
    write (None: leave it out). The metadata and the ``.truth.json`` sidecar are copied.
    """
    from mavtool.io.log import open_log
    from mavtool.io.writer import LogWriter

    edits = edits or {}
    dropped = set(drop)
    with open_log(src) as log:
        w = LogWriter(dst, "mcap")
        for name, info in log.topics.items():
            if name not in dropped:
                w.add_topic(name, info.msgtype)
        count: dict[str, int] = {}
        for m in log.messages():
            if m.topic in dropped:
                continue
            if m.topic in edits:
                i = count.get(m.topic, 0)
                count[m.topic] = i + 1
                msg = edits[m.topic](i, m.decode())
                if msg is not None:
                    w.write(m.topic, m.log_time_ns, msg)
            else:
                w.write(m.topic, m.log_time_ns, m.raw)
        for name, data in log.metadata().items():
            w.add_metadata(name, dict(data))
        w.close()
    side = src.parent / (src.name + ".truth.json")
    if side.exists():
        shutil.copyfile(side, dst.parent / (dst.name + ".truth.json"))


def _replace(obj: Any, path: str, value: Any) -> Any:
    """``obj`` with the dotted attribute ``path`` set to ``value`` (nested dataclasses rebuilt)."""
    head, _, rest = path.partition(".")
    new = value if not rest else _replace(getattr(obj, head), rest, value)
    return dataclasses.replace(obj, **{head: new})


def _at(k: int, path: str, value: Any) -> Edit:
    return lambda i, m: _replace(m, path, value) if i == k else m


def _all(path: str, value: Any) -> Edit:
    return lambda i, m: _replace(m, path, value)


def _backwards(k: int, step_ns: int) -> Edit:
    """From message k on, header stamps go back in time by ``step_ns`` per message."""
    state: dict[str, int] = {}

    def edit(i: int, m: Any) -> Any:
        if i == k:
            state["t0"] = _stamp_ns(m.header)
        if i >= k:
            return _replace(m, "header.stamp", _stamp(state["t0"] - (i - k + 1) * step_ns))
        return m

    return edit


def _equal_stamps(i: int, m: Any) -> Any:
    return _replace(m, "header.stamp", _stamp(1_700_000_000_000_000_000))


def _caminfo_zero(i: int, m: Any) -> Any:
    k = np.array(m.k, dtype=np.float64).copy()
    p = np.array(m.p, dtype=np.float64).copy()
    k[0] = k[4] = 0.0
    p[0] = p[5] = 0.0
    return dataclasses.replace(m, k=k, p=p)


def _caminfo_nan(i: int, m: Any) -> Any:
    k = np.array(m.k, dtype=np.float64).copy()
    p = np.array(m.p, dtype=np.float64).copy()
    k[0] = p[0] = math.nan
    return dataclasses.replace(m, k=k, p=p)


def _no_pixels(i: int, m: Any) -> Any:
    return dataclasses.replace(m, data=np.zeros(0, dtype=np.uint8))


def _zero_size(i: int, m: Any) -> Any:
    return dataclasses.replace(m, width=0, height=0, step=0, data=np.zeros(0, dtype=np.uint8))


def _short_rows(i: int, m: Any) -> Any:
    return dataclasses.replace(m, data=np.asarray(m.data)[: len(m.data) // 2].copy())


#: crafted logs: name -> (source, edits, dropped topics)
CRAFTED: dict[str, tuple[str, dict[str, Edit], tuple[str, ...]]] = {
    "depth_rgb8.mcap": ("so.mcap", {DEPTH: _all("encoding", "rgb8")}, ()),
    "depth_nodata.mcap": ("so.mcap", {DEPTH: _no_pixels}, ()),
    "depth_zero_size.mcap": ("so.mcap", {DEPTH: _zero_size}, ()),
    "depth_half_rows.mcap": ("so.mcap", {DEPTH: _short_rows}, ()),
    "depth_backwards.mcap": ("so.mcap", {DEPTH: _backwards(5, 100_000_000)}, ()),
    "depth_equal_stamps.mcap": ("so.mcap", {DEPTH: _equal_stamps}, ()),
    "pose_nan.mcap": ("so.mcap", {"/truth/camera_pose": _at(4, "pose.position.x", math.nan)}, ()),
    "pose_1e300.mcap": ("so.mcap", {"/truth/camera_pose": _at(4, "pose.position.x", 1e300)}, ()),
    "caminfo_zero.mcap": ("so.mcap", {"/camera/depth/camera_info": _caminfo_zero}, ()),
    "caminfo_nan.mcap": ("so.mcap", {"/camera/depth/camera_info": _caminfo_nan}, ()),
    "no_depth.mcap": ("so.mcap", {}, (DEPTH,)),
    "vio_pose_nan.mcap": ("vio_lab.mcap", {"/truth/camera_pose": _at(5, "pose.position.y", math.nan)}, ()),
    "vio_pose_backwards.mcap": ("vio_lab.mcap", {"/truth/camera_pose": _backwards(10, 200_000_000)}, ()),
    "vio_pose_equal.mcap": ("vio_lab.mcap", {"/truth/camera_pose": _equal_stamps}, ()),
    "sys_cmd_nan.mcap": ("sys.mcap", {"/bebop/cmd_vel": _at(50, "linear.x", math.nan)}, ()),
    "sys_body_nan.mcap": ("sys.mcap", {"/vrpn_client_node/bebop/pose": _at(500, "pose.position.z", math.nan)}, ()),
    "sys_body_backwards.mcap": ("sys.mcap", {"/vrpn_client_node/bebop/pose": _backwards(500, 50_000_000)}, ()),
    "cal_images_empty.mcap": ("cal.mcap", {"/camera/infra1/image_rect_raw": _no_pixels}, ()),
    "cal_mav_nan.mcap": ("cal.mcap", {MOCAP_MAV: _all("pose.position.x", math.nan)}, ()),
}


def imu_log(path: Path, variant: str) -> None:
    """A 60 s stationary IMU log (accel 250 Hz, gyro 400 Hz, realsense topics) with one fault.

    ``variant``: 'nan' (an accel sample), 'inf' (a gyro sample), 'backwards' (gyro stamps jump
    back 2 s) or 'equal' (every accel stamp the same).
    """
    from mavtool.io.writer import LogWriter

    rng = np.random.default_rng(8)
    t0 = 1_700_000_000_000_000_000
    n_a, n_g = 15_000, 24_000
    ta = t0 + np.arange(n_a, dtype=np.int64) * 4_000_000
    tg = t0 + np.arange(n_g, dtype=np.int64) * 2_500_000 + 700_000
    va = np.zeros((n_a, 37))
    vg = np.zeros((n_g, 37))
    va[:, 3] = vg[:, 3] = 1.0
    va[:, 25:28] = rng.normal(0, 2e-2, (n_a, 3)) + [0, 0, 9.81]
    vg[:, 13:16] = rng.normal(0, 2e-3, (n_g, 3))
    sa, sg = ta.copy(), tg.copy()
    if variant == "nan":
        va[100, 26] = math.nan
    elif variant == "inf":
        vg[100, 15] = math.inf
    elif variant == "backwards":
        sg[5000:] -= 2_000_000_000
    elif variant == "equal":
        sa[:] = t0
    w = LogWriter(path, "mcap")
    w.add_topic("/camera/accel/sample", "sensor_msgs/msg/Imu")
    w.add_topic("/camera/gyro/sample", "sensor_msgs/msg/Imu")
    w.write_fixed_batch("/camera/accel/sample", ta, sa, "camera_accel_optical_frame", va)
    w.write_fixed_batch("/camera/gyro/sample", tg, sg, "camera_gyro_optical_frame", vg)
    w.close()


def _quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions (x, y, z, w), (n, 3, 3)."""
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], 1)


def _tum_rows(path: Path) -> np.ndarray:
    return np.loadtxt(path, comments="#")


def _tum(rows: np.ndarray) -> bytes:
    return ("\n".join(" ".join(repr(float(v)) for v in r) for r in rows) + "\n").encode()


def _kitti(rows: np.ndarray) -> bytes:
    R = _quat_to_rot(rows[:, 4:8])
    T = np.concatenate([R, rows[:, 1:4, None]], axis=2).reshape(len(rows), 12)
    return ("\n".join(" ".join(repr(float(v)) for v in r) for r in T) + "\n").encode()


def _noise(n: int, seed: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def trajectory_files(gt: np.ndarray, est: np.ndarray) -> dict[str, bytes]:
    """Bad trajectory, times and table files derived from the TUM fr1/xyz pair (name -> bytes)."""
    e = est.copy()
    out: dict[str, bytes] = {}
    out["t_empty.txt"] = b""
    out["t_comments.txt"] = b"# timestamp tx ty tz qx qy qz qw\n# nothing else\n"
    out["t_random.txt"] = _noise(3000, 1)
    out["t_latin1.txt"] = "# caf\xe9 mesur\xe9\n".encode("latin-1") + _tum(e[:50])
    out["t_one.txt"] = _tum(e[:1])
    out["t_two.txt"] = _tum(e[:2])
    big = e[:200].copy()
    big[:, 1:4] = 1e300
    out["t_1e300.txt"] = _tum(big)
    nan = e[:200].copy()
    nan[20, 2] = math.nan
    out["t_nan.txt"] = _tum(nan)
    inf = e[:200].copy()
    inf[30, 3] = math.inf
    out["t_inf.txt"] = _tum(inf)
    eq = e[:200].copy()
    eq[:, 0] = eq[0, 0]
    out["t_equal_stamps.txt"] = _tum(eq)
    back = e[:200].copy()
    back[50:, 0] -= 5.0
    out["t_backwards.txt"] = _tum(back)
    out["t_7cols.txt"] = _tum(e[:100, :7])
    out["t_words.txt"] = b"".join(b"a b c d e f g h\n" for _ in range(20))
    zq = e[:200].copy()
    zq[10, 4:8] = 0.0
    out["t_zero_quat.txt"] = _tum(zq)
    far = e[:200].copy()
    far[:, 0] += 1e6
    out["t_no_overlap.txt"] = _tum(far)
    still = e[:300].copy()
    still[:, 1:4] = still[0, 1:4]
    still[:, 4:8] = still[0, 4:8]
    out["t_stationary.txt"] = _tum(still)
    out["t_kitti11.txt"] = b"".join(b"1 0 0 0 0 1 0 0 0 0 1\n" for _ in range(50))
    out["t_euroc_words.csv"] = b"#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z\n" + b"".join(b"x,y,z,1,0,0,0,1\n" for _ in range(20))
    # KITTI times files for a 200-pose KITTI ground truth
    t = gt[:200, 0]
    out["times_empty.txt"] = b""
    out["times_random.txt"] = _noise(2000, 2)
    out["times_short.txt"] = ("\n".join(repr(float(v)) for v in t[:100]) + "\n").encode()
    tn = t.copy()
    tn[7] = math.nan
    out["times_nan.txt"] = ("\n".join(repr(float(v)) for v in tn) + "\n").encode()
    tb = t.copy()
    tb[100:] -= 10.0
    out["times_backwards.txt"] = ("\n".join(repr(float(v)) for v in tb) + "\n").encode()
    out["times_words.txt"] = b"".join(b"abc\n" for _ in range(200))
    # allan tables (t, ax, ay, az, gx, gy, gz)
    rng = np.random.default_rng(3)
    n = 20_000
    tt = np.arange(n) * 0.005
    vals = np.column_stack([tt, rng.normal(0, 1e-2, (n, 3)) + [0, 0, 9.81], rng.normal(0, 1e-3, (n, 3))])

    def csv(v: np.ndarray) -> bytes:
        return ("t,ax,ay,az,gx,gy,gz\n" + "\n".join(",".join(repr(float(x)) for x in r) for r in v) + "\n").encode()

    vn = vals.copy()
    vn[500, 2] = math.nan
    out["imu_nan.csv"] = csv(vn)
    vb = vals.copy()
    vb[1000:, 0] -= 2.0
    out["imu_backwards.csv"] = csv(vb)
    ve = vals.copy()
    ve[:, 0] = 0.0
    out["imu_equal_stamps.csv"] = csv(ve)
    out["imu_header_only.csv"] = b"t,ax,ay,az,gx,gy,gz\n"
    out["imu_empty.csv"] = b""
    out["imu_latin1.csv"] = "t,ax,ay,az,gx,gy,gz # \xb5s\n".encode("latin-1") + csv(vals[:2000]).split(b"\n", 1)[1]
    out["imu_words.csv"] = b"t,ax,ay,az,gx,gy,gz\n" + b"".join(b"a,b,c,d,e,f,g\n" for _ in range(100))
    out["imu_random.npz"] = _noise(5000, 4)
    out["imu_5cols.csv"] = ("t,ax,ay,az,gx\n" + "\n".join(",".join(repr(float(x)) for x in r[:5]) for r in vals[:3000]) + "\n").encode()
    return out


#: bad transform files for --gt-extrinsic, --est-extrinsic, --camera-in-marker, --pattern-in-landmark
TRANSFORM_FILES: dict[str, bytes] = {
    "x_binary.yaml": _noise(700, 5),
    "x_latin1.yaml": "# r\xe9glage\nT_M_C: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n".encode("latin-1"),
    "x_invalid.yaml": b"T_M_C: [[1, 0, 0, 0], [0, 1\n",
    "x_3x3.yaml": b"T_M_C: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n",
    "x_scaled.yaml": b"T_M_C: [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]\n",
    "x_nan.yaml": b"T_M_C: [[.nan, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n",
    "x_words.json": b'"hello"\n',
    "x_empty.yaml": b"",
    "x_words_matrix.yaml": b"T_M_C: [[a, b, c, d], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n",
}

#: bad config / parameter files (for every command's --config / --params), name -> (bytes, exit code)
CONFIG_FILES: dict[str, tuple[bytes, int]] = {
    "cfg_binary.yaml": (_noise(600, 6), 3),
    "cfg_latin1.yaml": ("# param\xe8tres\n".encode("latin-1"), 3),
    "cfg_invalid.yaml": (b"a: [1, 2\nb: {\n", 3),
    "cfg_tabs.yaml": (b"a:\n\t- 1\n", 3),
    "cfg_nul.yaml": (b"a: 1\x00\x01\n", 3),
    "cfg_list.yaml": (b"- 1\n- 2\n", 2),
    "cfg_scalar.yaml": (b"42\n", 2),
    "cfg_string.yaml": (b"hello\n", 2),
    "cfg_unknown_top.yaml": (b"no_such_key: 1\n", 2),
}


def build_fixtures(root: Path, cases: Iterable[Case]) -> None:
    """Write every input of the matrix into ``root`` (slow part: a few synthetic logs, ~10 s)."""
    root.mkdir(parents=True, exist_ok=True)
    _synth("static-obstacles", root / "so.mcap", "mcap", 1.0, 15.0)
    _synth("static-obstacles", root / "so.bag", "ros1", 0.5, 5.0)
    _synth("static-obstacles", root / "so_ros2", "ros2", 0.5, 5.0)
    _synth("imu-static", root / "imu.mcap", "mcap", 60.0)
    from mavtool.sim.calib_log import write_calib_mocap_log
    from mavtool.sim.sysid_log import write_sysid_log

    write_calib_mocap_log(root / "cal.mcap", "mcap", 0, 5.0)
    write_sysid_log(root / "sys.mcap", "mcap", 0, 30.0)
    shutil.copyfile(DATA / "sample/vio_lab.mcap", root / "vio_lab.mcap")
    shutil.copyfile(DATA / "sample/vio_lab.mcap.truth.json", root / "vio_lab.mcap.truth.json")
    shutil.copyfile(DATA / "tum_fr1_xyz/groundtruth.txt", root / "gt.txt")
    shutil.copyfile(DATA / "tum_fr1_xyz/rgbdslam.txt", root / "est.txt")
    gt, est = _tum_rows(root / "gt.txt"), _tum_rows(root / "est.txt")
    (root / "kitti_gt.txt").write_bytes(_kitti(gt[:200]))
    (root / "kitti_est.txt").write_bytes(_kitti(est[:200]))
    (root / "kitti_times.txt").write_bytes(("\n".join(repr(float(v)) for v in gt[:200, 0]) + "\n").encode())
    for name, (src, edits, drop) in CRAFTED.items():
        rewrite_log(root / src, root / name, edits, drop)
    for variant in ("nan", "inf", "backwards", "equal"):
        imu_log(root / f"imu_{variant}.mcap", variant)
    bad = root / "bad"
    bad.mkdir()
    for name, data in bad_logs(root).items():
        if data is None:
            (bad / name).mkdir(parents=True, exist_ok=True)
        else:
            (bad / name).parent.mkdir(parents=True, exist_ok=True)
            (bad / name).write_bytes(data)
    for name, data in {**trajectory_files(gt, est), **TRANSFORM_FILES,
                       **{k: v for k, (v, _c) in CONFIG_FILES.items()}}.items():
        (root / name).write_bytes(data)
    (root / "adir").mkdir()
    os.link(root / "so.mcap", root / "so_hardlink.mcap")
    os.symlink(root / "so.mcap", root / "so_symlink.mcap")
    c = root / "c"
    c.mkdir()
    written: dict[str, bytes] = {}
    for case in cases:
        for name, data in case.files:
            if name in written:
                assert written[name] == data, f"fixture {name} defined twice with different contents"
                continue
            written[name] = data
            (c / name).write_bytes(data)
    os.chmod(root / "so.mcap", 0o444)  # read-only copies (root may still write: the checksums are the test)
    os.chmod(root / "vio_lab.mcap", 0o444)


def bad_logs(root: Path) -> dict[str, bytes | None]:
    """Damaged logs of each format (name -> bytes; None: an empty folder)."""
    so = (root / "so.mcap").read_bytes()
    bag = (root / "so.bag").read_bytes()
    ros2 = root / "so_ros2"
    meta = (ros2 / "metadata.yaml").read_bytes()
    storage = next(p for p in ros2.iterdir() if p.name != "metadata.yaml")
    sto = storage.read_bytes()
    lying = bytearray(so)
    lying[9:17] = (2**62).to_bytes(8, "little")  # the Header record's length
    bag_lying = bytearray(bag)
    bag_lying[13:17] = (0xFFFFFFF0).to_bytes(4, "little")  # the bag header record's header length
    flipped = bytearray(so)
    flipped[len(so) // 3 : len(so) // 3 + 64] = bytes(64)  # zeros over a chunk's compressed bytes
    text = (root / "gt.txt").read_bytes()[:4000]
    out: dict[str, bytes | None] = {
        "empty.mcap": b"",
        "empty.bag": b"",
        "empty.db3": b"",
        "random.mcap": _noise(4096, 10),
        "random.bag": _noise(4096, 11),
        "random.db3": _noise(4096, 12),
        "magic_only.mcap": so[:8],
        "trunc_head.mcap": so[:300],
        "trunc_half.mcap": so[: len(so) // 2],
        "trunc_end.mcap": so[:-100],
        "lying_length.mcap": bytes(lying),
        "zeroed_chunk.mcap": bytes(flipped),
        "bad_magic.mcap": b"\x00" + so[1:],
        "magic_only.bag": bag[:13],
        "trunc_half.bag": bag[: len(bag) // 2],
        "lying_length.bag": bytes(bag_lying),
        "text.mcap": text,
        "text.bag": text,
        "json.bag": b'{"not": "a bag"}\n',
        "dir.mcap": None,
        "ros2_empty": None,
        "ros2_badmeta/metadata.yaml": _noise(500, 13),
        "ros2_meta_only/metadata.yaml": meta,
        "ros2_random_storage/metadata.yaml": meta,
        f"ros2_random_storage/{storage.name}": _noise(4096, 14),
        "ros2_trunc_storage/metadata.yaml": meta,
        f"ros2_trunc_storage/{storage.name}": sto[: len(sto) // 2],
    }
    return out


#: bad logs (under {FX}/bad) that every log-reading command must refuse with exit 3
BAD_LOGS = (
    "empty.mcap", "empty.bag", "empty.db3", "random.mcap", "random.bag", "random.db3", "magic_only.mcap",
    "trunc_head.mcap", "trunc_half.mcap", "trunc_end.mcap", "lying_length.mcap", "zeroed_chunk.mcap",
    "bad_magic.mcap", "magic_only.bag", "trunc_half.bag", "lying_length.bag", "text.mcap", "text.bag",
    "json.bag", "dir.mcap", "ros2_empty", "ros2_badmeta", "ros2_meta_only", "ros2_random_storage",
    "ros2_trunc_storage",
)


# -- case generation -----------------------------------------------------------------------------
def _log_argv(cmd: str, log: str) -> tuple[str, ...]:
    """A command line of ``cmd`` that reads ``log`` (and nothing else that could fail)."""
    return {
        "info": ("info", log),
        "vio-eval": ("vio-eval", f"{log}:{MOCAP_MAV}", f"{VIO}:/truth/camera_pose"),
        "allan": ("allan", log, "--no-progress"),
        "detect": ("detect", "--bag", log, "--quiet"),
        "plan-replay": ("plan", "replay", log, "--no-jit"),
        "calib-mocap": ("calib-mocap", log, "--quiet"),
        "sysid": ("sysid", log),
        "vio": ("vio", log, "--quiet"),
    }[cmd]


LOG_COMMANDS = ("info", "vio-eval", "allan", "detect", "plan-replay", "calib-mocap", "sysid", "vio")

#: a valid command line per command (the baseline the bad cases change one thing of)
BASE: dict[str, tuple[str, ...]] = {
    "info": ("info", SO),
    "vio-eval": ("vio-eval", GT, EST),
    "vio-eval-log": ("vio-eval", f"{VIO}:{MOCAP_MAV}", f"{VIO}:/truth/camera_pose", "--gt-extrinsic", f"{VIO}.truth.json"),
    "vio-eval-kitti": ("vio-eval", KGT, KEST, "--format", "kitti", "--gt-times", f"{FX}/kitti_times.txt"),
    "synth": ("synth", "static-obstacles", "--out", f"{W}/o.mcap", "--duration", "0.2", "--depth-rate", "5", "--quiet"),
    "allan": ("allan", IMU, "--no-progress"),
    "allan-csv": ("allan", f"{FX}/c/imu_ok.csv", "--no-progress"),
    "detect": ("detect", "--bag", SO, "--quiet"),
    "plan-sim": ("plan", "sim", "forest", "--no-jit", "--params", f"{FX}/c/plan_short.yaml"),
    "plan-replay": ("plan", "replay", SO, "--no-jit"),
    "calib-mocap": ("calib-mocap", CAL, "--quiet"),
    "sysid": ("sysid", SYS),
    "vio": ("vio", VIO, "--calib", "truth", "--quiet"),
}


def _yaml(doc: Any) -> bytes:
    return yaml.safe_dump(doc, sort_keys=False).encode()


def _slug(v: Any) -> str:
    s = str(v).replace(".", "p").replace("-", "m").replace(",", "_").replace(" ", "")
    return s.replace("[", "").replace("]", "").replace("/", "_").replace(":", "_") or "empty"


def cases_bad_logs() -> Iterator[Case]:
    for cmd in LOG_COMMANDS:
        for name in BAD_LOGS:
            if cmd == "info" and name == "zeroed_chunk.mcap":
                continue  # info reads the index only (README): a damaged chunk is not its business
            yield Case(f"{cmd}-badlog-{_slug(name)}", "damaged-log", _log_argv(cmd, f"{FX}/bad/{name}"), 3,
                       mentions=(name,))
    # a log of the wrong format (a text file, a trajectory given as a log)
    for cmd in ("info", "detect", "plan-replay", "calib-mocap", "sysid", "vio"):
        yield Case(f"{cmd}-badlog-trajectory-as-log", "damaged-log", _log_argv(cmd, GT), 3)
        yield Case(f"{cmd}-badlog-yaml-as-log", "damaged-log", _log_argv(cmd, f"{FX}/cfg_list.yaml"), 3)


def cases_topics() -> Iterator[Case]:
    k = "missing-topic"
    vio_b = f"{VIO}:/truth/camera_pose"
    yield Case("vio-eval-topic-missing-est", k, ("vio-eval", f"{VIO}:{MOCAP_MAV}", f"{VIO}:/nope"), 3)
    yield Case("vio-eval-topic-missing-gt", k, ("vio-eval", f"{VIO}:/nope", vio_b), 3)
    yield Case("vio-eval-topic-missing-tf-chain", k, ("vio-eval", f"{VIO}:{MOCAP_MAV}", f"{VIO}:/tf:world.nope"), 3)
    yield Case("vio-eval-topic-missing-ros1", k, ("vio-eval", f"{SO_BAG}:/nope", vio_b), 3)
    yield Case("vio-eval-topic-missing-ros2", k, ("vio-eval", f"{SO_ROS2}:/nope", vio_b), 3)
    for opt in ("--accel-topic", "--gyro-topic", "--imu-topic"):
        yield Case(f"allan-topic-missing{opt}", k, ("allan", IMU, "--no-progress", opt, "/nope"), 3)
    yield Case("allan-topic-none-in-log", k, ("allan", SYS, "--no-progress"), 3)
    yield Case("detect-topic-missing-depth", k, ("detect", "--bag", SO, "--quiet", "--depth-topic", "/nope"), 3)
    yield Case("detect-topic-missing-pose-log", k, ("detect", "--bag", SO, "--quiet", "--pose", f"{SO}:/nope"), 3)
    yield Case("detect-topic-missing-pose-mocap", k, ("detect", "--bag", SO, "--quiet", "--pose", "mocap:/nope"), 3)
    yield Case("detect-topic-no-depth-in-log", k, ("detect", "--bag", IMU, "--quiet"), 3)
    yield Case("detect-topic-no-depth-crafted", k, ("detect", "--bag", f"{FX}/no_depth.mcap", "--quiet"), 3)
    yield Case("detect-topic-no-depth-sysid-log", k, ("detect", "--bag", SYS, "--quiet"), 3)
    yield Case("plan-replay-topic-no-depth", k, ("plan", "replay", IMU, "--no-jit"), 3)
    yield Case("plan-replay-topic-no-depth-sysid", k, ("plan", "replay", SYS, "--no-jit"), 3)
    for opt, val in (("--image-topic", "/nope"), ("--camera-body", "/nope"), ("--landmark", "/a,/b,/c"),
                     ("--landmark-body", "/nope"), ("--depth-topic", "/nope")):
        yield Case(f"calib-mocap-topic-missing{opt}", k, ("calib-mocap", CAL, "--quiet", opt, val), 3)
    yield Case("calib-mocap-topic-none-in-log", k, ("calib-mocap", IMU, "--quiet"), 3)
    yield Case("calib-mocap-topic-no-landmark", k, ("calib-mocap", SO, "--quiet"), 3)
    yield Case("sysid-topic-missing-cmd", k, ("sysid", SYS, "--cmd-topic", "/nope"), 3)
    yield Case("sysid-topic-missing-body", k, ("sysid", SYS, "--body", "/nope"), 3)
    yield Case("sysid-topic-no-cmd-in-log", k, ("sysid", SO), 3)
    yield Case("sysid-topic-no-cmd-imu-log", k, ("sysid", IMU), 3)

    k = "wrong-topic-type"
    for t in ("/camera/accel/sample", DEPTH, "/truth/obstacles", "/camera/depth/camera_info"):
        yield Case(f"vio-eval-type-est{_slug(t)}", k, ("vio-eval", f"{SO}:{MOCAP_MAV}", f"{SO}:{t}"), 3)
    yield Case("vio-eval-type-gt-imu", k, ("vio-eval", f"{SO}:/camera/gyro/sample", f"{SO}:/truth/camera_pose"), 3)
    for opt, t in (("--accel-topic", "/truth/camera_pose"), ("--gyro-topic", DEPTH), ("--imu-topic", "/truth/imu_state"),
                   ("--imu-topic", "/camera/depth/camera_info")):
        yield Case(f"allan-type{opt}{_slug(t)}", k, ("allan", SO, "--no-progress", opt, t), 3)
    for t in ("/camera/accel/sample", "/camera/infra1/image_rect_raw", "/camera/depth/camera_info", "/truth/camera_pose",
              "/truth/obstacles"):
        yield Case(f"detect-type-depth{_slug(t)}", k, ("detect", "--bag", SO, "--quiet", "--depth-topic", t), 3)
    for t in ("/camera/accel/sample", DEPTH):
        yield Case(f"detect-type-pose-log{_slug(t)}", k, ("detect", "--bag", SO, "--quiet", "--pose", f"{SO}:{t}"), 3)
        yield Case(f"detect-type-pose-mocap{_slug(t)}", k,
                   ("detect", "--bag", SO, "--quiet", "--pose", f"mocap:{t}", "--camera-in-marker", f"{FX}/c/eye.yaml"), 3,
                   files=(("eye.yaml", _yaml({"T_M_C": np.eye(4).tolist()})),))
    for opt, t in (("--image-topic", MOCAP_MAV), ("--image-topic", "/camera/infra1/camera_info"),
                   ("--camera-body", "/camera/infra1/image_rect_raw"), ("--landmark-body", "/camera/infra1/camera_info"),
                   ("--depth-topic", MOCAP_MAV), ("--landmark", f"{DEPTH},{MOCAP_MAV},{MOCAP_MAV}")):
        yield Case(f"calib-mocap-type{opt}{_slug(t)}", k, ("calib-mocap", CAL, "--quiet", opt, t), 3)
    yield Case("sysid-type-cmd-pose", k, ("sysid", SYS, "--cmd-topic", "/vrpn_client_node/bebop/pose"), 3)
    yield Case("sysid-type-body-twist", k, ("sysid", SYS, "--body", "/bebop/cmd_vel"), 3)


def cases_log_content() -> Iterator[Case]:
    k = "log-content"
    for name in ("depth_rgb8", "depth_nodata", "depth_zero_size", "depth_half_rows", "depth_backwards",
                 "depth_equal_stamps", "pose_nan", "pose_1e300", "caminfo_zero", "caminfo_nan"):
        yield Case(f"detect-content-{name}", k, ("detect", "--bag", f"{FX}/{name}.mcap", "--quiet"), 3)
    for name in ("depth_rgb8", "depth_nodata", "depth_half_rows", "depth_backwards", "pose_nan", "caminfo_zero"):
        yield Case(f"plan-replay-content-{name}", k, ("plan", "replay", f"{FX}/{name}.mcap", "--no-jit"), 3)
    for name in ("imu_nan", "imu_inf", "imu_backwards", "imu_equal"):
        yield Case(f"allan-content-{name}-log", k, ("allan", f"{FX}/{name}.mcap", "--no-progress"), 3)
    for name in ("imu_nan", "imu_backwards", "imu_equal_stamps", "imu_header_only", "imu_empty", "imu_latin1",
                 "imu_words", "imu_5cols"):
        yield Case(f"allan-content-{name}-csv", k, ("allan", f"{FX}/{name}.csv", "--no-progress"), 3)
    yield Case("allan-content-random-npz", k, ("allan", f"{FX}/imu_random.npz", "--no-progress"), 3)
    for name in ("vio_pose_nan", "vio_pose_backwards", "vio_pose_equal"):
        yield Case(f"vio-eval-content-{name}-est", k, ("vio-eval", f"{VIO}:{MOCAP_MAV}", f"{FX}/{name}.mcap:/truth/camera_pose"), 3)
        yield Case(f"vio-eval-content-{name}-gt", k, ("vio-eval", f"{FX}/{name}.mcap:/truth/camera_pose", f"{VIO}:{MOCAP_MAV}"), 3)
    for name in ("sys_cmd_nan", "sys_body_nan", "sys_body_backwards"):
        yield Case(f"sysid-content-{name}", k, ("sysid", f"{FX}/{name}.mcap"), 3)
    for name in ("cal_images_empty", "cal_mav_nan"):
        yield Case(f"calib-mocap-content-{name}", k, ("calib-mocap", f"{FX}/{name}.mcap", "--quiet"), 3)


TRAJ_BAD = ("t_empty", "t_comments", "t_random", "t_latin1", "t_one", "t_two", "t_1e300", "t_nan", "t_inf",
            "t_equal_stamps", "t_backwards", "t_7cols", "t_words", "t_zero_quat", "t_no_overlap", "t_kitti11")


def cases_trajectories() -> Iterator[Case]:
    k = "trajectory-file"
    for name in TRAJ_BAD:
        kind = "degenerate" if name in ("t_two", "t_1e300", "t_equal_stamps", "t_no_overlap") else k
        yield Case(f"vio-eval-traj-est-{name}", kind, ("vio-eval", GT, f"{FX}/{name}.txt"), 3)
    for name in ("t_empty", "t_random", "t_latin1", "t_one", "t_two", "t_1e300", "t_nan", "t_equal_stamps",
                 "t_backwards", "t_words", "t_zero_quat"):
        kind = "degenerate" if name in ("t_two", "t_1e300", "t_equal_stamps") else k
        yield Case(f"vio-eval-traj-gt-{name}", kind, ("vio-eval", f"{FX}/{name}.txt", EST), 3)
    yield Case("vio-eval-traj-est-euroc-words", k, ("vio-eval", GT, f"{FX}/t_euroc_words.csv"), 3)
    yield Case("vio-eval-traj-second-est-bad", k, ("vio-eval", GT, EST, f"{FX}/t_nan.txt"), 3, warnings=True)
    yield Case("vio-eval-degenerate-stationary-sim3", "degenerate", ("vio-eval", GT, f"{FX}/t_stationary.txt", "--align", "sim3"), 3)
    yield Case("vio-eval-degenerate-two-poses-all", "degenerate", ("vio-eval", GT, f"{FX}/t_two.txt", "--n-align", "all"), 3)
    yield Case("vio-eval-traj-tum-as-kitti", k, ("vio-eval", GT, EST, "--format", "kitti"), 3)
    yield Case("vio-eval-traj-kitti-as-tum", k, ("vio-eval", KGT, KEST, "--format", "tum"), 3)
    for name in ("times_empty", "times_random", "times_short", "times_nan", "times_backwards", "times_words"):
        yield Case(f"vio-eval-gt-times-{name}", k, ("vio-eval", KGT, KEST, "--format", "kitti", "--gt-times", f"{FX}/{name}.txt"), 3)
    for name in ("t_empty", "t_random", "t_nan", "t_words"):
        yield Case(f"detect-pose-file-{name}", k, ("detect", "--bag", SO, "--quiet", "--pose", f"{FX}/{name}.txt"), 3)
    k = "transform-file"
    for name in TRANSFORM_FILES:
        slug = _slug(name.rsplit(".", 1)[0])
        yield Case(f"vio-eval-gt-extrinsic-{slug}", k, ("vio-eval", GT, EST, "--gt-extrinsic", f"{FX}/{name}"), 3)
        yield Case(f"vio-eval-est-extrinsic-{slug}", k, ("vio-eval", GT, EST, "--est-extrinsic", f"{FX}/{name}"), 3)
        yield Case(f"detect-camera-in-marker-{slug}", k,
                   ("detect", "--bag", SO, "--quiet", "--pose", f"mocap:{MOCAP_MAV}", "--camera-in-marker", f"{FX}/{name}"), 3)
        yield Case(f"calib-mocap-pattern-in-landmark-{slug}", k, ("calib-mocap", CAL, "--quiet", "--pattern-in-landmark", f"{FX}/{name}"), 3)
    for name in ("x_binary.yaml", "x_latin1.yaml", "x_invalid.yaml"):
        yield Case(f"detect-obstacle-sizes-{_slug(name.rsplit('.', 1)[0])}", k,
                   ("detect", "--bag", SO, "--quiet", "--truth", "mocap", "--obstacle-sizes", f"{FX}/{name}"), 3)


#: command -> (argv before the config option, the config option, argv after it)
CONFIG_OPTION: dict[str, tuple[tuple[str, ...], str, tuple[str, ...]]] = {
    "vio-eval": (("vio-eval", GT, EST), "--config", ()),
    "synth": (BASE["synth"], "--config", ()),
    "allan": (("allan", IMU, "--no-progress"), "--params", ()),
    "detect": (("detect", "--bag", SO, "--quiet"), "--config", ()),
    "plan-sim": (("plan", "sim", "forest", "--no-jit"), "--params", ()),
    "plan-replay": (("plan", "replay", SO, "--no-jit"), "--params", ()),
    "calib-mocap": (("calib-mocap", CAL, "--quiet"), "--config", ()),
    "sysid": (("sysid", SYS), "--config", ()),
}


def _with_config(cmd: str, path: str) -> tuple[str, ...]:
    pre, opt, post = CONFIG_OPTION[cmd]
    return (*pre, opt, path, *post)


def cases_config_files() -> Iterator[Case]:
    for cmd in CONFIG_OPTION:
        for name, (_data, code) in CONFIG_FILES.items():
            yield Case(f"{cmd}-config-{_slug(name.rsplit('.', 1)[0])}", "config-file", _with_config(cmd, f"{FX}/{name}"), code)
        yield Case(f"{cmd}-config-missing", "missing-file", _with_config(cmd, f"{FX}/no_such.yaml"), MISSING_INPUT)
        yield Case(f"{cmd}-config-directory", "dir-for-file", _with_config(cmd, f"{FX}/adir"), MISSING_INPUT)


def _sections(cmd: str) -> dict[str | None, type]:
    """The parameter classes a command's config file holds: section (None: top level) -> class."""
    if cmd == "vio-eval":
        from mavtool.metrics.trajectory_eval import EvalParams

        return {None: EvalParams}
    if cmd == "allan":
        from mavtool.calib.allan_analysis import AllanParams

        return {None: AllanParams}
    if cmd == "detect":
        from mavtool.perception.params import ObstacleParams

        return _nested(ObstacleParams)
    if cmd in ("plan-sim", "plan-replay"):
        from mavtool.plan.params import PlanParams

        return _nested(PlanParams)
    if cmd == "calib-mocap":
        from mavtool.calib.mocap import CalibMocapParams

        return {None: CalibMocapParams}
    if cmd == "sysid":
        from mavtool.calib.sysid import SysidParams

        return {None: SysidParams}
    raise KeyError(cmd)


def _nested(cls: type) -> dict[str | None, type]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _rule(cls: type, name: str) -> Any:
    from mavtool.params import parse_rule

    text = getattr(cls, "LIMITS", {}).get(name)
    return parse_rule(text) if text is not None else None


def bad_values(cls: type, name: str, hint: Any) -> list[tuple[str, Any]]:
    """(label, value) of values the field must refuse, from its type and declared range.

    Every number refuses NaN, a string and a list; +-inf unless its rule is closed on infinity;
    values just outside a finite bound of its rule; an int refuses 2.5; a bool refuses a string
    and a number; a string option (an enum) refuses an unknown name and a number.
    """
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, __import__("types").UnionType):
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return bad_values(cls, name, rest[0])
    rule = _rule(cls, name)
    out: list[tuple[str, Any]] = []
    if hint in (float, int):
        out += [("nan", math.nan), ("str", "abc")]
        if rule is None or not rule.admits(math.inf):
            out.append(("inf", math.inf))
        if rule is None or not rule.admits(-math.inf):
            out.append(("minf", -math.inf))
        if hint is int:
            out.append(("frac", 2.5))
        if rule is not None:
            if math.isfinite(rule.lo):
                lo = rule.lo if rule.lo_open else rule.lo - (1 if hint is int else max(1e-3, abs(rule.lo) * 0.5))
                out.append(("below", int(lo) if hint is int and float(lo).is_integer() else lo))
            if math.isfinite(rule.hi):
                hi = rule.hi if rule.hi_open else rule.hi + (1 if hint is int else max(1e-3, abs(rule.hi) * 0.5))
                out.append(("above", int(hi) if hint is int and float(hi).is_integer() else hi))
        return out
    if hint is bool:
        return [("str", "maybe"), ("num", 2)]
    if hint is str or origin is typing.Literal:
        return [("bogus", "bogus"), ("num", 3)]
    if origin is tuple:
        n = len(args) if not (len(args) == 2 and args[1] is Ellipsis) else 3
        return [("str", "abc"), ("short", [1.0] * (n - 1) if n > 1 else []), ("nan", [math.nan] * n)]
    return []


def _param_doc(cmd: str, section: str | None, name: str, value: Any) -> dict[str, Any]:
    base: dict[str, Any] = json.loads(json.dumps(PLAN_SHORT)) if cmd == "plan-sim" else {}
    if section is None:
        base[name] = value
    else:
        base.setdefault(section, {})[name] = value
    return base


def cases_params() -> Iterator[Case]:
    """Every field of every parameter class a command's YAML loads x each bad kind (exit 2)."""
    for cmd in ("vio-eval", "allan", "detect", "plan-sim", "plan-replay", "calib-mocap", "sysid"):
        for section, cls in _sections(cmd).items():
            fields = _fields(cls)
            for j, (name, hint, owner) in enumerate(fields):
                kinds = _some(bad_values(owner, name.rsplit(".", 1)[-1], hint), j)
                if cmd == "plan-replay":  # the same classes as plan sim: one kind per field here
                    kinds = kinds[:1]
                for label, value in kinds:
                    doc = _param_doc(cmd, section, name, value) if "." not in name else \
                        _param_doc(cmd, section, name.split(".")[0], {name.split(".")[1]: value})
                    key = f"{section}.{name}" if section else name
                    fname = f"p_{cmd}_{_slug(key)}_{label}.yaml"
                    yield Case(f"{cmd}-param-{key}-{label}", "param-yaml", _with_config(cmd, f"{FX}/c/{fname}"), 2,
                               files=((fname, _yaml(doc)),), mentions=(name.rsplit(".", 1)[-1], fname))
            if section is not None:
                for label, value in (("scalar", 5), ("list", [1, 2])):
                    fname = f"p_{cmd}_{section}_{label}.yaml"
                    yield Case(f"{cmd}-param-{section}-{label}", "yaml-shape", _with_config(cmd, f"{FX}/c/{fname}"), 2,
                               files=((fname, _yaml({**(PLAN_SHORT if cmd == "plan-sim" and section != "sim" else {}), section: value})),))
            fname = f"p_{cmd}_{section or 'top'}_unknown.yaml"
            doc = {"no_such_key": 1} if section is None else {section: {"no_such_key": 1}}
            yield Case(f"{cmd}-param-{section or 'top'}-unknown-key", "unknown-key", _with_config(cmd, f"{FX}/c/{fname}"), 2,
                       files=((fname, _yaml(doc)),), mentions=("no_such_key",))
    # --set overrides of detect
    for section, cls in _sections("detect").items():
        for name, hint, owner in _fields(cls):
            for label, value in bad_values(owner, name, hint):
                if label in ("inf", "minf", "frac"):
                    continue  # the YAML cases have these; --set: NaN, type, range
                text = {math.nan: ".nan", math.inf: ".inf", -math.inf: "-.inf"}.get(value, None) if isinstance(value, float) else None
                raw = text if text is not None else (json.dumps(value) if not isinstance(value, str) else value)
                yield Case(f"detect-set-{section}.{name}-{label}", "param-set",
                           ("detect", "--bag", SO, "--quiet", "--set", f"{section}.{name}={raw}"), 2, mentions=(name,))
    # synth --config: the sensor sections
    yield from _synth_params()


def _some(kinds: list[tuple[str, Any]], j: int) -> list[tuple[str, Any]]:
    """NaN, the out-of-range values and one of the other kinds (in turn over the fields ``j``):
    every kind is covered over a class while the matrix stays small enough to run in minutes."""
    keep = {"nan", "below", "above", "bogus", "num", "str", "short"}
    fixed = [kv for kv in kinds if kv[0] in keep]
    rest = [kv for kv in kinds if kv[0] not in keep]
    if not any(kv[0] == "nan" for kv in kinds):
        return kinds
    if fixed and any(kv[0] == "str" for kv in fixed) and rest:
        fixed = [kv for kv in fixed if kv[0] != "str"]
        rest = [*rest, *[kv for kv in kinds if kv[0] == "str"]]
    return fixed + ([rest[j % len(rest)]] if rest else [])


def _fields(cls: type) -> list[tuple[str, Any, type]]:
    """(name, type, owning class) of the fields of ``cls``; nested parameter classes give 'sub.name'."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        h = hints[f.name]
        if isinstance(h, type) and dataclasses.is_dataclass(h):
            sub_hints = typing.get_type_hints(h)
            out += [(f"{f.name}.{g.name}", sub_hints[g.name], h) for g in dataclasses.fields(h)]
        else:
            out.append((f.name, h, cls))
    return out


def _synth_params() -> Iterator[Case]:
    from mavtool.sim.depth_sensor import DepthNoise
    from mavtool.sim.scenarios import get_scenario

    rig = get_scenario("static-obstacles").rig
    sections: dict[str, tuple[type, list[str]]] = {
        "imu": (type(rig.imu.noise), [f.name for f in dataclasses.fields(rig.imu.noise)]),
        "accel_clock": (type(rig.imu.accel_clock), [f.name for f in dataclasses.fields(rig.imu.accel_clock)]),
        "gyro_clock": (type(rig.imu.gyro_clock), [f.name for f in dataclasses.fields(rig.imu.gyro_clock)]),
        "depth_noise": (DepthNoise, [f.name for f in dataclasses.fields(DepthNoise)]),
    }
    if rig.mocap is not None:
        sections["mocap"] = (type(rig.mocap), [f.name for f in dataclasses.fields(rig.mocap)])
    for section, (cls, names) in sections.items():
        hints = typing.get_type_hints(cls)
        for j, name in enumerate(names):
            for label, value in _some(bad_values(cls, name, hints[name]), j):
                fname = f"s_{section}_{name}_{label}.yaml"
                yield Case(f"synth-param-{section}.{name}-{label}", "param-yaml", _with_config("synth", f"{FX}/c/{fname}"), 2,
                           files=((fname, _yaml({section: {name: value}})),), mentions=(name, fname))
        fname = f"s_{section}_unknown.yaml"
        yield Case(f"synth-param-{section}-unknown-key", "unknown-key", _with_config("synth", f"{FX}/c/{fname}"), 2,
                   files=((fname, _yaml({section: {"no_such_key": 1}})),))
        fname = f"s_{section}_scalar.yaml"
        yield Case(f"synth-param-{section}-scalar", "yaml-shape", _with_config("synth", f"{FX}/c/{fname}"), 2,
                   files=((fname, _yaml({section: 5})),))
    for name, label, value in (("time_shift_cam_imu_s", "nan", math.nan), ("time_shift_cam_imu_s", "str", "abc")):
        fname = f"s_imu_{name}_{label}.yaml"
        yield Case(f"synth-param-imu.{name}-{label}", "param-yaml", _with_config("synth", f"{FX}/c/{fname}"), 2,
                   files=((fname, _yaml({"imu": {name: value}})),))
    for name in ("ir_rate_hz", "depth_rate_hz", "exposure_noise_std"):
        for label, value in (("nan", math.nan), ("minf", -math.inf), ("str", "abc"), ("neg", -1.0)):
            fname = f"s_camera_{name}_{label}.yaml"
            yield Case(f"synth-param-camera.{name}-{label}", "param-yaml", _with_config("synth", f"{FX}/c/{fname}"), 2,
                       files=((fname, _yaml({"camera": {name: value}})),))
    yield Case("synth-param-camera-unknown-key", "unknown-key", _with_config("synth", f"{FX}/c/s_camera_unknown.yaml"), 2,
               files=(("s_camera_unknown.yaml", _yaml({"camera": {"no_such_key": 1}})),))
    yield Case("synth-param-unknown-section", "unknown-key", _with_config("synth", f"{FX}/c/s_unknown_section.yaml"), 2,
               files=(("s_unknown_section.yaml", _yaml({"lidar": {"rate_hz": 10}})),))


def cases_flags() -> Iterator[Case]:
    """Numeric and enum flags with bad values (exit 2)."""
    k = "flag"
    vio = ("vio-eval", GT, EST)

    for flag, values in (("--max-diff", ("nan", "-inf", "-1", "abc")), ("--t-offset", ("nan", "inf", "-inf", "abc")),
                         ("--rpe-delta", ("nan", "inf", "-inf", "-1", "0", "abc")),
                         ("--scale-k", ("0", "-1", "abc", "1.5", "nan"))):
        for v in values:
            yield Case(f"vio-eval-flag{flag}-{_slug(v)}", k, (*vio, flag, v), 2)
    for v in ("0", "1", "2", "-1", "abc", "nan", "2.5", "inf", ""):
        yield Case(f"vio-eval-flag--n-align-{_slug(v)}", k, (*vio, "--n-align", v), 2)
    for flag in ("--fail-ate", "--fail-rpe"):
        for v in ("nan", "-1", "-inf", "abc"):
            yield Case(f"vio-eval-flag{flag}-{_slug(v)}", k, (*vio, flag, v), 2)
    yield Case("vio-eval-flag-rpe-unit-f-fractional", k, (*vio, "--rpe-unit", "f", "--rpe-delta", "2.5"), 2)
    yield Case("vio-eval-flag-label-count", k, (*vio, "--label", "a", "--label", "b"), 2)
    for flag in ("--format", "--sync", "--align", "--rpe-unit"):
        yield Case(f"vio-eval-flag{flag}-bogus", "enum", (*vio, flag, "bogus"), 2)
    yield Case("vio-eval-flag-no-estimate", k, ("vio-eval", GT), 2)
    yield Case("vio-eval-flag-unknown-option", k, (*vio, "--no-such-option"), 2)

    syn = ("synth", "static-obstacles", "--out", f"{W}/o.mcap", "--quiet", "--depth-rate", "5")
    for v in ("nan", "-inf", "-1", "0", "abc"):
        yield Case(f"synth-flag--duration-{_slug(v)}", k, (*syn, "--duration", v), 2)
    for scen in ("vio-lab", "static-obstacles", "pedestrians", "imu-static", "calib-mocap", "sysid"):
        pre = ("synth", scen, "--out", f"{W}/o.mcap", "--quiet")
        yield Case(f"synth-resource-{scen}-duration-1e9", "resource", (*pre, "--duration", "1e9"), 2)
        yield Case(f"synth-resource-{scen}-duration-inf", "resource", (*pre, "--duration", "inf"), 2)
    syn2 = ("synth", "static-obstacles", "--out", f"{W}/o.mcap", "--quiet", "--duration", "0.2")
    for v in ("nan", "inf", "-inf", "-1", "0", "abc", "91"):
        yield Case(f"synth-flag--depth-rate-{_slug(v)}", k, (*syn2, "--depth-rate", v), 2)
    for v in ("-1", "abc", "1.5"):
        yield Case(f"synth-seed-{_slug(v)}", "seed", (*syn2, "--depth-rate", "5", "--seed", v), 2)
    for flag in ("--format", "--imu", "--compression"):
        yield Case(f"synth-flag{flag}-bogus", "enum", (*syn2, flag, "bogus"), 2)
    yield Case("synth-flag-scenario-bogus", "enum", ("synth", "bogus", "--out", f"{W}/o.mcap"), 2)
    yield Case("synth-flag-ros1-zstd", k, (*syn2, "--format", "ros1", "--compression", "zstd"), 2)
    yield Case("synth-flag-calib-depth-rate", k, ("synth", "calib-mocap", "--out", f"{W}/o.mcap", "--depth-rate", "5"), 2)
    yield Case("synth-flag-sysid-config", k, ("synth", "sysid", "--out", f"{W}/o.mcap", "--config", f"{FX}/c/plan_short.yaml"), 2)
    yield Case("synth-flag-no-out", k, ("synth", "static-obstacles"), 2)

    al = ("allan", IMU, "--no-progress")
    for v in ("0", "-1", "101", "abc", "1.5", "nan"):
        yield Case(f"allan-flag--taus-per-decade-{_slug(v)}", k, (*al, "--taus-per-decade", v), 2)
    for flag in ("--gaps", "--combine"):
        yield Case(f"allan-flag{flag}-bogus", "enum", (*al, flag, "bogus"), 2)

    de = ("detect", "--bag", SO, "--quiet")
    for flag in ("--max-facade-error", "--max-position-error", "--max-velocity-error"):
        for v in ("nan", "-1", "-inf", "abc"):
            yield Case(f"detect-flag{flag}-{_slug(v)}", k, (*de, flag, v), 2)
    yield Case("detect-flag--truth-bogus", "enum", (*de, "--truth", "bogus"), 2)
    for v in ("detect", "=1", "detect.t_h", "nosuch.t_h=1", "detect.nosuch=1", "detect=5", "track=[1]", "detect.t_h.x=1"):
        yield Case(f"detect-set-malformed-{_slug(v)}", "param-set", (*de, "--set", v), 2)
    yield Case("detect-flag-no-bag", k, ("detect", "--quiet"), 2)
    for v, label in (("detect.max_depth=1e6", "max-depth-1e6"), ("detect.bin_size=1e-9", "bin-size-1e-9"),
                     ("detect.max_depth=1e300", "max-depth-1e300")):
        yield Case(f"detect-resource-{label}", "resource", (*de, "--set", v), 2)

    ps = ("plan", "sim", "forest", "--no-jit", "--params", f"{FX}/c/plan_short.yaml")
    for v in ("0", "-1", "abc", "1.5"):
        yield Case(f"plan-sim-flag--runs-{_slug(v)}", k, (*ps, "--runs", v), 2)
    for v in ("-1", "abc"):
        yield Case(f"plan-sim-seed-{_slug(v)}", "seed", (*ps, "--seed", v), 2)
    for flag in ("--solver", "--perception"):
        yield Case(f"plan-sim-flag{flag}-bogus", "enum", (*ps, flag, "bogus"), 2)
    yield Case("plan-sim-flag-scenario-bogus", "enum", ("plan", "sim", "bogus"), 2)
    pr = ("plan", "replay", SO, "--no-jit")
    for v in ("nan,0,0", "inf,0,0", "1,2", "1,2,3,4", "a,b,c", "", "1e400,0,0"):
        yield Case(f"plan-replay-flag--goal-{_slug(v)}", k, (*pr, "--goal", v), 2)
    yield Case("plan-replay-flag--solver-bogus", "enum", (*pr, "--solver", "bogus"), 2)
    yield Case("plan-flag-no-subcommand-bogus", "enum", ("plan", "bogus"), 2)

    cm = ("calib-mocap", CAL, "--quiet")
    for v in ("nan", "inf", "-inf", "0", "-1", "1.5", "abc"):
        yield Case(f"calib-mocap-flag--alpha-{_slug(v)}", k, (*cm, "--alpha", v), 2)
    for v in ("bogus", "chessboard:9x6", "chessboard:0x6:0.03", "chessboard:9x6:-0.03", "chessboard:9x6:nan",
              "chessboard:axb:0.03", "charuco:5x7:0.04:0.05", "charuco:5x7:0.04:0.02:NO_SUCH_DICT", "chessboard:9x6:inf"):
        yield Case(f"calib-mocap-flag--pattern-{_slug(v)}", k, (*cm, "--pattern", v), 2)
    for v in ("/a,/b", ",,", "/a,/b,/c,/d"):
        yield Case(f"calib-mocap-flag--landmark-{_slug(v)}", k, (*cm, "--landmark", v), 2)
    yield Case("calib-mocap-flag-landmark-and-body", k, (*cm, "--landmark", "/a,/b,/c", "--landmark-body", "/d"), 2)
    yield Case("info-flag-no-log", k, ("info",), 2)
    yield Case("sysid-flag-unknown-option", k, ("sysid", SYS, "--no-such"), 2)


def cases_missing_inputs() -> Iterator[Case]:
    k = "missing-file"
    nope = f"{FX}/no_such_file"
    yield Case("info-missing-log", k, ("info", f"{nope}.mcap"), MISSING_INPUT)
    yield Case("vio-eval-missing-gt", k, ("vio-eval", f"{nope}.txt", EST), MISSING_INPUT)
    yield Case("vio-eval-missing-est", k, ("vio-eval", GT, f"{nope}.txt"), MISSING_INPUT)
    yield Case("vio-eval-missing-log-spec", k, ("vio-eval", f"{nope}.mcap:/pose", EST), MISSING_INPUT)
    for opt in ("--gt-times", "--gt-extrinsic", "--est-extrinsic"):
        yield Case(f"vio-eval-missing{opt}", k, ("vio-eval", GT, EST, opt, f"{nope}.yaml"), MISSING_INPUT)
    yield Case("allan-missing-log", k, ("allan", f"{nope}.mcap"), MISSING_INPUT)
    yield Case("detect-missing-bag", k, ("detect", "--bag", f"{nope}.mcap"), MISSING_INPUT)
    yield Case("detect-missing-pose-file", k, ("detect", "--bag", SO, "--quiet", "--pose", f"{nope}.txt"), MISSING_INPUT)
    yield Case("detect-missing-camera-in-marker", k, ("detect", "--bag", SO, "--quiet", "--camera-in-marker", f"{nope}.yaml"), MISSING_INPUT)
    yield Case("detect-missing-obstacle-sizes", k, ("detect", "--bag", SO, "--quiet", "--obstacle-sizes", f"{nope}.yaml"), MISSING_INPUT)
    yield Case("plan-replay-missing-log", k, ("plan", "replay", f"{nope}.mcap"), MISSING_INPUT)
    yield Case("calib-mocap-missing-log", k, ("calib-mocap", f"{nope}.mcap"), MISSING_INPUT)
    yield Case("calib-mocap-missing-pattern-in-landmark", k, ("calib-mocap", CAL, "--pattern-in-landmark", f"{nope}.yaml"), MISSING_INPUT)
    yield Case("sysid-missing-log", k, ("sysid", f"{nope}.mcap"), MISSING_INPUT)
    k = "dir-for-file"
    d = f"{FX}/adir"
    yield Case("vio-eval-dir-gt", k, ("vio-eval", d, EST), MISSING_INPUT)
    yield Case("vio-eval-dir-est", k, ("vio-eval", GT, d), MISSING_INPUT)
    for opt in ("--gt-times", "--gt-extrinsic", "--est-extrinsic"):
        yield Case(f"vio-eval-dir{opt}", k, ("vio-eval", GT, EST, opt, d), MISSING_INPUT)
    yield Case("detect-dir-camera-in-marker", k, ("detect", "--bag", SO, "--quiet", "--camera-in-marker", d), MISSING_INPUT)
    yield Case("detect-dir-obstacle-sizes", k, ("detect", "--bag", SO, "--quiet", "--obstacle-sizes", d), MISSING_INPUT)
    yield Case("detect-dir-pose", k, ("detect", "--bag", SO, "--quiet", "--pose", d), MISSING_INPUT)
    yield Case("calib-mocap-dir-pattern-in-landmark", k, ("calib-mocap", CAL, "--pattern-in-landmark", d), MISSING_INPUT)
    yield Case("allan-dir-log", k, ("allan", d, "--no-progress"), MISSING_INPUT)
    yield Case("sysid-dir-log", k, ("sysid", d), MISSING_INPUT)
    yield Case("info-dir-log", k, ("info", d), MISSING_INPUT)


#: every output option: command -> (base argv, [(option, kind 'file'|'dir', inputs it may not overwrite)])
def _outputs() -> dict[str, tuple[tuple[str, ...], list[tuple[str, str]]]]:
    return {
        "info": (("info", SO), [("--json", "file")]),
        "vio-eval": (("vio-eval", GT, EST), [("--json", "file"), ("--plot", "dir")]),
        "synth": (BASE["synth"], [("--json", "file")]),
        "allan": (("allan", IMU, "--no-progress"), [("--json", "file"), ("--yaml", "file"), ("--out", "dir")]),
        "detect": (("detect", "--bag", SO, "--quiet"), [("--json", "file"), ("--mcap-out", "file"), ("--out", "dir")]),
        "plan-sim": (BASE["plan-sim"], [("--json", "file"), ("--mcap-out", "file"), ("--out", "dir")]),
        "plan-replay": (("plan", "replay", SO, "--no-jit"), [("--json", "file"), ("--mcap-out", "file")]),
        "calib-mocap": (("calib-mocap", CAL, "--quiet"), [("--json", "file"), ("--yaml", "file"), ("--out", "dir")]),
        "sysid": (("sysid", SYS), [("--json", "file"), ("--params-yaml", "file"), ("--out", "dir")]),
    }


def cases_outputs() -> Iterator[Case]:
    uw = "output-unwritable"
    wk = "output-wrong-kind"
    for cmd, (base, opts) in _outputs().items():
        for opt, kind in opts:
            name = "out.json" if kind == "file" else "plots"
            yield Case(f"{cmd}-out{opt}-proc", uw, (*base, opt, f"/proc/mavtool/{name}"), 3, mentions=("/proc/mavtool",))
            yield Case(f"{cmd}-out{opt}-sys", uw, (*base, opt, f"/sys/mavtool/{name}"), 3)
            yield Case(f"{cmd}-out{opt}-proc-self", uw, (*base, opt, f"/proc/self/{name}"), 3)
            if kind == "file":
                yield Case(f"{cmd}-out{opt}-is-dir", wk, (*base, opt, f"{W}/adir"), 3, setup=(("adir", None),))
                yield Case(f"{cmd}-out{opt}-parent-is-file", wk, (*base, opt, f"{W}/afile/out.json"), 3, setup=(("afile", b"x"),))
            else:
                yield Case(f"{cmd}-out{opt}-is-file", wk, (*base, opt, f"{W}/afile"), 3, setup=(("afile", b"x"),))
                yield Case(f"{cmd}-out{opt}-parent-is-file", wk, (*base, opt, f"{W}/afile/sub"), 3, setup=(("afile", b"x"),))
            if os.geteuid() != 0:
                yield Case(f"{cmd}-out{opt}-readonly-dir", uw, (*base, opt, f"{W}/ro/{name}"), 3, setup=(("ro", None),))
    # synth: the log output itself
    syn = ("synth", "static-obstacles", "--duration", "0.2", "--depth-rate", "5", "--quiet")
    yield Case("synth-out-proc", uw, (*syn, "--out", "/proc/mavtool/o.mcap"), 3)
    yield Case("synth-out-sys", uw, (*syn, "--out", "/sys/mavtool/o.mcap"), 3)
    yield Case("synth-out-mcap-is-dir", wk, (*syn, "--out", f"{W}/adir"), 3, setup=(("adir", None),))
    yield Case("synth-out-ros2-is-file", wk, (*syn, "--format", "ros2", "--out", f"{W}/afile"), 3, setup=(("afile", b"x"),))
    yield Case("synth-out-parent-is-file", wk, (*syn, "--out", f"{W}/afile/o.mcap"), 3, setup=(("afile", b"x"),))
    yield Case("synth-out-sidecar-is-dir", wk, (*syn, "--out", f"{W}/o.mcap"), 3, setup=(("o.mcap.truth.json", None),))
    yield Case("synth-out-ros1-is-dir", wk, (*syn, "--format", "ros1", "--out", f"{W}/adir"), 3, setup=(("adir", None),))

    k = "output-is-input"
    truth = f"{SO}.truth.json"
    rows: list[tuple[str, tuple[str, ...]]] = [
        ("info-json-is-log", ("info", SO, "--json", SO)),
        ("info-json-is-sidecar", ("info", SO, "--json", truth)),
        ("info-json-is-hardlink", ("info", SO, "--json", f"{FX}/so_hardlink.mcap")),
        ("info-json-via-symlink", ("info", f"{FX}/so_symlink.mcap", "--json", SO)),
        ("info-json-inside-ros2", ("info", SO_ROS2, "--json", f"{SO_ROS2}/metadata.yaml")),
        ("info-json-new-inside-ros2", ("info", SO_ROS2, "--json", f"{SO_ROS2}/summary.json")),
        ("info-json-is-bag", ("info", SO_BAG, "--json", SO_BAG)),
        ("vio-eval-json-is-gt", ("vio-eval", GT, EST, "--json", GT)),
        ("vio-eval-json-is-est", ("vio-eval", GT, EST, "--json", EST)),
        ("vio-eval-json-is-config", ("vio-eval", GT, EST, "--config", f"{FX}/c/vio_ok.yaml", "--json", f"{FX}/c/vio_ok.yaml")),
        ("vio-eval-json-is-log", (*BASE["vio-eval-log"], "--json", VIO)),
        ("vio-eval-json-is-extrinsic", (*BASE["vio-eval-log"], "--json", f"{VIO}.truth.json")),
        ("vio-eval-json-is-gt-times", (*BASE["vio-eval-kitti"], "--json", f"{FX}/kitti_times.txt")),
        ("vio-eval-plot-is-ros2-log", ("vio-eval", f"{SO_ROS2}:{MOCAP_MAV}", f"{SO_ROS2}:/truth/camera_pose", "--plot", SO_ROS2)),
        ("vio-eval-plot-is-gt-file", ("vio-eval", GT, EST, "--plot", GT)),
        ("vio-eval-json-in-plot", ("vio-eval", GT, EST, "--plot", f"{W}/p", "--json", f"{W}/p/trajectories.png")),
        ("synth-out-is-config", ("synth", "static-obstacles", "--out", f"{FX}/c/synth_ok.yaml", "--config", f"{FX}/c/synth_ok.yaml",
                                 "--duration", "0.2", "--quiet")),
        ("synth-json-is-config", (*BASE["synth"], "--config", f"{FX}/c/synth_ok.yaml", "--json", f"{FX}/c/synth_ok.yaml")),
        ("synth-json-is-out", (*BASE["synth"], "--json", f"{W}/o.mcap")),
        ("synth-json-is-out-sidecar", (*BASE["synth"], "--json", f"{W}/o.mcap.truth.json")),
        ("synth-out-sidecar-is-config", ("synth", "static-obstacles", "--out", f"{FX}/c/synth_side", "--config",
                                         f"{FX}/c/synth_side.truth.json", "--duration", "0.2", "--quiet")),
        ("allan-json-is-log", (*BASE["allan"], "--json", IMU)),
        ("allan-yaml-is-log", (*BASE["allan"], "--yaml", IMU)),
        ("allan-yaml-is-params", (*BASE["allan"], "--params", f"{FX}/c/allan_ok.yaml", "--yaml", f"{FX}/c/allan_ok.yaml")),
        ("allan-json-is-yaml", (*BASE["allan"], "--json", f"{W}/a.yaml", "--yaml", f"{W}/a.yaml")),
        ("allan-json-is-out-imu-yaml", (*BASE["allan"], "--out", f"{W}/d", "--json", f"{W}/d/imu.yaml")),
        ("allan-json-is-out-csv", (*BASE["allan"], "--out", f"{W}/d", "--json", f"{W}/d/allan_accel.csv")),
        ("allan-json-is-sidecar", (*BASE["allan"], "--json", f"{IMU}.truth.json")),
        ("allan-json-is-csv-table", ("allan", f"{FX}/c/imu_ok.csv", "--no-progress", "--json", f"{FX}/c/imu_ok.csv")),
        ("detect-json-is-log", (*BASE["detect"], "--json", SO)),
        ("detect-mcap-out-is-log", (*BASE["detect"], "--mcap-out", SO)),
        ("detect-mcap-out-is-hardlink", (*BASE["detect"], "--mcap-out", f"{FX}/so_hardlink.mcap")),
        ("detect-mcap-out-is-sidecar", (*BASE["detect"], "--mcap-out", truth)),
        ("detect-json-is-sidecar", (*BASE["detect"], "--json", truth)),
        ("detect-json-is-config", (*BASE["detect"], "--config", f"{FX}/c/detect_ok.yaml", "--json", f"{FX}/c/detect_ok.yaml")),
        ("detect-json-is-camera-in-marker", (*BASE["detect"], "--pose", f"mocap:{MOCAP_MAV}", "--camera-in-marker", f"{FX}/c/eye.yaml",
                                             "--json", f"{FX}/c/eye.yaml")),
        ("detect-json-is-pose-file", ("detect", "--bag", SO, "--quiet", "--pose", GT, "--json", GT)),
        ("detect-json-is-mcap-out", (*BASE["detect"], "--json", f"{W}/x.mcap", "--mcap-out", f"{W}/x.mcap")),
        ("detect-out-is-ros2-log", ("detect", "--bag", SO_ROS2, "--quiet", "--out", SO_ROS2)),
        ("detect-json-inside-ros2-log", ("detect", "--bag", SO_ROS2, "--quiet", "--json", f"{SO_ROS2}/det.json")),
        ("detect-mcap-out-is-ros1-log", ("detect", "--bag", SO_BAG, "--quiet", "--mcap-out", SO_BAG)),
        ("plan-sim-json-is-params", (*BASE["plan-sim"], "--json", f"{FX}/c/plan_short.yaml")),
        ("plan-sim-mcap-out-is-params", (*BASE["plan-sim"], "--mcap-out", f"{FX}/c/plan_short.yaml")),
        ("plan-sim-json-is-mcap-out", (*BASE["plan-sim"], "--json", f"{W}/x.out", "--mcap-out", f"{W}/x.out")),
        ("plan-sim-json-is-out-plot", (*BASE["plan-sim"], "--out", f"{W}/d", "--json", f"{W}/d/top_view.png")),
        ("plan-replay-json-is-log", (*BASE["plan-replay"], "--json", SO)),
        ("plan-replay-mcap-out-is-log", (*BASE["plan-replay"], "--mcap-out", SO)),
        ("plan-replay-mcap-out-is-sidecar", (*BASE["plan-replay"], "--mcap-out", truth)),
        ("plan-replay-json-is-params", (*BASE["plan-replay"], "--params", f"{FX}/c/plan_short.yaml", "--json",
                                        f"{FX}/c/plan_short.yaml")),
        ("plan-replay-json-is-mcap-out", (*BASE["plan-replay"], "--json", f"{W}/x.mcap", "--mcap-out", f"{W}/x.mcap")),
        ("calib-mocap-json-is-log", (*BASE["calib-mocap"], "--json", CAL)),
        ("calib-mocap-yaml-is-log", (*BASE["calib-mocap"], "--yaml", CAL)),
        ("calib-mocap-yaml-is-sidecar", (*BASE["calib-mocap"], "--yaml", f"{CAL}.truth.json")),
        ("calib-mocap-yaml-is-pattern-in-landmark", (*BASE["calib-mocap"], "--pattern-in-landmark", f"{FX}/c/eye.yaml",
                                                     "--yaml", f"{FX}/c/eye.yaml")),
        ("calib-mocap-json-is-config", (*BASE["calib-mocap"], "--config", f"{FX}/c/calib_ok.yaml", "--json", f"{FX}/c/calib_ok.yaml")),
        ("calib-mocap-json-is-yaml", (*BASE["calib-mocap"], "--json", f"{W}/c.yaml", "--yaml", f"{W}/c.yaml")),
        ("sysid-json-is-log", (*BASE["sysid"], "--json", SYS)),
        ("sysid-params-yaml-is-log", (*BASE["sysid"], "--params-yaml", SYS)),
        ("sysid-params-yaml-is-config", (*BASE["sysid"], "--config", f"{FX}/c/sysid_ok.yaml", "--params-yaml", f"{FX}/c/sysid_ok.yaml")),
        ("sysid-json-is-sidecar", (*BASE["sysid"], "--json", f"{SYS}.truth.json")),
        ("sysid-json-is-params-yaml", (*BASE["sysid"], "--json", f"{W}/m.yaml", "--params-yaml", f"{W}/m.yaml")),
        ("sysid-params-yaml-in-out", (*BASE["sysid"], "--out", f"{W}/d", "--params-yaml", f"{W}/d/model_params.yaml")),
    ]
    ok_files = (
        ("vio_ok.yaml", _yaml({"align": "se3"})), ("synth_ok.yaml", _yaml({"depth_noise": {"sigma_d": 0.08}})),
        ("synth_side.truth.json", _yaml({"depth_noise": {"sigma_d": 0.08}})), ("allan_ok.yaml", _yaml({"combine": "max"})),
        ("detect_ok.yaml", _yaml({"detect": {"t_h": 0.3}})), ("eye.yaml", _yaml({"T_M_C": np.eye(4).tolist()})),
        ("plan_short.yaml", _yaml(PLAN_SHORT)), ("calib_ok.yaml", _yaml({"alpha": 0.01})),
        ("sysid_ok.yaml", _yaml({"cutoff_hz": 8.0})), ("imu_ok.csv", _imu_ok_csv()),
    )
    for cid, argv in rows:
        yield Case(cid, k, argv, 2, files=ok_files)


def _imu_ok_csv() -> bytes:
    rng = np.random.default_rng(9)
    n = 20_000
    tt = np.arange(n) * 0.005
    v = np.column_stack([tt, rng.normal(0, 1e-2, (n, 3)) + [0, 0, 9.81], rng.normal(0, 1e-3, (n, 3))])
    return ("t,ax,ay,az,gx,gy,gz\n" + "\n".join(",".join(f"{x:.9g}" for x in r) for r in v) + "\n").encode()


def all_cases() -> list[Case]:
    """The whole matrix (ids unique)."""
    out: list[Case] = []
    for gen in (cases_bad_logs, cases_topics, cases_log_content, cases_trajectories, cases_config_files, cases_params,
                cases_flags, cases_missing_inputs, cases_outputs):
        out.extend(gen())
    return out


def sha256_tree(path: Path) -> dict[str, str]:
    """sha256 of the file ``path``, or of every file under the folder ``path`` (relative name -> hex)."""
    if path.is_file():
        return {"": hashlib.sha256(path.read_bytes()).hexdigest()}
    out = {}
    for p in sorted(path.rglob("*")):
        if p.is_file():
            out[str(p.relative_to(path))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def listing(root: Path) -> set[str]:
    """Every file and folder under ``root`` (hidden ones too), relative."""
    out = set()
    for dirpath, dirnames, filenames in os.walk(root):
        rel = os.path.relpath(dirpath, root)
        for n in dirnames + filenames:
            out.add(os.path.normpath(os.path.join(rel, n)))
    return out


def input_paths(argv: Iterable[str], fx: Path) -> list[Path]:
    """The fixture paths a command line names (LOG:TOPIC specs included), with their sidecars."""
    out: list[Path] = []
    root = str(fx)
    for a in argv:
        for part in (a, a.split(":", 1)[0]):
            if part.startswith(root) and os.path.lexists(part):
                p = Path(part)
                out.append(p)
                side = p.parent / (p.name + ".truth.json")
                if side.exists():
                    out.append(side)
    return sorted(set(out))
