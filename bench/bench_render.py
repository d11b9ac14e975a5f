"""Renderer speed: time per depth frame and per infrared frame, implied real-time factor.

Usage: python bench/bench_render.py [--frames N]

Runs on one core (OpenCV and BLAS limited to one thread) and measures the process's CPU
time (``time.process_time``), so other jobs on a shared machine do not inflate the
numbers; with one thread that is the time the work takes on one dedicated core. Uses the
camera poses and
primitives of the ``pedestrians`` and ``vio-lab`` scenarios, sampled uniformly over each
scenario, and prints for each:

- depth frame: ``render`` + ``depth_from_render`` (range, grazing, stereo occlusion band
  by shadow rays, noise, mm quantisation);
- infrared frame: ``render`` + ``shade_infrared`` (texture, light, exposure noise);
- shade only: ``shade_infrared`` on an existing render (infra1 at a depth stamp);
- real-time factor (log seconds per wall second) of the rendering alone for 60 Hz depth
  + 15 Hz stereo, both with separate renders for every image
  (``1 / (60 t_depth + 30 t_ir)``) and with infra1 sharing the depth render as the
  generator does (``1 / (60 t_depth + 15 t_shade + 15 t_ir)``). Goal: >= 1, with headroom
  for IMU, mocap and writing.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import time

import numpy as np


def _poses_and_prims(name: str, n: int):
    from mavtool.sim.scenarios import get_scenario

    scene = get_scenario(name)
    T_I_C = scene.rig.T_I_C
    ts = np.linspace(0.0, scene.duration_s * 0.999, n)
    T_W_C = scene.mav.state(ts).T_W_X @ T_I_C
    return [(T_W_C[k], scene.primitives_at(float(t))) for k, t in enumerate(ts)]


def bench(name: str, n: int) -> dict[str, float]:
    from mavtool.camera import T_C1_C2, PinholeCamera
    from mavtool.sim.depth_sensor import depth_from_render
    from mavtool.sim.render import render, shade_infrared

    cam = PinholeCamera.d435i_infra1()
    frames = _poses_and_prims(name, n)
    rng = np.random.default_rng(0)
    # warm-up: caches (ray grids, texture mip atlas), lazy imports
    T0, p0 = frames[0]
    shade_infrared(render(p0, T0, cam), p0, T0, cam, rng)
    depth_from_render(render(p0, T0, cam), p0, T0, cam, rng)

    t0 = time.process_time()
    for T, prims in frames:
        depth_from_render(render(prims, T, cam), prims, T, cam, rng)
    t_depth = (time.process_time() - t0) / n

    t0 = time.process_time()
    for T, prims in frames:
        T2 = T @ T_C1_C2
        shade_infrared(render(prims, T2, cam), prims, T2, cam, rng)
    t_ir = (time.process_time() - t0) / n

    rrs = [render(prims, T, cam) for T, prims in frames]
    t0 = time.process_time()
    for rr, (T, prims) in zip(rrs, frames, strict=True):
        shade_infrared(rr, prims, T, cam, rng)
    t_shade = (time.process_time() - t0) / n

    return {
        "depth_ms": 1e3 * t_depth,
        "ir_ms": 1e3 * t_ir,
        "shade_ms": 1e3 * t_shade,
        "rtf_separate": 1.0 / (60 * t_depth + 30 * t_ir),
        "rtf_shared": 1.0 / (60 * t_depth + 15 * t_shade + 15 * t_ir),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per measurement (default 60)")
    args = ap.parse_args()
    import cv2

    cv2.setNumThreads(1)
    from mavtool.table import render_table

    rows = []
    for name in ("pedestrians", "vio-lab"):
        r = bench(name, args.frames)
        rows.append(
            [
                name,
                f"{r['depth_ms']:.2f}",
                f"{r['ir_ms']:.2f}",
                f"{r['shade_ms']:.2f}",
                f"{r['rtf_separate']:.2f}",
                f"{r['rtf_shared']:.2f}",
            ]
        )
    header = ["scenario", "depth frame ms", "IR frame ms", "shade only ms", "RTF separate", "RTF shared"]
    print(render_table(header, rows, "renderer, one core, 424x240, 60 Hz depth + 15 Hz stereo"))


if __name__ == "__main__":
    main()
