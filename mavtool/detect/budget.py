"""The memory a detection run needs, checked against the machine before anything is allocated.

The U-depth map of a frame has ``n_bins`` = max_depth / bin_size rows and one column per
image column, in int64 (:func:`mavtool.detect.udepth.udepth_map`). A run holds many frames'
maps at once: the frames waiting for a later pose (``MAX_PENDING_FRAMES``), the batch being
detected (``BATCH_FRAMES``, whose maps are also stacked and windowed in int32 with a stacked
POI map of ``n_bins + cluster_bin_gap`` rows per frame), and the frames read ahead (the
shared slots of the forked reader, or the queue of the reader thread). So the memory grows
with n_bins x width x (frames held), and a small ``bin_size`` or a large ``max_depth`` can
ask for more than the machine has: that is a usage error naming the parameter
(:func:`check_memory`), raised before the reader process is forked or a slot allocated.
"""

from __future__ import annotations

from dataclasses import dataclass

from mavtool.camera import PinholeCamera
from mavtool.detect.params import DetectParams

#: bytes of the batch's working arrays per depth bin, image column and frame (see MemoryEstimate)
BATCH_BYTES_PER_CELL = 24
#: bytes that do not grow with the U-depth map
FIXED_BYTES = 64 << 20


@dataclass(frozen=True)
class MemoryEstimate:
    """An upper estimate of a run's memory, bytes, and what it is made of.

    Attributes:
        per_frame: one frame held: its U-depth map (int64, n_bins + 1 rows), its pixel
            bins (uint16) and its pixels (at most 4 bytes each).
        frames_held: frames held at once at most (waiting, in the batch, read ahead).
        batch: the batch's working arrays: the stacked and windowed maps in int32, the stacked
            POI map, its runs, labels and gathers; measured (tracemalloc) at 16-21 bytes per
            bin, column and frame on frames full of POIs, taken as :data:`BATCH_BYTES_PER_CELL`.
        fixed: what does not grow with the map (:data:`FIXED_BYTES`: the reader's chunk
            buffers, decoded messages, the tracker).
    """

    per_frame: int
    frames_held: int
    batch: int
    fixed: int = 0

    @property
    def total(self) -> int:
        return self.per_frame * self.frames_held + self.batch + self.fixed


def estimate_memory(params: DetectParams, camera: PinholeCamera, frames_held: int, batch_frames: int) -> MemoryEstimate:
    """:class:`MemoryEstimate` of detecting with ``params`` in images of ``camera``'s size."""
    n, w, h = params.n_bins, camera.width, camera.height
    per_frame = 8 * (n + 1) * w + 2 * w * h + 4 * w * h
    period = n + max(1, params.cluster_bin_gap)  # rows per frame of the stacked maps
    batch = batch_frames * period * w * BATCH_BYTES_PER_CELL
    return MemoryEstimate(per_frame, frames_held, batch, FIXED_BYTES)


def check_memory(
    params: DetectParams, camera: PinholeCamera, frames_held: int, batch_frames: int, available: int | None = None,
) -> MemoryEstimate:
    """The estimate, or a ParamError on ``detect.bin_size`` (exit code 2) when it does not fit in
    the memory available (:func:`mavtool.resources.require_memory`)."""
    from mavtool.resources import require_memory

    est = estimate_memory(params, camera, frames_held, batch_frames)
    what = (f"{params.n_bins} depth bins (detect.max_depth {params.max_depth:g} m / detect.bin_size "
            f"{params.bin_size:g} m) x {camera.width} image columns in the U-depth maps of up to "
            f"{frames_held} frames held at once (raise detect.bin_size or lower detect.max_depth)")
    require_memory(est.total, "detect.bin_size", params.bin_size, what, available)
    return est
