"""Facade errors on constructed inputs."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from mavtool.geometry import yaw_matrix
from mavtool.perception.facade_errors import FACADES, FacadeErrors, box_facades, cube_facades
from mavtool.perception.obstacle_truth import TruthBoxes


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
