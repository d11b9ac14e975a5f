"""Accuracy and consistency of ``mavtool vio`` on synthetic vio-lab flights (issue 16's goals).

For each seed and emitter setting: generate (or reuse) a vio-lab log, run the VIO from the
log's own calibration (camera_info, /tf_static) plus the truth's camera-IMU time shift,
started at the true state (the flight never stands still), and evaluate it against
``/truth/imu_state`` with the vio-eval protocol (ATE after a first-100 SE(3) alignment, RPE
over 0.5 s, scale error, K = 10). Consistency: the pose NEES against the filter's own
covariance (orientation and position, 3 dof each) and the yaw NEES in the first and last
thirds of the flight.

    python bench/vio_accuracy.py                       # 5 seeds x emitter off/on, 60 s (~25 min)
    python bench/vio_accuracy.py --seeds 0 --duration 20 --emitter off

Time offset: the estimate's stamps shifted by 30 ms, ``--t-offset auto``'s estimator
(:func:`mavtool.metrics.time_offset.estimate_time_offset`) against the log's mocap must find
the shift within 3 ms.

Prints one row per run and the goal checks: RPE(0.5 s) <= 0.03 m, ATE <= 0.15 m, scale error
<= 0.02, time-offset error <= 3 ms, no reset; with the emitter on, ATE within 2x of the same
seed's emitter-off run.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as mavtool's CLI does
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mavtool.geometry import quat_wxyz_to_matrix  # noqa: E402
from mavtool.io.poses import read_pose_topic  # noqa: E402
from mavtool.lie import so3_log  # noqa: E402
from mavtool.metrics.time_offset import estimate_time_offset  # noqa: E402
from mavtool.metrics.trajectory_eval import EvalParams, evaluate  # noqa: E402
from mavtool.odometry.run import run_vio_log  # noqa: E402
from mavtool.odometry.sources import open_vio_input  # noqa: E402
from mavtool.sim.generate import SynthOptions, synthesize  # noqa: E402
from mavtool.sim.scenarios import get_scenario  # noqa: E402
from mavtool.trajectory import Trajectory  # noqa: E402
from mavtool.vio.params import VioParams  # noqa: E402
from mavtool.vio.result import VioResult  # noqa: E402

GOALS = {"rpe": 0.03, "ate": 0.15, "scale": 0.02, "offset_err_ms": 3.0}
#: the known shift put on the estimate's stamps for --t-offset auto to find against the mocap, s
SHIFT_S = 0.030


def make_log(cache: Path, seed: int, duration: float, emitter: str) -> Path:
    path = cache / f"vio_lab_{duration:g}s_seed{seed}_emitter{emitter}.mcap"
    if not path.exists():
        opts = SynthOptions(duration_s=duration, seed=seed, depth_rate_hz=1.0, emitter=emitter == "on",
                            show_progress=False)
        synthesize(get_scenario("vio-lab"), path, opts)
    return path


def nees(res: VioResult, log: Path) -> dict[str, float]:
    gt = read_pose_topic(log, "/truth/imu_state")
    j = np.clip(np.searchsorted(gt.t, res.t), 0, len(gt.t) - 1)
    R_t = quat_wxyz_to_matrix(gt.q_W_X[j])
    p_t = gt.p_W[j]
    dth = so3_log(np.swapaxes(res.R_W_I, -1, -2) @ R_t)
    dp = p_t - res.p_W_I
    P = res.cov_pose
    n_th = np.einsum("ni,nij,nj->n", dth, np.linalg.inv(P[:, :3, :3]), dth)
    n_p = np.einsum("ni,nij,nj->n", dp, np.linalg.inv(P[:, 3:, 3:]), dp)
    d_W = np.einsum("nij,nj->ni", res.R_W_I, dth)
    var_yaw = np.einsum("ni,nij,nj->n", res.R_W_I[:, :, 2], P[:, :3, :3], res.R_W_I[:, :, 2])
    yaw = d_W[:, 2] ** 2 / var_yaw
    third = len(yaw) // 3
    return {"nees_rot": float(n_th.mean()), "nees_pos": float(n_p.mean()),
            "yaw_nees_first": float(yaw[:third].mean()), "yaw_nees_last": float(yaw[-third:].mean())}


def run_one(log: Path) -> dict[str, float | int]:
    truth = json.loads(Path(str(log) + ".truth.json").read_text())
    inp = open_vio_input(log, time_shift=float(truth["timeshift_cam_imu_s"]))
    res = run_vio_log(inp, VioParams(), init="truth")
    gt = read_pose_topic(log, "/truth/imu_state")
    ev = evaluate(gt, res.trajectory(), EvalParams()).to_dict()
    rt = res.runtime_ms()
    mocap = read_pose_topic(log, "/vrpn_client_node/mav/pose")
    shifted = Trajectory.from_matrices(res.t + SHIFT_S, res.T_W_I())
    off = estimate_time_offset(mocap, shifted)
    return {
        "frames": len(res), "resets": len(res.resets), "offset_err_ms": 1e3 * abs(off.value + SHIFT_S),
        "offset_std_ms": 1e3 * off.std,
        "ate": ev["ate"]["trans"]["rmse"], "rpe": ev["rpe"]["trans"]["mean"],
        "scale": ev["scale_error"]["mean"], "ms_median": float(rt["median"] or 0.0),
        **nees(res, log),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--emitter", choices=["off", "on", "both"], default="both")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/mavtool_bench_vio"))
    args = ap.parse_args(argv)
    args.cache.mkdir(parents=True, exist_ok=True)
    settings = ["off", "on"] if args.emitter == "both" else [args.emitter]
    rows: dict[tuple[int, str], dict[str, float | int]] = {}
    head = (f"{'seed':>4} {'emitter':>7} {'frames':>6} {'resets':>6} {'ATE m':>8} {'RPE m':>8} {'scale':>7} "
            f"{'NEES rot':>8} {'NEES pos':>8} {'yaw first':>9} {'yaw last':>8} {'dt err ms':>9} {'dt std':>6} {'ms/pair':>7}")
    print(head)
    for seed in args.seeds:
        for em in settings:
            r = run_one(make_log(args.cache, seed, args.duration, em))
            rows[(seed, em)] = r
            print(f"{seed:>4} {em:>7} {r['frames']:>6} {r['resets']:>6} {r['ate']:>8.4f} {r['rpe']:>8.4f} {r['scale']:>7.4f} "
                  f"{r['nees_rot']:>8.2f} {r['nees_pos']:>8.2f} {r['yaw_nees_first']:>9.2f} {r['yaw_nees_last']:>8.2f} "
                  f"{r['offset_err_ms']:>9.2f} {r['offset_std_ms']:>6.2f} {r['ms_median']:>7.1f}", flush=True)
    ok = True
    for (seed, em), r in rows.items():
        for key, goal in GOALS.items():
            if not float(r[key]) <= goal:
                ok = False
                print(f"FAIL seed {seed} emitter {em}: {key} {float(r[key]):.4f} > {goal}")
        if r["resets"]:
            ok = False
            print(f"FAIL seed {seed} emitter {em}: {r['resets']} resets")
        if em == "on" and (seed, "off") in rows and float(r["ate"]) > 2 * float(rows[(seed, "off")]["ate"]):
            ok = False
            print(f"FAIL seed {seed}: emitter-on ATE {float(r['ate']):.4f} > 2x emitter-off")
    print("all goals met" if ok else "some goals missed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
