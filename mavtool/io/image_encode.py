"""Encoding ROS images: sensor_msgs Image (raw encodings, padding, byte order) and
CompressedImage (png, jpeg, compressedDepth), as :mod:`mavtool.io.images` decodes them.

Depth: 16UC1 uint16 millimetres, 32FC1 float32 metres; compressedDepth 32FC1 is quantised as
inverse depth the way compressed_depth_image_transport does (``q = A / d + B``).
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from mavtool.io import rosmsg
from mavtool.io.images import DEPTH_MAX_M, DEPTH_QUANTIZATION, ENCODINGS
from mavtool.io.serialize import TYPESTORE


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
    return TYPESTORE.types["sensor_msgs/msg/Image"](
        header=rosmsg.header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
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
    return TYPESTORE.types["sensor_msgs/msg/CompressedImage"](header=rosmsg.header(stamp_ns, frame_id), format=text, data=data)
