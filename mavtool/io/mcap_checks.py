"""Structure checks of MCAP files before the ``mcap`` library reads them, and bounded reads.

The library reads a length from the file and then that many bytes; a length that lies (a
flipped bit, a truncated file) would allocate up to 2^64 bytes first. These checks refuse
such files with a :class:`~mavtool.errors.BadInput` naming the damage: the magics, the
record lengths of the data section and of the summary, and each chunk's sizes against what
its compression can produce (:data:`MAX_RATIO`). :class:`BoundedFile` caps every read at
what is left in the file.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import IO, Any

from mavtool.errors import BadInput
from mavtool.io.mcap_records import MAGIC

#: log times are int64 nanoseconds everywhere in mavtool; MCAP stores uint64
MAX_LOG_TIME_NS = (1 << 63) - 1
OP_CHUNK = 0x06
#: most bytes one compressed byte of a chunk can stand for: a zstd RLE block holds 128 KiB in 4 bytes,
#: an lz4 match-length byte 255 bytes; uncompressed chunks hold what they store
MAX_RATIO = {"zstd": 1 << 15, "lz4": 256, "": 1}
#: slack on top of the ratio (frame headers, small chunks), bytes
RATIO_SLACK = 1 << 20


class BoundedFile:
    """A binary file whose reads never ask for more than what is left in it.

    The mcap library reads a length from the file and then that many bytes; a length that
    lies (a flipped bit, a truncated file) would allocate up to 2^64 bytes first. Wrapped,
    the read comes back short and the library reports the damage.
    """

    def __init__(self, f: IO[bytes], size: int) -> None:
        self._f = f
        self._size = size

    def read(self, n: int | None = -1) -> bytes:
        if n is None or n < 0:
            return self._f.read()
        return self._f.read(max(0, min(n, self._size - self._f.tell())))

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def seekable(self) -> bool:
        return True

    def readable(self) -> bool:
        return True

    def __getattr__(self, name: str) -> Any:
        return getattr(self._f, name)


def open_bounded(path: Path) -> tuple[IO[bytes], BoundedFile]:
    f = path.open("rb")
    return f, BoundedFile(f, path.stat().st_size)


def check_chunk(path: Path, f: IO[bytes] | BoundedFile, offset: int, size: int) -> tuple[int, int, str]:
    """(uncompressed size, compressed size, compression) of the Chunk record at ``offset``; BadInput unless it
    is plausible: its lengths within the file and its uncompressed size (and that its zstd /
    lz4 frame declares) within what the compressed bytes can hold (see MAX_RATIO), so that
    decompression allocates no more."""
    f.seek(offset)
    head = f.read(9 + 8 + 8 + 8 + 4 + 4)
    if len(head) < 41 or head[0] != OP_CHUNK:
        raise BadInput(path, f"corrupt MCAP file: no chunk record at byte {offset}")
    length, _start, _end, usize, _crc, clen = struct.unpack_from("<QQQQII", head, 1)
    if length > size - offset - 9 or clen > length:
        raise BadInput(path, f"corrupt MCAP file: the chunk at byte {offset} claims {length} bytes, "
                             f"{size - offset - 9} are left")
    compression = f.read(clen).decode("utf-8", "replace")
    (dlen,) = struct.unpack("<Q", f.read(8).ljust(8, b"\xff"))
    if dlen > length - 36 - clen:
        raise BadInput(path, f"corrupt MCAP file: the chunk at byte {offset} holds {length} bytes but claims "
                             f"{dlen} of data")
    ratio = MAX_RATIO.get(compression)
    if ratio is None:
        return usize, dlen, compression  # the library names the compression it does not know
    declared = [usize]
    frame = f.read(min(dlen, 32))
    if compression == "zstd":
        import zstandard

        try:
            content = zstandard.frame_content_size(frame)
        except zstandard.ZstdError as exc:
            raise BadInput(path, f"corrupt MCAP file: the chunk at byte {offset} is not zstd data ({exc})") from exc
        if content >= 0:
            declared.append(content)
    elif compression == "lz4":
        import lz4.frame

        try:
            content = int(lz4.frame.get_frame_info(frame).get("content_size", 0))
        except RuntimeError as exc:
            raise BadInput(path, f"corrupt MCAP file: the chunk at byte {offset} is not lz4 data ({exc})") from exc
        if content:
            declared.append(content)
    if compression == "" and usize != dlen:
        raise BadInput(path, f"corrupt MCAP file: the uncompressed chunk at byte {offset} says {usize} bytes, "
                             f"holds {dlen}")
    # a frame may declare less than the chunk holds (several frames), never more
    if max(declared) > ratio * dlen + RATIO_SLACK or max(declared) > usize:
        raise BadInput(path, f"corrupt MCAP file: the chunk at byte {offset} claims {max(declared)} uncompressed "
                             f"bytes from {dlen} bytes of {compression} data")
    return usize, dlen, compression


def check_summary(path: Path, f: IO[bytes] | BoundedFile, size: int) -> None:
    """BadInput when a record of the summary section (from the footer's summary start to the
    footer) claims more bytes than are left before the footer: other readers (rosbags) read
    those lengths as they stand. A footer or summary start that is not plausible is left to
    the readers, which say so."""
    footer = size - len(MAGIC) - 29
    if footer < len(MAGIC):
        return
    f.seek(footer)
    rec = f.read(29)
    if len(rec) < 29 or rec[0] != 0x02:
        return
    start = int.from_bytes(rec[9:17], "little")
    if not len(MAGIC) <= start <= footer:
        return
    pos = start
    while pos < footer:
        f.seek(pos)
        head = f.read(9)
        if len(head) < 9:
            break
        length = int.from_bytes(head[1:], "little")
        if length > footer - pos - 9:
            raise BadInput(path, f"corrupt MCAP file: the summary record at byte {pos} claims {length} bytes, "
                                 f"{max(footer - pos - 9, 0)} are left before the footer")
        pos += 9 + length


def check_records(path: Path, f: IO[bytes] | BoundedFile, size: int) -> None:
    """Walk the top-level records of an MCAP file (9 bytes read per record, chunks checked with
    :func:`check_chunk`): BadInput for a length that runs past the end."""
    pos = len(MAGIC)
    end = size - len(MAGIC)
    while pos < end:
        f.seek(pos)
        head = f.read(9)
        if len(head) < 9:
            raise BadInput(path, f"truncated MCAP file: it ends inside the record at byte {pos}")
        op, length = head[0], int.from_bytes(head[1:], "little")
        if length > end - pos - 9:
            raise BadInput(path, f"corrupt MCAP file: the record at byte {pos} claims {length} bytes, "
                                 f"{max(end - pos - 9, 0)} are left")
        if op == OP_CHUNK:
            check_chunk(path, f, pos, size)
        if op == 0x02:  # footer
            return
        pos += 9 + length


def check_mcap_file(path: Path) -> None:
    """Raise BadInput for an empty, non-MCAP or truncated file (checks both magics)."""
    size = path.stat().st_size
    if size == 0:
        raise BadInput(path, "empty file (0 bytes)")
    with path.open("rb") as f:
        head = f.read(8)
        if head != MAGIC:
            raise BadInput(path, "not an MCAP file (bad magic at start)")
        if size < 8 + 9 + 37:
            raise BadInput(path, "truncated MCAP file (too short for header and footer)")
        f.seek(-8, 2)
        if f.read(8) != MAGIC:
            raise BadInput(path, "truncated MCAP file (no footer / end magic: the file ends early)")
