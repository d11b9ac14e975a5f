"""numpy's and scipy's numerical warnings turned into mavtool's own one-line warnings.

A degenerate computation (a division by zero, an overflow, the mean of an empty slice) is
reported by numpy through Python's ``warnings`` module, which would print a multi-line
message with a source line on stderr. Inside :func:`collect_numeric_warnings` those
RuntimeWarnings are recorded instead and handed back as one-line sentences, which the
commands print as ``mavtool: warning: ...`` and store under ``"warnings"`` in their JSON.
Warnings of other categories are passed on unchanged.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def collect_numeric_warnings(sink: list[str], where: str | None = None) -> Iterator[list[str]]:
    """Record the RuntimeWarnings raised inside as ``"[where: ]numerical warning: ..."`` in ``sink``
    (each distinct message once, when the block ends); other warnings are re-issued."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield sink
    seen: set[str] = set(sink)
    head = f"{where}: " if where else ""
    for w in caught:
        if issubclass(w.category, RuntimeWarning):
            text = f"{head}numerical warning: {' '.join(str(w.message).split())}"
            if text not in seen:
                seen.add(text)
                sink.append(text)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


@contextmanager
def numeric_warnings() -> Iterator[list[str]]:
    """:func:`collect_numeric_warnings` into a new list, yielded (filled when the block ends)."""
    with collect_numeric_warnings([]) as out:
        yield out
