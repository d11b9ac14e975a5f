"""Benchmark of ``mavtool.calib.allan.overlapping_adev`` against ``allantools.oadev``, and the peak
memory of streaming a multi-hour IMU log through ``mavtool allan``'s reader and analysis.

Run with the project venv; allantools (GPL-3) lives in a separate venv and is run as a
subprocess so that it is never imported into the project::

    python3 -m venv /tmp/allanvenv && /tmp/allanvenv/bin/pip install allantools numpy
    /tmp/venv/bin/python bench/bench_allan.py [--allantools-python /tmp/allanvenv/bin/python]
                                              [--hours 4] [--log-hours 2] [--skip-log]

Prints, from one run on the same 4 h x 250 Hz 3-axis series and the same taus: the time of
each implementation, the speed ratio (goal >= 3x) and the largest relative difference
(goal <= 1e-9); then the peak RSS of a subprocess that streams a ``--log-hours`` MCAP log
(accel 250 Hz + gyro 400 Hz topics) and analyses it, beside the log size and the bytes
the sample arrays need.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mavtool.calib.allan import default_taus, overlapping_adev  # noqa: E402

RATE = 250.0
ALLANTOOLS_RUNNER = r"""
import sys, time, json
import numpy as np
import allantools
y = np.load(sys.argv[1]); taus = np.load(sys.argv[2]); rate = float(sys.argv[3])
t0 = time.perf_counter()
out = []
for k in range(y.shape[1]):
    t, d, e, n = allantools.oadev(y[:, k], rate=rate, data_type="freq", taus=taus)
    out.append(d)
dt = time.perf_counter() - t0
np.save(sys.argv[4], np.stack(out, axis=1)); np.save(sys.argv[5], t)
print(json.dumps({"seconds": dt, "version": getattr(allantools, "__version__", "?")}))
"""

STREAM_RUNNER = r"""
import sys, json, resource, time
from mavtool.calib.allan_analysis import allan_from_path
t0 = time.perf_counter()
r = allan_from_path(sys.argv[1])
dt = time.perf_counter() - t0
print(json.dumps({"seconds": dt, "maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "n_accel": r.accel.stamps.n_samples, "n_gyro": r.gyro.stamps.n_samples}))
"""


def make_series(hours: float, seed: int = 1) -> np.ndarray:
    """(n, 3) accelerometer-like samples: Table A-1 white noise + bias random walk + gravity."""
    rng = np.random.default_rng(seed)
    n = int(hours * 3600 * RATE)
    y = rng.standard_normal((n, 3)) * 1.317e-3 * np.sqrt(RATE)
    y += np.cumsum(rng.standard_normal((n, 3)) * 3.163e-4 / np.sqrt(RATE), axis=0)
    y += np.array([0.05, -0.1, 9.81])
    return y


def bench_numerics(hours: float, allantools_python: str | None) -> None:
    y = make_series(hours)
    taus = default_taus(y.shape[0], RATE, per_decade=16)
    print(f"series: {y.shape[0]} samples x {y.shape[1]} axes ({hours:g} h at {RATE:g} Hz), {taus.size} taus "
          f"{taus[0]:.4g}..{taus[-1]:.4g} s")
    t0 = time.perf_counter()
    tau_m, adev_m, _ = overlapping_adev(y, RATE, taus)
    t_mav = time.perf_counter() - t0
    print(f"mavtool overlapping_adev : {t_mav:8.3f} s")
    py = allantools_python or shutil.which("python3")
    if allantools_python is None or not Path(allantools_python).exists():
        print("SKIP allantools comparison: no --allantools-python with allantools installed "
              "(python3 -m venv /tmp/allanvenv && /tmp/allanvenv/bin/pip install allantools numpy)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        np.save(d / "y.npy", y)
        np.save(d / "taus.npy", taus)
        (d / "run.py").write_text(ALLANTOOLS_RUNNER)
        proc = subprocess.run(
            [str(py), str(d / "run.py"), str(d / "y.npy"), str(d / "taus.npy"), str(RATE), str(d / "a.npy"),
             str(d / "t.npy")],
            capture_output=True, text=True, check=False,
        )
        if proc.returncode != 0:
            print(f"SKIP allantools comparison: {proc.stderr.strip().splitlines()[-1] if proc.stderr else 'failed'}")
            return
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        adev_a = np.load(d / "a.npy")
        tau_a = np.load(d / "t.npy")
    t_at = float(info["seconds"])
    print(f"allantools {info['version']} oadev  : {t_at:8.3f} s")
    same = np.array_equal(np.round(tau_a * RATE), np.round(tau_m * RATE))
    if not same:
        print(f"WARNING: tau sets differ ({tau_a.size} vs {tau_m.size}); comparing the common ones")
    common, ia, im = np.intersect1d(np.round(tau_a * RATE), np.round(tau_m * RATE), return_indices=True)
    rel = np.max(np.abs(adev_m[im] / adev_a[ia] - 1.0))
    ratio = t_at / t_mav
    print(f"speed ratio allantools / mavtool: {ratio:.2f}x (goal >= 3x) -> {'OK' if ratio >= 3 else 'BELOW GOAL'}")
    print(f"largest relative difference over {common.size} taus x 3 axes: {rel:.3e} (goal <= 1e-9) -> "
          f"{'OK' if rel <= 1e-9 else 'ABOVE GOAL'}")


def bench_stream(log_hours: float) -> None:
    from mavtool.io.writer import LogWriter

    fa, fg = 250.0, 400.0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "static.mcap"
        t_write = time.perf_counter()
        w = LogWriter(path, "mcap")
        rng = np.random.default_rng(2)
        for topic, rate, frame, col in (("/camera/accel/sample", fa, "accel", 25), ("/camera/gyro/sample", fg, "gyro", 13)):
            w.add_topic(topic, "sensor_msgs/msg/Imu")
            n = int(log_hours * 3600 * rate)
            step = 200_000
            for i0 in range(0, n, step):
                k = min(step, n - i0)
                t = 1_700_000_000_000_000_000 + np.round((i0 + np.arange(k)) * 1e9 / rate).astype(np.int64)
                v = np.zeros((k, 37))
                v[:, 3] = 1.0
                v[:, col : col + 3] = rng.standard_normal((k, 3)) * 0.02
                w.write_fixed_batch(topic, t, t, f"camera_{frame}_optical_frame", v)
        w.close()
        t_write = time.perf_counter() - t_write
        size = path.stat().st_size
        n_total = int(log_hours * 3600 * (fa + fg))
        print(f"log: {log_hours:g} h, {n_total} messages (accel {fa:g} Hz + gyro {fg:g} Hz), {size / 2**20:.1f} MiB "
              f"MCAP (written in {t_write:.1f} s)")
        env = dict(os.environ, PYTHONPATH=str(REPO))
        proc = subprocess.run([sys.executable, "-c", STREAM_RUNNER, str(path)], capture_output=True, text=True,
                              env=env, check=False)
        if proc.returncode != 0:
            print("stream bench FAILED:", proc.stderr.strip()[-500:])
            return
        info = json.loads(proc.stdout.strip().splitlines()[-1])
    arrays = n_total * (8 + 3 * 8)  # stamp + the 3 values of its sensor, per message
    print(f"streamed + analysed in {info['seconds']:.1f} s ({n_total / info['seconds'] / 1e3:.0f} k msg/s); "
          f"peak RSS {info['maxrss_kib'] / 1024:.0f} MiB (log {size / 2**20:.0f} MiB, sample arrays "
          f"{arrays / 2**20:.0f} MiB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=4.0, help="length of the numerics series [h]")
    ap.add_argument("--allantools-python", default="/tmp/allanvenv/bin/python",
                    help="python of a venv with allantools (run as a subprocess)")
    ap.add_argument("--log-hours", type=float, default=2.0, help="length of the streamed log [h]")
    ap.add_argument("--skip-log", action="store_true", help="skip the streaming / memory part")
    args = ap.parse_args()
    bench_numerics(args.hours, args.allantools_python)
    if not args.skip_log:
        bench_stream(args.log_hours)


if __name__ == "__main__":
    main()
