"""``vio-eval --t-offset auto`` on a ``synth vio-lab`` log: the mocap against ``/truth/imu_state``
with its stamps shifted by known amounts; prints the recovered offsets, their errors and stds.

    python bench/bench_time_offset.py [--duration 60] [--seed 0] [--work DIR]

Offsets: t_gt = t_est + value; the estimate's stamps are moved by -shift, so value should be
shift (the generator's mocap and IMU truth share one clock). Exit 1 if an error exceeds 3 ms.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

SHIFTS = (-0.073, 0.041, 0.25)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work")
    a = ap.parse_args()
    from mavtool.io.trajsource import load_trajectory
    from mavtool.metrics.time_offset import estimate_time_offset
    from mavtool.trajectory import Trajectory

    work = Path(a.work or tempfile.mkdtemp(prefix="time_offset_"))
    log = work / f"vio_lab_{a.duration:g}s_{a.seed}.mcap"
    if not log.exists():
        subprocess.run([sys.executable, "-m", "mavtool", "synth", "vio-lab", "--out", str(log), "--duration",
                        str(a.duration), "--seed", str(a.seed), "--quiet"], check=True, stdout=subprocess.DEVNULL)
    gt = load_trajectory(f"{log}:/vrpn_client_node/mav/pose", None, None)
    imu = load_trajectory(f"{log}:/truth/imu_state", None, None)
    worst = 0.0
    print(f"{log.name}: mocap {len(gt)} poses, imu truth {len(imu)}")
    for shift in SHIFTS:
        r = estimate_time_offset(gt, Trajectory(imu.t - shift, imu.p_W, imu.q_W_X, "imu"))
        err = r.value - shift
        worst = max(worst, abs(err))
        print(f"shift {shift * 1e3:+8.1f} ms: value {r.value * 1e3:+8.2f} ms, error {err * 1e3:+6.2f} ms,"
              f" std {r.std * 1e3:5.2f} ms")
    print(f"worst error {worst * 1e3:.2f} ms (goal <= 3 ms)")
    return 0 if worst <= 3e-3 else 1


if __name__ == "__main__":
    sys.exit(main())
