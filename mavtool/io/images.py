"""Decoding ROS images: sensor_msgs Image and CompressedImage (jpeg, png, compressedDepth).

Raw encodings: mono8 / 8UC1, mono16 / 16UC1, 32FC1, rgb8, bgr8, rgba8, bgra8 (also 8UC3 /
8UC4), with the big-endian flag and row padding (``step``). Arrays come back as
(height, width) for one channel and (height, width, channels) otherwise, in the
encoding's own channel order. Compressed colour images come back in the order of the
original encoding named in ``format`` ('rgb8; jpeg compressed bgr8' -> RGB); a bare
'jpeg' / 'png' format gives OpenCV's BGR.

Depth (D435i): 16UC1 in millimetres with 0 = no data, or 32FC1 in metres with 0, NaN or
inf = no data; :func:`depth_to_metres` turns either into float32 metres with NaN for
invalid pixels. compressedDepth payloads are the 12-byte ROS header (int32 format,
float32 depthQuantA, float32 depthQuantB, little-endian) followed by a PNG: 16UC1 as is,
32FC1 as inverse depth quantised ``q = A / d + B`` (0 = invalid), decoded as
``d = A / (q - B)``. Encoding: :mod:`mavtool.io.image_encode`.

Compressed payloads must be PNG or JPEG. Their structure is checked before OpenCV sees them
(chunk and segment lengths against the payload size, PNG CRCs, the end chunk / marker), and
the image size their header declares against what the payload can hold (a deflate byte
inflates to at most ``DEFLATE_MAX_RATIO`` bytes, a Huffman-coded JPEG byte holds at most
``JPEG_MAX_PIXELS_PER_BYTE`` pixels): a lying header is refused instead of allocating
gigabytes. What libpng / libjpeg print about a payload is kept off the terminal; when the
decode fails it becomes part of the error message.

Length: every decoder shares the size and bomb checks above; encoding is in image_encode.
"""

from __future__ import annotations

import os
import struct
import sys
import threading
import zlib
from typing import Any

import numpy as np

from mavtool.errors import BadInput

#: encoding -> (numpy dtype char, channels)
ENCODINGS: dict[str, tuple[str, int]] = {
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "mono16": ("u2", 1),
    "16UC1": ("u2", 1),
    "32FC1": ("f4", 1),
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "8UC3": ("u1", 3),
    "rgba8": ("u1", 4),
    "bgra8": ("u1", 4),
    "8UC4": ("u1", 4),
}
DEPTH_MM_ENCODINGS = frozenset({"16UC1", "mono16"})
DEPTH_M_ENCODINGS = frozenset({"32FC1"})
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: defaults of compressed_depth_image_transport for 32FC1 (metres)
DEPTH_MAX_M = 10.0
DEPTH_QUANTIZATION = 100.0
JPEG_MAGIC = b"\xff\xd8"
#: most bytes one byte of deflate data inflates to (RFC 1951: a 258-byte match costs at least 2 bits)
DEFLATE_MAX_RATIO = 1032
#: most pixels per byte of a Huffman-coded JPEG scan (at least one bit per 8x8 block: 512; twice that)
JPEG_MAX_PIXELS_PER_BYTE = 1024
#: most pixels of a compressed image (OpenCV's own limit, CV_IO_MAX_IMAGE_PIXELS)
MAX_IMAGE_PIXELS = 1 << 30
#: channels of the PNG colour types
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
_PNG_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
#: JPEG start-of-frame markers (not DHT 0xC4, JPG 0xC8, DAC 0xCC)
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def _bad(problem: str, path: Any = None, topic: str | None = None) -> BadInput:
    return BadInput(path, problem, topic)


def _bytes(data: Any) -> np.ndarray:
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8) if data.dtype != np.uint8 else data.reshape(-1)
    return np.frombuffer(bytes(data), dtype=np.uint8)


def decode_image(msg: Any, *, depth_scale_m: float | None = None, path: Any = None, topic: str | None = None) -> np.ndarray:
    """Pixels of a decoded sensor_msgs Image or CompressedImage message.

    Args:
        msg: decoded message (rosbags-style object with the ROS fields).
        depth_scale_m: when given, return depth in float32 metres with NaN for no data:
            integer depth (16UC1 / mono16) is multiplied by this scale (0.001 for mm),
            32FC1 is already metres. Other encodings raise BadInput.
        path, topic: named in the BadInput errors.

    Raises:
        BadInput: unknown encoding, size mismatch (data length vs height * step), empty image,
            a message without the fields of an image, a compressed payload that is not an
            intact PNG / JPEG or declares more pixels than it can hold, depth asked of a
            colour image.
    """
    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        img, encoding = decode_compressed(msg, path=path, topic=topic)
    else:
        img, encoding = _decode_raw(msg, path, topic), str(_field(msg, "encoding", path, topic))
    if depth_scale_m is None:
        return img
    return depth_to_metres(img, encoding, scale_m=depth_scale_m, path=path, topic=topic)


def decode_message_image(message: Any, *, path: Any = None, depth_scale_m: float | None = None) -> np.ndarray:
    """Pixels of a :class:`~mavtool.io.log.Message` holding an Image / CompressedImage; errors name its topic."""
    return decode_image(message.decode(), depth_scale_m=depth_scale_m, path=path, topic=message.topic)


def _field(msg: Any, name: str, path: Any, topic: str | None) -> Any:
    """``msg.name``; BadInput when the message lacks it (a message of another type)."""
    try:
        return getattr(msg, name)
    except AttributeError as exc:
        kind = getattr(msg, "__msgtype__", type(msg).__name__)
        raise _bad(f"not an image message: {kind} has no field {name!r}", path, topic) from exc


def _int_field(msg: Any, name: str, path: Any, topic: str | None) -> int:
    value = _field(msg, name, path, topic)
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise _bad(f"image field {name} is not a whole number ({value!r})", path, topic) from exc


def _data(msg: Any, path: Any, topic: str | None) -> np.ndarray:
    try:
        return _bytes(_field(msg, "data", path, topic))
    except (TypeError, ValueError) as exc:
        raise _bad(f"image data is not bytes ({exc})", path, topic) from exc


def _decode_raw(msg: Any, path: Any, topic: str | None) -> np.ndarray:
    enc = str(_field(msg, "encoding", path, topic))
    if enc not in ENCODINGS:
        raise _bad(f"unsupported image encoding {enc!r} (supported: {', '.join(ENCODINGS)})", path, topic)
    kind, ch = ENCODINGS[enc]
    h, w, step = (_int_field(msg, k, path, topic) for k in ("height", "width", "step"))
    if min(h, w, step) < 0:
        raise _bad(f"negative image size ({w}x{h}, step {step})", path, topic)
    data = _data(msg, path, topic)
    if h == 0 or w == 0 or data.size == 0:
        raise _bad(f"empty image ({w}x{h}, {data.size} bytes)", path, topic)
    bpp = np.dtype(kind).itemsize * ch
    if step < w * bpp:
        raise _bad(f"image step {step} is smaller than width * bytes per pixel ({w} * {bpp})", path, topic)
    if data.size != h * step:
        raise _bad(f"image size mismatch: {data.size} bytes of data, height * step = {h} * {step} = {h * step}", path, topic)
    dtype = np.dtype(kind).newbyteorder(">" if _field(msg, "is_bigendian", path, topic) else "<")
    rows = np.ascontiguousarray(data.reshape(h, step)[:, : w * bpp])  # drop the row padding
    img = rows.view(dtype).reshape((h, w, ch) if ch > 1 else (h, w))
    return img.astype(dtype.newbyteorder("="), copy=False)


def _png_size(raw: bytes, path: Any, topic: str | None) -> tuple[int, int]:
    """(width, height) of a whole, intact PNG: chunk lengths, CRCs, IHDR first, IEND last, the size it can hold."""
    n, pos, idat = len(raw), len(PNG_MAGIC), 0
    size: tuple[int, int] | None = None
    while True:
        if pos + 12 > n:
            raise _bad(f"truncated PNG: it ends at byte {n} before its IEND chunk", path, topic)
        length = int.from_bytes(raw[pos : pos + 4], "big")
        ctype = raw[pos + 4 : pos + 8]
        name = ctype.decode("latin-1")
        if length > n - pos - 12:
            raise _bad(f"truncated or corrupt PNG: chunk {name!r} at byte {pos} claims {length} bytes, "
                       f"{n - pos - 12} are left", path, topic)
        body = raw[pos + 8 : pos + 8 + length]
        if zlib.crc32(ctype + body) != int.from_bytes(raw[pos + 8 + length : pos + 12 + length], "big"):
            raise _bad(f"corrupt PNG: chunk {name!r} at byte {pos} fails its CRC", path, topic)
        if size is None:
            if ctype != b"IHDR" or length != 13:
                raise _bad(f"corrupt PNG: the first chunk is {name!r}, not IHDR", path, topic)
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            if depth not in _PNG_DEPTHS.get(colour, ()):
                raise _bad(f"corrupt PNG: bit depth {depth} with colour type {colour}", path, topic)
            if w == 0 or h == 0 or w >= 1 << 31 or h >= 1 << 31:
                raise _bad(f"corrupt PNG: image size {w}x{h}", path, topic)
            size = (w, h)
            row_bytes = (w * _PNG_CHANNELS[colour] * depth + 7) // 8
        elif ctype == b"IDAT":
            idat += length
        elif ctype == b"IEND":
            break
        pos += 12 + length
    w, h = size
    if w * h > MAX_IMAGE_PIXELS or h * row_bytes > DEFLATE_MAX_RATIO * idat + 1024:
        raise _bad(f"corrupt PNG: its header says {w}x{h} pixels, more than its {idat} bytes of image data "
                   "can hold", path, topic)
    return size


def _jpeg_size(raw: bytes, path: Any, topic: str | None) -> tuple[int, int]:
    """(width, height) of a JPEG: segment lengths up to the first scan, an end marker after it, the size it can hold."""
    n, pos = len(raw), 2
    size: tuple[int, int] | None = None
    arithmetic = False
    while True:
        if pos + 4 > n:
            raise _bad(f"truncated JPEG: it ends at byte {n} inside its headers", path, topic)
        if raw[pos] != 0xFF:
            raise _bad(f"corrupt JPEG: no marker at byte {pos}", path, topic)
        marker = raw[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:  # markers without a length
            pos += 2
            continue
        if marker == 0xD9:
            raise _bad("corrupt JPEG: end-of-image marker before any scan", path, topic)
        length = int.from_bytes(raw[pos + 2 : pos + 4], "big")
        if length < 2 or length > n - pos - 2:
            raise _bad(f"truncated or corrupt JPEG: segment 0xFF{marker:02X} at byte {pos} claims {length} bytes, "
                       f"{n - pos - 2} are left", path, topic)
        if marker in _JPEG_SOF:
            if length < 8:
                raise _bad(f"corrupt JPEG: frame header of {length} bytes", path, topic)
            h, w = struct.unpack(">HH", raw[pos + 5 : pos + 9])
            size, arithmetic = (w, h), marker >= 0xC9
        if marker == 0xDA:
            scan = pos + 2 + length
            break
        pos += 2 + length
    if size is None:
        raise _bad("corrupt JPEG: a scan before the frame header", path, topic)
    if raw.rfind(b"\xff\xd9") < scan:
        raise _bad("truncated JPEG: no end-of-image marker after its image data", path, topic)
    w, h = size
    if w == 0 or h == 0:
        raise _bad(f"corrupt or unsupported JPEG: image size {w}x{h}", path, topic)
    if w * h > MAX_IMAGE_PIXELS or (not arithmetic and w * h > JPEG_MAX_PIXELS_PER_BYTE * (n - scan) + 65536):
        raise _bad(f"corrupt JPEG: its header says {w}x{h} pixels, more than its {n - scan} bytes of image data "
                   "can hold", path, topic)
    return size


class _StderrCapture:
    """What C libraries write to file descriptor 2 while a block runs (libpng and libjpeg print there).

    One capture at a time in the process (a lock); the buffer is an in-memory file, renewed
    in a forked child.
    """

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self._fd: int | None = None
        if hasattr(os, "register_at_fork"):
            os.register_at_fork(after_in_child=self._forget)

    def _forget(self) -> None:
        self.lock = threading.Lock()
        self._fd = None

    def _buffer(self) -> int:
        if self._fd is None:
            if hasattr(os, "memfd_create"):
                self._fd = os.memfd_create("mavtool-stderr", os.MFD_CLOEXEC)
            else:
                import tempfile

                fd, name = tempfile.mkstemp(prefix="mavtool-stderr-")
                os.unlink(name)
                self._fd = fd
        return self._fd

    def run(self, fn: Any, *args: Any) -> tuple[Any, str]:
        """``fn(*args)`` and the text written to fd 2 meanwhile (not shown)."""
        with self.lock:
            try:
                sys.stderr.flush()
                buf = self._buffer()
                os.ftruncate(buf, 0)
                os.lseek(buf, 0, os.SEEK_SET)
                saved = os.dup(2)
            except (OSError, ValueError, AttributeError):  # no fd 2 to redirect: just run
                return fn(*args), ""
            try:
                os.dup2(buf, 2)
                result = fn(*args)
            finally:
                os.dup2(saved, 2)
                os.close(saved)
            size = os.lseek(buf, 0, os.SEEK_CUR)
            os.lseek(buf, 0, os.SEEK_SET)
            text = os.read(buf, min(size, 4096)).decode("utf-8", "replace") if size else ""
        return result, text


_STDERR = _StderrCapture()


def _quiet_imdecode(buf: np.ndarray, flags: int) -> tuple[np.ndarray | None, str]:
    import cv2

    log = cv2.utils.logging
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)
    try:
        return cv2.imdecode(buf, flags), ""
    finally:
        log.setLogLevel(level)


def _imdecode(buf: np.ndarray, flags: int, path: Any, topic: str | None) -> np.ndarray:
    """Decode a PNG or JPEG payload after checking its structure and declared size."""
    if buf.size == 0:
        raise _bad("empty compressed image", path, topic)
    raw = buf.tobytes()
    if raw.startswith(PNG_MAGIC):
        _png_size(raw, path, topic)
    elif raw.startswith(JPEG_MAGIC):
        _jpeg_size(raw, path, topic)
    else:
        raise _bad(f"compressed image data does not decode: neither PNG nor JPEG (it starts with {raw[:8]!r})",
                   path, topic)
    import cv2

    try:
        (img, _), said = _STDERR.run(_quiet_imdecode, np.frombuffer(raw, dtype=np.uint8), flags)
    except cv2.error as exc:
        text = " ".join(str(exc).split())[:200]
        raise _bad(f"compressed image data does not decode (corrupt jpeg/png; OpenCV: {text})", path, topic) from exc
    if img is None:
        lines = [ln.strip() for ln in said.splitlines() if ln.strip()]
        detail = f" ({'; '.join(lines)[:200]})" if lines else ""
        raise _bad(f"compressed image data does not decode (corrupt jpeg/png){detail}", path, topic)
    return img


#: channels of the decoded image -> the encoding OpenCV gives it
_DECODED_ENCODING = {(1, "u1"): "mono8", (1, "u2"): "mono16", (3, "u1"): "bgr8", (4, "u1"): "bgra8"}


def decode_compressed(msg: Any, *, path: Any = None, topic: str | None = None) -> tuple[np.ndarray, str]:
    """(pixels, encoding) of a CompressedImage: jpeg / png, or compressedDepth (16UC1 / 32FC1).

    The encoding is the original one named in ``format`` when the decoded pixels have its
    channels and depth, else the one OpenCV decoded (mono8, mono16, bgr8, bgra8).
    """
    import cv2

    fmt = str(_field(msg, "format", path, topic)).strip()
    data = _data(msg, path, topic)
    first = fmt.split(";")[0].strip()
    low = fmt.lower()
    if "compresseddepth" in low:
        return _decode_compressed_depth(data, first or "16UC1", path, topic), first or "16UC1"
    if not any(k in low for k in ("jpeg", "jpg", "png")):
        raise _bad(f"unsupported compressed image format {fmt!r} (jpeg, png, compressedDepth)", path, topic)
    img = _imdecode(data, cv2.IMREAD_UNCHANGED, path, topic)
    channels = 1 if img.ndim == 2 else img.shape[2]
    decoded = _DECODED_ENCODING.get((channels, img.dtype.str[1:]))
    if decoded is None:
        raise _bad(f"compressed image decodes to {channels} channels of {img.dtype} (supported: 8-bit mono, "
                   "BGR, BGRA and 16-bit mono)", path, topic)
    original = first if first in ENCODINGS and ENCODINGS[first] == (img.dtype.str[1:], channels) else ""
    if channels == 3 and original == "rgb8":
        img = img[:, :, ::-1]
    elif channels == 4 and original == "rgba8":
        img = img[:, :, [2, 1, 0, 3]]
    return np.ascontiguousarray(img), original or decoded


def _decode_compressed_depth(data: np.ndarray, encoding: str, path: Any, topic: str | None) -> np.ndarray:
    import cv2

    raw = data.tobytes()
    if encoding not in ("16UC1", "32FC1"):
        raise _bad(f"compressedDepth of encoding {encoding!r} is not supported (16UC1, 32FC1)", path, topic)
    if raw.startswith(PNG_MAGIC):
        header, png = None, data
    elif len(raw) > 12 and raw[12:20] == PNG_MAGIC:
        header, png = struct.unpack("<iff", raw[:12]), data[12:]
    else:
        raise _bad("compressedDepth data is not the 12-byte header followed by a PNG", path, topic)
    img = _imdecode(png, cv2.IMREAD_UNCHANGED, path, topic)
    if img.dtype != np.uint16 or img.ndim != 2:
        raise _bad(f"compressedDepth PNG must be one 16-bit channel, got {img.dtype} {img.shape}", path, topic)
    if encoding == "16UC1":
        return img
    if header is None:
        raise _bad("32FC1 compressedDepth without the quantisation header", path, topic)
    _fmt, quant_a, quant_b = header
    if not (np.isfinite(quant_a) and np.isfinite(quant_b) and quant_a != 0):
        raise _bad(f"compressedDepth quantisation header is not usable (A = {quant_a!r}, B = {quant_b!r})", path, topic)
    q = img.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(img == 0, np.nan, np.float32(quant_a) / (q - np.float32(quant_b))).astype(np.float32)
    return depth


def depth_to_metres(
    img: np.ndarray, encoding: str, *, scale_m: float = 0.001, path: Any = None, topic: str | None = None
) -> np.ndarray:
    """Depth image -> float32 metres, NaN where there is no data.

    16UC1 / mono16: ``img * scale_m`` (millimetres by default), 0 = no data.
    32FC1: metres already; 0 (or below), NaN and inf = no data.
    The image must have one channel.
    """
    if img.ndim != 2 and encoding in DEPTH_MM_ENCODINGS | DEPTH_M_ENCODINGS:
        raise _bad(f"depth image of encoding {encoding} with {img.shape[2]} channels (one expected)", path, topic)
    if encoding in DEPTH_MM_ENCODINGS:
        out = img.astype(np.float32) * np.float32(scale_m)
        out[img == 0] = np.nan
        return out
    if encoding in DEPTH_M_ENCODINGS:
        out = img.astype(np.float32, copy=True)
        out[~(np.isfinite(out) & (out > 0))] = np.nan
        return out
    raise _bad(f"encoding {encoding!r} is not a depth encoding (16UC1 millimetres or 32FC1 metres)", path, topic)
