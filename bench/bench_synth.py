"""Generation speed of ``mavtool synth``: real-time factor (log seconds per wall second) on one core.

Goal (issue 3): >= 1 for ``pedestrians`` and ``vio-lab`` with depth at 60 Hz plus stereo at 15 Hz,
IMU, mocap, truth and writing included; ``imu-static`` (4 h) in seconds.

    /tmp/venv/bin/python bench/bench_synth.py [--duration 10] [--imu-hours 4] [--formats mcap,ros1,ros2]

Each line is measured in this run; threads are pinned to one (BLAS / OpenMP / OpenCV).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=10.0, help="log seconds for the camera scenarios (0: skip)")
    ap.add_argument("--imu-hours", type=float, default=4.0, help="hours of imu-static (0: skip)")
    ap.add_argument("--formats", default="mcap", help="comma-separated formats for the camera scenarios")
    ap.add_argument("--imu-formats", default="mcap", help="comma-separated formats for imu-static")
    args = ap.parse_args()

    import cv2

    cv2.setNumThreads(1)
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario

    tmp = Path(tempfile.mkdtemp(prefix="bench_synth_"))
    try:
        # warm-up: texture tiles, lru caches, imports
        synthesize(get_scenario("pedestrians"), tmp / "warm.mcap", SynthOptions(duration_s=0.2, show_progress=False))
        print(f"load average before: {os.getloadavg()[0]:.2f} (other work on the machine lowers the wall-clock factor)")
        print(
            f"{'scenario':18s} {'format':6s} {'log s':>8s} {'wall s':>8s} {'real-time factor':>17s}"
            f" {'cpu s':>8s} {'log s / cpu s':>14s} {'MB':>8s}"
        )
        runs = [(s, f, args.duration) for s in ("pedestrians", "vio-lab") for f in args.formats.split(",") if args.duration > 0]
        if args.imu_hours > 0:
            runs += [("imu-static", f, args.imu_hours * 3600.0) for f in args.imu_formats.split(",")]
        for scenario, fmt, duration in runs:
            out = tmp / f"{scenario}.{fmt}"
            cpu0 = time.process_time()
            s = synthesize(get_scenario(scenario), out, SynthOptions(fmt=fmt, duration_s=duration, show_progress=False))  # type: ignore[arg-type]
            cpu = time.process_time() - cpu0
            print(
                f"{scenario:18s} {fmt:6s} {s.duration_s:8.1f} {s.wall_s:8.2f} {s.realtime_factor:17.2f}"
                f" {cpu:8.2f} {s.duration_s / cpu:14.2f} {s.size_bytes / 1e6:8.1f}",
                flush=True,
            )
            shutil.rmtree(out, ignore_errors=True) if out.is_dir() else out.unlink()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
