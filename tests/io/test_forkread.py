"""Reading ahead in a forked process (mavtool.io.forkread): the same results in order, arrays
handed over through shared slots that are not reused while a result still holds them,
errors raised where they occurred (the contract shared with the reader thread is tested in
test_prefetch.py), and no child left behind."""

from __future__ import annotations

import itertools
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pytest

from mavtool.io.forkread import fork_available, forked

pytestmark = pytest.mark.skipif(not fork_available(), reason="needs fork (Linux)")

SLOT = 1 << 20  # bytes


def frame(k: int) -> dict[str, object]:
    """A result with two large arrays (through a slot), a small one and plain values."""
    rng = np.random.default_rng(k)
    depth = rng.integers(0, 65535, size=(240, 424), dtype=np.uint16)
    return {"k": k, "depth": depth, "counts": np.bincount(depth.ravel() // 700), "small": np.arange(k % 7)}


def same(a: dict[str, object], b: dict[str, object]) -> bool:
    return a["k"] == b["k"] and all(np.array_equal(a[x], b[x]) for x in ("depth", "counts", "small"))  # type: ignore[arg-type]


def _children() -> list[multiprocessing.process.BaseProcess]:
    return [p for p in multiprocessing.active_children() if p.name == "mavtool-reader"]


def test_results_in_order_with_slots_reused() -> None:
    # each result dropped before the next: 3 slots carry 40 frames
    n = 0
    for k, got in enumerate(forked(lambda: range(40), frame, n_slots=3, slot_bytes=SLOT)):
        assert same(got, frame(k))
        n += 1
    assert n == 40
    assert _children() == []


def test_results_kept_are_not_overwritten() -> None:
    """The consumer keeps every result: the child runs out of slots and, after waiting, sends
    the rest whole through the pipe; none of the kept arrays changes (a slot handed back too
    early would be overwritten by a later frame)."""
    kept = list(forked(lambda: range(12), frame, n_slots=4, slot_bytes=SLOT))
    assert len(kept) == 12
    for k, got in enumerate(kept):
        assert same(got, frame(k))
    # views of a result keep its slot too
    views = [got["depth"][10:20] for got in forked(lambda: range(10), frame, n_slots=2, slot_bytes=SLOT)]  # type: ignore[index]
    for k, v in enumerate(views):
        assert np.array_equal(v, frame(k)["depth"][10:20])  # type: ignore[index]


def test_results_too_large_for_a_slot_go_whole() -> None:
    got = list(forked(lambda: range(3), frame, n_slots=2, slot_bytes=1 << 16))
    assert all(same(g, frame(k)) for k, g in enumerate(got))


class Unpicklable(Exception):
    def __init__(self, a: int, b: int) -> None:  # pickling rebuilds it from args: fails
        super().__init__(f"{a}-{b}")


def test_error_that_cannot_be_pickled_arrives_as_its_text() -> None:
    def transform(x: int) -> int:
        raise Unpicklable(1, 2)

    with pytest.raises(RuntimeError, match="Unpicklable: 1-2"):
        list(forked(lambda: range(3), transform, n_slots=2, slot_bytes=SLOT))


def test_child_dying_is_an_error() -> None:
    def transform(x: int) -> int:
        if x == 2:
            os._exit(7)
        return x

    with pytest.raises(RuntimeError, match="exit code 7"):
        list(forked(lambda: range(100), transform, n_slots=2, slot_bytes=SLOT))
    assert _children() == []


def test_closing_early_stops_the_child() -> None:
    gen = forked(lambda: itertools.count(), frame, n_slots=2, slot_bytes=SLOT)
    assert [next(gen)["k"] for _ in range(3)] == [0, 1, 2]
    gen.close()
    assert _children() == []


def _sqlite_bag(path: Path) -> None:
    """A one-message rosbag2 with sqlite3 storage (rosbags' writer)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    msg = store.types["std_msgs/msg/String"](data="x")
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        w.write(conn, 1, store.serialize_cdr(msg, "std_msgs/msg/String"))


def test_logs_that_may_cross_a_fork(tmp_path: Path) -> None:
    """MCAP files, ROS 1 bags and ROS 2 bags with MCAP storage may; rosbag2 sqlite3 storage,
    as a folder or a bare .db3 file, may not (an SQLite connection must not cross a fork)."""
    from mavtool.io.log import open_log
    from mavtool.io.writer import LogWriter

    for fmt, name in (("mcap", "a.mcap"), ("ros1", "a.bag"), ("ros2", "a2")):
        with LogWriter(tmp_path / name, fmt) as w:  # type: ignore[arg-type]
            w.add_topic("/x", "std_msgs/msg/String")
        with open_log(tmp_path / name) as log:
            assert log.fork_safe, fmt
    _sqlite_bag(tmp_path / "sq")
    for p in (tmp_path / "sq", next((tmp_path / "sq").glob("*.db3"))):
        with open_log(p) as log:
            assert not log.fork_safe, p


def test_read_ahead_mode_of_run_detection() -> None:
    """The process by default; logs that may not cross a fork (sqlite3 storage) and callers
    running other threads in a thread; explicit choices kept, unknown ones refused."""
    from mavtool.perception.run import read_ahead_mode

    assert read_ahead_mode(True, True) == "process"
    assert read_ahead_mode(True, False) == "thread"
    assert read_ahead_mode("thread", True) == "thread"
    # a caller with other threads running gets the thread unless it asks for the process
    import threading

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert read_ahead_mode(True, True) == "thread"
        assert read_ahead_mode("process", True) == "process"
    finally:
        stop.set()
        other.join()
    assert read_ahead_mode(False, True) is None
    with pytest.raises(ValueError):
        read_ahead_mode("process", False)
    with pytest.raises(ValueError):
        read_ahead_mode("fork", True)


def test_on_idle_is_called_while_the_child_is_behind() -> None:
    import time

    def slow(x: int) -> int:
        time.sleep(0.002)
        return x

    idle: list[int] = []
    got = list(forked(lambda: range(50), slow, n_slots=2, slot_bytes=SLOT, on_idle=lambda: idle.append(1)))
    assert got == list(range(50))
    assert len(idle) >= 2  # at least before the first batch and once more


def test_child_ends_when_its_parent_is_killed(tmp_path: Path) -> None:
    """A consumer killed outright (no cleanup) leaves no reader behind: the child sees the
    pipes close and exits instead of waiting on them forever."""
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    script = tmp_path / "consumer.py"
    script.write_text(textwrap.dedent("""
        import itertools, multiprocessing, sys, time
        import numpy as np
        from mavtool.io.forkread import forked
        gen = forked(lambda: itertools.count(), lambda k: np.full(100_000, k, dtype=np.uint16), n_slots=2,
                     slot_bytes=1 << 20)
        next(gen)
        print(multiprocessing.active_children()[0].pid, flush=True)
        time.sleep(60)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    child = int(proc.stdout.readline())
    proc.send_signal(signal.SIGKILL)
    proc.wait()

    def running() -> bool:
        try:
            with open(f"/proc/{child}/status") as fh:
                return not any(line.startswith("State:") and "Z" in line for line in fh)  # a zombie has exited
        except FileNotFoundError:
            return False

    deadline = time.monotonic() + 10.0
    while running() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not running()


@pytest.mark.parametrize("window", [1, 3, 6])
def test_consumer_holding_a_window_of_results(window: int) -> None:
    """The consumer keeps the last ``window`` results (as run_detection keeps frames waiting for
    poses), sometimes more than there are slots, and is sometimes slower, sometimes faster than
    the child: every result it held is intact when it lets go of it, every result was made in
    the one child process (the reading ran ahead beside the consumer, never in it), and the
    stream ends. (A stall would hang here rather than take long: no wall-time bound is asserted.)"""
    import os
    import time

    rng = np.random.default_rng(window)
    pauses = rng.uniform(0, 0.002, size=(2, 60))

    def slow_frame(k: int) -> dict[str, object]:
        time.sleep(pauses[0, k])
        return {**frame(k), "pid": os.getpid()}

    held: list[dict[str, object]] = []
    makers: set[object] = set()
    for k, got in enumerate(forked(lambda: range(60), slow_frame, n_slots=3, slot_bytes=SLOT)):
        makers.add(got["pid"])
        held.append(got)
        time.sleep(pauses[1, k])
        if len(held) > window:
            old = held.pop(0)
            assert same(old, frame(int(old["k"])))  # type: ignore[call-overload]
    assert [h["k"] for h in held] == list(range(60 - window, 60))
    assert all(same(h, frame(int(h["k"]))) for h in held)  # type: ignore[call-overload]
    assert len(makers) == 1 and os.getpid() not in makers


def test_results_dropped_after_the_child_ended_write_nothing(tmp_path: Path) -> None:
    """Results kept past the end of the stream and dropped later do not hand their slots to
    the child that has gone: in a program with SIGPIPE at its default (which some hosts set)
    that write would kill the program."""
    import subprocess
    import sys
    import textwrap

    script = tmp_path / "consumer.py"
    script.write_text(textwrap.dedent("""
        import gc, signal, time
        import numpy as np
        from mavtool.io.forkread import forked
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
        kept = list(forked(lambda: range(6), lambda k: np.full(100_000, k, dtype=np.uint16), n_slots=8,
                           slot_bytes=1 << 20))
        time.sleep(0.3)  # the child has exited
        assert [int(a[0]) for a in kept] == list(range(6))
        del kept
        gc.collect()
        print("ok")
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
