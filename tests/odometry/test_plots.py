"""The ``--plot`` figures of ``mavtool vio``: the values they draw, and the files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mavtool.odometry.plots import PLOT_NAMES, frame_period, gt_in_estimate_frame, plot_run, pose_std
from tests.odometry.hand_result import DT, P_POS, P_THETA, circle_result, rot_z


def test_pose_std_along_the_world_axes() -> None:
    res = circle_result()
    pos, rot = pose_std(res)
    np.testing.assert_allclose(pos, np.tile(np.sqrt(P_POS), (len(res), 1)), rtol=1e-12)
    # frame 0: R = Rz(90), I's x is W's y: the stds about W's x and y are I's y and x
    np.testing.assert_allclose(rot[0], np.degrees(np.sqrt(P_THETA[[1, 0, 2]])), rtol=1e-12)
    period = frame_period(res.t)
    assert period is not None and abs(period - DT) < 1e-12
    assert frame_period(res.t[:1]) is None


def test_ground_truth_mapped_into_the_estimate_frame_inverts_the_alignment() -> None:
    rng = np.random.default_rng(1)
    p_est = rng.normal(size=(20, 3))
    R, t, s = rot_z(np.array(0.7)), np.array([1.0, -2.0, 0.5]), 1.3
    p_gt = s * p_est @ R.T + t  # the alignment's p_gt = s R p_est + t
    np.testing.assert_allclose(gt_in_estimate_frame(p_gt, R, t, s), p_est, atol=1e-12)


def test_plot_run_writes_its_png_files(tmp_path: Path) -> None:
    res = circle_result()
    written = plot_run(res, tmp_path / "plots", gt_in_W=res.p_W_I + 0.01)
    assert [p.name for p in written] == list(PLOT_NAMES)
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    assert sorted(q.name for q in (tmp_path / "plots").iterdir()) == sorted(PLOT_NAMES)  # nothing else left
