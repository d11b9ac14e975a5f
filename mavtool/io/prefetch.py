"""Reading ahead: a log's messages read and decoded in a background thread.

Reading a log is chunk decompression (zstd, lz4, bz2: C code that releases the GIL), record
parsing and message deserialisation; a command that also computes on every message (numpy
and OpenCV release the GIL for their loops) then overlaps the two on a machine with more
than one core. :func:`prefetched` runs ``transform(item)`` for the items of an iterable in
one thread, ``ahead`` items at most in front of the consumer, and yields the results in order.

An exception raised by the iterable or by ``transform`` is raised by the consumer at the
position where it occurred (after every earlier result), so errors and their messages are
those of the plain loop. Closing the generator early (the consumer raised, or stopped)
stops the thread and waits for it: the log can then be closed safely.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")
U = TypeVar("U")

#: items read ahead of the consumer at most (a 424x240 depth frame with its U-depth map: ~0.75 MB)
AHEAD = 128

_END = object()


class _Failure:
    """An exception of the reader, handed to the consumer in order."""

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def prefetched(items: Iterable[T], transform: Callable[[T], U], ahead: int = AHEAD) -> Iterator[U]:
    """``transform(x)`` for every x of ``items``, in order, computed in a reader thread.

    Args:
        items: any iterable (e.g. a log's message stream); iterated in the reader thread only.
        transform: applied to every item in the reader thread (e.g. deserialisation).
        ahead: the most results waiting for the consumer (>= 1).
    Yields:
        the results, in the order of ``items``; an exception of ``items`` or ``transform`` is
        raised here once the results before it have been yielded.
    """
    if ahead < 1:
        raise ValueError("ahead must be >= 1")
    q: queue.Queue[object] = queue.Queue(maxsize=ahead)
    stop = threading.Event()

    def put(obj: object) -> bool:
        while not stop.is_set():
            try:
                q.put(obj, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def reader() -> None:
        try:
            for x in items:
                if not put(transform(x)):
                    return
        except BaseException as exc:  # handed over in order, raised by the consumer
            put(_Failure(exc))
            return
        put(_END)

    thread = threading.Thread(target=reader, name="mavtool-prefetch", daemon=True)
    thread.start()
    try:
        while True:
            obj = q.get()
            if obj is _END:
                return
            if isinstance(obj, _Failure):
                raise obj.exc
            yield obj  # type: ignore[misc]
    finally:
        stop.set()
        thread.join()
