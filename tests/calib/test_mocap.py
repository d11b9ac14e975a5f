"""Camera-mocap calibration (mavtool calib-mocap): landmark frame, pattern + PnP, estimates, CLI.

Truth comes from the synthetic generator (mavtool.sim.calib_log): the board pose, T_L_P and
T_M_C are known exactly, images are rendered from them.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.calib.mocap_estimate import pose_errors
from mavtool.calib.mocap_landmark import DegenerateLandmark, landmark_frame
from mavtool.calib.mocap_pattern import PatternSpec, detect, solve_pnp
from mavtool.camera import PinholeCamera
from mavtool.cli import cli
from mavtool.geometry import se3, se3_inverse
from mavtool.lie import interpolate_poses, so3_exp
from mavtool.sim.calib_log import CalibLogParams, board_image, camera_trajectory, write_calib_mocap_log


def test_landmark_frame_closed_form_and_degenerate() -> None:
    c = np.array([1.0, 2.0, 0.5])
    right = c + np.array([0.0, -0.6, 0.0])  # x_L = -y_W
    top = c + np.array([0.02, -0.01, 0.4])  # not orthogonal: Gram-Schmidt keeps y_L in the x-top plane
    T = landmark_frame(c, right, top)[0]
    np.testing.assert_allclose(T[:3, 3], c)
    np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-12)
    y = np.array([0.02, 0.0, 0.4]) / np.hypot(0.02, 0.4)
    np.testing.assert_allclose(T[:3, 1], y, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    with pytest.raises(DegenerateLandmark, match="collinear"):
        landmark_frame(c, right, c + 2 * (right - c) + 1e-3)


def test_pattern_spec_parse() -> None:
    s = PatternSpec.parse("chessboard:9x6:0.025")
    assert (s.kind, s.cols, s.rows, s.square_m) == ("chessboard", 9, 6, 0.025)
    assert s.object_points()[10].tolist() == pytest.approx([0.025, 0.025, 0.0])
    for bad in ("chessboard:9x6", "chess:9x6:0.1", "chessboard:9:0.1", "chessboard:1x6:0.1"):
        with pytest.raises(ValueError):
            PatternSpec.parse(bad)


def _render(T_W_C: np.ndarray, p: CalibLogParams, seed: int = 0) -> np.ndarray:
    from mavtool.sim.render import render, shade_infrared
    from mavtool.sim.shapes import Box, Room

    cam = PinholeCamera.d435i_infra1()
    bw, bh = p.board_size_m
    c = p.T_W_L() @ np.array([0.5 * bw, 0.5 * bh, 0.0, 1.0])
    prims = [Room((6.0, 6.0, 3.0), (-2.5, -3.0, 0.0)), Box((float(c[0]) + 0.005, float(c[1]), float(c[2])), (0.01, bw, bh))]
    rng = np.random.default_rng(seed)
    rr = render(prims, T_W_C, cam)
    ir = shade_infrared(rr, prims, T_W_C, cam, rng)
    return board_image(ir, (rr.hit_id == 1) & (rr.normal_W[..., 0] < -0.5), T_W_C, cam, p, rng)


@pytest.mark.parametrize("roll", [0.0, np.pi])
def test_pnp_on_rendered_board_matches_truth(roll: float) -> None:
    """PnP of the rendered chessboard gives T_C_P = T_C_W T_W_L T_L_P, also upside down
    (the corner order is fixed by the square colours, not by OpenCV's choice)."""
    p = CalibLogParams()
    T_W_C = camera_trajectory(np.array([3.0]), p, np.zeros(6))[0]
    T_W_C[:3, :3] = T_W_C[:3, :3] @ so3_exp(np.array([0.0, 0.0, roll]))
    img = _render(T_W_C, p)
    spec = PatternSpec("chessboard", p.cols, p.rows, p.square_m)
    det = detect(img, spec)
    assert det is not None
    cam = PinholeCamera.d435i_infra1()
    pnp = solve_pnp(det, cam.K, np.zeros(5))
    assert pnp is not None and pnp.rms_px < 0.3
    T_true = se3_inverse(T_W_C) @ p.T_W_L() @ p.T_L_P()
    dt, dr = pose_errors(pnp.T_C_P, T_true)
    assert dt < 3e-3 and dr < 0.3
    assert det.sharpness_px < 4.0


def test_blur_raises_edge_width() -> None:
    from mavtool.sim.calib_log import _blur

    p = CalibLogParams()
    img = _render(camera_trajectory(np.array([1.0]), p, np.zeros(6))[0], p)
    spec = PatternSpec("chessboard", p.cols, p.rows, p.square_m)
    sharp, blurred = detect(img, spec), detect(_blur(img, 9), spec)
    assert sharp is not None and blurred is not None
    assert sharp.sharpness_px < 4.0 < 7.0 < blurred.sharpness_px


def test_interpolate_poses_linear_slerp_and_gaps() -> None:
    t = np.array([0.0, 1.0, 2.0, 5.0])
    R = so3_exp(np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, 2.0], [0, 0, 2.0]]))
    T = se3(R, np.array([[0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [2.0, 0, 0]]))
    out, ok = interpolate_poses(t, T, np.array([0.5, 1.25, 3.0, -1.0, 5.0]), max_gap_s=1.5)
    assert ok.tolist() == [True, True, False, False, True]
    np.testing.assert_allclose(out[0], se3(so3_exp(np.array([0, 0, 0.5])), np.array([0.5, 0, 0])), atol=1e-12)
    np.testing.assert_allclose(out[1], se3(so3_exp(np.array([0, 0, 1.25])), np.array([1.25, 0, 0])), atol=1e-12)


# ------------------------------------------------------------------------ end to end


@pytest.fixture(scope="module")
def calib_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[int, tuple[Path, dict[str, Any]]]:
    d = tmp_path_factory.mktemp("calib")
    return {seed: (d / f"c{seed}.mcap", write_calib_mocap_log(d / f"c{seed}.mcap", seed=seed, duration=4.0)) for seed in (1, 2)}


@pytest.mark.parametrize("seed", [1, 2])
def test_cli_recovers_T_M_C(calib_logs: dict[int, tuple[Path, dict[str, Any]]], seed: int, tmp_path: Path) -> None:
    path, truth = calib_logs[seed]
    js, ym = tmp_path / "c.json", tmp_path / "c.yaml"
    res = CliRunner().invoke(cli, ["calib-mocap", str(path), "--json", str(js), "--yaml", str(ym), "--out", str(tmp_path / "plots"), "--quiet"])
    assert res.exit_code == 0, res.output
    assert "floor check" in res.output
    d = json.loads(js.read_text())
    T = np.array(d["T_M_C"]["matrix"])
    dt, dr = pose_errors(T, np.array(truth["T_M_C"]))
    assert dr <= 0.2 and dt <= 3e-3
    # blurred frames are rejected (as blurred, or not found at all); no sharp frame is rejected as blurred
    rej = d["frames_rejected"]
    n_blur = len(truth["blurred_stamps_ns"])
    assert 1 <= rej["blur"] <= n_blur <= rej["blur"] + rej["no_pattern"]
    assert d["frames_used"] + sum(rej.values()) == d["frames_total"]
    assert d["frames_used"] >= 0.85 * d["frames_total"]
    f = d["floor_check"]
    assert f["rms_after_m"] < 0.05 < 1.0 < f["rms_before_m"]
    q = np.array(d["T_M_C"]["quaternion_wxyz"])
    np.testing.assert_allclose(np.linalg.norm(q), 1.0)
    import yaml

    assert np.allclose(yaml.safe_load(ym.read_text())["T_M_C"]["matrix"], T)
    assert (tmp_path / "plots" / "calib_mocap_convergence.png").stat().st_size > 0
    assert (tmp_path / "plots" / "calib_mocap_floor.png").stat().st_size > 0


def _rewrite(src: Path, dst: Path, topic: str, change: Any) -> None:
    """Copy a log, passing the decoded messages of ``topic`` through ``change``."""
    from mavtool.io.log import open_log
    from mavtool.io.writer import LogWriter

    with open_log(src) as log, LogWriter(dst, "mcap") as w:
        for name, t in log.topics.items():
            w.add_topic(name, t.msgtype)
        for k, v in log.metadata().items():
            w.add_metadata(k, v)
        for m in log.messages():
            w.write(m.topic, m.log_time_ns, change(m.decode()) if m.topic == topic else m.raw)


def _bad_run(tmp_path: Path, src: Path, topic: str, change: Any) -> str:
    bad = tmp_path / "bad.mcap"
    _rewrite(src, bad, topic, change)
    res = CliRunner().invoke(cli, ["calib-mocap", str(bad), "--quiet"])
    assert res.exit_code == 3, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"mavtool: error: {bad}")
    return lines[0]


def _shift_stamp(msg: Any, dt_ns: int) -> Any:
    s = msg.header.stamp
    ns = s.sec * 1_000_000_000 + s.nanosec + dt_ns
    s.sec, s.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return msg


def test_bad_inputs_exit_3(calib_logs: dict[int, tuple[Path, dict[str, Any]]], tmp_path: Path) -> None:
    src = calib_logs[1][0]

    def blank(msg: Any) -> Any:
        msg.data = np.full_like(msg.data, 128)
        return msg

    assert "no calibration pattern" in _bad_run(tmp_path, src, "/camera/infra1/image_rect_raw", blank)

    def no_mocap(msg: Any) -> Any:
        return _shift_stamp(msg, 100 * 10**9)

    assert "mocap missing around the image stamps" in _bad_run(tmp_path, src, "/vrpn_client_node/mav/pose", no_mocap)

    centre = np.array(calib_logs[1][1]["markers_W"][0])
    right = np.array(calib_logs[1][1]["markers_W"][1])

    def collinear(msg: Any) -> Any:
        q = centre + 0.5 * (right - centre)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in q)
        return msg

    assert "degenerate landmark" in _bad_run(tmp_path, src, "/vrpn_client_node/landmark_top/pose", collinear)


def test_charuco_board_pnp_closed_form() -> None:
    """A ChArUco board drawn by OpenCV at 2500 px/m is what a camera with fx = 2500 px sees of it
    fronto-parallel at 1 m: PnP must give the identity rotation and t = (0, 0, 1)."""
    import cv2

    spec = PatternSpec.parse("charuco:6x4:0.04:0.03")
    aruco = cv2.aruco
    board = aruco.CharucoBoard((6, 4), 0.04, 0.03, aruco.getPredefinedDictionary(aruco.DICT_4X4_50))
    img = cv2.copyMakeBorder(board.generateImage((600, 400), marginSize=0), 50, 50, 50, 50, cv2.BORDER_CONSTANT, value=255)
    det = detect(img, spec)
    assert det is not None and len(det.corners_px) == 15
    # pixel edges at integers in the drawing, pixel centres at integers in OpenCV: c = 50 - 0.5
    K = np.array([[2500.0, 0, 49.5], [0, 2500.0, 49.5], [0, 0, 1]])
    pnp = solve_pnp(det, K, np.zeros(5))
    assert pnp is not None
    dt, dr = pose_errors(pnp.T_C_P, se3(np.eye(3), np.array([0.0, 0.0, 1.0])))
    assert dt < 5e-4 and dr < 0.05


class _NoTopics:
    """A log with no topics (what :func:`resolve_topics` asks of a log)."""

    path = "empty.mcap"
    topics: ClassVar[dict[str, Any]] = {}

    def topics_by_role(self, role: str) -> list[str]:
        return []


def test_missing_inputs_hint_at_the_parameters_calib_mocap_has() -> None:
    """Each 'what is missing' error names the parameter that gives it: the keyword of
    read_calib_inputs (``image_topic=``) for a library caller, an option of ``mavtool calib-mocap``."""
    import string

    from mavtool.calib.mocap import read_calib_inputs, resolve_topics
    from mavtool.commands.calib_mocap import calib_mocap
    from mavtool.errors import BadInput

    cases = [
        ((None, None, None, None, None), ["image_topic"]),
        (("/img", None, None, None, None), ["camera_body"]),
        (("/img", "/body", None, None, None), ["landmark_markers", "landmark_body"]),
    ]
    options = {p.name for p in calib_mocap.params}
    keywords = set(inspect.signature(read_calib_inputs).parameters)
    for args, names in cases:
        with pytest.raises(BadInput) as err:
            resolve_topics(_NoTopics(), {}, *args)
        hinted = [f for _, f, _, _ in string.Formatter().parse(err.value.hint or "") if f]
        assert hinted == names
        assert set(names) <= options and set(names) <= keywords
        assert all(f"{n}=" in str(err.value) for n in names)
    assert {"pattern", "T_L_P"} <= options & keywords  # the two hints of read_calib_inputs itself
