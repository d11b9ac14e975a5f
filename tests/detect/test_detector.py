"""U-depth detection on hand-built depth images with closed-form expected cubes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtool.camera import R_C_B
from mavtool.detect import D435I_DEPTH, R_B_C, DepthError, DetectParams, detect_frame
from mavtool.detect.ellipsoid import SQRT3_2, cube_to_ellipsoid
from mavtool.detect.segments import Segments, cluster_boxes, line_segments, poi_mask
from mavtool.detect.udepth import udepth_map
from mavtool.errors import ParamError
from mavtool.geometry import se3, yaw_matrix
from mavtool.perception.params import ObstacleParams

CAM = D435I_DEPTH
P = DetectParams()


def camera_pose(p_W: tuple[float, float, float], yaw: float = 0.0) -> np.ndarray:
    """T_W_C of a level camera at p_W looking along the world direction ``yaw``."""
    return se3(yaw_matrix(yaw) @ R_B_C, np.asarray(p_W, dtype=float))


def face_pixels(z: float, y0: float, y1: float, h0: float, h1: float) -> tuple[int, int, int, int]:
    """Columns c0..c1 and rows r0..r1 whose centres see the fronto-parallel rectangle.

    The rectangle is at depth z, spans lateral body y in [y0, y1] (left positive) and
    height relative to the camera in [h0, h1] (up positive).
    """
    # body y = -(u - cx) z / fx  =>  u = cx - y fx / z ; body z = -(v - cy) z / fy
    c0 = math.ceil(CAM.cx - y1 * CAM.fx / z)
    c1 = math.floor(CAM.cx - y0 * CAM.fx / z)
    r0 = math.ceil(CAM.cy - h1 * CAM.fy / z)
    r1 = math.floor(CAM.cy - h0 * CAM.fy / z)
    return c0, c1, r0, r1


def expected_cube(z: float, c0: int, c1: int, r0: int, r1: int) -> tuple[np.ndarray, np.ndarray]:
    """docs/methods.md §4.3-4.4 closed form for a one-bin face covering columns c0..c1, rows r0..r1."""
    k = math.floor(z / P.bin_size)
    d_t, d_b = k * P.bin_size, (k + 1) * P.bin_size
    u_l, u_r, h_t, h_b = c0 - 0.5, c1 + 0.5, r0 - 0.5, r1 + 0.5
    p = np.array([d_b, -((u_l + u_r) / 2 - CAM.cx) * d_b / CAM.fx, -((h_t + h_b) / 2 - CAM.cy) * d_b / CAM.fy])
    s = np.array([2 * (d_b - d_t), (u_r - u_l) * d_b / CAM.fx, (h_b - h_t) * d_b / CAM.fy])
    return p, s


def render_faces(faces: list[tuple[float, float, float, float, float]], dtype: type = np.uint16) -> np.ndarray:
    """Depth image (no data elsewhere) of fronto-parallel rectangles (z, y0, y1, h0, h1)."""
    img = np.zeros((CAM.height, CAM.width), dtype=np.float64)
    for z, y0, y1, h0, h1 in sorted(faces, reverse=True):  # far first, near overwrite
        c0, c1, r0, r1 = face_pixels(z, y0, y1, h0, h1)
        img[r0 : r1 + 1, c0 : c1 + 1] = z
    if dtype == np.uint16:
        return np.round(img * 1000).astype(np.uint16)
    out = img.astype(dtype)
    out[out == 0] = np.nan
    return out


def render_floor(img_m: np.ndarray, cam_height: float) -> np.ndarray:
    """Add a floor (z_W = 0) seen by a level camera ``cam_height`` above it, where empty."""
    v = np.arange(CAM.height, dtype=np.float64)[:, None] - CAM.cy
    with np.errstate(divide="ignore"):
        z_floor = np.where(v > 0, cam_height * CAM.fy / v, np.inf)  # z-depth of the floor per row
    z_floor = np.broadcast_to(z_floor, img_m.shape)
    out = img_m.copy()
    empty = (out == 0) | np.isnan(out)
    visible = empty & (z_floor < 8.0)
    out[visible] = z_floor[visible]
    # the floor is also visible in front of objects: nearer floor overwrites
    nearer = ~empty & (z_floor < out)
    out[nearer] = z_floor[nearer]
    return out


def test_R_B_C_maps_optical_axes_to_FLU() -> None:
    assert np.allclose(R_B_C @ [0, 0, 1], [1, 0, 0])  # optical z (forward) -> body x
    assert np.allclose(R_B_C @ [1, 0, 0], [0, -1, 0])  # optical x (right) -> body -y
    assert np.allclose(R_B_C @ [0, 1, 0], [0, 0, -1])  # optical y (down) -> body -z
    assert np.isclose(np.linalg.det(R_B_C), 1.0)
    assert np.allclose(R_B_C @ R_C_B, np.eye(3))


def test_udepth_matches_per_column_histogram() -> None:
    rng = np.random.default_rng(3)
    mm = rng.integers(0, 6500, size=(CAM.height, CAM.width)).astype(np.uint16)
    mm[rng.random(mm.shape) < 0.1] = 0
    ud = udepth_map(mm, P)
    # reference: a per-column np.histogram in integer millimetres (exact edges), valid >= 100 mm
    edges = np.arange(0, 5001, 50)
    ref = np.stack([np.histogram(mm[:, u][mm[:, u] >= 100], bins=edges)[0] for u in range(CAM.width)], axis=1)
    ref[-1] -= np.count_nonzero(mm == 5000, axis=0)  # np.histogram closes the last bin; 5 m is out
    d = mm.astype(np.float64) / 1000.0
    assert np.array_equal(ud.counts, ref)
    assert ud.n_valid == int(ref.sum())
    # the same in float32 metres with NaN as no data
    f = d.astype(np.float32)
    f[mm == 0] = np.nan
    ud_f = udepth_map(f, P)
    # float32 rounding may move a value sitting exactly on a bin edge; compare totals per column
    assert np.abs(ud_f.counts - ref).sum() <= 0.002 * ref.sum()
    assert np.array_equal(ud_f.counts.sum(axis=0), ref.sum(axis=0))


def test_udepth_bin_edges_exact_for_millimetres() -> None:
    mm = np.zeros((CAM.height, CAM.width), dtype=np.uint16)
    mm[0, 0], mm[0, 1], mm[0, 2], mm[0, 3], mm[0, 4] = 1999, 2000, 2049, 4999, 5000
    counts = udepth_map(mm, P).counts
    assert counts[39, 0] == 1 and counts[40, 1] == 1 and counts[40, 2] == 1 and counts[99, 3] == 1
    assert counts[:, 4].sum() == 0  # 5 m is beyond the map


def test_poi_threshold_is_depth_adaptive() -> None:
    counts = np.zeros((P.n_bins, CAM.width), dtype=np.int64)
    for k in (10, 40, 90):
        t_poi = CAM.fx * P.t_h / ((k + 0.5) * P.bin_size)
        counts[k, 0] = math.floor(t_poi)  # not above the threshold (unless integral)
        counts[k, 1] = math.floor(t_poi) + 1
    mask = poi_mask(counts, CAM.fx, P)
    assert not mask[[10, 40, 90], 0].any()
    assert mask[[10, 40, 90], 1].all()


def test_segments_keep_length_above_t_line_and_bridge_gaps() -> None:
    k = 40
    t_line = CAM.fx * P.t_w / ((k + 0.5) * P.bin_size)  # 20.95 columns at 2.025 m
    poi = np.zeros((P.n_bins, CAM.width), dtype=bool)
    poi[k, 10 : 10 + math.floor(t_line)] = True  # 20 columns: too short
    poi[k, 100:111] = True
    poi[k, 113:125] = True  # 2-column gap: bridged into 100..124 (25 columns)
    poi[k, 200:211] = True
    poi[k, 214:230] = True  # 3-column gap: two short pieces, both dropped
    seg = line_segments(poi, CAM.fx, P)
    assert list(zip(seg.row, seg.start, seg.end, strict=True)) == [(40, 100, 124)]


def test_clusters_join_adjacent_bins_only() -> None:
    seg = Segments(np.array([40, 41, 45]), np.array([100, 120, 100]), np.array([150, 170, 150]))
    boxes = cluster_boxes(seg, P)
    got = sorted(zip(boxes.k_near, boxes.k_far, boxes.c_left, boxes.c_right, strict=True))
    assert got == [(40, 41, 100, 170), (45, 45, 100, 150)]


@pytest.mark.parametrize(
    ("z", "y0", "y1", "h0", "h1"),
    [(2.02, -0.3, 0.4, -0.8, 0.6), (3.37, 0.5, 1.3, -1.0, 0.2), (1.23, -0.9, -0.2, -0.5, 0.3), (4.61, -1.5, -0.4, -1.1, 0.9)],
)
@pytest.mark.parametrize("dtype", [np.uint16, np.float32])
def test_fronto_parallel_face_gives_closed_form_cube(
    z: float, y0: float, y1: float, h0: float, h1: float, dtype: type
) -> None:
    img = render_faces([(z, y0, y1, h0, h1)], dtype)
    det = detect_frame(img, CAM, P)
    assert len(det.cubes) == 1 and not det.empty
    c0, c1, r0, r1 = face_pixels(z, y0, y1, h0, h1)
    p_exp, s_exp = expected_cube(z, c0, c1, r0, r1)
    assert np.allclose(det.cubes.p_B[0], p_exp, atol=1e-9)
    assert np.allclose(det.cubes.size[0], s_exp, atol=1e-9)
    assert np.allclose(det.cubes.px[0], [c0 - 0.5, c1 + 0.5, r0 - 0.5, r1 + 0.5])
    # the closed form is within pixel/bin quantisation of the true rectangle
    assert abs(det.cubes.p_B[0, 1] - (y0 + y1) / 2) < 0.01 * z + 0.02
    assert abs(det.cubes.size[0, 1] - (y1 - y0)) < 0.02 * z + 0.03


def test_world_cube_follows_the_pose() -> None:
    img = render_faces([(2.52, -0.2, 0.3, -0.6, 0.4)])
    T_W_C = camera_pose((1.0, -2.0, 1.1), yaw=0.7)
    det = detect_frame(img, CAM, DetectParams(remove_floor=False), T_W_C)
    c = det.cubes
    R_W_B = yaw_matrix(0.7)
    assert np.allclose(c.p_W[0], R_W_B @ c.p_B[0] + [1.0, -2.0, 1.1])
    assert np.allclose(c.cov_p_W[0], R_W_B @ c.cov_p_B[0] @ R_W_B.T + P.sigma_mav**2 * np.eye(3))
    assert np.isclose(c.yaw[0], 0.7)


def test_two_faces_at_different_depths_are_two_cubes() -> None:
    img = render_faces([(2.02, 0.3, 0.9, -0.7, 0.5), (3.52, -1.2, -0.5, -0.9, 0.8)])
    det = detect_frame(img, CAM, P)
    order = np.argsort(det.cubes.p_B[:, 0])
    assert len(det.cubes) == 2
    for i, face in zip(order, [(2.02, 0.3, 0.9, -0.7, 0.5), (3.52, -1.2, -0.5, -0.9, 0.8)], strict=True):
        p_exp, s_exp = expected_cube(face[0], *face_pixels(*face))
        assert np.allclose(det.cubes.p_B[i], p_exp) and np.allclose(det.cubes.size[i], s_exp)


def test_band_pixels_separated_from_the_obstacle_are_ignored() -> None:
    cam_h = 1.0
    face = (2.02, -0.3, 0.3, -0.6, 0.5)  # bottom 0.4 m above the floor: floor visible behind
    img = render_floor(render_faces([face], np.float64), cam_h)
    c0, c1, r0, r1 = face_pixels(*face)
    p_exp, s_exp = expected_cube(face[0], c0, c1, r0, r1)
    band_floor = (img[:, c0 : c1 + 1] >= 2.0) & (img[:, c0 : c1 + 1] < 2.1)
    assert band_floor[r1 + 10 :].any()  # the floor behind is in the depth band, rows below
    for par in (DetectParams(remove_floor=False), P):
        c = detect_frame(img.astype(np.float32), CAM, par, camera_pose((0.0, 0.0, cam_h))).cubes
        assert len(c) == 1
        assert np.allclose(c.p_B[0], p_exp) and np.allclose(c.size[0], s_exp)


def test_floor_touching_the_obstacle_is_removed_with_the_pose() -> None:
    cam_h = 1.0
    # two faces in adjacent bins (band [2.0, 2.2) m), bottom 0.1 m above the floor: the floor
    # behind them is in the band and joins the obstacle's rows in the image
    faces = [(2.02, -0.3, 0.3, -0.9, 0.5), (2.07, -0.7, -0.2, -0.9, 0.5)]
    img = render_floor(render_faces(faces, np.float64), cam_h).astype(np.float32)
    T_W_C = camera_pose((0.0, 0.0, cam_h))
    with_floor = detect_frame(img, CAM, DetectParams(remove_floor=False), T_W_C).cubes
    no_floor = detect_frame(img, CAM, P, T_W_C).cubes
    assert len(with_floor) == 1 and len(no_floor) == 1
    bottom = lambda c: c.p_W[0, 2] - c.size[0, 2] / 2  # noqa: E731
    top = lambda c: c.p_W[0, 2] + c.size[0, 2] / 2  # noqa: E731
    assert bottom(with_floor) < 0.0  # dragged below the floor
    # without the floor, the bottom row is the nearer face's last row, scaled by d_b = 2.1 m
    r1 = face_pixels(*faces[0])[3]
    assert np.isclose(bottom(no_floor), cam_h - (r1 + 0.5 - CAM.cy) * 2.1 / CAM.fy)
    assert abs(bottom(no_floor) - 0.1) < 0.05
    assert np.isclose(top(no_floor), top(with_floor))


def test_floor_pass_of_many_frames_marks_the_pixels_below_the_floor_height() -> None:
    """floor_free_bins_many (rays and rows for all frames at once) against each frame alone,
    and both against the world height of every pixel computed plainly in float64: a pixel is
    moved out of its bin exactly when t_z + d r_z < floor_z + floor_margin (pixels within
    1e-4 m of that height may go either way: the test runs in float32)."""
    from mavtool.detect.heights import floor_free_bins, floor_free_bins_many, pixel_rays

    rng = np.random.default_rng(3)
    img = render_floor(render_faces([(2.02, -0.3, 0.3, -0.9, 0.5), (3.5, 0.2, 1.0, -0.5, 0.8)], np.float64), 1.0)
    mm = np.round(np.nan_to_num(img) * 1000).astype(np.uint16)
    mm[rng.random(mm.shape) < 0.05] = 0
    poses: list[np.ndarray | None] = []
    for k in range(12):  # heights above and below floor_z + floor_margin, pitched down and up, yawed
        pitch = rng.uniform(-0.4, 0.4) if k != 3 else -1.2  # one looking far up: no row meets the floor
        R_W_B = yaw_matrix(rng.uniform(-3, 3)) @ np.array(
            [[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]]
        )
        poses.append(se3(R_W_B @ R_B_C, np.array([0.0, 0.0, 0.05 if k == 5 else rng.uniform(0.3, 2.0)])))
    poses.append(None)
    uds = [udepth_map(mm, P) for _ in poses]
    many = floor_free_bins_many(uds, CAM, P, poses)
    xn, yn = pixel_rays(CAM)
    d = mm.astype(np.float64) * P.depth_scale
    moved_total = 0
    for ud, T, out in zip(uds, poses, many, strict=True):
        assert np.array_equal(out, floor_free_bins(ud, CAM, P, T))
        moved = out != ud.bins
        if T is None:
            assert not moved.any() and out is ud.bins
            continue
        ray_W = np.einsum("ij,hwj->hwi", T[:3, :3], np.stack(np.broadcast_arrays(xn[None, :], yn[:, None], 1.0), -1))
        z_W = T[2, 3] + d * ray_W[..., 2]  # d is the optical z-depth: the ray (x_n, y_n, 1) scaled by d
        limit = P.floor_z + P.floor_margin
        band = (ud.bins > 0) & (ud.bins < P.n_bins)  # pixels a band can hold
        sure = band & (np.abs(z_W - limit) > 1e-4)
        assert np.array_equal(moved[sure], (z_W < limit)[sure])
        assert np.all(out[moved] >= P.n_bins)
        moved_total += int(moved[band].sum())
    assert moved_total > 10_000


def test_covariances_grow_with_depth_squared_and_are_spd() -> None:
    near = detect_frame(render_faces([(1.02, -0.3, 0.3, -0.5, 0.5)]), CAM, P).cubes
    far = detect_frame(render_faces([(4.02, -0.6, 0.6, -1.0, 1.0)]), CAM, P).cubes
    s0, sc = P.sigma_p0, P.centre_sigma
    for c, d in ((near, 1.05), (far, 4.05)):
        sq = d**2 * P.disparity_sigma_px / (CAM.fx * P.baseline)
        var_b, var_t = s0**2 + sq**2 + sc**2, s0**2 + sq**2
        assert np.isclose(c.cov_p_B[0, 0, 0], var_b)  # x = d_b
        assert np.isclose(c.cov_s[0, 0, 0], 4 * (var_b + var_t))  # l = 2 (d_b - d_t)
        assert np.isclose(c.cov_ps[0, 0, 0], 2 * var_b)  # cov(d_b, 2 (d_b - d_t))
        joint = np.block([[c.cov_p_W[0], c.cov_ps[0]], [c.cov_ps[0].T, c.cov_s[0]]])
        assert np.all(np.linalg.eigvalsh(joint) > 0)
    assert far.cov_p_B[0, 0, 0] > near.cov_p_B[0, 0, 0]


def test_ellipsoid_passes_through_the_cube_corners() -> None:
    p = np.array([[1.0, 2.0, 0.9]])
    s = np.array([[0.6, 0.4, 1.8]])
    e = cube_to_ellipsoid(p, s, np.array([0.4]))
    assert np.allclose(e.semi_axes, SQRT3_2 * s)
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    corners = p + (0.5 * signs * s) @ yaw_matrix(0.4).T
    local = (corners - p) @ yaw_matrix(0.4)
    assert np.allclose(np.sum((local / e.semi_axes) ** 2, axis=1), 1.0)
    assert e.contains(p).all() and not e.contains(p + [[0, 0, 1.6]]).any()


def test_bad_depth_is_an_error_or_a_flagged_empty_frame() -> None:
    with pytest.raises(DepthError, match="dtype"):
        detect_frame(np.zeros((240, 424), dtype=np.uint8), CAM, P)
    with pytest.raises(DepthError, match="480x240"):
        detect_frame(np.zeros((240, 480), dtype=np.uint16), CAM, P)
    with pytest.raises(DepthError, match="2-D"):
        detect_frame(np.zeros((240, 424, 3), dtype=np.uint16), CAM, P)
    zeros = detect_frame(np.zeros((240, 424), dtype=np.uint16), CAM, P)
    assert zeros.empty and len(zeros.cubes) == 0
    nans = detect_frame(np.full((240, 424), np.nan, dtype=np.float32), CAM, P)
    assert nans.empty and len(nans.cubes) == 0


def test_params_yaml_and_overrides(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "p.yaml"
    f.write_text("detect:\n  t_h: 0.4\n  segment_gap: 1\ntrack:\n  max_coast: 2\n")
    par = ObstacleParams.from_yaml(f)
    assert par.detect.t_h == 0.4 and par.detect.segment_gap == 1 and par.track.max_coast == 2.0
    assert par.detect.bin_size == 0.05 and par.detect.n_bins == 100
    par2 = par.with_overrides(["detect.t_w=0.3", "track.min_hits=5", "detect.remove_floor=false"])
    assert par2.detect.t_w == 0.3 and par2.track.min_hits == 5 and par2.detect.remove_floor is False
    f.write_text("detect:\n  nope: 1\n")
    with pytest.raises(ParamError, match=r"detect\.nope"):
        ObstacleParams.from_yaml(f)
    with pytest.raises(ParamError, match=r"track\.min_hits = 1\.5: must be a whole number"):
        ObstacleParams().with_overrides(["track.min_hits=1.5"])


def test_main_row_run_keeps_the_heaviest_connected_run() -> None:
    from mavtool.detect.heights import main_row_run, main_row_runs

    per_row = np.zeros(240, dtype=np.int64)
    per_row[5:15] = 30  # a ceiling patch: 300 pixels
    per_row[40:50] = 50
    per_row[52:120] = 50  # a 2-row gap (bridged with gap 3): the obstacle, 3900 pixels
    per_row[200:230] = 2  # below the row threshold
    assert main_row_run(per_row, 5, 3) == (40, 119)
    assert main_row_run(per_row, 5, 1) == (52, 119)  # the gap is not bridged: heaviest part
    assert main_row_run(np.zeros(240, dtype=np.int64), 1, 3) is None
    first, last = main_row_runs(np.stack([per_row, np.zeros(240, np.int64), per_row]), np.array([5, 1, 40]), 3)
    assert first.tolist() == [40, -1, 40] and last.tolist() == [119, -1, 119]
