"""Image decoding: round trips for every encoding, compressed formats, depth, and bad input."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from mavtool.errors import BadInput
from mavtool.io.image_encode import encode_compressed, encode_image
from mavtool.io.images import ENCODINGS, decode_image, depth_to_metres
from mavtool.io.log_decode import default_typestore

RNG = np.random.default_rng(7)


def _random(encoding: str, h: int = 5, w: int = 7) -> np.ndarray:
    kind, ch = ENCODINGS[encoding]
    shape = (h, w) if ch == 1 else (h, w, ch)
    if kind == "f4":
        return RNG.uniform(0.1, 5.0, shape).astype(np.float32)
    info = np.iinfo(np.dtype(kind))
    return RNG.integers(0, info.max, shape, endpoint=True).astype(np.dtype(kind))


def _smooth_bgr(h: int = 48, w: int = 64) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 3, y * 4, (x + y) * 2], axis=2).astype(np.uint8)


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
@pytest.mark.parametrize("bigendian", [False, True])
@pytest.mark.parametrize("pad", [0, 3])
def test_raw_round_trip(encoding: str, bigendian: bool, pad: int) -> None:
    arr = _random(encoding)
    msg = encode_image(arr, encoding, bigendian=bigendian, pad=pad)
    assert msg.step == arr.shape[1] * arr.dtype.itemsize * ENCODINGS[encoding][1] + pad
    out = decode_image(msg)
    assert out.dtype == arr.dtype.newbyteorder("=") and out.shape == arr.shape
    np.testing.assert_array_equal(out, arr)


def test_raw_round_trip_through_cdr() -> None:
    store = default_typestore("ros2")
    arr = _random("16UC1")
    msg = encode_image(arr, "16UC1", stamp_ns=1_500_000_000_123, frame_id="camera_depth")
    back = store.deserialize_cdr(store.serialize_cdr(msg, "sensor_msgs/msg/Image"), "sensor_msgs/msg/Image")
    np.testing.assert_array_equal(decode_image(back), arr)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1500, 123)


def test_big_endian_mono16_from_hand_made_bytes() -> None:
    # 2x2 mono16, big endian, one padding byte per row: values 1, 258, 65535, 4096
    data = struct.pack(">HHx", 1, 258) + struct.pack(">HHx", 65535, 4096)
    msg = encode_image(np.zeros((2, 2), np.uint16), "mono16")
    msg.height, msg.width, msg.step, msg.is_bigendian = 2, 2, 5, 1
    msg.data = np.frombuffer(data, np.uint8)
    np.testing.assert_array_equal(decode_image(msg), [[1, 258], [65535, 4096]])


def test_rgb_channel_order_is_kept() -> None:
    arr = np.zeros((1, 2, 3), np.uint8)
    arr[0, 0] = (255, 0, 0)  # red in rgb8
    msg = encode_image(arr, "rgb8")
    assert bytes(msg.data[:3]) == b"\xff\x00\x00"
    np.testing.assert_array_equal(decode_image(msg), arr)


@pytest.mark.parametrize("encoding", ["mono8", "bgr8", "rgb8", "rgba8", "bgra8"])
def test_png_round_trip_is_exact(encoding: str) -> None:
    arr = _random(encoding, 9, 11)
    msg = encode_compressed(arr, "png", encoding=encoding)
    np.testing.assert_array_equal(decode_image(msg), arr)


def test_png_mono16_round_trip() -> None:
    arr = _random("mono16", 6, 4)
    np.testing.assert_array_equal(decode_image(encode_compressed(arr, "png", encoding="mono16")), arr)


@pytest.mark.parametrize("encoding", ["bgr8", "rgb8"])
def test_jpeg_round_trip_is_close(encoding: str) -> None:
    arr = _smooth_bgr()
    out = decode_image(encode_compressed(arr, "jpeg", encoding=encoding, jpeg_quality=98))
    assert out.shape == arr.shape
    assert np.abs(out.astype(int) - arr.astype(int)).mean() < 2.0


def test_bare_format_strings_decode() -> None:
    import cv2

    arr = _smooth_bgr()
    msg = encode_compressed(arr, "png")
    msg.format = "png"
    np.testing.assert_array_equal(decode_image(msg), arr)  # OpenCV order: BGR
    _ok, buf = cv2.imencode(".jpg", arr[:, :, 0])
    msg.format, msg.data = "jpeg", buf.reshape(-1)
    assert decode_image(msg).shape == arr.shape[:2]


def test_compressed_depth_16uc1_round_trip_and_header() -> None:
    depth_mm = RNG.integers(0, 6000, (24, 32)).astype(np.uint16)
    depth_mm[0, :5] = 0
    msg = encode_compressed(depth_mm, "compressedDepth", encoding="16UC1")
    assert msg.format == "16UC1; compressedDepth png"
    assert bytes(msg.data[12:20]) == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_array_equal(decode_image(msg), depth_mm)
    m = decode_image(msg, depth_scale_m=0.001)
    assert np.isnan(m[0, :5]).all()
    np.testing.assert_allclose(m[1:], depth_mm[1:] / 1000.0, rtol=1e-6)


def test_compressed_depth_32fc1_inverse_depth_quantisation() -> None:
    depth = RNG.uniform(0.3, 8.0, (20, 30)).astype(np.float32)
    depth[0, 0], depth[0, 1], depth[0, 2], depth[0, 3] = 0.0, np.nan, np.inf, 12.0  # invalid / beyond max
    msg = encode_compressed(depth, "compressedDepth", encoding="32FC1", depth_max_m=10.0, depth_quantization=100.0)
    quant_a, quant_b = struct.unpack("<ff", bytes(msg.data[4:12]))
    assert quant_a == pytest.approx(100.0 * 101.0)
    assert quant_b == pytest.approx(1.0 - 10100.0 / 10.0)
    out = decode_image(msg)
    assert np.isnan(out[0, :4]).all()
    valid = np.isfinite(depth) & (depth > 0) & (depth < 10.0)
    # rounding q = A/d + B to an integer moves d by at most |dd/dq| * 0.5 = d^2 / A * 0.5
    bound = depth[valid].astype(np.float64) ** 2 / quant_a * 0.5 * 1.01 + 1e-6
    assert (np.abs(out[valid] - depth[valid]) <= bound).all()


def test_depth_to_metres_conventions() -> None:
    mm = np.array([[0, 1500], [65535, 1]], np.uint16)
    m = depth_to_metres(mm, "16UC1")
    assert np.isnan(m[0, 0]) and m[0, 1] == pytest.approx(1.5) and m[1, 1] == pytest.approx(0.001)
    f = np.array([[0.0, np.nan], [np.inf, 2.5]], np.float32)
    mf = depth_to_metres(f, "32FC1")
    assert np.isnan(mf[0]).all() and np.isnan(mf[1, 0]) and mf[1, 1] == np.float32(2.5)
    assert mf.dtype == np.float32 and m.dtype == np.float32
    raw = encode_image(mm, "16UC1")
    np.testing.assert_array_equal(np.isnan(decode_image(raw, depth_scale_m=0.001)), np.isnan(m))


def test_bad_images_raise_bad_input() -> None:
    good = encode_image(_random("mono8"), "mono8")
    bad = encode_image(_random("mono8"), "mono8")
    bad.encoding = "bayer_rggb8"
    with pytest.raises(BadInput, match="unsupported image encoding"):
        decode_image(bad, path="x.bag", topic="/cam")
    short = encode_image(_random("mono8"), "mono8")
    short.data = short.data[:-1]
    with pytest.raises(BadInput, match="size mismatch"):
        decode_image(short)
    empty = encode_image(_random("mono8"), "mono8")
    empty.height, empty.data = 0, np.zeros(0, np.uint8)
    with pytest.raises(BadInput, match="empty image"):
        decode_image(empty)
    narrow = encode_image(_random("rgb8"), "rgb8")
    narrow.step = narrow.width * 2
    with pytest.raises(BadInput, match="step"):
        decode_image(narrow)
    corrupt = encode_compressed(_smooth_bgr(), "jpeg")
    corrupt.data = np.frombuffer(b"not a jpeg at all", np.uint8)
    with pytest.raises(BadInput, match="does not decode"):
        decode_image(corrupt)
    nodepth = encode_compressed(_smooth_bgr(), "png")
    nodepth.format = "16UC1; compressedDepth png"
    with pytest.raises(BadInput, match="compressedDepth"):
        decode_image(nodepth)
    with pytest.raises(BadInput, match="not a depth encoding"):
        decode_image(good, depth_scale_m=0.001)
    with pytest.raises(BadInput) as err:
        decode_image(bad, path="x.bag", topic="/cam")
    assert str(err.value).startswith("x.bag: /cam: ")


def _in_store(store, msg, typename: str):
    """The same image message as an object of ``store`` (ROS 1 headers carry a seq field)."""
    from .test_log_synthetic import header, make_msg

    fields = {k: getattr(msg, k) for k in ("height", "width", "encoding", "is_bigendian", "step", "format", "data") if hasattr(msg, k)}
    t_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    return make_msg(store, typename, header=header(store, t_ns, msg.header.frame_id), **fields)


@pytest.mark.parametrize("kind", ["ros1", "ros2-sqlite3", "mcap-ros2", "mcap-ros1"])
def test_images_through_logs(tmp_path, kind: str) -> None:
    from mavtool.io.images import decode_message_image
    from mavtool.io.log import open_log

    from .test_log_synthetic import store_for, write_log

    store = store_for(kind)
    depth = RNG.integers(0, 5000, (12, 16)).astype(np.uint16)
    infra = _random("mono8", 12, 16)
    img = _in_store(store, encode_image(depth, "16UC1", stamp_ns=5, pad=2), "sensor_msgs/msg/Image")
    cmp_ = _in_store(store, encode_compressed(depth, "compressedDepth", encoding="16UC1"), "sensor_msgs/msg/CompressedImage")
    ir = _in_store(store, encode_image(infra, "mono8"), "sensor_msgs/msg/Image")
    path = write_log(
        tmp_path / "img",
        kind,
        [
            ("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", 10, img),
            ("/camera/depth/image_rect_raw/compressedDepth", "sensor_msgs/msg/CompressedImage", 11, cmp_),
            ("/camera/infra1/image_rect_raw", "sensor_msgs/msg/Image", 12, ir),
        ],
    )
    with open_log(path) as log:
        assert log.topics_by_role("depth") == ["/camera/depth/image_rect_raw", "/camera/depth/image_rect_raw/compressedDepth"]
        assert log.topics_by_role("infra_left") == ["/camera/infra1/image_rect_raw"]
        out = {m.topic: decode_message_image(m, path=path) for m in log.messages()}
        metres = [decode_message_image(m, depth_scale_m=0.001) for m in log.messages(log.topics_by_role("depth"))]
    np.testing.assert_array_equal(out["/camera/depth/image_rect_raw"], depth)
    np.testing.assert_array_equal(out["/camera/depth/image_rect_raw/compressedDepth"], depth)
    np.testing.assert_array_equal(out["/camera/infra1/image_rect_raw"], infra)
    expect = np.where(depth == 0, np.nan, depth.astype(np.float32) * np.float32(0.001))
    for m in metres:
        np.testing.assert_array_equal(m, expect)
