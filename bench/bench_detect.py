"""Speed of ``mavtool detect``, as ratios measured in one run (machine-independent goals).

1. Detection of one 424x240 16UC1 frame, U-depth map to world-frame cubes, over one full
   read of the frame (``frame.astype(np.float32)``); goal <= 50x. Also per frame in a
   batch of 32 different frames (``detect_frames``, as ``mavtool detect`` runs it) over 32
   reads. For scale, the same ratio for the U-depth map alone (one fused ``np.bincount``)
   and for a per-column ``np.histogram`` loop.
2. The whole ``mavtool detect`` over a 60 Hz log (detection, tracking, evaluation) over
   merely streaming and decoding the same depth messages; goal <= 3x. ``mavtool detect``
   reads, decodes and makes the U-depth maps in a forked reader process, ahead of the rest
   (:mod:`mavtool.io.forkread`); the ratios with a reader thread instead
   (:mod:`mavtool.io.prefetch`) and with everything in one thread are printed too.
3. The tracker's time per frame with 10 tracks (and 10 detections).

Usage: python bench/bench_detect.py [--log LOG.mcap] [--seconds 4 20]
(without --log, synthetic static-obstacles logs of 4 s and 20 s are generated in a temporary
folder: mavtool detect's costs once per run, e.g. reading the camera_info first, which
decompresses the log's first chunk once more, weigh more in a short log).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mavtool.detect import D435I_DEPTH, R_B_C, DetectParams, detect_frame
from mavtool.detect.detector import detect_frames
from mavtool.detect.udepth import udepth_map
from mavtool.geometry import se3
from mavtool.track import Tracker


def steady_heap() -> bool:
    """Keep freed memory in the process (glibc: no trimming, no fresh mmap for large blocks).

    A log reader allocates a few MB per chunk; by default glibc returns such blocks to the
    kernel and every new one is page-faulted in again, so the time of merely streaming a log
    depends on what the process did before (in a fresh process ~40 % of it is page faults,
    after the log was synthesised almost none). With the heap kept, neither side of a ratio
    pays that and the ratios repeat. Returns False where this is not glibc.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        return bool(libc.mallopt(m_trim_threshold, 1 << 30) and libc.mallopt(m_mmap_threshold, 32 << 20))
    except (OSError, AttributeError):
        return False


def best_time(fn: Callable[[], object], repeat: int = 7, number: int = 50) -> float:
    """Best of ``repeat`` batches of the mean time of ``number`` calls, seconds."""
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return float(best)


def scene_frame(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 424x240 16UC1 frame: floor, back wall at 4.6 m, two boxes, D435i-like noise and holes."""
    cam = D435I_DEPTH
    rng = np.random.default_rng(seed)
    h_cam = 1.2
    v = np.arange(cam.height)[:, None] - cam.cy + np.zeros((1, cam.width))
    u = np.arange(cam.width)[None, :] - cam.cx + np.zeros((cam.height, 1))
    with np.errstate(divide="ignore"):
        z = np.where(v > 0, h_cam * cam.fy / v, np.inf)
    z = np.minimum(z, 4.6)
    for zf, y0, y1, top in ((2.0, -0.5, 0.3, 1.5), (3.4, 0.6, 1.4, 1.8)):
        cols = (-(u * zf / cam.fx) >= y0) & (-(u * zf / cam.fx) <= y1)
        rows = (h_cam - v * zf / cam.fy >= 0.0) & (h_cam - v * zf / cam.fy <= top)
        z = np.where(cols & rows & (zf < z), zf, z)
    z = z + rng.normal(size=z.shape) * z**2 * 0.08 / (cam.fx * 0.05)
    mm = np.clip(np.round(z * 1000), 0, 65535).astype(np.uint16)
    mm[rng.random(mm.shape) < 0.03] = 0
    T_W_C = se3(R_B_C, np.array([0.0, 0.0, h_cam]))
    return mm, T_W_C


def bench_frame() -> None:
    frame, T_W_C = scene_frame()
    par = DetectParams()
    cam = D435I_DEPTH
    t_read = best_time(lambda: frame.astype(np.float32), number=200)
    t_det = best_time(lambda: detect_frame(frame, cam, par, T_W_C))
    t_umap = best_time(lambda: udepth_map(frame, par))
    edges = np.arange(par.n_bins + 1) * par.bin_size
    metres = frame.astype(np.float64) / 1000.0

    def column_loop() -> list[np.ndarray]:
        return [np.histogram(metres[:, c], bins=edges)[0] for c in range(frame.shape[1])]

    batch = [scene_frame(seed) for seed in range(32)]
    depths, poses = [d for d, _ in batch], [T for _, T in batch]
    t_read32 = best_time(lambda: [d.astype(np.float32) for d in depths], number=20)
    t_batch = best_time(lambda: detect_frames(depths, cam, par, poses), number=5)
    t_umap32 = best_time(lambda: [udepth_map(d, par) for d in depths], number=5)
    t_loop = best_time(column_loop, repeat=3, number=3)
    literal = DetectParams(poi_window=0.0, column_depths=False, occluded_depth_sigma=0.0)
    t_lit = best_time(lambda: detect_frame(frame, cam, literal, T_W_C))
    # the read again after the rest: a 10 us copy into a fresh 400 kB array sometimes times at
    # twice that for a while (where the allocator puts it); the best of both is the read
    t_read = min(t_read, best_time(lambda: frame.astype(np.float32), number=200))
    n = len(detect_frame(frame, cam, par, T_W_C).cubes)
    print(f"1. one 424x240 frame ({n} cubes): frame.astype(np.float32) {t_read * 1e6:.1f} us")
    print(f"   detection, U-map to world cubes: {t_det * 1e3:.3f} ms = {t_det / t_read:.1f}x the read (goal <= 50x)")
    print(f"   per frame in a batch of 32 frames (detect_frames): {t_batch / 32 * 1e3:.3f} ms = "
          f"{t_batch / t_read32:.1f}x the 32 reads ({t_read32 / 32 * 1e6:.1f} us each) = "
          f"{t_batch / 32 / t_read:.1f}x the one read; their U-depth maps alone "
          f"{t_umap32 / t_read32:.1f}x the 32 reads")
    print(f"   U-depth map alone (fused bincount): {t_umap / t_read:.1f}x; per-column np.histogram loop: "
          f"{t_loop / t_read:.0f}x")
    print(f"   docs/methods.md §4 boxes literally (no range window, bin depths, no occlusion term): {t_lit * 1e3:.3f} ms "
          f"= {t_lit / t_read:.1f}x")


def bench_log(log: Path | None, seconds: float, rounds: int = 5) -> None:
    from mavtool.io.images import decode_image
    from mavtool.io.log import open_log
    from mavtool.perception.run import run_detection

    with tempfile.TemporaryDirectory() as tmp:
        if log is None:
            import dataclasses

            from mavtool.sim.generate import SynthOptions, synthesize
            from mavtool.sim.scenarios import get_scenario

            scene = get_scenario("static-obstacles")
            scene = dataclasses.replace(scene, rig=dataclasses.replace(scene.rig, ir_rate_hz=None))
            log = Path(tmp) / "bench.mcap"
            synthesize(scene, log, SynthOptions(duration_s=seconds, seed=0, depth_rate_hz=60.0, show_progress=False))

        def stream() -> int:
            n = 0
            with open_log(log) as lg:
                topic = lg.topics_by_role("depth")[0]
                for m in lg.messages([topic]):
                    decode_image(m.decode())
                    n += 1
            return n

        # the five measured in turn, best of `rounds` each: the process's state (its heap, the
        # page cache, the CPU clock) is then the same for the baseline and for the runs
        jobs: dict[str, Callable[[], object]] = {
            "stream": stream,
            "run": lambda: run_detection(log),
            "bare": lambda: run_detection(log, truth="none"),
            "thread": lambda: run_detection(log, prefetch="thread"),
            "one": lambda: run_detection(log, prefetch=False),
        }
        best = {name: np.inf for name in jobs}
        for job in jobs.values():  # warm-up
            job()
        for _ in range(rounds):
            for name, job in jobs.items():
                t0 = time.perf_counter()
                job()
                best[name] = min(best[name], time.perf_counter() - t0)
        t_stream, t_run, t_bare, t_one = best["stream"], best["run"], best["bare"], best["one"]
        t_thread = best["thread"]
        n = stream()
    print(f"2. {n} depth frames at 60 Hz: stream + decode {t_stream:.2f} s, mavtool detect {t_run:.2f} s "
          f"= {t_run / t_stream:.2f}x (goal <= 3x)")
    print(f"   without the evaluation (--truth none: no MarkerArray truth decoding): {t_bare:.2f} s "
          f"= {t_bare / t_stream:.2f}x")
    print(f"   with a reader thread instead of the process (run_detection(prefetch='thread')): {t_thread:.2f} s "
          f"= {t_thread / t_stream:.2f}x")
    print(f"   all in one thread (no reading ahead: run_detection(prefetch=False)): {t_one:.2f} s "
          f"= {t_one / t_stream:.2f}x")


def bench_tracker(n_tracks: int = 10, frames: int = 300) -> None:
    rng = np.random.default_rng(1)
    p0 = rng.uniform([1, -3, 0.9], [5, 3, 0.9], size=(n_tracks, 3))
    v = rng.uniform(-1.2, 1.2, size=(n_tracks, 3)) * [1, 1, 0]
    size = np.tile([0.6, 0.6, 1.8], (n_tracks, 1))
    cov = np.tile(0.05**2 * np.eye(3), (n_tracks, 1, 1))
    seq = [p0 + v * k / 60 + rng.normal(0, 0.03, p0.shape) for k in range(frames)]

    tr = Tracker()
    for k in range(5):
        tr.step(k / 60, seq[k], size, cov, cov)
    t0 = time.perf_counter()
    for k in range(5, frames):
        tr.step(k / 60, seq[k], size, cov, cov)
    per = (time.perf_counter() - t0) / (frames - 5)
    print(f"3. tracker with {len(tr)} tracks and {n_tracks} detections per frame: {per * 1e3:.3f} ms per frame")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, default=None, help="a 60 Hz log with a depth topic")
    ap.add_argument("--seconds", type=float, nargs="+", default=[4.0, 20.0],
                    help="lengths of the generated logs, s (one measurement each)")
    ap.add_argument("--default-heap", action="store_true",
                    help="leave glibc's heap trimming on (see steady_heap: the ratios then depend on the process's past)")
    args = ap.parse_args()
    if not args.default_heap:
        print(f"heap kept between allocations (glibc mallopt): {'yes' if steady_heap() else 'no (not glibc)'}")
    bench_frame()
    if args.log is not None:
        bench_log(args.log, 0.0)
    else:
        for seconds in args.seconds:
            bench_log(None, seconds)
    bench_tracker()


if __name__ == "__main__":
    main()
