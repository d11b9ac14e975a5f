"""Decoding and encoding ROS images: sensor_msgs Image and CompressedImage (jpeg, png, compressedDepth).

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
``d = A / (q - B)``.
"""

from __future__ import annotations

import struct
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
        BadInput: unknown encoding, size mismatch (data length vs height * step), empty image.
    """
    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        img, encoding = decode_compressed(msg, path=path, topic=topic)
    else:
        img, encoding = _decode_raw(msg, path, topic), str(msg.encoding)
    if depth_scale_m is None:
        return img
    return depth_to_metres(img, encoding, scale_m=depth_scale_m, path=path, topic=topic)


def decode_message_image(message: Any, *, path: Any = None, depth_scale_m: float | None = None) -> np.ndarray:
    """Pixels of a :class:`~mavtool.io.log.Message` holding an Image / CompressedImage; errors name its topic."""
    return decode_image(message.decode(), depth_scale_m=depth_scale_m, path=path, topic=message.topic)


def _decode_raw(msg: Any, path: Any, topic: str | None) -> np.ndarray:
    enc = str(msg.encoding)
    if enc not in ENCODINGS:
        raise _bad(f"unsupported image encoding {enc!r} (supported: {', '.join(ENCODINGS)})", path, topic)
    kind, ch = ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = _bytes(msg.data)
    if h == 0 or w == 0 or data.size == 0:
        raise _bad(f"empty image ({w}x{h}, {data.size} bytes)", path, topic)
    bpp = np.dtype(kind).itemsize * ch
    if step < w * bpp:
        raise _bad(f"image step {step} is smaller than width * bytes per pixel ({w} * {bpp})", path, topic)
    if data.size != h * step:
        raise _bad(f"image size mismatch: {data.size} bytes of data, height * step = {h} * {step} = {h * step}", path, topic)
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    rows = np.ascontiguousarray(data.reshape(h, step)[:, : w * bpp])  # drop the row padding
    img = rows.view(dtype).reshape((h, w, ch) if ch > 1 else (h, w))
    return img.astype(dtype.newbyteorder("="), copy=False)


def _imdecode(buf: np.ndarray, flags: int, path: Any, topic: str | None) -> np.ndarray:
    import cv2

    if buf.size == 0:
        raise _bad("empty compressed image", path, topic)
    img = cv2.imdecode(buf, flags)
    if img is None:
        raise _bad("compressed image data does not decode (corrupt jpeg/png)", path, topic)
    return img


def decode_compressed(msg: Any, *, path: Any = None, topic: str | None = None) -> tuple[np.ndarray, str]:
    """(pixels, encoding) of a CompressedImage: jpeg / png, or compressedDepth (16UC1 / 32FC1)."""
    import cv2

    fmt = str(msg.format).strip()
    data = _bytes(msg.data)
    first = fmt.split(";")[0].strip()
    low = fmt.lower()
    if "compresseddepth" in low:
        return _decode_compressed_depth(data, first or "16UC1", path, topic), first or "16UC1"
    if not any(k in low for k in ("jpeg", "jpg", "png")):
        raise _bad(f"unsupported compressed image format {fmt!r} (jpeg, png, compressedDepth)", path, topic)
    img = _imdecode(data, cv2.IMREAD_UNCHANGED, path, topic)
    original = first if first in ENCODINGS else ""
    if img.ndim == 3 and img.shape[2] == 3 and original == "rgb8":
        img = img[:, :, ::-1]
    elif img.ndim == 3 and img.shape[2] == 4 and original == "rgba8":
        img = img[:, :, [2, 1, 0, 3]]
    if not original:
        original = {1: "mono8" if img.dtype == np.uint8 else "mono16", 3: "bgr8", 4: "bgra8"}[1 if img.ndim == 2 else img.shape[2]]
    return np.ascontiguousarray(img), original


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
    q = img.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(img == 0, np.nan, np.float32(quant_a) / (q - np.float32(quant_b))).astype(np.float32)
    return depth


def depth_to_metres(
    img: np.ndarray, encoding: str, *, scale_m: float = 0.001, path: Any = None, topic: str | None = None
) -> np.ndarray:
    """Depth image -> float32 metres, NaN where there is no data.

    16UC1 / mono16: ``img * scale_m`` (millimetres by default), 0 = no data.
    32FC1: metres already; 0, NaN and inf = no data.
    """
    if encoding in DEPTH_MM_ENCODINGS:
        out = img.astype(np.float32) * np.float32(scale_m)
        out[img == 0] = np.nan
        return out
    if encoding in DEPTH_M_ENCODINGS:
        out = img.astype(np.float32, copy=True)
        out[~np.isfinite(out) | (out == 0)] = np.nan
        return out
    raise _bad(f"encoding {encoding!r} is not a depth encoding (16UC1 millimetres or 32FC1 metres)", path, topic)


# ------------------------------------------------------------------------------ encode


def _header(stamp_ns: int, frame_id: str) -> Any:
    from mavtool.io.log_decode import default_typestore

    types = default_typestore("ros2").types
    stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def encode_image(
    arr: np.ndarray, encoding: str, *, stamp_ns: int = 0, frame_id: str = "", bigendian: bool = False, pad: int = 0
) -> Any:
    """A sensor_msgs/msg/Image (rosbags ROS 2 class) holding ``arr`` in ``encoding``.

    ``pad`` extra bytes end each row (step = width * bytes per pixel + pad).
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {encoding!r}")
    kind, ch = ENCODINGS[encoding]
    a = np.asarray(arr)
    h, w = a.shape[:2]
    if (a.ndim == 2 and ch != 1) or (a.ndim == 3 and a.shape[2] != ch) or a.ndim not in (2, 3):
        raise ValueError(f"array of shape {a.shape} does not fit encoding {encoding}")
    dtype = np.dtype(kind).newbyteorder(">" if bigendian else "<")
    rows = a.astype(dtype).reshape(h, -1).view(np.uint8)
    step = rows.shape[1] + pad
    buf = np.zeros((h, step), dtype=np.uint8)
    buf[:, : rows.shape[1]] = rows
    from mavtool.io.log_decode import default_typestore

    image = default_typestore("ros2").types["sensor_msgs/msg/Image"]
    return image(
        header=_header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
        is_bigendian=int(bigendian), step=step, data=buf.reshape(-1),
    )


def encode_compressed(
    arr: np.ndarray,
    fmt: str = "png",
    *,
    encoding: str | None = None,
    stamp_ns: int = 0,
    frame_id: str = "",
    jpeg_quality: int = 95,
    depth_max_m: float = DEPTH_MAX_M,
    depth_quantization: float = DEPTH_QUANTIZATION,
) -> Any:
    """A sensor_msgs/msg/CompressedImage of ``arr``.

    ``fmt`` 'png' or 'jpeg' (colour arrays are taken in the order of ``encoding``, BGR by
    default), or 'compressedDepth' with ``encoding`` '16UC1' (uint16 millimetres) or
    '32FC1' (float32 metres, quantised as inverse depth with ``depth_quantization``
    and ``depth_max_m`` as compressed_depth_image_transport does).
    """
    import cv2

    a = np.asarray(arr)
    if fmt == "compressedDepth":
        enc = encoding or ("32FC1" if a.dtype.kind == "f" else "16UC1")
        if enc == "16UC1":
            header = struct.pack("<iff", 0, 0.0, 0.0)
            img = a.astype(np.uint16)
        elif enc == "32FC1":
            quant_a = np.float32(depth_quantization * (depth_quantization + 1.0))
            quant_b = np.float32(1.0 - quant_a / depth_max_m)
            d = a.astype(np.float32)
            valid = np.isfinite(d) & (d > 0) & (d < depth_max_m)
            with np.errstate(divide="ignore", invalid="ignore"):
                q = np.where(valid, quant_a / d + quant_b, 0.0)
            img = np.clip(np.rint(q), 0, 65535).astype(np.uint16)
            header = struct.pack("<iff", 0, float(quant_a), float(quant_b))
        else:
            raise ValueError(f"compressedDepth needs encoding 16UC1 or 32FC1, got {enc!r}")
        ok, png = cv2.imencode(".png", img)
        if not ok:
            raise ValueError("PNG encoding failed")
        data = np.frombuffer(header + png.tobytes(), dtype=np.uint8)
        text = f"{enc}; compressedDepth png"
    elif fmt in ("png", "jpeg"):
        enc = encoding or ("mono8" if a.ndim == 2 else "bgr8")
        img = a
        if a.ndim == 3 and enc == "rgb8":
            img = a[:, :, ::-1]
        elif a.ndim == 3 and enc == "rgba8":
            img = a[:, :, [2, 1, 0, 3]]
        params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if fmt == "jpeg" else []
        ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", np.ascontiguousarray(img), params)
        if not ok:
            raise ValueError(f"{fmt} encoding failed")
        data = buf.reshape(-1)
        target = "bgr8" if a.ndim == 3 else enc
        text = f"{enc}; {fmt} compressed {target}"
    else:
        raise ValueError(f"unsupported compressed format {fmt!r}")
    from mavtool.io.log_decode import default_typestore

    compressed = default_typestore("ros2").types["sensor_msgs/msg/CompressedImage"]
    return compressed(header=_header(stamp_ns, frame_id), format=text, data=data)
