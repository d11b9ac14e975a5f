"""Reading ahead in a background thread (mavtool.io.prefetch): same results, in order, and
errors raised where they occurred; the error contract also for the forked reader
(mavtool.io.forkread, whose own tests are in test_forkread.py)."""

from __future__ import annotations

import itertools
import multiprocessing
import threading
from collections.abc import Callable, Iterable, Iterator

import pytest

from mavtool.errors import BadInput
from mavtool.io.forkread import fork_available, forked
from mavtool.io.prefetch import prefetched


def _alive() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "mavtool-prefetch"]


def _children() -> list[multiprocessing.process.BaseProcess]:
    return [p for p in multiprocessing.active_children() if p.name == "mavtool-reader"]


@pytest.mark.parametrize("ahead", [1, 3, 64])
def test_results_in_order(ahead: int) -> None:
    assert list(prefetched(range(500), lambda x: x * x, ahead=ahead)) == [x * x for x in range(500)]
    assert _alive() == []


def _reader(kind: str) -> Callable[[Callable[[], Iterable[int]], Callable[[int], int]], Iterator[int]]:
    """The reading-ahead implementations, one contract: a thread (mavtool.io.prefetch) and a
    forked process (mavtool.io.forkread)."""
    if kind == "thread":
        return lambda items, transform: prefetched(items(), transform, ahead=8)
    if not fork_available():
        pytest.skip("needs fork (Linux)")
    return lambda items, transform: forked(items, transform, n_slots=2, slot_bytes=1 << 20)


READERS = ["thread", "process"]


@pytest.mark.parametrize("kind", READERS)
def test_error_of_the_stream_after_the_earlier_items(kind: str) -> None:
    def items() -> Iterator[int]:
        yield from range(5)
        raise BadInput("log.mcap", "damaged log, reading failed: bad chunk", "/depth")

    got: list[int] = []
    with pytest.raises(BadInput, match="bad chunk") as err:
        for x in _reader(kind)(items, lambda x: x):
            got.append(x)
    assert got == [0, 1, 2, 3, 4]
    # the error itself, with its fields (the process hands it over pickled)
    assert (err.value.path, err.value.topic, str(err.value)) == (
        "log.mcap", "/depth", "log.mcap: /depth: damaged log, reading failed: bad chunk")
    assert _alive() == [] and _children() == []


@pytest.mark.parametrize("kind", READERS)
def test_error_of_the_transform_at_its_item(kind: str) -> None:
    def transform(x: int) -> int:
        if x == 3:
            raise ValueError("item 3")
        return x

    got: list[int] = []
    with pytest.raises(ValueError, match="item 3"):
        for x in _reader(kind)(lambda: range(10), transform):
            got.append(x)
    assert got == [0, 1, 2]


def test_closing_early_stops_the_reader() -> None:
    read: list[int] = []

    def transform(x: int) -> int:
        read.append(x)
        return x

    gen = prefetched(itertools.count(), transform, ahead=4)
    assert [next(gen) for _ in range(3)] == [0, 1, 2]
    gen.close()
    assert _alive() == []
    # the reader stopped within 'ahead' items of the consumer (+1 being put when stopped)
    assert len(read) <= 3 + 4 + 1


def test_ahead_must_be_positive() -> None:
    with pytest.raises(ValueError):
        list(prefetched([1], lambda x: x, ahead=0))
