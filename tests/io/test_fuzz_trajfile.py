"""Fuzzing ``read_trajectory`` (TUM, EuRoC csv, KITTI and its times file) with hypothesis.

Mutated valid files (dropped / duplicated columns and lines, NaN / inf / 1e400 / non-numbers,
unsorted and repeated stamps, a BOM, CRLF, comments, other encodings, truncation, flipped
bytes) must give a trajectory that keeps the reader's promises (see
:func:`tests.io.fuzzing.check_trajectory`) or BadInput with one line; anything else fails.
The bench script ``bench/fuzz_readers.py`` runs the same target for 10^5 inputs.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavtool.errors import BadInput
from mavtool.io.bounds import MAX_ABS_POSITION_M, MAX_ABS_STAMP_S
from mavtool.io.trajfile import read_trajectory
from tests.io import fuzzing

FUZZ = settings(max_examples=600, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def target() -> Iterator[fuzzing.TrajectoryTarget]:
    with fuzzing.scratch_dir() as scratch:
        yield fuzzing.TrajectoryTarget(fuzzing.trajectory_seeds(), scratch)


@FUZZ
@given(data=st.data())
def test_mutated_trajectory_files_give_a_trajectory_or_bad_input(target: fuzzing.TrajectoryTarget,
                                                                 data: st.DataObject) -> None:
    seed = data.draw(st.sampled_from(target.seeds), label="seed")
    ops = data.draw(fuzzing.ops_strategy(seed), label="ops")
    assert target.run(seed, fuzzing.apply_ops(seed, ops)) in (fuzzing.ACCEPTED, fuzzing.REJECTED)


def test_seeds_are_accepted_and_truncations_at_every_line_give_both_outcomes(target: fuzzing.TrajectoryTarget) -> None:
    """The fuzzing is not vacuous: each seed reads, and cutting it at every line boundary (and one
    byte either side) yields shorter valid files as well as refused ones."""
    outcomes: set[str] = set()
    for seed in target.seeds:
        assert target.run(seed, fuzzing.Case(seed.data)) == fuzzing.ACCEPTED, seed.name
        for ops in fuzzing.exhaustive_cases(seed):
            outcomes.add(target.run(seed, fuzzing.apply_ops(seed, ops)))
    assert outcomes == {fuzzing.ACCEPTED, fuzzing.REJECTED}


TUM = "1.0 0 0 0 0 0 0 1\n2.0 1 2 3 0 0 0 1\n"


def _write(tmp_path: Path, text: str | bytes, name: str = "t.txt") -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def test_bom_and_crlf_read_like_the_plain_file(tmp_path: Path) -> None:
    plain = read_trajectory(_write(tmp_path, TUM, "plain.txt"))
    for variant in (b"\xef\xbb\xbf" + TUM.encode(), TUM.replace("\n", "\r\n").encode(),
                    b"\xef\xbb\xbf# t x y z qx qy qz qw\r\n" + TUM.replace("\n", "\r\n").encode()):
        tr = read_trajectory(_write(tmp_path, variant, "v.txt"))
        np.testing.assert_array_equal(tr.t, plain.t)
        np.testing.assert_array_equal(tr.p_W, plain.p_W)
        np.testing.assert_array_equal(tr.q_W_X, plain.q_W_X)


@pytest.mark.parametrize(
    ("raw", "problem"),
    [
        (b"1.0 0 0 0 0 0 0 1\n2.0 \xe9 0 0 0 0 0 1\n", "not a UTF-8 text file (byte 22: 0xe9)"),
        ("\ufeff\ufeff1 0 0 0 0 0 0 1\n".encode(), "not a number"),
        (f"1 0 0 0 0 0 0 1\n{MAX_ABS_STAMP_S * 1.01:.6e} 0 0 0 0 0 0 1\n".encode(), "line 2: stamp"),
        (f"1 0 0 0 0 0 0 1\n2 0 {MAX_ABS_POSITION_M * 2:g} 0 0 0 0 1\n".encode(), "line 2: position"),
        (b"1 0 0 0 0 0 0 1\n2 0 0 0 1e300 1e300 0 1\n", "line 2: quaternion too large"),
        (b"1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1e-7\n", "line 2: zero quaternion"),
    ],
)
def test_bad_tum_files_name_the_line(tmp_path: Path, raw: bytes, problem: str) -> None:
    p = _write(tmp_path, raw)
    with pytest.raises(BadInput) as exc:
        read_trajectory(p, "tum")
    assert problem in str(exc.value) and str(p) in str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(
    ("row", "problem"),
    [
        ("1 0 0 0 0 0 0 0 0 0 1 0", "line 2: not a rotation matrix"),  # a singular block
        ("2 0 0 0 0 2 0 0 0 0 2 0", "line 2: not a rotation matrix"),  # scaled by 2
        ("1 0 0 0 0 1 0 0 0 0 -1 0", "line 2: rotation matrix with determinant -1"),  # a reflection
        ("1e200 0 0 0 0 1 0 0 0 0 1 0", "line 2: not a rotation matrix"),  # overflows R^T R
        ("1 0 0 5e9 0 1 0 0 0 0 1 0", "line 2: position"),
    ],
)
def test_kitti_blocks_must_be_rotations(tmp_path: Path, row: str, problem: str) -> None:
    good = "1 0 0 0 0 1 0 0 0 0 1 0"
    p = _write(tmp_path, f"{good}\n{row}\n")
    with pytest.raises(BadInput, match=problem):
        read_trajectory(p, "kitti")


def test_kitti_rotation_printed_with_six_digits_is_accepted(tmp_path: Path) -> None:
    c, s = np.cos(0.3), np.sin(0.3)
    rows = [[c, -s, 0, 1, s, c, 0, 2, 0, 0, 1, 3]] * 2
    p = _write(tmp_path, "".join(" ".join(f"{v:.6e}" for v in r) + "\n" for r in rows))
    tr = read_trajectory(p, "kitti")
    np.testing.assert_allclose(tr.p_W[0], [1, 2, 3])
    assert abs(tr.q_W_X[0, 3] - np.sin(0.15)) < 1e-6


def test_times_file_beyond_the_nanosecond_range(tmp_path: Path) -> None:
    poses = _write(tmp_path, "1 0 0 0 0 1 0 0 0 0 1 0\n" * 2, "p.txt")
    times = _write(tmp_path, "0\n1e10\n", "times.txt")
    with pytest.raises(BadInput, match=r"times.txt: line 2: stamp 10000000000.0 s is beyond"):
        read_trajectory(poses, "kitti", times)
