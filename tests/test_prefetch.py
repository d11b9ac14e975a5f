"""Reading ahead in a background thread (mavtool.io.prefetch): same results, in order, and
errors raised where they occurred."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Iterator

import pytest

from mavtool.errors import BadInput
from mavtool.io.prefetch import prefetched


def _alive() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "mavtool-prefetch"]


@pytest.mark.parametrize("ahead", [1, 3, 64])
def test_results_in_order(ahead: int) -> None:
    assert list(prefetched(range(500), lambda x: x * x, ahead=ahead)) == [x * x for x in range(500)]
    assert _alive() == []


def test_error_of_the_stream_after_the_earlier_items() -> None:
    def items() -> Iterator[int]:
        yield from range(5)
        raise BadInput("log.mcap", "damaged log, reading failed: bad chunk")

    got: list[int] = []
    with pytest.raises(BadInput, match="bad chunk"):
        for x in prefetched(items(), lambda x: x):
            got.append(x)
    assert got == [0, 1, 2, 3, 4]
    assert _alive() == []


def test_error_of_the_transform_at_its_item() -> None:
    def transform(x: int) -> int:
        if x == 3:
            raise ValueError("item 3")
        return x

    got: list[int] = []
    with pytest.raises(ValueError, match="item 3"):
        for x in prefetched(range(10), transform, ahead=8):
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
