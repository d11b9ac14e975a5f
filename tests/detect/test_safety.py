"""Detection on bad parameters and resources (issue 14): DetectParams checked where built, sizes
bounded by the machine and by the camera's range, wide windows without blow-ups, and a forked
reader that stops quietly on SIGINT / SIGTERM."""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from mavtool.detect import D435I_DEPTH, detect_frame
from mavtool.detect.budget import check_memory, estimate_memory
from mavtool.detect.params import MAX_BINS, MAX_DEPTH_M, DetectParams
from mavtool.errors import ParamError
from mavtool.perception.params import ObstacleParams

REPO = Path(__file__).resolve().parents[2]
CAM = D435I_DEPTH


def box_frame(depth_mm: int = 2020) -> np.ndarray:
    img = np.zeros((240, 424), np.uint16)
    img[60:200, 150:250] = depth_mm
    return img


def level_camera() -> np.ndarray:
    """T_W_C of a level camera at 1 m looking along +x (optical z = world x)."""
    from mavtool.camera import R_B_C

    T = np.eye(4)
    T[:3, :3] = R_B_C
    T[2, 3] = 1.0
    return T


# -- the fields --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("bin_size", 0.0, "must be > 0"),  # was ZeroDivisionError
        ("bin_size", -0.05, "must be > 0"),
        ("max_depth", 0.0, f"must be in (0, {MAX_DEPTH_M}]"),
        ("max_depth", 1e6, f"must be in (0, {MAX_DEPTH_M}]"),  # was out of memory
        ("max_depth", float("inf"), "must be a finite number"),
        ("min_depth", -0.1, "must be >= 0"),
        ("depth_scale", 0.0, "must be in [1e-06, 0.01]"),
        ("depth_scale", 1.0, "must be in [1e-06, 0.01]"),
        ("t_h", -0.3, "must be > 0"),  # negative thresholds were accepted
        ("t_h", 0.0, "must be > 0"),
        ("t_w", -0.2, "must be > 0"),
        ("segment_gap", -1, "must be >= 0"),
        ("cluster_bin_gap", 0, "must be >= 1"),
        ("row_min_fraction", 1.5, "must be in [0, 1]"),
        ("row_gap", -3, "must be >= 0"),
        ("floor_z", float("nan"), "must be a finite number"),
        ("floor_margin", -0.05, "must be >= 0"),
        ("length_model", "bogus", "must be one of 'spec', 'width'"),
        ("sigma_p0", 0.0, "must be in [0.001, 100.0]"),  # the floor of the measurement covariance
        ("sigma_s0", 0.0005, "must be in [0.001, 100.0]"),
        ("disparity_sigma_px", -0.08, "must be >= 0"),
        ("baseline", 0.0, "must be > 0"),
        ("centre_sigma", -0.05, "must be in [0, 100.0]"),
        ("sigma_mav", -0.01, "must be in [0, 100.0]"),
        ("edge_sigma", -1.0, "must be in [0, 100.0]"),
        ("edge_sigma", 1e6, "must be in [0, 100.0]"),
        ("poi_window", -0.5, "must be >= 0"),
        ("occluded_depth_sigma", -0.5, "must be in [0, 100.0]"),
        ("centroid_window", -3.0, "must be >= 0"),
        ("remove_floor", 1, "must be true or false"),
        ("segment_gap", 2.5, "must be a whole number"),
        ("t_h", "0.3", "must be a number"),
    ],
)
def test_bad_values_are_refused(field: str, value: object, rule: str) -> None:
    with pytest.raises(ParamError) as err:
        DetectParams(**{field: value})  # type: ignore[arg-type]
    assert err.value.key == field and rule in err.value.allowed, err.value
    with pytest.raises(ParamError) as err:
        ObstacleParams.from_dict({"detect": {field: value}}, "p.yaml")
    assert err.value.key == f"detect.{field}" and err.value.source == "p.yaml"


def test_min_depth_below_max_depth() -> None:
    with pytest.raises(ParamError, match=r"max_depth = 5\.0: must be > min_depth \(5\.0\)"):
        DetectParams(min_depth=5.0)
    with pytest.raises(ParamError, match=r"max_depth = 0\.5: must be > min_depth \(1\.0\)"):
        DetectParams(max_depth=0.5, min_depth=1.0)
    DetectParams(max_depth=0.5, min_depth=0.0, bin_size=0.05)  # bins 1..9 are valid


def test_at_most_16_bit_bins() -> None:
    """Bins are uint16 with the discard bin n_bins: n_bins <= 65535. At bin_size = 5 m / 65535
    exactly, the map has 65535 bins and a pixel at 2.5 m lands in bin floor(2.5 / b) = 32767."""
    b = 5.0 / MAX_BINS
    par = DetectParams(bin_size=b)
    assert par.n_bins == MAX_BINS
    with pytest.raises(ParamError, match=r"bin_size .*must be >= max_depth / 65535 .*16 bits"):
        DetectParams(bin_size=b * 0.999)
    from mavtool.detect.udepth import udepth_map

    img = np.zeros((3, 4), np.float32)
    img[1, 2] = 2.5
    ud = udepth_map(img, par)  # a narrow image: 65535 bins x 4 columns
    assert ud.counts.shape == (MAX_BINS, 4) and ud.n_valid == 1
    assert ud.counts[int(np.floor(2.5 * MAX_BINS / 5.0)), 2] == 1 == ud.counts.sum()


def test_at_least_one_depth_bin() -> None:
    """bin 0 holds the pixels without depth and bins below min_depth / b are invalid: a bin as
    wide as the range leaves no bin to detect in."""
    with pytest.raises(ParamError, match="at least one depth bin"):
        DetectParams(bin_size=5.0)  # n_bins = 1: only bin 0
    with pytest.raises(ParamError, match="at least one depth bin"):
        DetectParams(bin_size=0.5, max_depth=5.2, min_depth=5.1)  # bins 0..9, the first valid would be 10
    assert DetectParams(bin_size=0.5, min_depth=4.8).n_bins == 10  # bin 9 (4.5-5 m) is valid


def test_cluster_gap_within_the_map() -> None:
    with pytest.raises(ParamError, match=r"cluster_bin_gap = 101: must be <= the number of depth bins \(100\)"):
        DetectParams(cluster_bin_gap=101)
    assert DetectParams(cluster_bin_gap=100).cluster_bin_gap == 100


def test_admitted_extremes_detect_the_box() -> None:
    """Values at the edges of what is allowed still detect the face at 2.02 m: x_W = 2.05 m
    (the far edge of its bin 40, 5 cm bins), y_W = 0 +- one column's width at 2 m."""
    T = level_camera()
    for change in ({}, {"min_depth": 0.0}, {"poi_window": 0.0, "column_depths": False}, {"edge_sigma": 0.0},
                   {"disparity_sigma_px": 0.0}, {"sigma_mav": 0.0, "centre_sigma": 0.0}, {"row_min_fraction": 1.0},
                   {"max_depth": MAX_DEPTH_M}, {"cluster_bin_gap": 100}, {"sigma_p0": 0.001, "sigma_s0": 0.001},
                   {"edge_sigma": 100.0, "occluded_depth_sigma": 100.0, "centre_sigma": 100.0}):
        par = dataclasses.replace(DetectParams(), **change)
        det = detect_frame(box_frame(), CAM, par, T)
        assert len(det.cubes) == 1, change
        assert np.isclose(det.cubes.p_W[0, 0], 2.05, atol=0.051), (change, det.cubes.p_W)
        assert abs(det.cubes.p_W[0, 1] - (CAM.cx - 199.5) * 2.02 / CAM.fx) < 0.05, (change, det.cubes.p_W)
        assert np.all(np.linalg.eigvalsh(det.cubes.cov_p_W) > 0), change  # the tracker factorises these


# -- wide windows ------------------------------------------------------------------------------
def test_wide_windows_are_cumulative_sums_of_the_same_integers() -> None:
    """Windowed counts over bins k - r_k .. k + r_k (clipped to the map), by brute force, equal
    both ways of :func:`windowed_counts` (slices for narrow windows, cumulative sums for wide)."""
    from mavtool.detect.range_window import WIDE_WINDOW, _windowed_cumsum, windowed_counts

    rng = np.random.default_rng(3)
    for dtype in (np.int32, np.int64):
        counts: NDArray[np.integer] = rng.integers(0, 30, size=(2, 40, 7)).astype(dtype)
        for r_max in (1, WIDE_WINDOW, WIDE_WINDOW + 1, 39, 40):
            radius = np.sort(rng.integers(0, r_max + 1, size=40)).astype(np.int64)
            radius[-1] = r_max
            ref = np.stack([counts[:, max(0, k - r):k + r + 1, :].sum(axis=1) for k, r in enumerate(radius)], axis=1)
            got = windowed_counts(counts, radius)
            assert got.dtype == dtype and np.array_equal(got, ref), (dtype, r_max)
            assert np.array_equal(_windowed_cumsum(counts, radius, dtype), ref)


def test_window_radius_stops_at_the_map() -> None:
    from mavtool.detect.range_window import window_radius

    assert window_radius(CAM.fx, DetectParams(poi_window=1e300)).max() == 100  # not an int64 overflow
    # unchanged below the map's size: at the last bin centre, 4.975 m, sigma_q = 4.975^2 0.08 / (fx 0.05)
    sigma_q = 4.975**2 * 0.08 / (CAM.fx * 0.05)
    assert window_radius(CAM.fx, DetectParams(poi_window=0.5))[-1] == int(0.5 * sigma_q / 0.05) == 1


def test_windows_wider_than_the_map_run() -> None:
    """A window of 1e300 sigma covers the whole map (every column's counts summed): no obstacle
    stands out, and the run ends quickly without an overflow or a huge allocation."""
    det = detect_frame(box_frame(), CAM, DetectParams(poi_window=1e300, centroid_window=1e300), level_camera())
    assert not det.empty and det.n_valid == 140 * 100


def test_centroids_in_chunks_are_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    import mavtool.detect.range_window as rw

    T = level_camera()
    frames = [box_frame(2020), box_frame(3000), box_frame(3530)]  # window radius 0, 1, 1
    par = DetectParams(poi_window=1.0, centroid_window=3.0)
    whole = [detect_frame(f, CAM, par, T).cubes for f in frames]
    monkeypatch.setattr(rw, "CENTROID_CELLS", 64)  # 7 columns per chunk at m = 4 (window of 9 bins)
    chunked = [detect_frame(f, CAM, par, T).cubes for f in frames]
    for a, b in zip(whole, chunked, strict=True):
        assert len(a) == len(b) == 1
        assert np.array_equal(a.p_W, b.p_W) and np.array_equal(a.size, b.size) and np.array_equal(a.d_near, b.d_near)


# -- memory --------------------------------------------------------------------------------------
def test_memory_check_names_the_parameter() -> None:
    par = DetectParams(bin_size=0.0001, max_depth=6.0)  # 60000 bins
    with pytest.raises(ParamError) as err:
        check_memory(par, CAM, frames_held=248, batch_frames=32, available=16 << 30)
    e = err.value
    assert e.key == "detect.bin_size" and e.value == 0.0001
    assert "60000 depth bins" in e.allowed and "424 image columns" in e.allowed and "17.2 GB available" in e.allowed
    # 60000 bins: a U-map of 8 bytes x 60001 x 424 = 204 MB, 248 of them: 50 GB
    assert estimate_memory(par, CAM, 248, 32).total > 248 * 8 * 60001 * 424
    check_memory(DetectParams(), CAM, frames_held=248, batch_frames=32, available=1 << 30)  # defaults: 1 GB is enough


# -- the forked reader and signals ----------------------------------------------------------------
def test_the_parent_signal_mask_is_restored() -> None:
    """SIGINT and SIGTERM are blocked only while the child is forked: a consumer left with them
    blocked would never see Ctrl-C."""
    from mavtool.io.forkread import fork_available, forked

    if not fork_available():
        pytest.skip("needs fork")
    before = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    gen = forked(lambda: range(5), lambda k: k * 2, n_slots=2, slot_bytes=1 << 16)
    assert next(gen) == 0
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == before
    assert list(gen) == [2, 4, 6, 8]
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == before


CONSUMER = textwrap.dedent("""
    import sys, time
    from mavtool import interrupt
    from mavtool.io.forkread import forked

    interrupt.install()  # as the command line does: the child inherits these handlers

    def slow(k):
        time.sleep(0.01)
        return k

    try:
        for k in forked(lambda: iter(range(10**9)), slow, n_slots=2, slot_bytes=1 << 16):
            if k == 3:
                import multiprocessing
                print(multiprocessing.active_children()[0].pid, flush=True)
    except KeyboardInterrupt as exc:  # Terminated is one
        print(type(exc).__name__, flush=True)
        sys.exit(0)
""")


def caught_signals(pid: int) -> set[int]:
    """The signals process ``pid`` has handlers for (SigCgt of /proc/PID/status)."""
    line = next(ln for ln in Path(f"/proc/{pid}/status").read_text().splitlines() if ln.startswith("SigCgt:"))
    mask = int(line.split()[1], 16)
    return {n for n in range(1, 65) if mask >> (n - 1) & 1}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs fork")
@pytest.mark.parametrize(("signum", "raised"), [(signal.SIGINT, "KeyboardInterrupt"), (signal.SIGTERM, "Terminated")])
def test_a_signal_to_the_reader_alone_stops_the_consumer_quietly(tmp_path: Path, signum: int, raised: str) -> None:
    """The child dies of the signal without a traceback of its own; the consumer raises the
    matching interruption (exit 130 / 143 in the command line) and leaves no process behind."""
    script = tmp_path / "consumer.py"
    script.write_text(CONSUMER)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO)
    assert proc.stdout is not None
    child = int(proc.stdout.readline())
    import os

    # the kernel's view: the consumer catches SIGINT and SIGTERM (Python handlers), the child
    # does not (default actions: it ends without running any Python code)
    assert caught_signals(proc.pid) >= {signal.SIGINT, signal.SIGTERM}
    assert not caught_signals(child) & {signal.SIGINT, signal.SIGTERM}
    os.kill(child, signum)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out.strip() == raised and err == "", (out, err)
    assert not Path(f"/proc/{child}").exists() or "State:\tZ" in Path(f"/proc/{child}/status").read_text()


def test_wide_cluster_gaps_paint_the_same_map_without_the_gap_factor() -> None:
    """Segments grown by gap - 1 rows painted cell by cell (gap x their length: 20 GB for 5000
    bins of segments at gap 50) and as rectangles of a difference array (the map's size) give
    the same compact map."""
    import mavtool.detect.segments as sm

    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(60):
        shape = (int(rng.integers(3, 40)), int(rng.integers(5, 80)))
        poi = rng.random(shape) < rng.uniform(0.05, 0.9)
        seg = sm.poi_runs(poi, DetectParams())
        if len(seg) == 0:
            continue
        for gap in (1, 2, 3, 7, 50):
            rows, got = sm.compact_rows(seg, gap, shape)
            grown = (seg.row[None, :] + np.arange(gap)[:, None]).ravel()
            inside = grown < shape[0]
            cells = sm.Segments(rows[grown[inside]], np.tile(seg.start, gap)[inside], np.tile(seg.end, gap)[inside])
            ref = sm.segment_mask(cells, (int(rows[-1]) + 1, shape[1]))
            assert np.array_equal(got, ref), (shape, gap)
            assert np.array_equal(sm._grown_mask(seg, rows, gap, shape[0], ref.shape), ref)
            checked += 1
    assert checked > 100
