"""Whole-process time of ``mavtool vio-eval`` against ``evo_ape`` + ``evo_rpe`` (issue 2).

Same data, same options: SE(3) alignment over all poses, RPE over 1 frame, nearest-stamp
association within 10 ms. mavtool computes ATE, RPE and scale error in one process; evo
needs one process for APE and one for RPE. Each command runs ``--repeat`` times; the
median wall time is compared. Goal: mavtool <= 0.5x evo.

    python3 -m venv /tmp/evovenv && /tmp/evovenv/bin/pip install evo==1.38.1
    python bench/bench_vio_eval.py --evo-bin /tmp/evovenv/bin --data ../shared/data/trajectories
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CASES = [
    ("fr2_desk ORB", "tum", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
    ("KITTI 00 ORB", "kitti", "KITTI_00_gt.txt", "KITTI_00_ORB.txt"),
]


def wall(cmd: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--evo-bin", type=Path, help="folder with evo_ape and evo_rpe (default: on PATH)")
    ap.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "trajectories")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    evo_ape = str(a.evo_bin / "evo_ape") if a.evo_bin else shutil.which("evo_ape")
    evo_rpe = str(a.evo_bin / "evo_rpe") if a.evo_bin else shutil.which("evo_rpe")
    if not evo_ape or not Path(evo_ape).exists() or not evo_rpe:
        print("skip: evo_ape/evo_rpe not found (pip install evo==1.38.1 in a separate venv, pass --evo-bin)")
        return 0
    if not a.data.is_dir():
        print(f"skip: no reference data at {a.data}")
        return 0
    mavtool = [sys.executable, "-m", "mavtool.cli"]
    print(f"{'case':<14} {'mavtool [s]':>12} {'evo_ape+evo_rpe [s]':>20} {'ratio':>7}")
    for name, kind, gt, est in CASES:
        g, e = str(a.data / gt), str(a.data / est)
        ours = [*mavtool, "vio-eval", g, e, "--align", "se3", "--n-align", "all", "--rpe-unit", "f", "--rpe-delta", "1"]
        ape = [evo_ape, kind, g, e, "-a", "--no_warnings", "--silent"]
        rpe = [evo_rpe, kind, g, e, "-a", "--delta", "1", "--delta_unit", "f", "--no_warnings", "--silent"]
        t_ours = wall(ours, a.repeat)
        t_evo = wall(ape, a.repeat) + wall(rpe, a.repeat)
        print(f"{name:<14} {t_ours:>12.3f} {t_evo:>20.3f} {t_ours / t_evo:>6.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
