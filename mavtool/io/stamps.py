"""Header stamps of decoded ROS messages as int64 nanoseconds.

Decoded messages from every log kind look like rosbags' dataclasses: a ``Time`` has
``sec`` and ``nanosec`` (ROS 1 ``time`` is mapped to the same shape). Objects with the
ROS 1 / genpy spelling ``secs`` / ``nsecs`` are accepted too.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mavtool.errors import BadInput


class StampError(BadInput, TypeError):
    """A message whose header has no usable stamp: bad input (exit 3), and a TypeError as before."""


def _parts(header_or_time: Any) -> tuple[Any, Any]:
    t = getattr(header_or_time, "stamp", header_or_time)
    if hasattr(t, "sec") and hasattr(t, "nanosec"):
        return t.sec, t.nanosec
    if hasattr(t, "secs") and hasattr(t, "nsecs"):
        return t.secs, t.nsecs
    kind = getattr(t, "__msgtype__", type(t).__name__)
    raise StampError(None, f"not a ROS header or time: {kind} has no sec / nanosec fields")


def stamp_ns(header_or_time: Any) -> int:
    """``header.stamp`` (or a Time itself) -> int nanoseconds since the epoch of the log.

    Raises:
        StampError: (a BadInput and a TypeError) the object has neither a ``stamp`` nor
            ``sec``/``nanosec`` fields, or they are not whole numbers.
    """
    sec, nsec = _parts(header_or_time)
    try:
        return int(sec) * 1_000_000_000 + int(nsec)
    except (TypeError, ValueError, OverflowError) as exc:
        raise StampError(None, f"header stamp is not whole numbers (sec {sec!r}, nanosec {nsec!r})") from exc


def stamp_s(header_or_time: Any) -> float:
    """``sec + nanosec * 1e-9`` as float64 seconds, computed the way evo does it (parity of stamps)."""
    sec, nsec = _parts(header_or_time)
    try:
        return float(sec) + float(nsec) * 1e-9
    except (TypeError, ValueError, OverflowError) as exc:
        raise StampError(None, f"header stamp is not numbers (sec {sec!r}, nanosec {nsec!r})") from exc


def ns_to_s(ns: np.ndarray | int) -> np.ndarray | float:
    """int64 nanoseconds -> float64 seconds (sec + nanosec * 1e-9, split to keep precision)."""
    a = np.asarray(ns, dtype=np.int64)
    out = (a // 1_000_000_000).astype(np.float64) + (a % 1_000_000_000).astype(np.float64) * 1e-9
    return float(out) if out.ndim == 0 else out


def check_increasing(path: Any, topic: str | None, t_ns: np.ndarray) -> None:
    """Raise BadInput naming the first message index where stamps go backwards (equal stamps pass)."""
    t = np.asarray(t_ns)
    back = np.diff(t) < 0
    if back.any():
        i = int(np.argmax(back)) + 1
        raise BadInput(path, f"header stamps go backwards at message index {i} ({t[i - 1]} -> {t[i]} ns)", topic)
