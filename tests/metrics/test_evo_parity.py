"""ATE / RPE statistics and matched counts equal evo 1.38.1's on the shared reference data.

The literals are in tests/metrics/data/evo_reference.json, produced by the evo command lines
recorded there (tests/metrics/make_evo_reference.py). Skipped without ../shared/data.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavtool.metrics.error_stats import summarize
from mavtool.metrics.trajectory_eval import EvalParams, evaluate
from mavtool.trajectory import Trajectory

REF = json.loads((Path(__file__).parent / "data" / "evo_reference.json").read_text())
CASES = {c["name"]: c for c in REF["cases"]}
APE_PARAMS = {
    "none": {"align": "none"},
    "se3": {"align": "se3", "n_align": None},
    "sim3": {"align": "sim3", "n_align": None},
    "se3_first20": {"align": "se3", "n_align": 20},
}
STAT_KEYS = ("rmse", "mean", "median", "std", "min", "max")
RTOL = 1e-6


def load(spec: str, kind: str, root: Path) -> Trajectory:
    from mavtool.io.trajfile import read_trajectory

    if kind in ("bag", "bag2"):
        from mavtool.io.poses import read_pose_topic

        bag, topic = spec.split(":", 1)
        return read_pose_topic(root / bag, topic)
    fmt = {"tum": "tum", "euroc": "euroc", "kitti": "kitti"}[kind]
    if kind == "euroc" and not spec.endswith(".csv"):
        fmt = "tum"  # evo's euroc mode: csv ground truth, TUM estimate
    return read_trajectory(root / spec, fmt)  # type: ignore[arg-type]


class _Loaded(dict):
    """Trajectories of each case, read on first use."""

    def __init__(self, root: Path) -> None:
        super().__init__()
        self.root = root

    def __missing__(self, name: str) -> tuple[Trajectory, Trajectory]:
        c = CASES[name]
        self[name] = (load(c["ref"], c["kind"], self.root), load(c["est"], c["kind"], self.root))
        return self[name]


@pytest.fixture(scope="module")
def trajectories(shared_data: Path) -> _Loaded:
    return _Loaded(shared_data / "trajectories")


def assert_stats(ours: dict, evo: dict, what: str) -> None:
    for k in STAT_KEYS:
        assert ours[k] == pytest.approx(evo[k], rel=RTOL, abs=1e-12), f"{what}: {k}"


@pytest.mark.parametrize("variant", list(APE_PARAMS))
@pytest.mark.parametrize("case", list(CASES))
def test_ape_equals_evo(case: str, variant: str, trajectories: dict) -> None:
    ref, est = trajectories[case]
    res = evaluate(ref, est, EvalParams(**APE_PARAMS[variant], rpe_unit="f", rpe_delta=1))
    evo = CASES[case]["ape"][variant]
    assert res.matched == evo["trans"]["n"]
    assert_stats(summarize(res.ate.trans).to_dict(), evo["trans"]["stats"], f"{case} {variant} trans")
    assert_stats(summarize(res.ate.rot_deg).to_dict(), evo["rot_deg"]["stats"], f"{case} {variant} rot")
    if "sim3" in evo["trans"]:
        import numpy as np

        S = np.asarray(evo["trans"]["sim3"])
        s = np.cbrt(np.linalg.det(S[:3, :3]))
        assert res.alignment.s == pytest.approx(s, rel=RTOL)
        np.testing.assert_allclose(res.alignment.t, S[:3, 3], rtol=RTOL, atol=1e-9)


@pytest.mark.parametrize("align", ["none", "se3"])
@pytest.mark.parametrize("case", list(CASES))
def test_rpe_equals_evo(case: str, align: str, trajectories: dict) -> None:
    ref, est = trajectories[case]
    for delta, evo in CASES[case]["rpe"].items():
        res = evaluate(ref, est, EvalParams(align=align, n_align=None, rpe_unit="f", rpe_delta=int(delta)))  # type: ignore[arg-type]
        assert res.rpe.trans.size == evo["trans"]["n"], f"{case} delta {delta}"
        assert_stats(summarize(res.rpe.trans).to_dict(), evo["trans"]["stats"], f"{case} delta {delta} trans")
        assert_stats(summarize(res.rpe.rot_deg).to_dict(), evo["rot_deg"]["stats"], f"{case} delta {delta} rot")


@pytest.mark.parametrize(
    ("case", "gt_arg", "est_arg"),
    [
        ("fr2_desk_orb", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
        ("ros_example_orb", "ROS_example.bag:groundtruth", "ROS_example.bag:ORB-SLAM"),
        ("kitti00_sptam", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt"),
    ],
)
def test_cli_json_equals_evo(case: str, gt_arg: str, est_arg: str, shared_data: Path, tmp_path: Path) -> None:
    """The command line gives evo's numbers too (options reach the library unchanged)."""
    from click.testing import CliRunner

    from mavtool.cli import cli

    root = shared_data / "trajectories"
    c = CASES[case]
    delta = c["rpe_half_second_delta"]
    for align in ("se3", "sim3"):
        out = tmp_path / f"{align}.json"
        args = ["vio-eval", str(root / gt_arg), str(root / est_arg), "--align", align, "--n-align", "all"]
        res = CliRunner().invoke(cli, [*args, "--rpe-unit", "f", "--rpe-delta", str(delta), "--json", str(out)])
        assert res.exit_code == 0, res.output
        est = json.loads(out.read_text())["estimates"][0]
        assert est["matched"] == c["ape"][align]["trans"]["n"]
        assert_stats(est["ate"]["trans"], c["ape"][align]["trans"]["stats"], f"cli ate {align}")
        assert_stats(est["ate"]["rot_deg"], c["ape"][align]["rot_deg"]["stats"], f"cli ate rot {align}")
    # SE(3) alignment leaves the RPE as evo computes it without alignment (the last run was Sim(3))
    out = tmp_path / "se3.json"
    est = json.loads(out.read_text())["estimates"][0]
    assert_stats(est["rpe"]["trans"], c["rpe"][str(delta)]["trans"]["stats"], "cli rpe")
    assert_stats(est["rpe"]["rot_deg"], c["rpe"][str(delta)]["rot_deg"]["stats"], "cli rpe rot")
