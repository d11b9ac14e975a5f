"""The cheaper per-frame work of ``mavtool detect`` outside the detector gives exactly the
results of the straightforward code it replaced (issue 5).

References patched in: the Kalman filter with the matrix H (H P, H P H^T, x H^T, K H as
products), ``np.linalg.norm`` distances, the Hungarian solver for every association and
every evaluation match, spawning far detections as tracks and deleting them, per-frame
pose interpolation, quaternion conversion per pose message, and the generic decoding of the
truth MarkerArrays. Tracks (ids, states, covariances, hits, times), camera poses, truth
boxes and the evaluation must be identical, bit for bit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from mavtool.detect import evaluate as evaluate_mod
from mavtool.detect import markers as markers_mod
from mavtool.detect import poses as poses_mod
from mavtool.detect import run as run_mod
from mavtool.detect.poses import StreamingCameraPoses
from mavtool.geometry import quat_wxyz_to_matrix, se3
from mavtool.track import associate as associate_mod
from mavtool.track import kalman
from mavtool.track import tracker as tracker_mod
from mavtool.track.params import TrackParams

FloatArray = NDArray[np.float64]

# ---------------------------------------------------------------- straightforward references


def ref_innovation(x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
    H = kalman.H_MEAS
    y = z[None, :, :] - (x @ H.T)[:, None, :]
    S = (H @ P @ H.T)[:, None, :, :] + R[None, :, :, :]
    return y, S


def ref_update_many(x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
    H = kalman.H_MEAS
    HP = H @ P
    S = HP @ H.T + R
    K = np.swapaxes(np.linalg.solve(S, HP), -1, -2)
    x_new = x + np.einsum("mij,mj->mi", K, z - x @ H.T)
    IKH = np.eye(9) - K @ H
    P_new = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return x_new, 0.5 * (P_new + np.swapaxes(P_new, -1, -2))


def ref_predict(x: FloatArray, P: FloatArray, dt: float, accel_psd: float, size_psd: float) -> tuple[FloatArray, FloatArray]:
    F = kalman.transition(dt)
    P_new = F @ P @ F.T + kalman.process_noise(dt, accel_psd, size_psd)
    return x @ F.T, 0.5 * (P_new + np.swapaxes(P_new, -1, -2))


def ref_distances(a: FloatArray, b: FloatArray) -> FloatArray:
    out: FloatArray = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    return out


def ref_camera_distance(p_W: FloatArray, p_W_cam: FloatArray) -> FloatArray:
    out: FloatArray = np.linalg.norm(p_W - p_W_cam, axis=1)
    return out


def use_references(mp: pytest.MonkeyPatch) -> None:
    mp.setattr(kalman, "innovation", ref_innovation)
    mp.setattr(kalman, "update_many", ref_update_many)
    mp.setattr(kalman, "predict", ref_predict)
    mp.setattr(tracker_mod, "_distances", ref_distances)
    mp.setattr(tracker_mod, "_camera_distance", ref_camera_distance)
    mp.setattr(tracker_mod, "_drop_far_spawns", lambda new, z, p_W_cam, max_distance: (new, 0))
    mp.setattr(tracker_mod, "_surely_outside", lambda y, S, gate: np.zeros(y.shape[:-1], dtype=bool))
    mp.setattr(associate_mod, "unique_pairs", lambda ok: None)
    mp.setattr(evaluate_mod, "unique_pairs", lambda ok: None)
    mp.setattr(run_mod, "BATCH_FRAMES", 1)
    mp.setattr(markers_mod, "cube_rows_cdr", lambda raw: None)
    mp.setattr(run_mod, "pose_stamped_cdr", lambda raw: None)


# ---------------------------------------------------------------- tracker


def walker_steps(seed: int, n: int = 8, frames: int = 120) -> list[tuple[float, dict[str, Any]]]:
    """Walkers (some beyond max_distance, listed before and after near ones), dropouts,
    fragments beside walker 0 and a newcomer; camera at the origin."""
    rng = np.random.default_rng(seed)
    p0 = rng.uniform([1, -3, 0.9], [7.5, 3, 0.9], size=(n, 3))
    v = rng.uniform(-1.2, 1.2, size=(n, 3)) * [1, 1, 0]
    size = np.tile([0.6, 0.6, 1.8], (n + 2, 1))
    steps = []
    for k in range(frames):
        t = k / 30
        p = p0 + v * t + rng.normal(0, 0.03, p0.shape)
        seen = rng.random(n) > 0.25
        if k % 7 == 0:  # a fragment beside walker 0
            p, seen = np.vstack([p, p[:1] + [0.1, 0.1, 0.0]]), np.append(seen, True)
        if k > 60:  # a newcomer
            p, seen = np.vstack([p, [[2.0, 0.0, 0.9]]]), np.append(seen, True)
        p = p[seen]
        m = len(p)
        c = np.tile(0.05**2 * np.eye(3), (m, 1, 1)) * rng.uniform(0.5, 2.0, (m, 1, 1))
        steps.append((t, dict(p_W=p, size=size[:m], cov_p=c, cov_s=c, yaw=rng.uniform(-1, 1, m),
                              p_W_cam=np.zeros(3), cov_ps=0.1 * c)))
    return steps


def run_tracker(steps: list[tuple[float, dict[str, Any]]], params: TrackParams) -> list[list[tuple[Any, ...]]]:
    tr = tracker_mod.Tracker(params)
    out = []
    for t, kw in steps:
        every = tr.step(t, **kw)
        shown = tr.tracks(confirmed_only=True)
        out.append([(tk.id, tk.x, tk.P, tk.yaw, tk.hits, tk.last_seen, tk.t) for tk in every + shown])
    return out


@pytest.mark.parametrize("imm", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_tracker_equals_reference(seed: int, imm: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    steps = walker_steps(seed)
    par = TrackParams(imm=imm)
    fast = run_tracker(steps, par)
    with monkeypatch.context() as mp:
        use_references(mp)
        slow = run_tracker(steps, par)
    assert sum(len(f) for f in fast) > 500
    assert max(tk[0] for f in fast for tk in f) > 8  # far detections used up ids
    for a, b in zip(fast, slow, strict=True):
        assert [x[0] for x in a] == [x[0] for x in b]
        for xa, xb in zip(a, b, strict=True):
            assert np.array_equal(xa[1], xb[1]) and np.array_equal(xa[2], xb[2])
            assert xa[3:] == xb[3:]


def test_snapshots_do_not_change_later() -> None:
    steps = walker_steps(2, frames=20)
    tr = tracker_mod.Tracker()
    tr.step(steps[0][0], **steps[0][1])
    snap = tr.tracks()
    kept = [(tk.x.copy(), tk.P.copy()) for tk in snap]
    for t, kw in steps[1:]:
        tr.step(t, **kw)
    for tk, (x, P) in zip(snap, kept, strict=True):
        assert np.array_equal(tk.x, x) and np.array_equal(tk.P, P)


def test_kalman_indexing_equals_products() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 9, 9))
    P = A @ np.swapaxes(A, -1, -2) + np.eye(9)
    B = rng.normal(size=(5, 6, 6))
    R = B @ np.swapaxes(B, -1, -2) + 0.1 * np.eye(6)
    x, z = rng.normal(size=(5, 9)), rng.normal(size=(5, 6))
    for fast, slow in zip(kalman.update_many(x, P, z, R), ref_update_many(x, P, z, R), strict=True):
        assert np.array_equal(fast, slow)
    for fast, slow in zip(kalman.innovation(x, P, z[:3], R[:3]), ref_innovation(x, P, z[:3], R[:3]), strict=True):
        assert np.array_equal(fast, slow)
    for dt in (1 / 60, 0.0166667, 1 / 60):  # the second 1/60 comes from the cache
        for fast, slow in zip(kalman.predict(x, P, dt, 3.0, 0.05), ref_predict(x, P, dt, 3.0, 0.05), strict=True):
            assert np.array_equal(fast, slow)


def test_surely_outside_is_a_lower_bound() -> None:
    rng = np.random.default_rng(9)
    A = rng.normal(size=(4000, 3, 3)) * rng.uniform(0.01, 1.0, (4000, 1, 1))
    S = A @ np.swapaxes(A, -1, -2) + 1e-4 * np.eye(3)
    y = rng.normal(size=(4000, 3)) * rng.uniform(0.01, 3.0, (4000, 1))
    gate = 11.34
    out = tracker_mod._surely_outside(y, S, gate)
    d2 = np.einsum("ni,nij,nj->n", y, np.linalg.inv(S), y)
    assert 0.1 < out.mean() < 0.9
    assert np.all(d2[out] >= 2 * gate * (1 - 1e-9))
    assert np.all(kalman.mahalanobis2(y, S)[out] >= gate)


def test_unique_pairs_are_the_solvers_choice() -> None:
    rng = np.random.default_rng(5)
    seen_unique = 0
    for _ in range(300):
        nt, nd = rng.integers(1, 6, size=2)
        d2 = rng.uniform(0, 30, size=(nt, nd))
        ld = rng.normal(0, 3, size=(nt, nd))
        gate = float(rng.uniform(1, 20))
        ok = d2 <= gate
        seen_unique += associate_mod.unique_pairs(ok) is not None
        got = associate_mod.assign(d2, ld, gate)
        cost = np.where(ok, 0.5 * (d2 + ld), 1e6 + 10.0 * float(np.abs(0.5 * (d2 + ld))[ok].max(initial=0)))
        r, c = linear_sum_assignment(cost)
        keep = ok[r, c]
        assert np.array_equal(got, np.stack([r[keep], c[keep]], axis=1))
        a, b = rng.normal(size=(nt, 2)), rng.normal(size=(nd, 2))
        d = np.linalg.norm(a[:, None] - b[None], axis=-1)
        r, c = linear_sum_assignment(np.where(d <= 0.8, d, 1e6))
        keep = d[r, c] <= 0.8
        assert np.array_equal(evaluate_mod.match(a, b, 0.8), np.stack([r[keep], c[keep]], axis=1))
    assert 50 < seen_unique < 290


def test_facades_equal_straightforward_forms() -> None:
    rng = np.random.default_rng(6)
    p, s = rng.normal(size=(7, 3)), rng.uniform(0.1, 2, size=(7, 3))
    x, y, z = p.T
    ln, w, h = s.T
    ref = np.stack([z + h / 2, z - h / 2, y + w / 2, y - w / 2, x - ln / 2, x + ln / 2], axis=1)
    assert np.array_equal(evaluate_mod.cube_facades(p, s), ref)
    R = quat_wxyz_to_matrix(rng.normal(size=(7, 4)))
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=np.float64)
    corners = np.einsum("nij,nkj->nki", R, 0.5 * signs[None] * s[:, None]) + p[:, None]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    ref = np.stack([hi[:, 2], lo[:, 2], hi[:, 1], lo[:, 1], lo[:, 0], hi[:, 0]], axis=1)
    assert np.array_equal(evaluate_mod.box_facades(p, s, R), ref)


# ---------------------------------------------------------------- poses


def test_streamed_quaternion_samples_equal_matrix_samples() -> None:
    rng = np.random.default_rng(7)
    n = 50
    t = np.cumsum(rng.uniform(0.005, 0.02, n)) + 1.7e9
    t[20] = t[19]  # a repeated stamp replaces the sample before
    p, q = rng.normal(size=(n, 3)), rng.normal(size=(n, 4))
    T_X_C = se3(quat_wxyz_to_matrix(rng.normal(size=4)), rng.normal(size=3))
    a, b = StreamingCameraPoses(T_X_C, "a"), StreamingCameraPoses(T_X_C, "b")
    stamps = np.sort(rng.uniform(t[0] - 0.03, t[-1] + 0.03, 40))
    for i in range(n):
        a.add(float(t[i]), se3(quat_wxyz_to_matrix(q[i]), p[i]))
        if i % 9 == 4:
            b.add(float(t[i]), se3(quat_wxyz_to_matrix(q[i]), p[i]))  # mixed with add_pq
        else:
            b.add_pq(float(t[i]), p[i], q[i])
        if i % 10 == 9:
            for fast, slow in zip(b.at(stamps), a.at(stamps), strict=True):
                assert np.array_equal(fast, slow)
    # one call for many stamps equals one call per stamp
    many = a.at(stamps)
    for k, s in enumerate(stamps):
        T, ok = a.at(np.array([s]))
        assert np.array_equal(T[0], many[0][k]) and ok[0] == many[1][k]


# ---------------------------------------------------------------- truth markers


def marker_arrays(store: Any, seed: int) -> list[tuple[bytes, list[int], list[int], list[tuple[float, ...]]]]:
    """Serialised MarkerArrays of ``store``'s Marker layout with what they must give."""
    rng = np.random.default_rng(seed)
    T = store.types
    fields = {f[0] for f in store.fielddefs["visualization_msgs/msg/Marker"][1]}
    out = []
    for _ in range(25):
        markers, stamps, ids, rows = [], [], [], []
        for _ in range(int(rng.integers(0, 5))):
            sec, nsec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
            mtype, action, mid = int(rng.integers(0, 4)), int(rng.choice([0, 0, 2])), int(rng.integers(-5, 99))
            pos, quat, scale = rng.normal(size=3), rng.normal(size=4), rng.uniform(0.1, 2, 3)
            kw: dict[str, Any] = dict(
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                                frame_id="w" * int(rng.integers(0, 9))),
                ns="n" * int(rng.integers(0, 7)), id=mid, type=mtype, action=action,
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=pos[0], y=pos[1], z=pos[2]),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=quat[1], y=quat[2], z=quat[3], w=quat[0])),
                scale=T["geometry_msgs/msg/Vector3"](x=scale[0], y=scale[1], z=scale[2]),
                color=T["std_msgs/msg/ColorRGBA"](r=0.1, g=0.2, b=0.3, a=0.4),
                lifetime=T["builtin_interfaces/msg/Duration"](sec=1, nanosec=2),
                frame_locked=bool(rng.integers(0, 2)),
                points=[T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0)] * int(rng.integers(0, 3)),
                colors=[T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.0, b=0.0, a=1.0)] * int(rng.integers(0, 3)),
                text="t" * int(rng.integers(0, 5)), mesh_resource="m" * int(rng.integers(0, 3)),
                mesh_use_embedded_materials=bool(rng.integers(0, 2)),
            )
            if "texture" in fields:
                kw.update(
                    texture_resource="r" * int(rng.integers(0, 3)),
                    texture=T["sensor_msgs/msg/CompressedImage"](
                        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                        frame_id="c"),
                        format="png"[: int(rng.integers(0, 4))], data=np.arange(int(rng.integers(0, 6)), dtype=np.uint8)),
                    uv_coordinates=[T["visualization_msgs/msg/UVCoordinate"](u=0.5, v=0.25)] * int(rng.integers(0, 3)),
                    mesh_file=T["visualization_msgs/msg/MeshFile"](filename="f" * int(rng.integers(0, 4)),
                                                                   data=np.zeros(int(rng.integers(0, 5)), np.uint8)),
                )
            markers.append(T["visualization_msgs/msg/Marker"](**kw))
            stamps.append(sec * 1_000_000_000 + nsec)
            if mtype == 1 and action == 0:
                ids.append(mid)
                rows.append((*pos, *quat, *scale))
        raw = bytes(store.serialize_cdr(T["visualization_msgs/msg/MarkerArray"](markers=markers),
                                        "visualization_msgs/msg/MarkerArray"))
        out.append((raw, stamps, ids, [tuple(float(v) for v in r) for r in rows]))
    return out


@pytest.mark.parametrize("store_name", ["ROS2_HUMBLE", "ROS2_FOXY"])
def test_truth_markers_read_like_the_decoder(store_name: str) -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(getattr(Stores, store_name))
    for raw, stamps, ids, rows in marker_arrays(store, seed=len(store_name)):
        got = markers_mod.cube_rows_cdr(raw)
        assert got is not None
        assert got[0] == stamps and got[1] == ids and got[2] == rows
        msg = store.deserialize_cdr(raw, "visualization_msgs/msg/MarkerArray")
        assert run_mod.cube_rows(msg) == (got[1], got[2])
        for cut in (1, 5, len(raw) // 2):  # damaged payloads are left to the generic decoder
            if len(raw) - cut > 8:
                assert markers_mod.cube_rows_cdr(raw[:-cut]) is None
        assert markers_mod.cube_rows_cdr(b"\x00\x00" + raw[2:]) is None  # big-endian CDR


def test_pose_stamped_read_like_the_decoder() -> None:
    from rosbags.typesys import Stores, get_typestore

    from mavtool.io.poses import pose_sample

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    rng = np.random.default_rng(8)
    for k in range(40):
        p, q = rng.normal(size=3), rng.normal(size=4)
        msg = T["geometry_msgs/msg/PoseStamped"](
            header=T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=int(rng.integers(0, 2**31)), nanosec=int(rng.integers(0, 10**9))),
                frame_id="f" * (k % 11)),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0])))
        raw = bytes(store.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))
        decoded = store.deserialize_cdr(raw, "geometry_msgs/msg/PoseStamped")
        assert poses_mod.pose_stamped_cdr(raw) == pose_sample(decoded, "pose")
        assert poses_mod.pose_stamped_cdr(raw[:-4]) is None
        assert poses_mod.pose_stamped_cdr(raw + bytes(8)) is None
        assert poses_mod.pose_stamped_cdr(b"\x00\x00" + raw[2:]) is None


# ---------------------------------------------------------------- whole run


def test_run_detection_equals_reference(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario

    scene = get_scenario("pedestrians")
    scene = dataclasses.replace(scene, rig=dataclasses.replace(scene.rig, ir_rate_hz=None))
    log = tmp_path / "p.mcap"
    synthesize(scene, log, SynthOptions(duration_s=1.5, seed=2, depth_rate_hz=30.0, show_progress=False))
    for pose in (None, "mocap:/vrpn_client_node/mav/pose"):
        fast = run_mod.run_detection(log, pose=pose)
        with monkeypatch.context() as mp:
            use_references(mp)
            slow = run_mod.run_detection(log, pose=pose)
        assert len(fast.frames) == len(slow.frames) > 40
        assert sum(len(f.tracks) for f in fast.frames) > 0
        for a, b in zip(fast.frames, slow.frames, strict=True):
            assert a.no_pose == b.no_pose and np.array_equal(a.T_W_C, b.T_W_C)
            assert [t.id for t in a.tracks] == [t.id for t in b.tracks]
            for ta, tb in zip(a.tracks, b.tracks, strict=True):
                assert np.array_equal(ta.x, tb.x) and np.array_equal(ta.P, tb.P)
        assert fast.truth.keys() == slow.truth.keys()
        for s, tb in fast.truth.items():
            for fa, fb in zip(dataclasses.astuple(tb), dataclasses.astuple(slow.truth[s]), strict=True):
                assert np.array_equal(fa, fb)
        assert fast.facades is not None and slow.facades is not None
        assert fast.facades.summary() == slow.facades.summary()
        assert fast.tracking is not None and slow.tracking is not None
        ra, rb = fast.tracking.summary(), slow.tracking.summary()
        assert ra.keys() == rb.keys()
        for k in ra:
            for name, va in ra[k].items():
                assert va == rb[k][name] or (va != va and rb[k][name] != rb[k][name]), (k, name)
