"""Facade and tracking errors on constructed inputs."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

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


def _facades_one_frame(fe: dict, t: float, p_W: np.ndarray, size: np.ndarray, yaw: float, o: np.ndarray,
                       truth: TruthBoxes, max_dist: float) -> bool:
    """The facade comparison of one frame written out plainly: heading frame, optimal
    matching by the solver on the horizontal distance, facades of the matched pairs.
    Returns whether the frame was ambiguous (a detection or box with two candidates)."""
    R = yaw_matrix(np.array([yaw]))[0]
    p_H = (p_W - o) @ R
    q_H = (truth.p_W - o) @ R
    if len(p_H) == 0 or len(q_H) == 0:
        return False
    d = np.linalg.norm(p_H[:, None, :2] - q_H[None, :, :2], axis=-1)
    r, c = linear_sum_assignment(np.where(d <= max_dist, d, 1e6))
    for i, j in zip(r, c, strict=True):
        if d[i, j] > max_dist:
            continue
        est = cube_facades(p_H[i : i + 1], size[i : i + 1])[0]
        tru = box_facades(q_H[j : j + 1], truth.size[j : j + 1], (R.T @ truth.R_W_O[j])[None])[0]
        fe.setdefault(int(truth.ids[j]), []).append((t, est, tru))
    ok = d <= max_dist
    return bool((ok.sum(axis=0) > 1).any() or (ok.sum(axis=1) > 1).any())


def test_facades_of_many_frames_at_once_equal_those_frame_by_frame() -> None:
    """add_frames (one pass over all frames, the solver only for ambiguous frames) against the
    plain per-frame comparison, on random frames: empty ones, crowded ones (several
    detections within max_dist of a box), yawed true boxes, boxes that come and go."""
    rng = np.random.default_rng(5)
    n_frames = 60
    ts, ps, ss, yaws, cams, truths = [], [], [], [], [], []
    ref: dict = {}
    ambiguous = 0
    for k in range(n_frames):
        n_t = int(rng.integers(0, 4))
        ids = rng.choice(10, size=n_t, replace=False)
        q = rng.uniform([1, -2, 0.3], [6, 2, 1.0], size=(n_t, 3))
        tb = TruthBoxes(ids, q, rng.uniform(0.3, 1.5, size=(n_t, 3)), yaw_matrix(rng.uniform(-3, 3, n_t)))
        n_d = int(rng.integers(0, 5))
        near = q[rng.integers(0, n_t, n_d)] if n_t else rng.uniform(1, 6, size=(n_d, 3))
        p = near + rng.normal(0, 0.5, size=(n_d, 3))  # often two within 1 m of one box
        size = rng.uniform(0.3, 1.5, size=(n_d, 3))
        yaw, cam = float(rng.uniform(-np.pi, np.pi)), rng.normal(0, 1, 3)
        ts.append(0.1 * k)
        ps.append(p)
        ss.append(size)
        yaws.append(yaw)
        cams.append(cam)
        truths.append(tb)
        ambiguous += _facades_one_frame(ref, 0.1 * k, p, size, yaw, cam, tb, 1.0)
    assert 5 <= ambiguous <= n_frames - 20  # both paths taken
    fe = FacadeErrors()
    fe.add_frames(ts, ps, ss, yaw_matrix(np.array(yaws)), np.array(cams), truths, 1.0)
    assert sorted(fe.t) == sorted(ref) and len(ref) >= 5
    assert sum(len(v) for v in ref.values()) > 30
    for oid, rows in ref.items():
        t, est, tru = fe.arrays(oid)
        assert t.tolist() == [r[0] for r in rows]
        assert np.allclose(est, [r[1] for r in rows], rtol=0, atol=1e-12)
        assert np.allclose(tru, [r[2] for r in rows], rtol=0, atol=1e-12)
    # one frame at a time through add_frame gives the same
    fe1 = FacadeErrors()
    for k in range(n_frames):
        fe1.add_frame(ts[k], ps[k], ss[k], yaws[k], cams[k], truths[k], 1.0)
    one, many = fe1.summary(), fe.summary()
    assert one.keys() == many.keys()
    for o in many:
        for f in FACADES:
            assert np.allclose(list(one[o][f].values()), list(many[o][f].values()), rtol=0, atol=1e-12)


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


def _truth1(y: float, v: float = 1.0) -> TruthBoxes:
    return TruthBoxes(np.array([1]), np.array([[3.0, y, 0.9]]), np.ones((1, 3)), np.eye(3)[None],
                      np.array([[0.0, v, 0.0]]))


def test_misses_and_tracked_fraction() -> None:
    te = TrackingErrors()
    for k in range(10):
        tb = _truth1(0.1 * k)
        if k < 6:  # tracked 6 frames with 0.2 m error, then no track reported (misses)
            te.add_frame(0.1 * k, [5], tb.p_W + [0.2, 0.0, 0.0], tb.v_W, tb)
        else:
            te.add_frame(0.1 * k, [], np.zeros((0, 3)), np.zeros((0, 3)), tb)
    s = te.summary()["1"]
    assert s["frames"] == 6 and s["misses"] == 4 and s["frames_present"] == 10
    assert np.isclose(s["tracked_fraction"], 0.6) and np.isclose(s["position_error"], 0.2)


def test_a_drifting_coasted_track_keeps_its_obstacle_and_is_charged() -> None:
    te = TrackingErrors(max_dist=1.0, keep_dist=2.0)
    errs = [0.1, 0.5, 1.2, 1.5, 2.5]  # the coasted track drifts off; beyond keep_dist it is let go
    for k, e in enumerate(errs):
        tb = _truth1(0.0)
        te.add_frame(0.1 * k, [3], tb.p_W + [e, 0.0, 0.0], tb.v_W, tb, seen=[k == 0])
    s = te.summary()["1"]
    assert s["frames"] == 4 and s["misses"] == 1  # 1.2 and 1.5 m (> max_dist) are still charged
    assert np.isclose(s["position_error"], np.mean(errs[:4]))
    assert s["frames_seen"] == 1 and np.isclose(s["position_error_seen"], 0.1)
    assert te.false_tracks == [0, 0, 0, 0, 1]


def test_id_switch_counted_across_misses_and_false_tracks() -> None:
    te = TrackingErrors()
    tb = _truth1(0.0)
    te.add_frame(0.0, [1], tb.p_W, tb.v_W, tb)
    te.add_frame(0.1, [], np.zeros((0, 3)), np.zeros((0, 3)), tb)
    te.add_frame(0.2, [2, 9], np.vstack([tb.p_W, tb.p_W + 5.0]), np.zeros((2, 3)), tb)
    s = te.summary()["1"]
    assert s["id_switches"] == 1 and s["track_ids"] == [1, 2] and s["misses"] == 1
    assert te.false_tracks == [0, 0, 1]
