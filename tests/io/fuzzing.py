"""Fuzzing the readers: seed inputs, structure-aware mutators and the targets that call the public readers.

Shared by ``tests/io/test_fuzz_*.py`` (hypothesis draws the mutations, bounded) and
``bench/fuzz_readers.py`` (a seeded ``random`` loop, 10^5 inputs per target).

A *seed* is a small valid input (a TUM file, an MCAP log, a PNG payload, a YAML config)
with its layout: the offsets where its records start (``boundaries``) and the fixed-width
integers in it that are lengths, offsets or counts (``fields``), found by parsing the
format here (MCAP records, ROS 1 bag records, SQLite pages, PNG chunks, JPEG segments).
A *mutation* is a short list of operations (tuples of plain values, so that hypothesis can
draw and shrink them): truncation at a record boundary or anywhere, flipped or replaced
bytes, a length field made to lie (huge, zero, off by one, the file size), dropped or
duplicated records, inserted or deleted bytes, and for text inputs line and column edits,
special tokens (NaN, 1e400, ...), a BOM, CRLF, other encodings.

A *target* writes the mutated input to its scratch folder, runs the public reader on it
and checks what the reader promises for an input it accepts. It returns ``"accepted"`` or
``"rejected"`` (one of the documented errors came out: :class:`~mavtool.errors.BadInput`,
and :class:`~mavtool.errors.ParamError` for parameter documents); any other exception
(or a broken promise: AssertionError) propagates and is a bug in the reader.
"""

from __future__ import annotations

import dataclasses
import math
import os
import random
import shutil
import struct
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput, ParamError

Op = tuple[Any, ...]

ACCEPTED = "accepted"
REJECTED = "rejected"


# ======================================================================================
# seeds and their layout
# ======================================================================================
@dataclass(frozen=True)
class Field:
    """A fixed-width unsigned integer inside a seed: ``kind`` 'length' | 'offset' | 'count' | 'value'."""

    offset: int
    size: int
    kind: str
    big_endian: bool = False

    def read(self, data: bytes) -> int:
        return int.from_bytes(data[self.offset : self.offset + self.size], "big" if self.big_endian else "little")


@dataclass(frozen=True)
class Seed:
    """A valid input with its layout, and what the target needs besides the bytes (``context``)."""

    name: str
    data: bytes
    boundaries: tuple[int, ...] = ()
    fields: tuple[Field, ...] = ()
    context: Mapping[str, Any] = field(default_factory=dict)
    text: bool = False
    #: re-seals checksums after a structural edit (PNG chunk CRCs), so that the edit reaches the decoder
    fix: Callable[[bytes], bytes] | None = None


@dataclass(frozen=True)
class Case:
    """One fuzz input: the mutated bytes and the overridden message fields (images)."""

    data: bytes
    overrides: Mapping[str, Any] = field(default_factory=dict)


# -------------------------------------------------------------------------------- MCAP
_MCAP_MAGIC = b"\x89MCAP0\r\n"


class _Cursor:
    """Walks the body of one record, noting its length / offset / count fields."""

    def __init__(self, data: bytes, pos: int, end: int, fields: list[Field]) -> None:
        self.data, self.pos, self.end, self.fields = data, pos, end, fields

    def u(self, size: int, kind: str | None = None) -> int:
        v = int.from_bytes(self.data[self.pos : self.pos + size], "little")
        if kind:
            self.fields.append(Field(self.pos, size, kind))
        self.pos += size
        return v

    def string(self) -> bytes:
        n = self.u(4, "length")
        s = self.data[self.pos : self.pos + n]
        self.pos += n
        return s

    def blob(self, width: int = 4) -> tuple[int, int]:
        n = self.u(width, "length")
        start = self.pos
        self.pos += n
        return start, n


def _mcap_body(data: bytes, op: int, c: _Cursor, boundaries: list[int], fields: list[Field]) -> None:
    if op == 0x01:  # Header
        c.string(), c.string()
    elif op == 0x02:  # Footer
        c.u(8, "offset"), c.u(8, "offset"), c.u(4)
    elif op == 0x03:  # Schema
        c.u(2, "value"), c.string(), c.string(), c.blob()
    elif op == 0x04:  # Channel
        c.u(2, "value"), c.u(2, "value"), c.string(), c.string(), c.blob()
    elif op == 0x05:  # Message
        c.u(2, "value"), c.u(4), c.u(8), c.u(8)
    elif op == 0x06:  # Chunk: inner records are reachable when uncompressed
        c.u(8), c.u(8), c.u(8, "length"), c.u(4)
        compression = c.string()
        start, n = c.blob(8)
        if compression == b"":
            _mcap_records(data, start, start + n, boundaries, fields)
    elif op == 0x07:  # MessageIndex: (time, offset) pairs
        c.u(2, "value")
        start, n = c.blob()
        for k in range(start, start + n, 16):
            fields.append(Field(k + 8, 8, "offset"))
    elif op == 0x08:  # ChunkIndex
        c.u(8), c.u(8), c.u(8, "offset"), c.u(8, "length")
        start, n = c.blob()
        for k in range(start, start + n, 10):
            fields.append(Field(k, 2, "value"))
            fields.append(Field(k + 2, 8, "offset"))
        c.u(8, "length"), c.string(), c.u(8, "length"), c.u(8, "length")
    elif op == 0x0B:  # Statistics
        c.u(8, "count"), c.u(2, "count"), c.u(4, "count"), c.u(4, "count"), c.u(4, "count"), c.u(4, "count")
        c.u(8), c.u(8)
        start, n = c.blob()
        for k in range(start, start + n, 10):
            fields.append(Field(k, 2, "value"))
            fields.append(Field(k + 2, 8, "count"))
    elif op == 0x0C:  # Metadata
        c.string(), c.blob()
    elif op == 0x0D:  # MetadataIndex
        c.u(8, "offset"), c.u(8, "length"), c.string()
    elif op == 0x0E:  # SummaryOffset
        c.u(1, "value"), c.u(8, "offset"), c.u(8, "length")


def _mcap_records(data: bytes, pos: int, end: int, boundaries: list[int], fields: list[Field]) -> None:
    while pos + 9 <= end:
        boundaries.append(pos)
        op = data[pos]
        fields.append(Field(pos, 1, "value"))
        fields.append(Field(pos + 1, 8, "length"))
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        _mcap_body(data, op, _Cursor(data, pos + 9, pos + 9 + length, fields), boundaries, fields)
        pos += 9 + length
    boundaries.append(pos)


def mcap_layout(data: bytes) -> tuple[tuple[int, ...], tuple[Field, ...]]:
    """Record boundaries and length / offset fields of a valid MCAP file (inner records of uncompressed chunks too)."""
    assert data.startswith(_MCAP_MAGIC)
    boundaries: list[int] = [0, 8]
    fields: list[Field] = []
    _mcap_records(data, 8, len(data) - 8, boundaries, fields)
    boundaries.append(len(data))
    return tuple(sorted(set(boundaries))), tuple(fields)


# ----------------------------------------------------------------------------- ROS 1
_ROS1_MAGIC = b"#ROSBAG V2.0\n"
_ROS1_VALUE_FIELDS = {b"index_pos": "offset", b"chunk_pos": "offset", b"conn_count": "count", b"chunk_count": "count",
                      b"count": "count", b"size": "length", b"conn": "value", b"ver": "value", b"op": "value"}


def _ros1_records(data: bytes, pos: int, end: int, boundaries: list[int], fields: list[Field]) -> None:
    while pos + 8 <= end:
        boundaries.append(pos)
        (hlen,) = struct.unpack_from("<I", data, pos)
        fields.append(Field(pos, 4, "length"))
        h, hend = pos + 4, pos + 4 + hlen
        header: dict[bytes, bytes] = {}
        while h + 4 <= hend:
            (n,) = struct.unpack_from("<I", data, h)
            fields.append(Field(h, 4, "length"))
            name, _, value = data[h + 4 : h + 4 + n].partition(b"=")
            header[name] = value
            at = h + 4 + len(name) + 1
            if name in _ROS1_VALUE_FIELDS and len(value) in (1, 4, 8):
                fields.append(Field(at, len(value), _ROS1_VALUE_FIELDS[name]))
            h += 4 + n
        (dlen,) = struct.unpack_from("<I", data, hend)
        fields.append(Field(hend, 4, "length"))
        dstart = hend + 4
        op = header.get(b"op", b"\x00")[:1]
        if op == b"\x05" and header.get(b"compression") == b"none":
            _ros1_records(data, dstart, dstart + dlen, boundaries, fields)
        elif op == b"\x04":  # index data: (time, offset) entries
            for k in range(dstart, dstart + dlen, 12):
                fields.append(Field(k + 8, 4, "offset"))
        elif op == b"\x06":  # chunk info: (conn, count) entries
            for k in range(dstart, dstart + dlen, 8):
                fields.append(Field(k, 4, "value"))
                fields.append(Field(k + 4, 4, "count"))
        pos = dstart + dlen
    boundaries.append(pos)


def ros1_layout(data: bytes) -> tuple[tuple[int, ...], tuple[Field, ...]]:
    """Record boundaries and length / offset / count fields of a valid ROS 1 bag (inner records of
    uncompressed chunks too)."""
    assert data.startswith(_ROS1_MAGIC)
    boundaries: list[int] = [0, len(_ROS1_MAGIC)]
    fields: list[Field] = []
    _ros1_records(data, len(_ROS1_MAGIC), len(data), boundaries, fields)
    boundaries.append(len(data))
    return tuple(sorted(set(boundaries))), tuple(fields)


# ---------------------------------------------------------------------------- SQLite
def sqlite_layout(data: bytes) -> tuple[tuple[int, ...], tuple[Field, ...]]:
    """Page boundaries and the header / b-tree page fields of a valid SQLite database."""
    assert data.startswith(b"SQLite format 3\x00")
    page = int.from_bytes(data[16:18], "big") or 65536
    boundaries = tuple(range(0, len(data) + 1, page)) + (100,)
    fields = [Field(16, 2, "length", True), Field(24, 4, "count", True), Field(28, 4, "count", True),
              Field(32, 4, "offset", True), Field(36, 4, "count", True), Field(40, 4, "value", True),
              Field(44, 4, "value", True), Field(52, 4, "offset", True), Field(56, 4, "value", True)]
    for start in range(0, len(data), page):
        h = start + (100 if start == 0 else 0)
        if data[h] in (2, 5, 10, 13):  # b-tree page: cell count, cell content start, cell pointers
            fields += [Field(h + 1, 2, "offset", True), Field(h + 3, 2, "count", True), Field(h + 5, 2, "offset", True)]
            ptrs = h + (12 if data[h] in (2, 5) else 8)
            n = int.from_bytes(data[h + 3 : h + 5], "big")
            fields += [Field(ptrs + 2 * k, 2, "offset", True) for k in range(min(n, 64))]
            if data[h] in (2, 5):
                fields.append(Field(h + 8, 4, "offset", True))
    return tuple(sorted(set(boundaries))), tuple(fields)


# ------------------------------------------------------------------------- PNG / JPEG
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_layout(data: bytes, base: int = 0) -> tuple[tuple[int, ...], tuple[Field, ...]]:
    """Chunk boundaries, chunk lengths and the IHDR size of a PNG starting at ``base``."""
    boundaries = [0, base, base + 8]
    fields: list[Field] = []
    pos = base + 8
    while pos + 12 <= len(data):
        boundaries.append(pos)
        n = int.from_bytes(data[pos : pos + 4], "big")
        fields.append(Field(pos, 4, "length", True))
        if data[pos + 4 : pos + 8] == b"IHDR":
            fields += [Field(pos + 8, 4, "length", True), Field(pos + 12, 4, "length", True), Field(pos + 16, 1, "value")]
            fields += [Field(pos + 17, 1, "value")]
        pos += 12 + n
    boundaries.append(len(data))
    return tuple(sorted(set(boundaries))), tuple(fields)


def png_fix(data: bytes) -> bytes:
    """The PNG in ``data`` (after an optional 12-byte compressedDepth header) with every chunk CRC recomputed."""
    base = data.find(_PNG_MAGIC)
    if base < 0:
        return data
    out = bytearray(data)
    pos = base + 8
    while pos + 12 <= len(out):
        n = int.from_bytes(out[pos : pos + 4], "big")
        if pos + 12 + n > len(out):
            break
        out[pos + 8 + n : pos + 12 + n] = struct.pack(">I", zlib.crc32(bytes(out[pos + 4 : pos + 8 + n])))
        pos += 12 + n
    return bytes(out)


def jpeg_layout(data: bytes) -> tuple[tuple[int, ...], tuple[Field, ...]]:
    """Segment boundaries, segment lengths and the frame size (SOF) of a JPEG."""
    boundaries = [0, 2]
    fields: list[Field] = []
    pos = 2
    while pos + 4 <= len(data) and data[pos] == 0xFF:
        marker = data[pos + 1]
        boundaries.append(pos)
        n = int.from_bytes(data[pos + 2 : pos + 4], "big")
        fields.append(Field(pos + 2, 2, "length", True))
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            fields += [Field(pos + 5, 2, "length", True), Field(pos + 7, 2, "length", True), Field(pos + 9, 1, "count")]
        if marker == 0xDA:  # entropy-coded data follows: stop at the segment boundary
            boundaries.append(pos + 2 + n)
            break
        pos += 2 + n
    boundaries += [len(data) - 2, len(data)]
    return tuple(sorted(set(boundaries))), tuple(fields)


def top_boundaries(data: bytes) -> tuple[int, ...]:
    """Offsets of the top-level records of an MCAP file or ROS 1 bag (pages of SQLite), and the end."""
    out = [0]
    if data.startswith(_MCAP_MAGIC):
        pos = 8
        while pos + 9 <= len(data) - 8:
            out.append(pos)
            pos += 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
        out.append(pos)
    elif data.startswith(_ROS1_MAGIC):
        pos = len(_ROS1_MAGIC)
        while pos + 8 <= len(data):
            out.append(pos)
            hlen = int.from_bytes(data[pos : pos + 4], "little")
            pos += 8 + hlen + int.from_bytes(data[pos + 4 + hlen : pos + 8 + hlen], "little")
    elif data.startswith(b"SQLite format 3\x00"):
        page = int.from_bytes(data[16:18], "big") or 65536
        out += list(range(page, len(data), page))
    return tuple(sorted({*out, len(data)}))


def text_layout(data: bytes) -> tuple[int, ...]:
    """Line starts of a text seed."""
    starts = [0] + [i + 1 for i, b in enumerate(data) if b == 0x0A]
    return tuple(sorted(set([*starts, len(data)])))


# ======================================================================================
# mutations
# ======================================================================================
#: tokens put in place of a number in a trajectory file
TRAJ_TOKENS = (
    "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e308", "1e309", "-1e309", "1e-320", "1e300", "-1e300",
    "0", "-0", "", "abc", "0x10", "1_000", "١٢٣", "+1", "1.5.5", "--1", "1e", "e5", ".", "\x00", "\ufeff1",
    "9" * 400, "123456789012345678901234567890", "1e19", "9.3e9", "-9.3e9", "1e12", "4e18", "1e30", "1e-300",
    "#", "%", "1,", ",", ";", "1;2", "\t", "١", "１２",
)
#: a YAML alias bomb: ten levels of ten aliases, 10^10 leaves if expanded (its repr would need 50 GB)
BOMB = "[" + ", ".join(
    ["&a0 [" + ",".join(["x"] * 10) + "]"] + [f"&a{k} [" + ",".join([f"*a{k - 1}"] * 10) + "]" for k in range(1, 10)]
) + "]"
#: what replaces a value in a YAML document
YAML_TOKENS = (
    ".nan", ".inf", "-.inf", "1e400", "1.0e400", "-1.0e400", "1" + "0" * 400, "-1", "0", "-0.0", "1e-320", "2", "0.5",
    "true", "no", "~", "null", "''", '""', "[]", "{}", "[1, 2, 3]", "[0.1, 0.2]", "{a: 1}", "!!binary aGVsbG8=",
    "2001-12-14", "!!set {a, b}", "!!python/object:os.system", "*nope", "&x [*x]", "&y {k: *y}", "0x10", "0o17",
    "1_000", "12:30:00", '"\\x00"', "é", "[" * 200 + "]" * 200, "[" * 1000 + "]" * 1000, "{a: " * 100 + "1" + "}" * 100,
    "!!float 1", "!!int 1.5", "!!str 1", "|\n  text", "\t", "@", "`", "%", "!", "&", "*", "? [a]", "- 1", ": x",
    "'unterminated", "[1, 2", "3.0", "-3.0", "1e-3", "1000000", "1e9", "bogus", "auto", "se3", "sim3", "none",
    BOMB,
)
#: byte strings put in front of or inside a file
BLOBS = (
    b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff", b"\x00", b"\xff", b"\x80\x81", b"\xe9", b"\r", b"\r\n", b"\n\n",
    b"#ROSBAG V2.0\n", _MCAP_MAGIC, b"SQLite format 3\x00", _PNG_MAGIC, b"\xff\xd8\xff", b"\x00" * 64, b"\xff" * 64,
    b"# comment\n", b"%YAML 1.2\n---\n", b"---\n", b"...\n", b"\t",
)
ENCODINGS = ("latin-1", "utf-16", "utf-16-le", "utf-32", "cp1252", "utf-8-sig")


def lies(f: Field, data: bytes) -> list[int]:
    """The values a lying length / offset / count field is set to: huge, zero, off by one, the file size..."""
    top = (1 << (8 * f.size)) - 1
    v = f.read(data)
    n = len(data)
    cand = [0, 1, v - 1, v + 1, v * 2, v // 2, n, n + 1, n - 1, n - 9, top, top >> 1, (top >> 1) + 1, 1 << 31,
            (1 << 32) - 1, 1 << 40, 1 << 62, v + 8, v - 8, v + 4096]
    out: list[int] = []
    for x in cand:
        if 0 <= x <= top and x not in out:
            out.append(x)
    return out


def _put(data: bytes, f: Field, value: int) -> bytes:
    if f.offset + f.size > len(data):
        return data
    raw = value.to_bytes(f.size, "big" if f.big_endian else "little")
    return data[: f.offset] + raw + data[f.offset + f.size :]


def _lines(data: bytes) -> list[str]:
    return data.decode("utf-8", "surrogateescape").split("\n")


def _join(lines: list[str]) -> bytes:
    return "\n".join(lines).encode("utf-8", "surrogateescape")


_SPLIT_SEPS = (",", " ", "\t", ";", ", ", "  ")


def _split(line: str) -> tuple[list[str], str]:
    for sep in (",", "\t", " "):
        if sep in line.strip():
            return line.split(sep), sep
    return [line], " "


def _line_op(seed: Seed, data: bytes, op: Op) -> bytes:
    kind = op[0]
    lines = _lines(data)
    n = len(lines)
    if kind == "line_drop":
        del lines[op[1] % n]
    elif kind == "line_dup":
        i = op[1] % n
        lines.insert(i, lines[i])
    elif kind == "line_swap":
        i, j = op[1] % n, op[2] % n
        lines[i], lines[j] = lines[j], lines[i]
    elif kind == "line_reverse":
        lines.reverse()
    elif kind == "col_drop":  # from every line (all rows lose one column)
        c = op[1]
        out = []
        for ln in lines:
            parts, sep = _split(ln)
            if len(parts) > 1:
                del parts[c % len(parts)]
            out.append(sep.join(parts))
        lines = out
    elif kind == "col_dup":
        c = op[1]
        out = []
        for ln in lines:
            parts, sep = _split(ln)
            k = c % len(parts)
            parts.insert(k, parts[k])
            out.append(sep.join(parts))
        lines = out
    elif kind in ("token", "cell_drop", "stamp_copy"):
        i = op[1] % n
        parts, sep = _split(lines[i])
        k = op[2] % len(parts)
        if kind == "token":
            tokens = seed.context.get("tokens", TRAJ_TOKENS)
            # YAML: replace the value after "key:" (or the k-th word)
            if ":" in lines[i] and seed.context.get("yaml"):
                head, _, _ = lines[i].partition(":")
                lines[i] = f"{head}: {tokens[op[3] % len(tokens)]}"
            else:
                parts[k] = tokens[op[3] % len(tokens)]
                lines[i] = sep.join(parts)
        elif kind == "cell_drop":
            if len(parts) > 1:
                del parts[k]
            lines[i] = sep.join(parts)
        else:  # the stamp (first column) of the previous line: repeated or backwards stamps
            prev = _split(lines[(i - 1 - op[2] % 3) % n])[0]
            parts[0] = prev[0]
            lines[i] = sep.join(parts)
    elif kind == "seps":
        sep = _SPLIT_SEPS[op[1] % len(_SPLIT_SEPS)]
        lines = [sep.join(_split(ln)[0]) for ln in lines]
    elif kind == "comment":
        lines.insert(op[1] % (n + 1), ("# c", "% c", "// c", "   ", "", "#", "\x0c", "\u2028")[op[2] % 8])
    elif kind == "indent":  # YAML: shift a line's indentation
        i = op[1] % n
        lines[i] = " " * (op[2] % 5) + lines[i].lstrip()
    elif kind == "long_line":
        lines.insert(op[1] % (n + 1), " ".join(["1.0"] * (1000 + op[2] % 20000)))
    return _join(lines)


def _encode(data: bytes, op: Op) -> bytes:
    name = ENCODINGS[op[1] % len(ENCODINGS)]
    text = data.decode("utf-8", "replace").replace("e", "é") if op[2] % 2 else data.decode("utf-8", "replace")
    try:
        return text.encode(name, "replace")
    except (UnicodeError, LookupError):
        return data


def apply_op(seed: Seed, case: Case, op: Op) -> Case:
    """One mutation of ``case`` (positions are taken modulo the current size)."""
    data = case.data
    n = len(data)
    kind = op[0]
    if kind == "field":  # a message field (images)
        names = seed.context.get("field_values", {})
        if names:
            name = sorted(names)[op[1] % len(names)]
            values = names[name](seed, case)
            return Case(data, {**case.overrides, name: values[op[2] % len(values)]})
        return case
    if kind == "cut":
        cuts = seed.boundaries or (0, n)
        return Case(data[: min(cuts[op[1] % len(cuts)], n)], case.overrides)
    if kind == "cut_at":
        return Case(data[: op[1] % (n + 1)], case.overrides)
    if kind == "empty":
        return Case(b"", case.overrides)
    if n == 0:
        return case
    if kind == "flip":
        i = op[1] % n
        return Case(data[:i] + bytes([data[i] ^ (1 << (op[2] % 8))]) + data[i + 1 :], case.overrides)
    if kind == "set":
        i = op[1] % n
        return Case(data[:i] + bytes([op[2] % 256]) + data[i + 1 :], case.overrides)
    if kind == "lie":
        if not seed.fields:
            return case
        f = seed.fields[op[1] % len(seed.fields)]
        values = lies(f, data)
        out = _put(data, f, values[op[2] % len(values)])
        if op[3] % 2 and seed.fix is not None:
            out = seed.fix(out)
        return Case(out, case.overrides)
    if kind in ("drop", "dup"):
        b = [x for x in seed.boundaries if x <= n] or [0, n]
        if len(b) < 2:
            return case
        i = op[1] % (len(b) - 1)
        lo, hi = b[i], b[i + 1]
        out = data[:lo] + data[hi:] if kind == "drop" else data[:hi] + data[lo:hi] + data[hi:]
        return Case(out, case.overrides)
    if kind == "insert":
        i = op[1] % (n + 1)
        return Case(data[:i] + BLOBS[op[2] % len(BLOBS)] + data[i:], case.overrides)
    if kind == "prefix":
        return Case(BLOBS[op[1] % len(BLOBS)] + data, case.overrides)
    if kind == "delete":
        i = op[1] % n
        return Case(data[:i] + data[i + 1 + op[2] % 64 :], case.overrides)
    if kind == "random_bytes":
        rng = random.Random(op[1])
        return Case(rng.randbytes(1 + op[2] % 4096), case.overrides)
    if kind == "crlf":
        return Case(data.replace(b"\n", (b"\r\n", b"\r", b"\n\r")[op[1] % 3]), case.overrides)
    if kind == "encode":
        return Case(_encode(data, op), case.overrides)
    if kind.startswith(("line_", "col_")) or kind in ("token", "cell_drop", "stamp_copy", "seps", "comment", "indent",
                                                       "long_line"):
        return Case(_line_op(seed, data, op), case.overrides)
    raise ValueError(f"unknown mutation {op!r}")


def apply_ops(seed: Seed, ops: Sequence[Op]) -> Case:
    """The seed after the mutations ``ops``, in order."""
    case = Case(seed.data)
    for op in ops:
        case = apply_op(seed, case, op)
    return case


#: (op name, number of integer arguments) of the byte-level mutations
BINARY_OPS: tuple[tuple[str, int], ...] = (
    ("cut", 1), ("cut_at", 1), ("flip", 2), ("set", 2), ("lie", 3), ("lie", 3), ("lie", 3), ("drop", 1), ("dup", 1),
    ("insert", 2), ("prefix", 1), ("delete", 2), ("flip", 2), ("cut", 1),
)
TEXT_OPS: tuple[tuple[str, int], ...] = (
    ("line_drop", 1), ("line_dup", 1), ("line_swap", 2), ("line_reverse", 0), ("col_drop", 1), ("col_dup", 1),
    ("token", 3), ("token", 3), ("token", 3), ("cell_drop", 2), ("stamp_copy", 2), ("seps", 1), ("comment", 2),
    ("indent", 2), ("crlf", 1), ("encode", 2), ("prefix", 1), ("insert", 2), ("flip", 2), ("cut_at", 1), ("cut", 1),
    ("delete", 2), ("long_line", 2),
)
RARE_OPS: tuple[tuple[str, int], ...] = (("empty", 0), ("random_bytes", 2))


def op_table(seed: Seed) -> tuple[tuple[str, int], ...]:
    ops = TEXT_OPS if seed.text else BINARY_OPS
    if seed.context.get("field_values"):
        ops = ops + (("field", 2),) * 6
    return ops


def random_ops(rng: random.Random, seed: Seed, max_ops: int = 3) -> list[Op]:
    """A random mutation of ``seed`` (the bench's mutator: plain ``random``, fast)."""
    table = op_table(seed)
    out: list[Op] = []
    for _ in range(rng.randint(1, max_ops)):
        if rng.random() < 0.01:
            name, nargs = RARE_OPS[rng.randrange(len(RARE_OPS))]
        else:
            name, nargs = table[rng.randrange(len(table))]
        args: list[int] = []
        for k in range(nargs):
            if name == "lie" and k == 2:
                args.append(rng.randrange(2))
            elif name in ("flip", "set", "insert", "delete", "cut_at", "token", "cell_drop", "stamp_copy") and k == 0:
                args.append(rng.randrange(1 << 24))
            else:
                args.append(rng.randrange(1 << 16))
        out.append((name, *args))
    return out


def ops_strategy(seed: Seed, max_ops: int = 3) -> Any:
    """Hypothesis strategy of mutations of ``seed`` (same op tuples as :func:`random_ops`)."""
    from hypothesis import strategies as st

    table = op_table(seed) + RARE_OPS
    one = st.one_of(*[
        st.tuples(st.just(name), *[st.integers(0, 1 << 24) for _ in range(nargs)]) for name, nargs in dict.fromkeys(table)
    ])
    return st.lists(one, min_size=1, max_size=max_ops)


# ======================================================================================
# targets
# ======================================================================================
@contextmanager
def memory_ceiling(extra_bytes: int = 2 << 30) -> Iterator[None]:
    """Cap this process's address space at its current size plus ``extra_bytes`` (Linux):
    a reader that believes a lying length and allocates gigabytes fails with MemoryError
    instead of going unnoticed (untouched allocations cost no RAM with overcommit)."""
    try:
        import resource

        with open("/proc/self/statm") as fh:
            vm = int(fh.read().split()[0]) * resource.getpagesize()
        old = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        yield
        return
    limit = vm + extra_bytes
    if old[1] != resource.RLIM_INFINITY:
        limit = min(limit, old[1])
    resource.setrlimit(resource.RLIMIT_AS, (limit, old[1]))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, old)


class Target:
    """A reader under fuzzing: its seeds, its scratch folder, and :meth:`run` on one case."""

    name = ""
    documented: tuple[type[BaseException], ...] = (BadInput,)

    def __init__(self, seeds: list[Seed], scratch: Path) -> None:
        self.seeds = seeds
        self.scratch = scratch
        scratch.mkdir(parents=True, exist_ok=True)

    def run(self, seed: Seed, case: Case) -> str:
        """``ACCEPTED`` or ``REJECTED`` (a documented error); anything else raises."""
        try:
            self.check(seed, case)
        except self.documented as exc:
            one_line(exc)
            return REJECTED
        return ACCEPTED

    def check(self, seed: Seed, case: Case) -> None:
        raise NotImplementedError


def one_line(exc: BaseException) -> None:
    """A documented error must read as one non-empty line (the CLI prints it as is), and must not
    stand for a MemoryError: a reader checks a length against the size of the data before it
    allocates (under :func:`memory_ceiling` a length that lies shows up as a MemoryError)."""
    text = str(exc)
    assert text.strip(), f"empty message from {type(exc).__name__}"
    assert "\n" not in text.strip() and "\r" not in text.strip(), f"multi-line message: {text[:300]!r}"
    assert "Traceback" not in text, text[:300]
    cause: BaseException | None = exc
    for _ in range(50):
        if cause is None:
            break
        assert not isinstance(cause, MemoryError), f"allocation for a lying length: {text[:200]}"
        cause = cause.__cause__ or cause.__context__


# ------------------------------------------------------------------------- trajectories
def _tum_rows(n: int = 12) -> list[list[float]]:
    rows = []
    for i in range(n):
        a = 0.1 * i
        rows.append([1.7e9 + 0.05 * i, math.cos(a), math.sin(a), 1.0 + 0.01 * i, 0.0, 0.0, math.sin(a / 2), math.cos(a / 2)])
    return rows


def trajectory_seeds() -> list[Seed]:
    """TUM, EuRoC (estimate and 17-column ground truth) and KITTI (with and without a times file)."""
    rows = _tum_rows()
    tum = "# timestamp tx ty tz qx qy qz qw\n" + "".join(" ".join(f"{v:.9f}" for v in r) + "\n" for r in rows)
    euroc_head = "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"
    euroc = euroc_head + "\n" + "".join(
        f"{round(r[0] * 1e9)}," + ",".join(f"{v:.9g}" for v in (*r[1:4], r[7], *r[4:7])) + "\n" for r in rows
    )
    gt = euroc_head + ",v_x,v_y,v_z,bw_x,bw_y,bw_z,ba_x,ba_y,ba_z\n" + "".join(
        f"{round(r[0] * 1e9)}," + ",".join(f"{v:.9g}" for v in (*r[1:4], r[7], *r[4:7], *([0.01] * 9))) + "\n" for r in rows
    )
    from mavtool.geometry import quat_wxyz_to_matrix

    kitti_lines = []
    for r in rows:
        R = quat_wxyz_to_matrix(np.array([r[7], r[4], r[5], r[6]]))
        T = np.column_stack([R, r[1:4]])
        kitti_lines.append(" ".join(f"{v:.12e}" for v in T.reshape(-1)))
    kitti = "\n".join(kitti_lines) + "\n"
    times = "".join(f"{0.05 * i:.6f}\n" for i in range(len(rows)))
    seeds = []
    for name, text, ctx in [
        ("tum", tum, {"suffix": ".txt", "fmt": None}),
        ("tum-explicit", tum, {"suffix": ".tum", "fmt": "tum"}),
        ("euroc", euroc, {"suffix": ".csv", "fmt": None}),
        ("euroc-gt", gt, {"suffix": ".csv", "fmt": None}),
        ("kitti", kitti, {"suffix": ".txt", "fmt": None}),
        ("kitti-times", kitti, {"suffix": ".txt", "fmt": "kitti", "times": times.encode()}),
        ("kitti-times-file", times, {"suffix": ".txt", "fmt": "kitti", "poses": kitti.encode()}),
    ]:
        data = text.encode()
        seeds.append(Seed(name, data, text_layout(data), (), {**ctx, "tokens": TRAJ_TOKENS}, text=True))
    return seeds


#: what an accepted trajectory file guarantees (see mavtool.io.trajfile)
MAX_ABS_STAMP_S = 9.2e9
MAX_ABS_POSITION_M = 1e9


class TrajectoryTarget(Target):
    """``read_trajectory`` on a mutated TUM / EuRoC / KITTI file (and KITTI times file)."""

    name = "trajectory"

    def check(self, seed: Seed, case: Case) -> None:
        from mavtool.io.trajfile import read_trajectory

        ctx = seed.context
        path = self.scratch / f"traj{ctx['suffix']}"
        times = None
        if "poses" in ctx:  # the times file is the mutated one
            path.write_bytes(ctx["poses"])
            times = self.scratch / "times.txt"
            times.write_bytes(case.data)
        else:
            path.write_bytes(case.data)
            if "times" in ctx:
                times = self.scratch / "times.txt"
                times.write_bytes(ctx["times"])
        traj = read_trajectory(path, ctx["fmt"], times)
        check_trajectory(traj)


def check_trajectory(traj: Any) -> None:
    """The promises of an accepted trajectory: poses, finite, bounded, stamps non-decreasing, rotations."""
    n = len(traj)
    assert n >= 1
    assert traj.t.shape == (n,) and traj.p_W.shape == (n, 3) and traj.q_W_X.shape == (n, 4)
    assert np.isfinite(traj.t).all() and np.isfinite(traj.p_W).all() and np.isfinite(traj.q_W_X).all()
    assert (np.diff(traj.t) >= 0).all(), "stamps go backwards"
    assert (np.abs(traj.t) < MAX_ABS_STAMP_S).all(), "stamp beyond the int64-nanosecond range"
    assert (np.abs(traj.p_W) <= MAX_ABS_POSITION_M).all(), "absurd position"
    norm = np.linalg.norm(traj.q_W_X, axis=1)
    assert (norm >= 1e-6).all() and np.isfinite(norm).all()
    R = traj.R_W_X
    assert np.isfinite(R).all()
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
    assert err < 0.02, f"not a rotation ({err})"
    assert (np.linalg.det(R) > 0).all()


# ------------------------------------------------------------------------------ logs
def _log_records() -> list[tuple[str, str, int, Any]]:
    """Small content of every kind the readers decode: IMU, poses, TF, raw / compressed / depth images, a string."""
    from mavtool.io.image_encode import encode_compressed, encode_image
    from mavtool.io.serialize import TYPESTORE

    T = TYPESTORE.types
    t0 = 1_000_000_000_000

    def header(t: int, frame: str) -> Any:
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                                        frame_id=frame)

    def vec(x: float, y: float, z: float) -> Any:
        return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def quat(w: float, x: float, y: float, z: float) -> Any:
        return T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)

    recs: list[tuple[str, str, int, Any]] = []
    for i in range(12):
        t = t0 + i * 5_000_000
        imu = T["sensor_msgs/msg/Imu"](
            header=header(t, "imu"), orientation=quat(1.0, 0.0, 0.0, 0.0), orientation_covariance=np.zeros(9),
            angular_velocity=vec(0.01 * i, 0.0, 0.0), angular_velocity_covariance=np.zeros(9),
            linear_acceleration=vec(0.0, 0.0, 9.81), linear_acceleration_covariance=np.zeros(9),
        )
        recs.append(("/camera/imu", "sensor_msgs/msg/Imu", t + 1000, imu))
    for i in range(6):
        t = t0 + i * 10_000_000
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.1 * i, y=0.0, z=1.0),
                                           orientation=quat(math.cos(0.05 * i), 0.0, 0.0, math.sin(0.05 * i)))
        recs.append(("/vrpn_client_node/mav/pose", "geometry_msgs/msg/PoseStamped", t + 2000,
                     T["geometry_msgs/msg/PoseStamped"](header=header(t, "world"), pose=pose)))
        tr = T["geometry_msgs/msg/TransformStamped"](
            header=header(t, "world"), child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](translation=vec(0.1 * i, 0.0, 1.0), rotation=quat(1.0, 0.0, 0.0, 0.0)),
        )
        recs.append(("/tf", "tf2_msgs/msg/TFMessage", t + 3000, T["tf2_msgs/msg/TFMessage"](transforms=[tr])))
    static = T["geometry_msgs/msg/TransformStamped"](
        header=header(t0, "base_link"), child_frame_id="camera",
        transform=T["geometry_msgs/msg/Transform"](translation=vec(0.0, 0.0, 0.1), rotation=quat(1.0, 0.0, 0.0, 0.0)),
    )
    recs.append(("/tf_static", "tf2_msgs/msg/TFMessage", t0, T["tf2_msgs/msg/TFMessage"](transforms=[static])))
    y, x = np.mgrid[0:4, 0:6]
    for i in range(2):
        t = t0 + i * 33_000_000
        mono = encode_image((x * 10 + y + i).astype(np.uint8), "mono8", stamp_ns=t, frame_id="infra1")
        recs.append(("/camera/infra1/image_rect_raw", "sensor_msgs/msg/Image", t + 10, mono))
        depth = encode_image((1000 + x * 7 + y).astype(np.uint16), "16UC1", stamp_ns=t, frame_id="depth")
        recs.append(("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", t + 20, depth))
        png = encode_compressed(np.dstack([x * 9, y * 9, x + y]).astype(np.uint8), "png", encoding="rgb8", stamp_ns=t)
        recs.append(("/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage", t + 30, png))
        cd = encode_compressed((0.5 + 0.1 * x + 0.01 * y).astype(np.float32), "compressedDepth", encoding="32FC1",
                               stamp_ns=t)
        recs.append(("/camera/aligned_depth/image_raw/compressedDepth", "sensor_msgs/msg/CompressedImage", t + 40, cd))
    recs.append(("/chatter", "std_msgs/msg/String", t0 + 50_000_000, T["std_msgs/msg/String"](data="hello")))
    return recs


def _write_with_logwriter(path: Path, fmt: str, compression: str | None, chunk_size: int = 1500) -> None:
    from mavtool.io.writer import LogWriter

    recs = sorted(_log_records(), key=lambda r: r[2])
    with LogWriter(path, fmt, compression, chunk_size=chunk_size) as w:  # type: ignore[arg-type]
        for topic, msgtype, _t, _m in recs:
            w.add_topic(topic, msgtype)
        for topic, _msgtype, t, msg in recs:
            w.write(topic, t, msg)
        if fmt != "ros1":
            w.add_metadata("fuzz", {"seed": "1"})


def _write_with_mcap_library(path: Path, variant: str) -> None:
    from mcap.writer import CompressionType, IndexType, Writer

    from mavtool.io.serialize import ROS1_TYPESTORE, TYPESTORE, to_ros1

    ros1 = variant == "ros1"
    recs = sorted(_log_records(), key=lambda r: r[2])
    with path.open("wb") as f:
        if variant == "unchunked":
            w = Writer(f, use_chunking=False)
        elif variant == "unindexed":
            w = Writer(f, index_types=IndexType.NONE, use_chunking=False, use_statistics=False,
                       use_summary_offsets=False, repeat_channels=False, repeat_schemas=False)
        else:
            w = Writer(f, chunk_size=1024, compression=CompressionType.LZ4 if ros1 else CompressionType.ZSTD)
        w.start(profile="ros1" if ros1 else "ros2", library="mavtool-fuzz")
        ids: dict[str, int] = {}
        for topic, msgtype, _t, _m in recs:
            if topic not in ids:
                store = ROS1_TYPESTORE if ros1 else TYPESTORE
                text = store.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)[0]
                sid = w.register_schema(msgtype.replace("/msg/", "/") if ros1 else msgtype,
                                        "ros1msg" if ros1 else "ros2msg", text.encode())
                ids[topic] = w.register_channel(topic, "ros1" if ros1 else "cdr", sid)
        for i, (topic, msgtype, t, msg) in enumerate(recs):
            raw = ROS1_TYPESTORE.serialize_ros1(to_ros1(msg), msgtype) if ros1 else TYPESTORE.serialize_cdr(msg, msgtype)
            w.add_message(ids[topic], log_time=t, data=bytes(raw), publish_time=t, sequence=i)
        w.add_metadata("fuzz", {"seed": "1"})
        w.finish()


def _write_sqlite_bag(folder: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    from mavtool.io.serialize import TYPESTORE

    recs = sorted(_log_records(), key=lambda r: r[2])
    with Writer2(folder, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns: dict[str, Any] = {}
        for topic, msgtype, _t, _m in recs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=TYPESTORE)
        for topic, msgtype, t, msg in recs:
            w.write(conns[topic], t, TYPESTORE.serialize_cdr(msg, msgtype))


#: log seeds: name -> (how the seed is laid out for the target)
LOG_KINDS = (
    "mcap-zstd", "mcap-lz4", "mcap-none", "mcap-unchunked", "mcap-unindexed", "mcap-ros1", "mcap-lib-zstd",
    "ros1-lz4", "ros1-none", "ros1-bz2", "db3", "ros2-sqlite3", "ros2-sqlite3-metadata", "ros2-mcap",
    "ros2-mcap-metadata",
)


def log_seeds(root: Path) -> list[Seed]:
    """Small valid logs of every format the readers take, written under ``root``, with their layout."""
    root.mkdir(parents=True, exist_ok=True)
    seeds: list[Seed] = []

    def add(name: str, data: bytes, layout: tuple[tuple[int, ...], tuple[Field, ...]], ctx: dict[str, Any]) -> None:
        seeds.append(Seed(name, data, layout[0], layout[1], {**ctx, "top": top_boundaries(data)}))

    for name, comp in (("mcap-zstd", "zstd"), ("mcap-lz4", "lz4"), ("mcap-none", "none")):
        p = root / f"{name}.mcap"
        _write_with_logwriter(p, "mcap", comp)
        data = p.read_bytes()
        add(name, data, mcap_layout(data), {"file": "log.mcap"})
    for name, variant in (("mcap-unchunked", "unchunked"), ("mcap-unindexed", "unindexed"), ("mcap-ros1", "ros1"),
                          ("mcap-lib-zstd", "zstd")):
        p = root / f"{name}.mcap"
        _write_with_mcap_library(p, variant)
        data = p.read_bytes()
        add(name, data, mcap_layout(data), {"file": "log.mcap"})
    for name, comp in (("ros1-lz4", "lz4"), ("ros1-none", "none"), ("ros1-bz2", "zstd")):
        p = root / f"{name}.bag"
        _write_with_logwriter(p, "ros1", comp)
        data = p.read_bytes()
        add(name, data, ros1_layout(data), {"file": "log.bag"})
    sq = root / "ros2-sqlite3"
    _write_sqlite_bag(sq)
    (db3,) = sorted(sq.glob("*.db3"))
    data = db3.read_bytes()
    add("db3", data, sqlite_layout(data), {"file": "log.db3"})
    add("ros2-sqlite3", data, sqlite_layout(data), {"folder": sq, "member": db3.name})
    meta = (sq / "metadata.yaml").read_bytes()
    seeds.append(Seed("ros2-sqlite3-metadata", meta, text_layout(meta), (),
                      {"folder": sq, "member": "metadata.yaml", "yaml": True, "tokens": YAML_TOKENS}, text=True))
    m2 = root / "ros2-mcap"
    _write_with_logwriter(m2, "ros2", "zstd")
    (storage,) = sorted(m2.glob("*.mcap"))
    data = storage.read_bytes()
    add("ros2-mcap", data, mcap_layout(data), {"folder": m2, "member": storage.name})
    meta = (m2 / "metadata.yaml").read_bytes()
    seeds.append(Seed("ros2-mcap-metadata", meta, text_layout(meta), (),
                      {"folder": m2, "member": "metadata.yaml", "yaml": True, "tokens": YAML_TOKENS}, text=True))
    assert [s.name for s in seeds] == list(LOG_KINDS)
    return seeds


class LogTarget(Target):
    """``open_log`` + every message decoded (images too), ``log_summary``, the pose topic and a TF chain."""

    name = "logs"

    def _path(self, seed: Seed, data: bytes) -> Path:
        ctx = seed.context
        if "file" in ctx:
            for stale in self.scratch.glob("log.*"):
                if stale.name != ctx["file"]:
                    stale.unlink()
            p = self.scratch / ctx["file"]
            p.write_bytes(data)
            return p
        folder = self.scratch / seed.name
        if not folder.is_dir():
            shutil.copytree(ctx["folder"], folder)
        for f in ctx["folder"].iterdir():  # the other files pristine, the member mutated
            if f.name != ctx["member"]:
                shutil.copyfile(f, folder / f.name)
        (folder / ctx["member"]).write_bytes(data)
        return folder

    def run(self, seed: Seed, case: Case) -> str:
        from mavtool.io.log import open_log

        path = self._path(seed, case.data)
        try:
            log = open_log(path)
        except self.documented as exc:
            one_line(exc)
            return REJECTED
        outcome = ACCEPTED
        with log:
            for step in (self._summary, self._messages, self._poses):
                try:
                    step(log)
                except self.documented as exc:
                    one_line(exc)
                    outcome = REJECTED
        return outcome

    @staticmethod
    def _summary(log: Any) -> None:
        from mavtool.io.log_info import render_summary, summarize

        summary = summarize(log)
        render_summary(summary)
        for t in summary["topics"]:
            assert t["count"] >= 0
            if t["first"] is not None and t["last"] is not None:
                assert t["first"] <= t["last"]

    @staticmethod
    def _messages(log: Any) -> None:
        from mavtool.io.images import decode_message_image

        rejected: BadInput | None = None
        last = None
        for m in log.messages():
            assert m.topic in log.topics, m.topic
            assert last is None or m.log_time_ns >= last, "messages out of log-time order"
            last = m.log_time_ns
            try:
                m.decode()
                role = log.topics[m.topic].role
                if log.topics[m.topic].msgtype in ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"):
                    img = decode_message_image(m, path=log.path, depth_scale_m=0.001 if role == "depth" else None)
                    assert isinstance(img, np.ndarray) and img.ndim in (2, 3) and img.size > 0
            except BadInput as exc:  # one bad message: the others are still decoded
                one_line(exc)
                rejected = exc
        log.metadata()
        if rejected is not None:
            raise rejected

    @staticmethod
    def _poses(log: Any) -> None:
        from mavtool.io.poses import read_pose_log

        rejected: BadInput | None = None
        for topic in ("/vrpn_client_node/mav/pose", "/tf:world.camera", "/tf:world.base_link"):
            try:
                check_trajectory(read_pose_log(log, topic))
            except BadInput as exc:
                one_line(exc)
                rejected = exc
        if rejected is not None:
            raise rejected


# ---------------------------------------------------------------------------- images
def _int_values(name: str) -> Callable[[Seed, Case], list[Any]]:
    def values(seed: Seed, case: Case) -> list[Any]:
        v = int(case.overrides.get(name, seed.context["msg"][name]))
        out = [0, 1, 2, 3, v - 1, v + 1, v * 2, v // 2, 2**16, 2**31 - 1, 2**32 - 1, 2**31, 65535, 4096]
        return [x for x in out if 0 <= x < 2**32]
    return values


def _str_values(options: Sequence[str]) -> Callable[[Seed, Case], list[Any]]:
    def values(seed: Seed, case: Case) -> list[Any]:
        return list(options)
    return values


IMAGE_ENCODINGS = (
    "mono8", "8UC1", "mono16", "16UC1", "32FC1", "rgb8", "bgr8", "8UC3", "rgba8", "bgra8", "8UC4", "", "MONO8", "mono8 ",
    "64FC1", "8UC2", "16SC1", "yuv422", "bayer_rggb8", "\x00", "32FC3", "16UC3", "rgb16", "jpeg", "é",
)
IMAGE_FORMATS = (
    "png", "jpeg", "jpg", "16UC1; compressedDepth", "32FC1; compressedDepth png", "rgb8; jpeg compressed bgr8",
    "bgr8; png compressed bgr8", "rgba8; png compressed bgra8", "mono8; png compressed mono8", "", "tiff",
    "compressedDepth", "8UC1; compressedDepth", "mono16; png compressed mono16", ";", "; compressedDepth", " png ",
    "16UC1; compressedDepth rvl", "rgb8; jpeg compressed rgb8", "PNG", "bmp",
)


def image_seeds() -> list[Seed]:
    """Raw images of every encoding (padded rows, big-endian), PNG / JPEG, and compressedDepth 16UC1 / 32FC1."""
    from mavtool.io.image_encode import encode_compressed, encode_image
    from mavtool.io.images import ENCODINGS as IMG_ENCODINGS

    y, x = np.mgrid[0:5, 0:7]
    seeds: list[Seed] = []
    raw_fields = {"height": _int_values("height"), "width": _int_values("width"), "step": _int_values("step"),
                  "encoding": _str_values(IMAGE_ENCODINGS), "is_bigendian": lambda s, c: [0, 1, 2, 255]}
    for enc in IMG_ENCODINGS:
        kind, ch = IMG_ENCODINGS[enc]
        shape = (5, 7) if ch == 1 else (5, 7, ch)
        base = np.broadcast_to((x * 13 + y * 7)[..., None] if ch > 1 else x * 13 + y * 7, shape)
        arr = (base / 100.0 + 0.25).astype(np.float32) if kind == "f4" else base.astype(np.dtype(kind))
        if kind == "f4":
            arr = arr.copy()
            arr[0, 0] = np.nan
        for big, pad in ((False, 0), (True, 3)):
            msg = encode_image(arr, enc, bigendian=big, pad=pad)
            data = np.asarray(msg.data).tobytes()
            ctx = {"kind": "raw", "msg": {"height": msg.height, "width": msg.width, "step": msg.step,
                                          "encoding": enc, "is_bigendian": msg.is_bigendian},
                   "field_values": raw_fields}
            rows = tuple(range(0, len(data) + 1, msg.step))
            seeds.append(Seed(f"raw-{enc}-{'be' if big else 'le'}{pad}", data, rows, (), ctx))
    comp_fields = {"format": _str_values(IMAGE_FORMATS)}
    bgr = np.dstack([x * 30, y * 40, (x + y) * 15]).astype(np.uint8)
    for name, arr, fmt, enc in (
        ("png-rgb8", bgr, "png", "rgb8"), ("png-mono8", (x * 30).astype(np.uint8), "png", "mono8"),
        ("png-mono16", (x * 3000 + y).astype(np.uint16), "png", "mono16"),
        ("png-bgra8", np.dstack([bgr, np.full((5, 7), 200, np.uint8)]), "png", "bgra8"),
        ("jpeg-rgb8", bgr, "jpeg", "rgb8"), ("jpeg-mono8", (x * 30).astype(np.uint8), "jpeg", "mono8"),
        ("cdepth-16UC1", (1000 + x * 10 + y).astype(np.uint16), "compressedDepth", "16UC1"),
        ("cdepth-32FC1", (0.5 + 0.2 * x + 0.01 * y).astype(np.float32), "compressedDepth", "32FC1"),
    ):
        msg = encode_compressed(arr, fmt, encoding=enc)
        data = np.asarray(msg.data).tobytes()
        if fmt == "jpeg":
            layout = jpeg_layout(data)
            fix = None
        else:
            layout = png_layout(data, data.find(_PNG_MAGIC))
            fix = png_fix
        ctx = {"kind": "compressed", "msg": {"format": msg.format}, "field_values": comp_fields}
        seeds.append(Seed(name, data, layout[0], layout[1], ctx, fix=fix))
    # a bare PNG as compressedDepth (no 12-byte header), as some recorders write it
    msg = encode_compressed((1000 + x).astype(np.uint16), "png", encoding="mono16")
    data = np.asarray(msg.data).tobytes()
    layout = png_layout(data)
    seeds.append(Seed("cdepth-bare-png", data, layout[0], layout[1],
                      {"kind": "compressed", "msg": {"format": "16UC1; compressedDepth"}, "field_values": comp_fields},
                      fix=png_fix))
    return seeds


class ImageTarget(Target):
    """``decode_image`` (as it is, and as depth in metres) on a message with mutated fields and payload."""

    name = "images"

    def __init__(self, seeds: list[Seed], scratch: Path) -> None:
        super().__init__(seeds, scratch)
        from mavtool.io.log_decode import default_typestore

        types = default_typestore("ros2").types
        self._image = types["sensor_msgs/msg/Image"]
        self._compressed = types["sensor_msgs/msg/CompressedImage"]
        self._header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=2),
                                                    frame_id="cam")

    def run(self, seed: Seed, case: Case) -> str:
        outcome = ACCEPTED
        for depth in (None, 0.001):  # the outcome is that of the plain decode; depth may refuse a colour image
            try:
                self.check_one(seed, case, depth)
            except self.documented as exc:
                one_line(exc)
                if depth is None:
                    outcome = REJECTED
        return outcome

    def check_one(self, seed: Seed, case: Case, depth: float | None) -> None:
        from mavtool.io.images import decode_image

        fields = {**seed.context["msg"], **case.overrides}
        data = np.frombuffer(case.data, dtype=np.uint8)
        if seed.context["kind"] == "raw":
            msg = self._image(header=self._header, data=data, **fields)
        else:
            msg = self._compressed(header=self._header, data=data, **fields)
        img = decode_image(msg, depth_scale_m=depth, path="fuzz.mcap", topic="/camera/image")
        assert isinstance(img, np.ndarray) and img.ndim in (2, 3) and img.size > 0
        if seed.context["kind"] == "raw":
            assert img.shape[:2] == (fields["height"], fields["width"])
        if depth is not None:
            assert img.dtype == np.float32 and img.ndim == 2
            finite = img[np.isfinite(img)]
            assert (finite != 0).all()


# ------------------------------------------------------------------------------ YAML
def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def yaml_seeds() -> list[Seed]:
    """One YAML document of the defaults of every parameter class (flat, and in a section)."""
    import yaml

    from mavtool.params import param_classes

    seeds = []
    for cls in param_classes():
        try:
            defaults = cls()
        except TypeError:  # a class without defaults for every field
            continue
        doc = _plain(defaults)
        for section in (None, "section"):
            text = yaml.safe_dump({section: doc} if section else doc, sort_keys=False)
            data = text.encode()
            ctx = {"cls": cls, "section": section, "yaml": True, "tokens": YAML_TOKENS}
            seeds.append(Seed(f"{cls.__module__}.{cls.__qualname__}{'@' + section if section else ''}", data,
                              text_layout(data), (), ctx, text=True))
    return seeds


class YamlTarget(Target):
    """``load_yaml`` + ``params_from_document`` (and ``params_from_yaml`` with a section) on a mutated document."""

    name = "yaml"
    documented = (BadInput, ParamError)

    def check(self, seed: Seed, case: Case) -> None:
        from mavtool.params import load_yaml, params_from_document, params_from_yaml

        cls = seed.context["cls"]
        section = seed.context["section"]
        path = self.scratch / "params.yaml"
        path.write_bytes(case.data)
        if section is None:
            doc = load_yaml(path)
            params = params_from_document(cls, doc, path)
        else:
            params = params_from_yaml(cls, path, section)
        assert isinstance(params, cls)
        assert dataclasses.replace(params) == params  # what was accepted validates again


# ======================================================================================
# driving a target
# ======================================================================================
@contextmanager
def scratch_dir(prefix: str = "mavtool_fuzz_") -> Iterator[Path]:
    """A temporary folder in memory (/dev/shm) when there is one: every input is written to a file."""
    import tempfile

    shm = Path("/dev/shm")
    where = str(shm) if shm.is_dir() and os.access(shm, os.W_OK) else None
    with tempfile.TemporaryDirectory(prefix=prefix, dir=where) as tmp:
        yield Path(tmp)


@dataclass
class Tally:
    """Counts of one fuzzing run of a target."""

    inputs: int = 0
    rejected: int = 0
    accepted: int = 0
    undocumented: int = 0
    failures: list[tuple[str, list[Op], str]] = field(default_factory=list)


def make_targets(root: Path, names: Sequence[str] = ("trajectory", "logs", "images", "yaml")) -> dict[str, Target]:
    """The targets (with their seeds) under ``root``."""
    out: dict[str, Target] = {}
    for name in names:
        if name == "trajectory":
            out[name] = TrajectoryTarget(trajectory_seeds(), root / "trajectory")
        elif name == "logs":
            out[name] = LogTarget(log_seeds(root / "seeds"), root / "logs")
        elif name == "images":
            out[name] = ImageTarget(image_seeds(), root / "images")
        elif name == "yaml":
            out[name] = YamlTarget(yaml_seeds(), root / "yaml")
        else:
            raise ValueError(f"unknown target {name!r}")
    return out


def exhaustive_cases(seed: Seed) -> Iterator[list[Op]]:
    """Truncation at every record boundary (and one byte either side), every lie of every field."""
    for i in range(len(seed.boundaries)):
        yield [("cut", i)]
    for b in seed.boundaries:
        yield [("cut_at", b + 1)]
        if b:
            yield [("cut_at", b - 1)]
    for k, f in enumerate(seed.fields):
        for j in range(len(lies(f, seed.data))):
            yield [("lie", k, j, 0)]
            if seed.fix is not None:
                yield [("lie", k, j, 1)]
