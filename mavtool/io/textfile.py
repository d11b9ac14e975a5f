"""Text files given to the commands (YAML parameters, transforms, csv tables): read as UTF-8 or refused.

A file of binary or Latin-1 bytes would otherwise fail deep inside a parser with a
``UnicodeDecodeError``; :func:`read_text` and :func:`check_utf8` name the file and the line of
the first bad byte instead (BadInput, exit code 3). :func:`check_utf8` reads in chunks, so a
large table is never held twice in memory.
"""

from __future__ import annotations

import codecs
import os
from pathlib import Path

from mavtool.errors import BadInput

#: bytes read at a time while checking that a file is UTF-8 text
_TEXT_CHUNK = 1 << 24


def _bad_byte(path: Path, data: bytes, start: int, lines_before: int = 0) -> BadInput:
    line = lines_before + data[:start].count(b"\n") + 1
    return BadInput(path, f"not a UTF-8 text file (line {line}, byte 0x{data[start]:02x})")


def read_text(path: str | os.PathLike[str], what: str = "file") -> str:
    """The UTF-8 text of ``path``; BadInput for a missing file, a folder, an unreadable or non-UTF-8 file."""
    p = Path(path)
    if p.is_dir():
        raise BadInput(p, f"is a folder, not a {what}")
    try:
        raw = p.read_bytes()
    except FileNotFoundError as err:
        raise BadInput(p, f"no such {what}") from err
    except OSError as exc:
        raise BadInput(p, f"cannot read the {what} ({exc.strerror or exc})") from exc
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _bad_byte(p, raw, exc.start) from exc


def check_utf8(path: str | os.PathLike[str]) -> None:
    """BadInput naming the line of the first byte of ``path`` that is not UTF-8 text (read in chunks)."""
    path = Path(path)
    dec = codecs.getincrementaldecoder("utf-8")()
    lines = 0
    try:
        with path.open("rb") as fh:
            while True:
                chunk = fh.read(_TEXT_CHUNK)
                buffered = dec.getstate()[0]
                try:
                    dec.decode(chunk, final=not chunk)
                except UnicodeDecodeError as exc:
                    raise _bad_byte(path, buffered + chunk, exc.start, lines) from exc
                if not chunk:
                    return
                lines += chunk.count(b"\n")
    except OSError as exc:
        raise BadInput(path, f"cannot read: {exc.strerror or exc}") from exc
