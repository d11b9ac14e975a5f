"""Trajectory file readers and writers: round trips, tolerant parsing, clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.errors import BadInput
from mavtool.geometry import matrix_to_quat_wxyz
from mavtool.io.trajfile import detect_format, read_trajectory, write_euroc, write_kitti, write_trajectory
from mavtool.trajectory import Trajectory


def sample(n: int = 50) -> Trajectory:
    rng = np.random.default_rng(3)
    t = 1403715524.907143 + np.arange(n) * 0.05
    R = Rotation.random(n, random_state=4).as_matrix()
    return Trajectory(t, rng.normal(size=(n, 3)), matrix_to_quat_wxyz(R), "x")


@pytest.mark.parametrize("fmt", ["tum", "euroc", "kitti"])
def test_round_trip(tmp_path: Path, fmt: str) -> None:
    tr = sample()
    path = tmp_path / ("traj.csv" if fmt == "euroc" else "traj.txt")
    write_trajectory(path, tr, fmt)  # type: ignore[arg-type]
    assert detect_format(path) == fmt
    back = read_trajectory(path)
    np.testing.assert_allclose(back.p_W, tr.p_W, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(back.R_W_X, tr.R_W_X, atol=1e-11)
    if fmt == "kitti":
        assert not back.stamped
        np.testing.assert_array_equal(back.t, np.arange(len(tr)))
    else:
        np.testing.assert_allclose(back.t, tr.t, atol=2e-6)


def test_kitti_times_file(tmp_path: Path) -> None:
    tr = sample()
    write_kitti(tmp_path / "p.txt", tr, times=tmp_path / "times.txt")
    back = read_trajectory(tmp_path / "p.txt", "kitti", times=tmp_path / "times.txt")
    assert back.stamped
    np.testing.assert_allclose(back.t, tr.t, atol=1e-6)


def test_tolerant_parsing(tmp_path: Path) -> None:
    p = tmp_path / "t.txt"
    p.write_text("# comment\n\n1.0, 0 0 0, 0,0,0,1\n2.0\t1 2 3 0 0 0 1\n  # another\n3.0 1 2 3 0 0 1 0\n")
    tr = read_trajectory(p)
    assert len(tr) == 3
    np.testing.assert_allclose(tr.q_W_X[2], [0, 0, 0, 1])  # (w, x, y, z) from TUM's qx qy qz qw
    np.testing.assert_allclose(tr.p_W[1], [1, 2, 3])


def test_euroc_ground_truth_columns(tmp_path: Path) -> None:
    p = tmp_path / "data.csv"
    p.write_text(
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v..., b..., b...\n"
        "1403715524907143168,0.5,1.9,0.9,0.0,1.0,0.0,0.0" + ",0.1" * 9 + "\n"
        "1403715524912143104,0.6,1.9,0.9,1.0,0.0,0.0,0.0" + ",0.1" * 9 + "\n"
    )
    tr = read_trajectory(p)
    assert tr.t[0] == 1403715524907143168 / 1e9
    np.testing.assert_allclose(tr.R_W_X[0], np.diag([1.0, -1.0, -1.0]), atol=1e-15)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1 9\n", "line 2: 9 fields"),
        ("1 0 0 0 0 0 0 1\n2 0 x 0 0 0 0 1\n", "line 2: not a number"),
        ("1 0 0 0 0 0 0 1\n2 nan 0 0 0 0 0 1\n", "line 2: NaN"),
        ("1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", "line 2: time going backwards"),
        ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 0\n", "line 2: zero quaternion"),
        ("# only a comment\n", "no poses"),
    ],
)
def test_bad_rows_name_file_and_line(tmp_path: Path, text: str, problem: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(BadInput) as exc:
        read_trajectory(p, "tum")
    assert problem in str(exc.value)
    assert str(p) in str(exc.value)


def test_repeated_stamps_are_kept(tmp_path: Path) -> None:
    p = tmp_path / "t.txt"
    p.write_text("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n")
    assert len(read_trajectory(p)) == 3


def test_missing_file() -> None:
    with pytest.raises(BadInput, match="no such trajectory file"):
        read_trajectory("/nonexistent/x.txt")


def test_euroc_writer_keeps_ns(tmp_path: Path) -> None:
    tr = sample(3)
    write_euroc(tmp_path / "e.csv", tr)
    first = (tmp_path / "e.csv").read_text().splitlines()[1].split(",")[0]
    assert int(first) == round(tr.t[0] * 1e9)
