"""Facade and tracking errors on constructed inputs."""

from __future__ import annotations

import numpy as np

from mavtool.detect.evaluate import (
    FACADES,
    FacadeErrors,
    TrackingErrors,
    TruthBoxes,
    box_facades,
    cube_facades,
)
from mavtool.geometry import yaw_matrix


def test_cube_facades_closed_form() -> None:
    f = cube_facades(np.array([[2.0, 0.5, 1.0]]), np.array([[0.4, 0.6, 1.8]]))
    assert np.allclose(f[0], [1.9, 0.1, 0.8, 0.2, 1.8, 2.2])
    assert FACADES == ("top", "bottom", "left", "right", "front", "back")


def test_yawed_box_facades_swap_length_and_width() -> None:
    p = np.array([[3.0, 0.0, 0.5]])
    s = np.array([[1.0, 0.4, 1.0]])
    f90 = box_facades(p, s, yaw_matrix(np.array([np.pi / 2])))
    assert np.allclose(f90[0], [1.0, 0.0, 0.5, -0.5, 2.8, 3.2])
    f45 = box_facades(p, s, yaw_matrix(np.array([np.pi / 4])))
    half = (1.0 + 0.4) / 2 * np.sqrt(0.5)
    assert np.allclose(f45[0, 4:], [3.0 - half, 3.0 + half])


def test_facade_errors_of_a_shifted_detection() -> None:
    truth = TruthBoxes(np.array([7]), np.array([[3.0, 1.0, 0.5]]), np.array([[0.5, 0.5, 1.0]]), np.eye(3)[None])
    fe = FacadeErrors()
    # camera at (1, 1, 1) looking along +y (yaw 90 deg): H-x = world +y, H-y = world -x
    cam = np.array([1.0, 1.0, 1.0])
    for k in range(10):
        fe.add_frame(0.1 * k, np.array([[3.0 + 0.1, 1.0, 0.5 + 0.05 * (k % 2)]]), np.array([[0.5, 0.5, 1.0]]),
                     np.pi / 2, cam, truth)
    s = fe.summary()["7"]
    assert np.isclose(s["front"]["mean"], 0.0) and np.isclose(s["back"]["mean"], 0.0)
    assert np.isclose(s["left"]["mean"], -0.1) and np.isclose(s["right"]["mean"], -0.1)  # +x world = -y in H
    assert np.isclose(s["top"]["mean"], 0.025) and np.isclose(s["top"]["std"], 0.025)
    assert np.isclose(s["bottom"]["mean_abs"], 0.025) and s["top"]["frames"] == 10


def test_unmatched_detections_are_ignored() -> None:
    truth = TruthBoxes(np.array([1]), np.array([[3.0, 0.0, 0.5]]), np.array([[0.5, 0.5, 1.0]]), np.eye(3)[None])
    fe = FacadeErrors()
    fe.add_frame(0.0, np.array([[5.0, 2.0, 0.5]]), np.array([[0.5, 0.5, 1.0]]), 0.0, np.zeros(3), truth)
    assert fe.summary() == {}


def test_tracking_errors_and_id_switches() -> None:
    te = TrackingErrors(max_dist=1.0)
    for k in range(20):
        t = k / 10.0
        truth = TruthBoxes(np.array([1, 2]), np.array([[2.0, t, 0.9], [4.0, -t, 0.9]]), np.ones((2, 3)),
                           np.tile(np.eye(3), (2, 1, 1)), np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]))
        ids = [10, 11] if k < 10 else [10, 12]  # walker 2 changes track id once
        te.add_frame(t, ids, truth.p_W + [0.3, 0.4, 0.0], truth.v_W + [0.0, 0.2 + 0.2 * (k % 2), 0.0], truth,
                     seen=[k % 2 == 0, True])
    s = te.summary()
    assert np.isclose(s["1"]["position_error"], 0.5) and np.isclose(s["1"]["velocity_error"], 0.3)
    assert np.isclose(s["1"]["velocity_error_seen"], 0.2) and s["1"]["frames_seen"] == 10
    assert s["2"]["frames_seen"] == 20
    assert s["1"]["id_switches"] == 0 and s["2"]["id_switches"] == 1
    assert s["2"]["track_ids"] == [11, 12] and s["2"]["frames"] == 20
