"""Reading ahead in a forked process: results made in a child, large arrays in shared memory.

The reader thread of :mod:`mavtool.io.prefetch` shares the interpreter lock with the
consumer. When both sides are mostly Python (a log reader parsing records and
deserialising messages, a consumer making thousands of small numpy calls per second) the
two threads take turns instead of running side by side. :func:`forked` runs
``transform(item)`` for the items of ``make_items()`` in a child process made by ``fork``
(it inherits the open log and every closure, nothing is pickled to start it) and yields
the results in order.

Transport: each result is pickled with protocol 5. Its buffers of at least ``min_shared``
bytes (the pixels and maps of a depth frame) go out of band into a free slot of an
anonymous shared mapping made before the fork; the pickles travel in batches through a
pipe. In the consumer those arrays are views of the slot, which goes back to the child once
the last view is garbage (one weak reference per buffer, on the array exporting it; its
callback is a C method that only notes it, the consumer hands the slot back at its next
result or wait, so that no Python code runs in a callback, where a Ctrl-C would be lost),
so results may be kept as long as wanted. With every slot taken the child waits until the
consumer hands one back or says that it has had every batch sent and waits for more (it
says so before each wait): then the result travels whole through the pipe, as does one too
large for a slot. Slower, never stuck, and no timeouts.

Errors: an exception raised by ``make_items``, the iterable or ``transform`` in the child is
pickled and raised by the consumer at its position, after every earlier result, as with
:func:`mavtool.io.prefetch.prefetched`. Closing the generator early kills the child.

Signals: the child inherits the parent's Python handlers of SIGINT and SIGTERM (the command
line's turn them into KeyboardInterrupt and :class:`~mavtool.errors.Terminated`); in the
child they would stop the reading with a traceback of its own or be handed over as an error.
So the child runs with the default actions (a signal ends it quietly; a signal the parent
ignores stays ignored), set before it runs any Python code of its own: the two signals are
blocked around the fork and unblocked in the child once its handlers are reset. The
consumer handles them: Ctrl-C in a terminal reaches both processes, the consumer raises
KeyboardInterrupt and kills the child; a signal that ended the child alone (``kill`` of its
pid) is raised by the consumer as that interruption.
"""

from __future__ import annotations

import mmap
import multiprocessing
import pickle
import signal
import sys
import warnings
import weakref
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import Connection
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")
U = TypeVar("U")

#: results per pipe message (fewer, larger writes; the child sends early when it would wait)
BATCH = 16
#: pipe buffer asked for, bytes (Linux allows up to 1 MB unprivileged)
PIPE_BYTES = 1 << 20
#: the signals that stop a command (see the module docstring)
STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})


def fork_available() -> bool:
    """Whether :func:`forked` can run here: Linux with the ``fork`` start method."""
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


class _ChildFailure:
    """An exception of the child, pickled (or its text when it cannot be pickled)."""

    def __init__(self, exc: BaseException) -> None:
        try:
            self.payload = pickle.dumps(exc)
            pickle.loads(self.payload)  # the consumer must be able to rebuild it
        except Exception:
            self.payload = pickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))

    def exception(self) -> BaseException:
        exc = pickle.loads(self.payload)
        assert isinstance(exc, BaseException)
        return exc


def _widen(conn: Connection, size: int = PIPE_BYTES) -> None:
    """Give the pipe under ``conn`` up to ``size`` bytes of buffer (Linux; else left as is):
    the child then runs on while the consumer is busy with a batch instead of blocking once
    the default 64 kB are full."""
    try:
        import fcntl

        fcntl.fcntl(conn.fileno(), fcntl.F_SETPIPE_SZ, size)
    except (ImportError, AttributeError, OSError):  # not Linux, or above /proc/sys/fs/pipe-max-size
        pass


def _quiet_signals() -> None:
    """In the child: the default action for SIGINT and SIGTERM (unless ignored), then unblocked."""
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def _interruption(exitcode: int | None) -> BaseException | None:
    """The interruption to raise for a child ended by SIGINT or SIGTERM (exit code -signum)."""
    from mavtool.errors import Terminated

    if exitcode == -signal.SIGINT:
        return KeyboardInterrupt()
    if exitcode == -signal.SIGTERM:
        return Terminated()
    return None


def _pickle_split(obj: object, min_shared: int) -> tuple[bytes, list[pickle.PickleBuffer]]:
    """``obj`` pickled (protocol 5) without its buffers of at least ``min_shared`` bytes, and those."""
    large: list[pickle.PickleBuffer] = []

    def keep_large(buf: pickle.PickleBuffer) -> bool:
        if buf.raw().nbytes >= min_shared:
            large.append(buf)
            return False  # out of band
        return True

    return pickle.dumps(obj, protocol=5, buffer_callback=keep_large), large


def _child(
    make_items: Callable[[], Iterable[T]], transform: Callable[[T], Any], out: Connection, back: Connection,
    parent_ends: tuple[Connection, Connection], shared: mmap.mmap, n_slots: int, slot_bytes: int,
    min_shared: int,
) -> None:
    """The child: results to ``out`` in batches; slot numbers handed back arrive on ``back``."""
    _quiet_signals()
    for conn in parent_ends:  # inherited: closed, so that a dead parent is seen (EOF, EPIPE), not waited for
        conn.close()
    view = memoryview(shared)
    free = list(range(n_slots - 1, -1, -1))  # a stack: the fewest slots touched
    batch: list[tuple[Any, ...]] = []

    sent = 0  # batches sent
    hungry_at = -1  # the most batches the consumer had received when it last waited for more

    def take_in(msg: bytes) -> None:
        """What came back: a slot handed back (4 bytes) or a request for more (8 bytes: the
        number of batches the consumer had received when it asked)."""
        nonlocal hungry_at
        if len(msg) == 8:
            hungry_at = max(hungry_at, int.from_bytes(msg, "little"))
        else:
            free.append(int.from_bytes(msg, "little"))

    def drain() -> None:
        while back.poll():
            take_in(back.recv_bytes())

    def flush() -> None:
        nonlocal sent
        if batch:
            out.send_bytes(pickle.dumps(batch, protocol=5))
            batch.clear()
            sent += 1
        drain()  # keeps the pipe back from filling up with requests

    def take_slot() -> int | None:
        """A free slot; None when the consumer waits for results while holding every slot."""
        drain()
        if not free:
            flush()  # the consumer may need these before it lets go of a slot
        while not free:
            if hungry_at == sent:  # it has had everything and waits for more: send in band
                return None
            take_in(back.recv_bytes())  # busy: wait until it hands a slot back or asks for more
        return free.pop()

    try:
        for item in make_items():
            obj = transform(item)
            data, large = _pickle_split(obj, min_shared)
            sizes = [b.raw().nbytes for b in large]
            spans: list[tuple[int, int]] = []
            end = 0
            for n in sizes:
                spans.append((end, n))
                end = (end + n + 63) // 64 * 64  # 64-byte aligned buffers
            slot = take_slot() if large and end <= slot_bytes else None
            if slot is None:
                if large:
                    data = pickle.dumps(obj, protocol=5)  # whole, in band
                batch.append((data, None, None))
            else:
                base = slot * slot_bytes
                for b, (o, n) in zip(large, spans, strict=True):
                    view[base + o:base + o + n] = b.raw()
                batch.append((data, slot, spans))
            if len(batch) >= BATCH:
                flush()
        batch.append((None, "end", None))
    except BaseException as exc:  # handed over in order, raised by the consumer
        batch.append((None, "error", _ChildFailure(exc)))
    try:
        flush()
    except OSError:  # the consumer is gone (killed): nobody to tell
        pass


def forked(
    make_items: Callable[[], Iterable[T]],
    transform: Callable[[T], U],
    n_slots: int,
    slot_bytes: int,
    min_shared: int = 1 << 16,
    on_idle: Callable[[], object] | None = None,
) -> Iterator[U]:
    """``transform(x)`` for every x of ``make_items()``, in order, computed in a forked child.

    Args:
        make_items: called in the child: the items (e.g. a log's message stream, from a
            log opened before the call: the child inherits it; the caller must not read
            that log while the generator runs).
        transform: applied to every item in the child; its results must pickle.
        n_slots, slot_bytes: the shared slots (a result's large buffers share one slot);
            more than the consumer holds at once, or results go through the pipe.
        min_shared: buffers of at least this many bytes go through a slot.
        on_idle: called (here, in the consumer's thread) whenever the next result has not
            arrived yet, before waiting for it: the consumer's chance to do work it holds
            back (e.g. a partial batch) instead of idling while the child reads.
    Yields:
        the results in order; an exception of the child is raised here in its place.
    Raises:
        RuntimeError: if the child dies without a word (killed, out of memory).
    """
    if not fork_available():
        raise RuntimeError("forked reading needs fork (Linux)")
    shared = mmap.mmap(-1, n_slots * slot_bytes)  # MAP_SHARED | MAP_ANONYMOUS: seen by the child
    out_r, out_w = multiprocessing.Pipe(duplex=False)
    back_r, back_w = multiprocessing.Pipe(duplex=False)
    _widen(out_w)
    ctx = multiprocessing.get_context("fork")
    proc = ctx.Process(
        target=_child, name="mavtool-reader", daemon=True,
        args=(make_items, transform, out_w, back_r, (out_r, back_w), shared, n_slots, slot_bytes, min_shared),
    )
    # SIGINT and SIGTERM wait until the child has its own handlers (see the module docstring);
    # one that arrives meanwhile is raised below, where the finally clause stops the child
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        with warnings.catch_warnings():
            # Python >= 3.12 warns on fork with threads running (numpy's BLAS pool): the child
            # runs only the reading code above, which takes none of their locks
            warnings.simplefilter("ignore", DeprecationWarning)
            proc.start()
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        raise
    out_w.close()
    back_r.close()
    held = [0] * n_slots  # buffers of each slot still alive in the consumer
    finished = False
    received = 0  # batches received

    # the exporting arrays that became garbage, appended by their weak references' callback
    freed: list[weakref.ref[np.ndarray]] = []
    # by id (a reference hashes as its array, which does not hash); keeps the references alive
    slot_of: dict[int, tuple[weakref.ref[np.ndarray], int]] = {}

    def hand_back() -> None:
        """Slots whose buffers are all garbage go back to the child."""
        while freed:
            _, slot = slot_of.pop(id(freed.pop()))
            held[slot] -= 1
            if held[slot] == 0:
                try:
                    back_w.send_bytes(slot.to_bytes(4, "little"))
                except OSError:  # the child died
                    pass

    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a signal that came meanwhile is raised here
        while True:
            hand_back()
            if not out_r.poll():
                if on_idle is not None:
                    on_idle()
                hand_back()
                if not out_r.poll():  # about to wait: a child waiting for a slot sends in band instead
                    try:
                        back_w.send_bytes(received.to_bytes(8, "little"))
                    except OSError:  # the child is gone: recv below says how
                        pass
            try:
                batch = pickle.loads(out_r.recv_bytes())
                received += 1
            except EOFError as exc:
                proc.join(1.0)
                stop = _interruption(proc.exitcode)
                if stop is not None:  # the child alone got the signal
                    raise stop from exc
                raise RuntimeError(f"the reader process ended unexpectedly (exit code {proc.exitcode})") from exc
            for data, slot, spans in batch:
                hand_back()
                if slot == "end":
                    finished = True
                    return
                if slot == "error":
                    finished = True
                    raise spans.exception()
                if slot is None:
                    yield pickle.loads(data)
                    continue
                base = slot * slot_bytes
                # one exporting array per buffer: the result's arrays keep it alive (a memoryview
                # would not be kept: numpy takes its own view of the exporter behind it)
                bufs = [np.frombuffer(shared, dtype=np.uint8, count=n, offset=base + o) for o, n in spans]
                held[slot] = len(bufs)
                for b in bufs:
                    ref = weakref.ref(b, freed.append)
                    slot_of[id(ref)] = (ref, slot)
                obj = pickle.loads(data, buffers=bufs)
                del bufs, b  # the result's arrays alone keep the slot now
                yield obj
    finally:
        if finished:
            proc.join(5.0)  # it has sent everything and is exiting
        if proc.is_alive():  # closed early (or stuck): stop it
            proc.kill()
        proc.join()
        out_r.close()
        back_w.close()  # results still alive no longer hand their slots back (nobody to take them)
