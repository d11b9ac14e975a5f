"""The detect -> track step (:class:`mavtool.perception.step.ObstaclePerception`) on constructed
depth frames: a flat box face 2.02 m in front of a level camera at 1 m looking along +x."""

from __future__ import annotations

import numpy as np

from mavtool.camera import D435I_DEPTH, R_B_C
from mavtool.detect.udepth import udepth_map
from mavtool.perception.params import ObstacleParams
from mavtool.perception.step import ObstaclePerception, PendingFrame

CAM = D435I_DEPTH
D_FACE = 2.02  # m, the box face
RATE_NS = 33_333_333  # 30 Hz


def box_frame() -> np.ndarray:
    img = np.zeros((240, 424), np.uint16)
    img[60:200, 150:250] = round(D_FACE * 1000)
    return img


def level_camera() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_B_C
    T[2, 3] = 1.0
    return T


def test_a_static_box_is_confirmed_after_min_hits_at_its_detection() -> None:
    par = ObstacleParams()
    step = ObstaclePerception(CAM, par)
    T = level_camera()
    results = [step.frame(box_frame(), k * RATE_NS * 1e-9, T) for k in range(5)]
    for r in results:
        assert not r.no_pose and not r.empty and len(r.cubes) == 1
        # x_B = d_b, the far edge of the face's depth band (SPEC §4.3): 2.05 m in front of the
        # camera at x = 0; y from the columns' centre 199.5 px: y = (cx - 199.5) d / fx
        assert np.isclose(r.cubes.p_W[0, 0], 2.05)
        assert abs(r.cubes.p_W[0, 1] - (CAM.cx - 199.5) * D_FACE / CAM.fx) < 0.05
        assert r.yaw_cam == 0.0 and np.array_equal(r.p_W_cam, [0.0, 0.0, 1.0])
    min_hits = par.track.min_hits
    assert [len(r.tracks) for r in results] == [0] * (min_hits - 1) + [1] * (5 - min_hits + 1)
    tk = results[-1].tracks[0]
    # the same measurement every frame: the filter stays on it, at rest
    np.testing.assert_allclose(tk.p, results[-1].cubes.p_W[0], atol=1e-9)
    np.testing.assert_allclose(tk.v, 0.0, atol=1e-9)


def test_a_frame_without_pose_has_no_detections_and_does_not_count() -> None:
    step = ObstaclePerception(CAM, ObstacleParams())
    frames = [PendingFrame((k + 1) * RATE_NS, box_frame(), udepth_map(box_frame(), step.params.detect), 0.0)
              for k in range(4)]
    T = np.stack([level_camera()] * 4)
    out = step.batch(frames, T, np.array([True, False, True, True]))
    assert [r.no_pose for r in out] == [False, True, False, False]
    assert len(out[1].cubes) == 0 and out[1].tracks == [] and out[1].T_W_C is None
    # min_hits 3: the third frame with a pose is the first with a confirmed track
    assert [len(r.tracks) for r in out] == [0, 0, 0, 1]
    assert [r.t for r in out] == [(k + 1) * RATE_NS * 1e-9 for k in range(4)]


def test_a_batch_equals_its_frames_one_by_one() -> None:
    rng = np.random.default_rng(4)
    imgs = []
    for k in range(6):
        img = box_frame()
        img[60:200, 150 + k : 250 + k] = round(D_FACE * 1000) + rng.integers(-20, 20, (140, 100))
        imgs.append(img)
    T = np.stack([level_camera()] * 6)
    T[:, 0, 3] = 0.02 * np.arange(6)  # the camera moves forward
    par = ObstacleParams()
    one = ObstaclePerception(CAM, par)
    by_one = [one.frame(img, (k + 1) * RATE_NS * 1e-9, T[k]) for k, img in enumerate(imgs)]
    batch = ObstaclePerception(CAM, par)
    frames = [PendingFrame((k + 1) * RATE_NS, img, udepth_map(img, par.detect), 0.0) for k, img in enumerate(imgs)]
    by_batch = batch.batch(frames, T, np.ones(6, dtype=bool))
    for a, b in zip(by_one, by_batch, strict=True):
        assert a.stamp_ns == b.stamp_ns
        np.testing.assert_array_equal(a.cubes.p_W, b.cubes.p_W)
        assert [(tk.id, tuple(tk.x)) for tk in a.tracks] == [(tk.id, tuple(tk.x)) for tk in b.tracks]
    assert len(by_batch[-1].tracks) == 1
