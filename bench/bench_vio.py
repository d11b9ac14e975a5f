"""Speed of the stereo VIO (``mavtool vio``'s ``run_vio_log``) on one core, as ratios measured in one run.

1. Per stereo pair at 424x240: the median and p95 of the processing time (front end + filter,
   ``VioResult.front_end_ms + filter_ms``) over the frame period (the log's, 66.7 ms at 15 Hz);
   goals median <= 0.22 and p95 <= 0.5. The split between front end and filter is printed. On
   one core the input's read-ahead thread (decoding the next images) shares the core, so these
   wall times include its share.
2. The whole run over a vio-lab log, ``open_vio_input`` + ``run_vio_log`` (reading and decoding
   the log, initialisation, front end, filter: what ``mavtool vio`` does but writing its
   outputs), as a real-time factor: log seconds / wall seconds; goal >= 3. The CPU-time factor
   is printed beside it (on a shared machine other jobs lower the wall-clock one), and the time
   of opening the input alone.

The process is pinned to one core (``os.sched_setaffinity``; OpenMP, BLAS and OpenCV to one
thread). Without ``--log`` a vio-lab log of ``--duration`` s (``--seed``) is generated once into
``--cache`` and reused (60 s takes about a minute). The goals print PASS or FAIL; the exit code is
0 unless ``--strict`` and a goal fails.

    python bench/bench_vio.py [--log LOG.mcap] [--duration 60] [--seed 0] [--cache DIR] [--strict]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mavtool.vio.result import VioResult  # noqa: E402

GOAL_MEDIAN = 0.22  # median time per pair / frame period
GOAL_P95 = 0.5  # p95 time per pair / frame period
GOAL_RTF = 3.0  # log seconds / wall seconds of the whole run
RESOLUTION = (424, 240)


def pin_one_core() -> str:
    """Pin this process (and what it forks) to one core it may run on; returns a description."""
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity here)"
    cpu = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return f"pinned to core {cpu}"


def vio_lab_log(cache: Path, duration: float, seed: int) -> Path:
    """The cached vio-lab log of ``duration`` s and ``seed`` (generated when absent)."""
    from mavtool.io.truth import sidecar_path
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario

    out = cache / f"vio-lab-{duration:g}s-seed{seed}.mcap"
    if out.is_file() and sidecar_path(out).is_file():
        return out
    cache.mkdir(parents=True, exist_ok=True)
    print(f"generating {out} ({duration:g} s of vio-lab, seed {seed}) ...", flush=True)
    tmp = out.with_name(out.stem + ".part.mcap")
    s = synthesize(get_scenario("vio-lab"), tmp, SynthOptions(duration_s=duration, seed=seed, show_progress=False))
    sidecar_path(tmp).replace(sidecar_path(out))
    tmp.replace(out)  # the log last: a log without its sidecar is never taken for a finished one
    print(f"  done in {s.wall_s:.0f} s", flush=True)
    return out


def run(log: Path) -> tuple[VioResult, float, float, float, float]:
    """``run_vio_log`` over ``log`` as ``mavtool vio LOG`` runs it (the input's IMU noise densities,
    init auto): the result, its wall and CPU seconds, the wall seconds of opening the input (IMU,
    truth, calibration, stereo stamps) and the log's length (the IMU record's), s."""
    from mavtool.odometry.run import run_vio_log
    from mavtool.odometry.sources import open_vio_input
    from mavtool.vio.params import VioParams

    cpu0, wall0 = time.process_time(), time.perf_counter()
    inp = open_vio_input(log)
    wall_open = time.perf_counter() - wall0
    w, h = inp.calibration.left.camera.width, inp.calibration.left.camera.height
    if (w, h) != RESOLUTION:
        print(f"note: the log's images are {w}x{h}, not {RESOLUTION[0]}x{RESOLUTION[1]}")
    res = run_vio_log(inp, VioParams(imu=inp.imu_params) if inp.imu_params else VioParams())
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return res, wall, cpu, wall_open, float(inp.imu.t[-1] - inp.imu.t[0])


def goal(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--log", type=Path, help="a vio-lab log with its .truth.json (default: generated into --cache)")
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of the generated log")
    ap.add_argument("--seed", type=int, default=0, help="seed of the generated log")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "mavtool-bench",
                    help="folder of the generated logs")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal fails")
    a = ap.parse_args()

    pinned = pin_one_core()
    import cv2

    cv2.setNumThreads(1)
    log = a.log if a.log is not None else vio_lab_log(a.cache, a.duration, a.seed)
    if not log.is_file():
        print(f"no such log: {log}")
        return 2
    print(f"{pinned}; load average before: {os.getloadavg()[0]:.2f} (other work on the machine lowers the wall-clock numbers)")
    res, wall, cpu, wall_open, duration = run(log)
    fe = np.asarray(res.front_end_ms, dtype=np.float64)
    fi = np.asarray(res.filter_ms, dtype=np.float64)
    t = np.asarray(res.t, dtype=np.float64)
    if t.size < 2:
        print(f"{log}: {t.size} frames processed, nothing to time")
        return 2
    period_ms = float(np.median(np.diff(t))) * 1e3
    total = fe + fi
    print(f"\nlog {log.name}: {duration:.1f} s, {t.size} stereo pairs, frame period {period_ms:.1f} ms")
    print(f"{'per stereo pair':<18} {'median ms':>10} {'p95 ms':>8} {'median/period':>14} {'p95/period':>11}")
    for name, x in (("front end", fe), ("filter", fi), ("total", total)):
        med, p95 = float(np.median(x)), float(np.percentile(x, 95))
        print(f"{name:<18} {med:>10.2f} {p95:>8.2f} {med / period_ms:>14.3f} {p95 / period_ms:>11.3f}")
    med_r, p95_r = float(np.median(total)) / period_ms, float(np.percentile(total, 95)) / period_ms
    rtf, rtf_cpu = duration / wall, duration / cpu
    print(f"\nwhole run: {wall:.1f} s wall, {cpu:.1f} s CPU -> real-time factor {rtf:.2f} (CPU {rtf_cpu:.2f});"
          f" of the wall time opening the input {wall_open:.1f} s, run_vio_log {wall - wall_open:.1f} s")
    checks = [
        (f"median per pair / period {med_r:.3f} <= {GOAL_MEDIAN}", med_r <= GOAL_MEDIAN),
        (f"p95 per pair / period {p95_r:.3f} <= {GOAL_P95}", p95_r <= GOAL_P95),
        (f"real-time factor {rtf:.2f} >= {GOAL_RTF}", rtf >= GOAL_RTF),
    ]
    print()
    for text, ok in checks:
        print(f"{goal(ok)}  {text}")
    return 1 if a.strict and not all(ok for _, ok in checks) else 0


if __name__ == "__main__":
    sys.exit(main())
