"""Stereo image pairs of a log or a EuRoC folder, matched by stamp and decoded lazily.

A pair is a left and a right image with exactly equal header stamps (int ns; realsense-ros
stamps both imagers of a frame alike, EuRoC lists both cameras at the same stamps); the
images of either side without a partner are dropped and counted. :meth:`StereoStream.pairs`
reads the images again when iterated, decodes them in a read-ahead thread
(:func:`mavtool.io.prefetch.prefetched`), checks each against the calibration's image size
and for one 8-bit channel (mono8), and yields them in stamp order: never all images at once.

Stamps: camera clock, float64 seconds (``sec + nanosec 1e-9``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Generator, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.euroc import EurocFolder
from mavtool.io.images import decode_image
from mavtool.io.log import Log, open_log
from mavtool.io.prefetch import prefetched
from mavtool.io.stamps import ns_to_s, stamp_ns
from mavtool.vio.calibration import StereoCalibration

Pair = tuple[float, NDArray[np.uint8], NDArray[np.uint8]]
#: expected (width, height) of the left and right images and the calibration's source, or None
Expect = tuple[tuple[int, int], tuple[int, int], str] | None
PairReader = Callable[[int, Expect], Iterator[Pair]]
#: messages decoded ahead of the consumer (a 424x240 mono8 image: 0.1 MB; 752x480: 0.36 MB)
AHEAD = 16
MONO8 = ("mono8", "8UC1")
T = TypeVar("T")


@contextmanager
def closing_iter(it: Iterator[T]) -> Generator[Iterator[T], None, None]:
    """``it``, closed on leaving the block when it is a generator (a log's message stream, a read-ahead)."""
    try:
        yield it
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()


def first_of(it: Iterator[T]) -> T | None:
    """The first item of ``it`` (None when empty), ``it`` closed."""
    with closing_iter(it) as items:
        return next(items, None)


@dataclass(frozen=True)
class StereoStream:
    """The matched stereo pairs of one input.

    ``stamps`` (N,) s camera clock, increasing; ``dropped_unpaired``: images without a
    partner of equal stamp; ``left_topic`` / ``right_topic``: topics (EuRoC: camera folders).
    """

    path: str
    left_topic: str | None
    right_topic: str | None
    stamps: FloatArray
    reader: PairReader = field(repr=False, compare=False)
    dropped_unpaired: int = 0
    expect: Expect = None

    def __len__(self) -> int:
        return len(self.stamps)

    def pairs(self, start: int = 0) -> Iterator[Pair]:
        """(stamp s, left, right) mono8 (2-D uint8) from pair ``start`` on, in stamp order, decoded lazily.

        BadInput (naming the topic) when an image does not match the calibration (size, encoding)."""
        if not 0 <= start <= len(self.stamps):
            raise ValueError(f"start {start} is outside the {len(self.stamps)} pairs")
        return self.reader(start, self.expect)

    def checked_against(self, calib: StereoCalibration) -> StereoStream:
        """This stream with every image checked against ``calib``'s image sizes; its first pair read now."""
        expect = ((calib.left.camera.width, calib.left.camera.height),
                  (calib.right.camera.width, calib.right.camera.height), calib.source)
        out = dataclasses.replace(self, expect=expect)
        first_of(out.pairs())
        return out


def _against(source: str) -> str:
    return "camera_info" if source == "log" else f"the {source} calibration"


def check_image(img: np.ndarray, path: Any, topic: str | None, size: tuple[int, int] | None, source: str) -> NDArray[np.uint8]:
    """``img`` when it is one 8-bit channel of ``size`` (width, height); BadInput naming ``topic`` otherwise."""
    if img.ndim != 2 or img.dtype != np.uint8:
        shape = "x".join(str(n) for n in img.shape)
        raise BadInput(path, f"image is {shape} of {img.dtype}, not one 8-bit channel (mono8) as {_against(source)} "
                             "needs", topic)
    if size is not None and (img.shape[1], img.shape[0]) != size:
        raise BadInput(path, f"image is {img.shape[1]}x{img.shape[0]}, {_against(source)} says {size[0]}x{size[1]}", topic)
    return img


def decode_mono8(msg: Any, path: Any, topic: str, size: tuple[int, int] | None, source: str) -> NDArray[np.uint8]:
    """Pixels of a decoded Image / CompressedImage, checked (:func:`check_image`; raw images: mono8 encoding)."""
    enc = getattr(msg, "encoding", None)
    if enc is not None and str(enc) not in MONO8:
        raise BadInput(path, f"image encoding {str(enc)!r} does not match {_against(source)} (mono8 expected)", topic)
    return check_image(decode_image(msg, path=path, topic=topic), path, topic, size, source)


def _stamp(msg: Any, path: Any, topic: str) -> int:
    try:
        return stamp_ns(msg.header)
    except (AttributeError, BadInput) as exc:
        raise BadInput(path, f"message without a usable header stamp ({exc})", topic) from exc


def _increasing(path: Any, topic: str, t: NDArray[np.int64]) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "go backwards" if t[i] < t[i - 1] else "repeat"
        raise BadInput(path, f"image header stamps {what} at image {i} ({ns_to_s(t[i - 1]):.9f} -> {ns_to_s(t[i]):.9f} s)",
                       topic)


def _log_reader(path: Path, left: str, right: str, stamps_ns: NDArray[np.int64], from_ns: NDArray[np.int64]) -> PairReader:
    stamps_s = np.asarray(ns_to_s(stamps_ns), dtype=np.float64)
    index = {int(s): k for k, s in enumerate(stamps_ns.tolist())}

    def read(start: int, expect: Expect) -> Iterator[Pair]:
        if start >= len(stamps_ns):
            return
        sizes = (expect[0], expect[1]) if expect else (None, None)
        source = expect[2] if expect else ""

        def decode(m: Any) -> tuple[int, int, NDArray[np.uint8] | None]:
            msg = m.decode()
            side = 0 if m.topic == left else 1
            k = index.get(_stamp(msg, path, m.topic), -1)
            if k < start:
                return side, k, None
            return side, k, decode_mono8(msg, path, m.topic, sizes[side], source)

        pending: dict[int, list[NDArray[np.uint8] | None]] = {}
        k = start
        with open_log(path) as log, closing_iter(prefetched(log.messages([left, right], start_ns=int(from_ns[start])),
                                                       decode, AHEAD)) as items:
            for side, j, img in items:
                if img is None:
                    continue
                pending.setdefault(j, [None, None])[side] = img
                while k in pending and pending[k][0] is not None and pending[k][1] is not None:
                    a, b = pending.pop(k)
                    assert a is not None and b is not None
                    yield float(stamps_s[k]), a, b
                    k += 1
        if k < len(stamps_ns):
            raise BadInput(path, f"the stereo pair at {stamps_s[k]:.9f} s was not found again (the log changed?)", left)

    return read


def scan_log(log: Log, left: str, right: str, also: Mapping[str, Callable[[Any], None]] | None = None
             ) -> StereoStream:
    """One pass over the image topics: the stream of their matched pairs. The messages of the
    topics of ``also`` (those in the log; as stored, :class:`mavtool.io.log_base.Message`) go to
    their callbacks in the same pass, so the log is read once."""
    path = log.path
    t: dict[str, list[int]] = {left: [], right: []}
    log_t: dict[str, list[int]] = {left: [], right: []}
    extra = {k: f for k, f in (also or {}).items() if k in log.topics and k not in (left, right)}
    for m in log.messages([left, right, *extra]):
        if m.topic in extra:
            extra[m.topic](m)
            continue
        msg = m.decode()
        t[m.topic].append(_stamp(msg, path, m.topic))
        log_t[m.topic].append(m.log_time_ns)
    tl, tr = (np.array(t[x], dtype=np.int64) for x in (left, right))
    for topic, arr in ((left, tl), (right, tr)):
        _increasing(path, topic, arr)
    common, ia, ib = np.intersect1d(tl, tr, assume_unique=True, return_indices=True)
    if common.size == 0:
        raise BadInput(path, f"no stereo pair: no left ({left}) and right ({right}) images share a header stamp "
                             f"({tl.size} left, {tr.size} right images)", hint="give {left_topic} and {right_topic}")
    first = np.minimum(np.array(log_t[left], dtype=np.int64)[ia], np.array(log_t[right], dtype=np.int64)[ib])
    from_ns = np.minimum.accumulate(first[::-1])[::-1]
    stream = StereoStream(str(path), left, right, np.asarray(ns_to_s(common), dtype=np.float64),
                          _log_reader(Path(path), left, right, common, from_ns), int(tl.size + tr.size - 2 * common.size))
    return stream


def euroc_stream(folder: EurocFolder, left: str, right: str) -> StereoStream:
    """The pairs of a EuRoC folder's cameras ``left`` and ``right`` (PNG files read when iterated)."""
    common, ia, ib = folder.stereo_pairs(left, right)
    a, b = folder.cameras[left], folder.cameras[right]
    if common.size == 0:
        raise BadInput(folder.path, f"no stereo pair: no {left} and {right} images share a stamp",
                       hint="give {left_topic} and {right_topic}")
    files = [(a.files[i], b.files[j]) for i, j in zip(ia.tolist(), ib.tolist(), strict=True)]
    stamps_s = np.asarray(ns_to_s(common), dtype=np.float64)

    def read(start: int, expect: Expect) -> Iterator[Pair]:
        import cv2

        sizes = (expect[0], expect[1]) if expect else (None, None)
        source = expect[2] if expect else ""

        def load(k: int) -> Pair:
            imgs = []
            for side, f in enumerate(files[k]):
                img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
                if img is None:
                    raise BadInput(f, "image does not decode (not a PNG or damaged)")
                imgs.append(check_image(img, f, None, sizes[side], source))
            return float(stamps_s[k]), imgs[0], imgs[1]

        with closing_iter(prefetched(range(start, len(files)), load, AHEAD)) as items:
            yield from items

    return StereoStream(str(folder.path), left, right, stamps_s, read, int(a.t_ns.size + b.t_ns.size - 2 * common.size))
