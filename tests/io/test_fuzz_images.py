"""Fuzzing image decoding (``decode_image``) with hypothesis.

Raw images of every encoding (mono8, 16UC1 millimetres, 32FC1 metres, rgb8, ...) with wrong
height / width / step / encoding / endianness and payloads of the wrong size; PNG and JPEG
(truncated, flipped bytes, lying chunk and segment lengths, a header claiming a huge image
with its CRC recomputed) under every format string; compressedDepth 16UC1 / 32FC1. Only an
image (of the message's size; one finite positive channel as depth) or BadInput with one line
may come out, and no decode may allocate gigabytes (the address space is capped).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavtool.errors import BadInput
from mavtool.io.image_encode import encode_compressed, encode_image
from mavtool.io.images import decode_image
from tests.io import fuzzing

FUZZ = settings(max_examples=800, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def target() -> Iterator[fuzzing.ImageTarget]:
    with fuzzing.scratch_dir() as scratch, fuzzing.memory_ceiling():
        yield fuzzing.ImageTarget(fuzzing.image_seeds(), scratch)


@FUZZ
@given(data=st.data())
def test_mutated_images_decode_or_give_bad_input(target: fuzzing.ImageTarget, data: st.DataObject) -> None:
    seed = data.draw(st.sampled_from(target.seeds), label="seed")
    ops = data.draw(fuzzing.ops_strategy(seed), label="ops")
    assert target.run(seed, fuzzing.apply_ops(seed, ops)) in (fuzzing.ACCEPTED, fuzzing.REJECTED)


def test_seeds_decode_and_every_truncation_and_lie_is_handled(target: fuzzing.ImageTarget) -> None:
    outcomes: set[str] = set()
    for seed in target.seeds:
        assert target.run(seed, fuzzing.Case(seed.data)) == fuzzing.ACCEPTED, seed.name
        for ops in fuzzing.exhaustive_cases(seed):
            outcomes.add(target.run(seed, fuzzing.apply_ops(seed, ops)))
    assert outcomes == {fuzzing.ACCEPTED, fuzzing.REJECTED}


def _png_with_size(width: int, height: int) -> np.ndarray:
    """A small valid 8-bit PNG whose IHDR (CRC recomputed) claims ``width`` x ``height``."""
    msg = encode_compressed(np.zeros((4, 4), np.uint8), "png", encoding="mono8")
    raw = bytearray(np.asarray(msg.data).tobytes())
    raw[16:24] = struct.pack(">II", width, height)
    raw[29:33] = struct.pack(">I", zlib.crc32(bytes(raw[12:29])))
    return np.frombuffer(bytes(raw), np.uint8)


def test_png_claiming_a_huge_image_is_refused_before_decoding() -> None:
    msg = encode_compressed(np.zeros((4, 4), np.uint8), "png", encoding="mono8")
    msg.data = _png_with_size(60000, 60000)  # 3.6 Gpx from a few bytes of deflate data
    with fuzzing.memory_ceiling(1 << 30), pytest.raises(BadInput, match=r"more than its .* bytes of image data"):
        decode_image(msg, path="x.mcap", topic="/cam")


def test_png_with_a_lying_chunk_length_is_refused(capfd: pytest.CaptureFixture[str]) -> None:
    msg = encode_compressed(np.zeros((4, 4), np.uint8), "png", encoding="mono8")
    raw = bytearray(np.asarray(msg.data).tobytes())
    end = raw.rfind(b"IEND") - 4
    raw[end : end + 4] = struct.pack(">I", 1 << 31)
    msg.data = np.frombuffer(bytes(raw), np.uint8)
    with pytest.raises(BadInput, match=r"chunk 'IEND' .* claims 2147483648 bytes"):
        decode_image(msg, path="x.mcap", topic="/cam")
    assert capfd.readouterr().err == ""  # no libpng / OpenCV chatter on stderr


def test_truncated_jpeg_is_refused_and_stderr_stays_clean(capfd: pytest.CaptureFixture[str]) -> None:
    y, x = np.mgrid[0:32, 0:32]
    msg = encode_compressed((x * 7 + y * 3).astype(np.uint8), "jpeg", encoding="mono8")
    raw = np.asarray(msg.data).tobytes()
    msg.data = np.frombuffer(raw[: len(raw) - 40], np.uint8)
    with pytest.raises(BadInput, match="truncated JPEG"):
        decode_image(msg, path="x.mcap", topic="/cam")
    flipped = bytearray(raw)
    flipped[len(raw) // 2] ^= 0xFF  # corrupt entropy-coded data: libjpeg warns and still decodes
    msg.data = np.frombuffer(bytes(flipped), np.uint8)
    assert decode_image(msg).shape == (32, 32)
    assert capfd.readouterr().err == ""


def test_colour_png_named_as_depth_is_not_depth() -> None:
    bgr = np.zeros((3, 5, 3), np.uint8)
    msg = encode_compressed(bgr, "png", encoding="bgr8")
    msg.format = "mono16; png compressed mono16"
    assert decode_image(msg).shape == (3, 5, 3)  # the pixels as decoded (BGR)
    with pytest.raises(BadInput, match="'bgr8' is not a depth encoding"):
        decode_image(msg, depth_scale_m=0.001)


def test_32fc1_depth_below_zero_and_bad_quantisation_header() -> None:
    d = np.array([[1.5, -2.0, 0.0, np.inf]], np.float32)
    out = decode_image(encode_image(d, "32FC1"), depth_scale_m=0.001)
    assert out[0, 0] == np.float32(1.5) and np.isnan(out[0, 1:]).all()
    msg = encode_compressed(np.full((2, 2), 2.0, np.float32), "compressedDepth", encoding="32FC1")
    raw = bytearray(np.asarray(msg.data).tobytes())
    raw[4:8] = struct.pack("<f", float("nan"))
    msg.data = np.frombuffer(bytes(raw), np.uint8)
    with pytest.raises(BadInput, match="quantisation header"):
        decode_image(msg, depth_scale_m=0.001)


def test_message_of_another_type_is_bad_input() -> None:
    from mavtool.io.log_decode import default_typestore

    types = default_typestore("ros2").types
    imu_like = types["std_msgs/msg/String"](data="x")
    with pytest.raises(BadInput, match="not an image message: std_msgs/msg/String has no field 'encoding'"):
        decode_image(imu_like, path="x.bag", topic="/imu")
