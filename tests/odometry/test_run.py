"""odometry.run: the VIO over a synthetic flight and over the real EuRoC excerpt, its start, and
vio-eval's time-offset estimate on its output."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from mavtool.errors import BadInput
from mavtool.geometry import quat_wxyz_to_matrix
from mavtool.io.poses import read_pose_topic
from mavtool.metrics.time_offset import estimate_time_offset
from mavtool.odometry.run import run_vio_log
from mavtool.odometry.sources import open_vio_input
from mavtool.params import params_from_yaml
from mavtool.sim.generate import SynthOptions, synthesize
from mavtool.sim.scenarios import get_scenario
from mavtool.trajectory import Trajectory
from mavtool.vio.params import VioParams
from mavtool.vio.result import VioResult

SECONDS = 10.0
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("vio_run") / "lab.mcap"
    synthesize(get_scenario("vio-lab"), out, SynthOptions(duration_s=SECONDS, seed=3, depth_rate_hz=1.0, show_progress=False))
    return out


@pytest.fixture(scope="module")
def flown(flight: Path) -> VioResult:
    return run_vio_log(open_vio_input(flight, calib="truth"), VioParams(), init="auto")


def test_a_flight_starts_from_the_truth_and_follows_it(flight: Path, flown: VioResult) -> None:
    # vio-lab never stands still: "auto" may find an IMU window that looks still, but its images move
    assert flown.init["method"] == "truth"
    assert not flown.resets
    gt = read_pose_topic(flight, "/truth/imu_state")
    j = np.searchsorted(gt.t, flown.t)
    assert np.allclose(gt.t[j], flown.t, atol=2e-3)
    err = np.linalg.norm(flown.p_W_I - gt.p_W[j], axis=1)
    assert err.max() < 0.05  # m, over 10 s without alignment (the start is the true state)
    R_err = np.einsum("nji,njk->nik", flown.R_W_I, quat_wxyz_to_matrix(gt.q_W_X[j]))
    angle = np.degrees(np.arccos(np.clip((np.trace(R_err, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert angle.max() < 1.0
    assert len(flown) >= 0.95 * SECONDS * 15


def test_static_start_is_refused_on_a_flight(flight: Path) -> None:
    with pytest.raises(BadInput, match="still") as exc:
        run_vio_log(open_vio_input(flight, calib="truth"), VioParams(), init="static")
    assert exc.value.hint == "give {init}"


def test_time_offset_of_the_estimate_against_the_mocap(flight: Path, flown: VioResult) -> None:
    """A known shift between the VIO estimate and the log's mocap is recovered within its reported
    uncertainty (3 sigma; on 10 s the std is a few ms: bench/vio_accuracy.py measures the 3 ms goal
    on 60 s flights)."""
    mocap = read_pose_topic(flight, "/vrpn_client_node/mav/pose")
    est = flown.trajectory()
    for shift in (-0.045, 0.030):
        shifted = Trajectory.from_matrices(est.t + shift, flown.T_W_I())
        off = estimate_time_offset(mocap, shifted)
        assert off.std < 0.01 and abs(off.value + shift) < 3 * off.std, (shift, off)


def test_euroc_standing_still(shared_data: Path) -> None:
    """V1_01_easy_micro: the MAV stands on the floor for its 95 frames."""
    folder = shared_data / "euroc" / "V1_01_easy_micro"
    inp = open_vio_input(folder)
    # 752 x 480 images: the shipped EuRoC configuration, a denser grid than the 424 x 240 defaults
    params = params_from_yaml(VioParams, REPO / "data" / "config" / "vio_euroc.yaml")
    if inp.imu_params is not None:
        params = dataclasses.replace(params, imu=inp.imu_params)
    res = run_vio_log(inp, params, init="auto")
    assert res.init["method"] == "static" and len(res) == 95
    assert np.linalg.norm(res.p_W_I - res.p_W_I[0], axis=1).max() < 0.02  # m
    assert res.tracked.min() >= 100
    assert res.zupt[5:].mean() > 0.8
    gt = inp.truth
    assert gt is not None
    rows = json.loads(json.dumps(res.to_dict()))
    assert rows["frames"] == 95 and rows["resets"] == []
    # the GT's own bias estimate at the start (state_groundtruth_estimate0: b_w)
    b_g_true = _euroc_gyro_bias(folder)
    assert np.linalg.norm(res.b_g[-1] - b_g_true) < 0.003


def _euroc_gyro_bias(folder: Path) -> np.ndarray:
    """The first ground-truth gyro bias, read from the csv here (columns 11-13: b_w_RS_S)."""
    csv = folder / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    row = next(line for line in csv.read_text().splitlines() if line and not line.startswith("#"))
    return np.array([float(x) for x in row.split(",")[11:14]])
